"""Extra passes beside the colour image: depth, view-space normals and the coverage mask.

Dataset and CI users need the geometry of a shot as well as its pixels. One more draw of
the same loaded meshes with the same view (the renderer's buffers, not a second upload)
into a float framebuffer gives all three at once: rgb the shading normal in view space, a
the depth along the view axis. Single-sampled on purpose: an MSAA-averaged depth or normal
is a value of no surface, and the mask must be exactly 0 or 255.

The normal is the one the method shades with: the cell normal for flat (flat.geom's, turned
to the side seen), the interpolated node normal renormalised for Gouraud and Phong (Phong's
per-pixel normal; Gouraud evaluates the model at the nodes with those very normals).
Point clouds and polylines are not drawn into the passes (they have no surface).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from viewer.rendering.programs import ProgramKey
from viewer.rendering.uniforms import pass_values, write_uniforms

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.rendering.frame import Frame
    from viewer.rendering.renderer import Renderer

NO_SURFACE = -1.0  # the clear value of the depth channel: no cell covers the pixel
DEPTH_LEVELS = 65535  # a 16-bit depth PNG: 0 at near, 65535 at far (and where nothing is)


@dataclass(frozen=True)
class Passes:
    """The passes of one frame, row 0 at the top like `Renderer.render`'s pixels.

    `depth`: (H, W) float32 distance from the eye along the view axis (view-space -z), in
    world units; +inf where no cell covers the pixel. `normal`: (H, W, 3) float32 unit
    shading normal in view space (x right, y up, z towards the eye); 0 where nothing is.
    `mask`: (H, W) bool coverage. `near`, `far`: the frame's fitted clipping planes, which
    the 16-bit depth PNG is linear between."""

    depth: np.ndarray
    normal: np.ndarray
    mask: np.ndarray
    near: float
    far: float
    projection: str
    normals: str  # "cell" (flat) or "node" (Gouraud, Phong): which normal `normal` is

    def depth16(self) -> np.ndarray:
        """(H, W) uint16: round(65535 (d - near) / (far - near)), 65535 where nothing is."""
        span = self.far - self.near
        t = (self.depth.astype(np.float64) - self.near) / span
        t = np.where(self.mask, np.clip(t, 0.0, 1.0), 1.0)
        return np.rint(t * DEPTH_LEVELS).astype(np.uint16)

    def normal8(self) -> np.ndarray:
        """(H, W, 3) uint8: round(255 (n + 1) / 2) per component; 0 where nothing is."""
        v = np.rint((np.clip(self.normal, -1.0, 1.0) + 1.0) * 127.5).astype(np.uint8)
        v[~self.mask] = 0
        return v

    def mask8(self) -> np.ndarray:
        """(H, W) uint8: 255 where a cell covers the pixel, 0 elsewhere."""
        return np.where(self.mask, 255, 0).astype(np.uint8)


def draw_passes(renderer: Renderer, loaded: Loaded, frame: Frame) -> Passes:
    """Draw `loaded` under `frame` once more into a float target of the scene's size (the
    renderer's own context and uploaded buffers) and read the three passes back."""
    with renderer.using(hand_back=True):
        return _draw(renderer, loaded, frame)


def _draw(renderer: Renderer, loaded: Loaded, frame: Frame) -> Passes:
    import moderngl

    ctx = renderer.ctx
    r = loaded.scene.render
    w, h = r.width, r.height
    node = frame.shading != "flat"
    key = ProgramKey("passes", (("NODE_NORMALS", ""),) if node else ())
    prog = renderer.programs.get(key)
    view = frame.view
    write_uniforms(prog, pass_values(view, loaded.origin))
    tex = ctx.texture((w, h), 4, dtype="f4")
    depth = ctx.depth_renderbuffer((w, h))
    fbo = ctx.framebuffer([tex], depth)
    try:
        renderer.begin(fbo, r, clear=False)  # the draw's own depth test and culling
        fbo.clear(0.0, 0.0, 0.0, NO_SURFACE, depth=1.0)
        for geo in loaded.geometries:
            if geo.kind != "cells":
                continue  # points and polylines: no surface to measure
            gpu = renderer.gpu
            geo = gpu.drawn(geo, node)  # "auto" normals: maybe the geometry split at creases
            g = gpu.mesh(geo, loaded.origin)
            vao = g.vaos.get(key)
            if vao is None:
                content = [(gpu.buffer(g, "a_pos"), "3f", "a_pos")]
                if node:
                    content.append((gpu.buffer(g, "a_normal"), "3f", "a_normal"))
                vao = g.vaos[key] = ctx.vertex_array(
                    prog,
                    content,
                    index_buffer=gpu.buffer(g, "cells"),
                    index_element_size=4,
                )
            for part in geo.draw_parts:
                vao.render(moderngl.TRIANGLES, vertices=3 * part.count, first=3 * part.start)
        ctx.finish()
        data = np.frombuffer(fbo.read(components=4, dtype="f4", alignment=1), np.float32)
    finally:
        if getattr(ctx, "fbo", None) is fbo:
            (ctx.screen or ctx.detect_framebuffer(0)).use()
        fbo.release()
        tex.release()
        depth.release()
    px = data.reshape(h, w, 4)[::-1]
    mask = px[:, :, 3] != NO_SURFACE
    d = np.where(mask, px[:, :, 3], np.inf).astype(np.float32)
    n = np.where(mask[:, :, None], px[:, :, :3], 0.0).astype(np.float32)
    return Passes(
        depth=np.ascontiguousarray(d),
        normal=np.ascontiguousarray(n),
        mask=np.ascontiguousarray(mask),
        near=float(view.near),
        far=float(view.far),
        projection=view.projection,
        normals="node" if node else "cell",
    )
