"""GPU resources the renderer owns: a geometry's buffers (`GpuMesh`, made lazily, only for
what a program reads) and the offscreen framebuffer it draws into (`Target`, multisampled if
asked, with its single-sample resolve). Each releases every GL object it made."""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import moderngl

    from viewer.geometry.mesh import Geometry


@dataclass
class GpuMesh:
    """GL buffers of one geometry; created lazily, only for what a program reads.

    It holds its geometry weakly: a geometry the geometry cache has let go of is freed, and
    its buffers go at the next draw (`geometry` is then None)."""

    ref: weakref.ref
    origin: np.ndarray
    version: int = 0  # the geometry's version its buffers were made from
    buffers: dict = field(default_factory=dict)
    vaos: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    textures: dict = field(default_factory=dict)  # (part, sRGB, nearest) -> texture

    @property
    def geometry(self) -> Geometry | None:
        return self.ref()

    @property
    def nbytes(self) -> int:
        return sum(int(b.size) for b in self.buffers.values()) + sum(
            t.width * t.height * 4 for t in self.textures.values()
        )

    def release(self) -> None:
        for v in self.vaos.values():
            v.release()
        for b in self.buffers.values():
            b.release()
        for t in self.textures.values():
            t.release()
        self.vaos.clear()
        self.buffers.clear()
        self.textures.clear()


class Target:
    """An offscreen framebuffer (multisampled if asked) with its single-sample resolve."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int, samples: int = 0) -> None:
        from viewer.rendering.contexts import pack_invert

        self.ctx, self.size, self.samples = ctx, (width, height), samples
        self._readback = bytearray()
        self._invert = pack_invert(ctx)  # None: rows flipped by a copy
        if samples > 1:
            color = ctx.renderbuffer((width, height), 4, samples=samples)
            depth = ctx.depth_renderbuffer((width, height), samples=samples)
            self.fbo = ctx.framebuffer([color], depth)
            resolved = ctx.renderbuffer((width, height), 4)
            self.resolved = ctx.framebuffer([resolved])
            self._objects = [color, depth, self.fbo, resolved, self.resolved]
        else:
            color = ctx.renderbuffer((width, height), 4)
            depth = ctx.depth_renderbuffer((width, height))
            self.fbo = self.resolved = ctx.framebuffer([color], depth)
            self._objects = [color, depth, self.fbo]

    def resolve(self) -> moderngl.Framebuffer:
        if self.fbo is not self.resolved:
            self.ctx.copy_framebuffer(self.resolved, self.fbo)
        return self.resolved

    def read(self, alpha: bool) -> np.ndarray:
        """RGBA8 pixels, row 0 at the top of the view."""
        fbo = self.resolve()
        w, h = self.size
        c = 4 if alpha else 3  # GL drops alpha as it reads: a 4-to-3 numpy copy was 2 ms
        if self._invert is not None:
            # Mesa reads the rows top first into the caller's own array: no copy at all.
            out = np.empty((h, w, c), np.uint8)
            self._invert(True)  # for this read only (texture reads would turn too)
            try:
                fbo.read_into(out, components=c, alignment=1)
            finally:
                self._invert(False)
            return out
        # Else into a buffer kept for this size: a fresh 1.4 MB `bytes` each frame, freed
        # right after the flip, costs its page faults every time (1.24 ms against 0.47 ms
        # at 800x600).
        n = w * h * c
        if len(self._readback) != n:
            self._readback = bytearray(n)
        fbo.read_into(self._readback, components=c, alignment=1)
        # rows flipped into a new array: the caller owns it, the buffer is ours
        return np.frombuffer(self._readback, np.uint8).reshape(h, w, c)[::-1].copy()

    def release(self) -> None:
        """Every GL object this target made: framebuffers first, then their attachments."""
        if getattr(self.ctx, "fbo", None) in (self.fbo, self.resolved):
            # moderngl rebinds the framebuffer bound last after each creation: not a released
            # one (GL_INVALID_OPERATION in a context another renderer goes on drawing in).
            (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
        for o in sorted(self._objects, key=lambda o: not hasattr(o, "color_attachments")):
            o.release()
        self._objects = []
