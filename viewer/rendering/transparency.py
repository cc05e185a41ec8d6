"""Which surfaces are transparent, and with what alpha (rendering/peeling.py draws them).

A mesh's `opacity` below 1, or a glTF part with alphaMode BLEND (drawn with the file's
colours) whose baseColorFactor alpha is below 1 or whose base-colour texture is sampled
(its texels' alpha multiplies the opacity per point), or whose nodes carry COLOR_0's
alpha below 1 (it multiplies the opacity per node, interpolated as the colours are). MASK
and OPAQUE parts stay as they were; points and lines are drawn opaque.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from viewer.geometry.nodealpha import has_node_alpha
from viewer.rendering.materials import part_colored, part_textured

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry, Part
    from viewer.rendering.frame import Frame
    from viewer.scene.spec import Material, MeshSpec

MAX_LAYERS = 8  # transparent layers peeled at most per pixel (exact up to this depth)


def item_alpha(spec: MeshSpec, part: Part, base: Material) -> tuple[float, bool]:
    """(opacity, texel alpha) of a mesh part: the mesh's `opacity` times, for a glTF BLEND
    part drawn with the file's colours, baseColorFactor's alpha; texel alpha: that part's
    base-colour texture's alpha multiplies it per point too."""
    fm = part.material
    blend = fm is not None and base.file_colors and fm.alpha_mode == "BLEND"
    if not blend or fm is None:
        return spec.opacity, False
    return spec.opacity * fm.alpha, part_textured(part, base)


def node_alpha(geo: Geometry, part: Part, base: Material) -> bool:
    """Is a part's alpha COLOR_0's per node too: a glTF BLEND part drawn with the file's
    colours whose nodes carry an alpha column (geometry/nodealpha.py: only BLEND parts with
    some node alpha below 1 get one)? Then the part is a transparent layer."""
    fm = part.material
    blend = fm is not None and base.file_colors and fm.alpha_mode == "BLEND"
    return blend and part_colored(geo, part, base) and has_node_alpha(geo.node_colors)


def node_mask(geo: Geometry, part: Part, base: Material) -> bool:
    """Does a glTF MASK part's cutoff test read COLOR_0's alpha (its nodes carry one)? The
    spec's alpha is the base colour's: factor x texture x COLOR_0."""
    fm = part.material
    mask = fm is not None and base.file_colors and fm.alpha_mode == "MASK"
    return mask and part_colored(geo, part, base) and has_node_alpha(geo.node_colors)


def is_transparent(alpha: tuple[float, bool]) -> bool:
    """A part with this (opacity, texel alpha) is drawn as a transparent layer."""
    return alpha[0] < 1.0 or alpha[1]


def transparent_scene(loaded: Loaded, frame: Frame) -> bool:
    """Does the frame draw a transparent surface (then every program writes linear values
    to the float targets, and the final pass encodes)?"""
    sc = loaded.scene
    for i, (spec, geo) in enumerate(zip(sc.meshes, loaded.geometries, strict=True)):
        if geo.kind != "cells":
            continue  # points and lines are drawn opaque
        base = frame.materials[i] if frame.materials else spec.material
        for p in geo.draw_parts:
            if is_transparent(item_alpha(spec, p, base)) or node_alpha(geo, p, base):
                return True
    return False


__all__ = [
    "MAX_LAYERS",
    "is_transparent",
    "item_alpha",
    "node_alpha",
    "node_mask",
    "transparent_scene",
]
