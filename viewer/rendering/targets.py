"""GPU resources the renderer owns: a geometry's buffers (`GpuMesh`, made lazily, only for
what a program reads) and the offscreen framebuffer it draws into (`Target`, multisampled if
asked, with its single-sample resolve). Each releases every GL object it made."""

from __future__ import annotations

import os
import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import SceneError

if TYPE_CHECKING:
    import moderngl

    from viewer.geometry.mesh import Geometry
    from viewer.rendering.guard import ContextGuard


# Below this many pixels an RGB read copies its channels in one thread (the hand-over to the
# helper costs more than half the copy: 0.061 against 0.066 ms at 256x256).
SPLIT_PIXELS = 256 * 256


def _channels(out: np.ndarray, rgba: np.ndarray, lo: int, hi: int) -> None:
    """Rows lo..hi of `rgba`'s red, green and blue into `out` (numpy copies without the GIL)."""
    for c in range(3):
        out[lo:hi, :, c] = rgba[lo:hi, :, c]


class Helper:
    """One worker thread of this process, for the second of two independent halves of a
    job. Plain locks, not concurrent.futures (whose import costs a cold shot 10 ms); a
    thread that finds it busy (another renderer's read) runs both halves itself."""

    def __init__(self) -> None:
        self._free = threading.Lock()  # held while a caller uses the worker
        self._go, self._done = threading.Lock(), threading.Lock()
        self._go.acquire()
        self._done.acquire()
        self._job: Callable[[], None] | None = None
        self._error: BaseException | None = None
        threading.Thread(target=self._serve, name="viewer-helper", daemon=True).start()

    def _serve(self) -> None:
        while True:
            self._go.acquire()
            try:
                assert self._job is not None  # run_pair sets it before releasing _go
                self._job()
            except BaseException as e:  # noqa: BLE001 (re-raised in the caller's thread)
                self._error = e
            self._done.release()

    def run_pair(self, first: Callable[[], None], second: Callable[[], None]) -> None:
        """first() in the worker and second() here, both done when this returns."""
        if not self._free.acquire(blocking=False):
            first()
            second()
            return
        try:
            self._job, self._error = first, None
            self._go.release()
            try:
                second()
            finally:
                self._done.acquire()
            if self._error is not None:
                raise self._error
        finally:
            self._job = None
            self._free.release()


_helper: tuple[int, Helper] | None = None


def helper() -> Helper:
    """This process's Helper, made at first use (a forked child makes its own: the parent's
    thread is not in it)."""
    global _helper
    pid = os.getpid()
    if _helper is None or _helper[0] != pid:
        _helper = (pid, Helper())
    return _helper[1]


@dataclass
class GpuMesh:
    """GL buffers of one geometry; created lazily, only for what a program reads.

    It holds its geometry weakly: a geometry the geometry cache has let go of is freed, and
    its buffers go at the next draw (`geometry` is then None)."""

    ref: weakref.ref
    origin: np.ndarray
    buffers: dict = field(default_factory=dict)
    vaos: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    textures: dict = field(default_factory=dict)  # (part, sRGB, nearest, map) -> texture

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
        self._readback = np.empty((0, 0, 4), np.uint8)  # RGB reads' RGBA, kept for the size
        self._invert = pack_invert(ctx)  # None: rows flipped by a copy
        if samples > 1:
            color = ctx.renderbuffer((width, height), 4, samples=samples)
            depth = ctx.depth_renderbuffer((width, height), samples=samples)
            self.fbo = ctx.framebuffer([color], depth)
            resolved = ctx.renderbuffer((width, height), 4)
            self.resolved = ctx.framebuffer([resolved])
            self._objects: list[moderngl.Renderbuffer | moderngl.Framebuffer] = [
                color,
                depth,
                self.fbo,
                resolved,
                self.resolved,
            ]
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
        """RGBA8 pixels (RGB8 unless `alpha`), row 0 at the top of the view: a new
        C-contiguous array the caller owns.

        RGB is read as RGBA into a buffer kept for this target, then copied channel by
        channel into the caller's array, the two halves of the rows in two threads:
        llvmpipe packs GL_RGB from its RGBA buffer a pixel at a time (0.75-0.83 ms at 800x600,
        3.4-3.6 ms at 1920x1080), while GL_RGBA is a plain copy (0.08 and 0.77 ms) and the
        channels' strided copies take 0.38 and 1.04 ms in two threads (numpy's one 3-of-4
        copy, `rgba[..., :3].copy()`, takes 3.3 ms). Every byte is the same (tested)."""
        fbo = self.resolve()
        w, h = self.size
        if alpha:
            out = np.empty((h, w, 4), np.uint8)
            if self._read_rgba(fbo, out):
                return out
            return out[::-1].copy()  # rows bottom first: flipped by a (row-wise) copy
        buf = self._readback
        if buf.shape != (h, w, 4):
            buf = self._readback = np.empty((h, w, 4), np.uint8)
        src = buf if self._read_rgba(fbo, buf) else buf[::-1]
        out = np.empty((h, w, 3), np.uint8)
        if w * h < SPLIT_PIXELS:
            _channels(out, src, 0, h)
        else:
            m = h // 2
            helper().run_pair(lambda: _channels(out, src, 0, m), lambda: _channels(out, src, m, h))
        return out

    def _read_rgba(self, fbo: moderngl.Framebuffer, out: np.ndarray) -> bool:
        """RGBA into `out`; True if its rows came top first (GL_MESA_pack_invert)."""
        if self._invert is None:
            fbo.read_into(out, components=4, alignment=1)
            return False
        self._invert(True)  # for this read only (texture reads would turn too)
        try:
            fbo.read_into(out, components=4, alignment=1)
        finally:
            self._invert(False)
        return True

    def release(self) -> None:
        """Every GL object this target made: framebuffers first, then their attachments."""
        if getattr(self.ctx, "fbo", None) in (self.fbo, self.resolved):
            # moderngl rebinds the framebuffer bound last after each creation: not a released
            # one (GL_INVALID_OPERATION in a context another renderer goes on drawing in).
            (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
        for o in sorted(self._objects, key=lambda o: not hasattr(o, "color_attachments")):
            o.release()
        self._objects = []


class Targets:
    """A renderer's offscreen target: one kept, of the size drawn last (a new size
    replaces it), checked against what the context can allocate."""

    def __init__(self, guard: ContextGuard) -> None:
        self.guard = guard
        self.held: dict[tuple[int, int, int], Target] = {}

    @property
    def ctx(self) -> moderngl.Context:
        self.guard.bind()
        return self.guard.ctx

    def check_samples(self, samples: int) -> None:
        mx = int(self.guard.ctx.max_samples)  # read at creation: no need to make it current
        if samples > 1 and (samples > mx or samples & (samples - 1)):
            raise SceneError(
                f"render.samples: {samples} is not supported by this context "
                f"(powers of two up to {mx}; 0 = off)"
            )

    def get(self, width: int, height: int, samples: int) -> Target:
        """The target of this size and sample count, made (and the one before released)
        if it is not the one kept."""
        key = (width, height, samples)
        t = self.held.get(key)
        if t is None:
            with self.guard.using():
                t = self._new(key)
        return t

    def _new(self, key: tuple[int, int, int]) -> Target:
        from viewer.rendering.contexts import target_problem

        width, height, samples = key
        t = self.held.get(key)
        if t is None:
            self.check_samples(samples)
            problem = target_problem(self.ctx, width, height, samples)
            if problem is not None:
                raise SceneError(f"render: {problem}; use a smaller size or fewer samples")
            # Create before releasing: moderngl rebinds the framebuffer bound before a
            # creation, and rebinding a released one is GL_INVALID_OPERATION.
            try:
                t = Target(self.ctx, width, height, samples)
            except Exception as e:  # noqa: BLE001 (moderngl.Error: the driver's own limit)
                if "framebuffer is not complete" not in str(e):
                    raise
                raise SceneError(
                    f"render: {width}x{height} at {max(samples, 1)} sample(s) is more than "
                    "this OpenGL context can allocate (its framebuffer is incomplete); use a "
                    "smaller size or fewer samples"
                ) from None
            for old in self.held.values():
                old.release()
            self.held = {key: t}
        return t

    def release(self) -> None:
        for t in self.held.values():
            t.release()
        self.held.clear()
