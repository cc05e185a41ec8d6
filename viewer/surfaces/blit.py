"""The few raw GL calls moderngl lacks for a resizable default framebuffer.

moderngl's `ctx.screen` keeps the size the window had when the context was made, so
`copy_framebuffer` and `read` clip after a resize; these take the size each call. The
functions come from the window system's loader (glfw.get_proc_address).
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from types import ModuleType

    import moderngl

_GL_READ_FRAMEBUFFER, _GL_DRAW_FRAMEBUFFER = 0x8CA8, 0x8CA9
_GL_COLOR_BUFFER_BIT, _GL_NEAREST, _GL_LINEAR, _GL_BACK = 0x4000, 0x2600, 0x2601, 0x0405
_GL_PACK_ALIGNMENT, _GL_RGB, _GL_RGBA, _GL_UNSIGNED_BYTE = 0x0D05, 0x1907, 0x1908, 0x1401
_GL_SCISSOR_TEST = 0x0C11


class Blit:
    """Copy a target onto the window's back buffer, and read that back (the `S` key)."""

    def __init__(self, glfw: ModuleType) -> None:
        def fn(name: str, *args: type) -> Callable[..., None]:
            return ctypes.CFUNCTYPE(None, *args)(glfw.get_proc_address(name))

        u, i = ctypes.c_uint, ctypes.c_int
        self._bind = fn("glBindFramebuffer", u, u)
        self._blit = fn("glBlitFramebuffer", i, i, i, i, i, i, i, i, u, u)
        self._read_buffer = fn("glReadBuffer", u)
        self._disable = fn("glDisable", u)
        self._pixel_store = fn("glPixelStorei", u, i)
        self._read_pixels = fn("glReadPixels", i, i, i, i, u, u, ctypes.c_void_p)

    def present(
        self, src_fbo: moderngl.Framebuffer, w: int, h: int, src: tuple[int, int] | None = None
    ) -> None:
        """Copy the resolved target onto the window's back buffer, pixel for pixel; a
        smaller one (`src`: its size, a proxy at a lower resolution) scaled up, filtered."""
        self._bind(_GL_READ_FRAMEBUFFER, src_fbo.glo)
        self._bind(_GL_DRAW_FRAMEBUFFER, 0)
        sw, sh = src or (w, h)
        f = _GL_NEAREST if (sw, sh) == (w, h) else _GL_LINEAR
        self._blit(0, 0, sw, sh, 0, 0, w, h, _GL_COLOR_BUFFER_BIT, f)

    def copy(
        self, src_fbo: moderngl.Framebuffer, size: tuple[int, int], at: tuple[int, int]
    ) -> None:
        """Copy `size` pixels of `src_fbo` 1:1 onto the back buffer with their lower left
        corner at `at` (GL's rows, bottom up): a figure's panel into its rectangle. The
        scissor test clips a blit, and moderngl leaves it on with the last target's box
        (programs.py's warm-up restores it so): off, or a panel beyond that box is lost."""
        self._disable(_GL_SCISSOR_TEST)
        self._bind(_GL_READ_FRAMEBUFFER, src_fbo.glo)
        self._bind(_GL_DRAW_FRAMEBUFFER, 0)
        (w, h), (x, y) = size, at
        self._blit(0, 0, w, h, x, y, x + w, y + h, _GL_COLOR_BUFFER_BIT, _GL_NEAREST)

    def read(self, w: int, h: int, alpha: bool) -> np.ndarray:
        """The window's back buffer (what the next swap shows), row 0 at the top."""
        c = 4 if alpha else 3
        out = np.empty((h, w, c), np.uint8)
        self._bind(_GL_READ_FRAMEBUFFER, 0)
        self._read_buffer(_GL_BACK)
        self._pixel_store(_GL_PACK_ALIGNMENT, 1)
        self._read_pixels(
            0, 0, w, h, _GL_RGBA if alpha else _GL_RGB, _GL_UNSIGNED_BYTE, out.ctypes.data
        )
        return np.ascontiguousarray(out[::-1])
