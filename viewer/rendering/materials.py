"""The material each part is drawn with. Precedence (docs/materials.md): the built-in
defaults, then the file's material (glTF's default material included), then what the user
gave (Material.user_keys: scene keys, flags, keywords, the window's keys).

Where a part's colour varies over it (the file's node colours, a texture), the shaders read
that colour C per point and the material's Ca and Cd become factors on it:
Ca = Ca_part * C, Cd = Cd_part * C. A part with node colours and no material of its own keeps
the lecture's rule (Ca = Cd = C: factors of 1); a textured part whose file gives no colour
shows its texture as it is (factors of 1). See docs/materials.md.
"""

from __future__ import annotations

import dataclasses

from viewer.geometry.materials import FileMaterial
from viewer.geometry.mesh import Geometry, Part
from viewer.scene.spec import Material

WHITE = (1.0, 1.0, 1.0)


def part_colored(geo: Geometry, part: Part, base: Material) -> bool:
    """The part's nodes carry colours the shaders read (the file's, when they are used)."""
    return base.file_colors and part.colored and geo.node_colors is not None


def part_textured(part: Part, base: Material) -> bool:
    return base.file_colors and part.material is not None and part.material.has_texture


def part_emissive(part: Part, base: Material) -> bool:
    """The part's emissive map is drawn (the file's, when they are used): Ie * E(uv)."""
    fm = part.material
    return base.file_colors and fm is not None and fm.has_emissive_texture


def part_material(geo: Geometry, part: Part, base: Material, coefficients_set: bool) -> Material:
    """`base` (the scene's, or the window's) with the part's file colours; the file's ks and
    n (glTF roughness) too, unless `coefficients_set` (the window changed them)."""
    if not base.file_colors:
        return base
    fm = part.material
    colored = part_colored(geo, part, base)
    if fm is None:
        if colored:  # C alone: Ca = Cd = C, the lecture's point colour (the reference's)
            return dataclasses.replace(base, diffuse_color=WHITE, ambient_color=WHITE)
        return base
    user = base.user_keys()  # what the user gave wins over the file's material
    kw = {k: v for k, v in _file_keys(fm, colored, coefficients_set).items() if k not in user}
    return dataclasses.replace(base, **kw) if kw else base


def _file_keys(fm: FileMaterial, colored: bool, coefficients_set: bool) -> dict:
    """The Material keys the file's material gives (rendering's names)."""
    kw: dict = {}
    diffuse = fm.diffuse
    if diffuse is None and (fm.has_texture or colored):
        diffuse = WHITE
    if diffuse is not None:
        kw["diffuse_color"] = diffuse
        kw["ambient_color"] = fm.ambient if fm.ambient is not None else diffuse
    elif fm.ambient is not None:
        kw["ambient_color"] = fm.ambient
    if fm.specular is not None:
        kw["specular_color"] = fm.specular
    if fm.emission is not None:
        kw["emission"] = fm.emission
    if not coefficients_set:
        if fm.ks is not None:
            kw["ks"] = fm.ks
        if fm.n is not None:
            kw["n"] = fm.n
    return kw
