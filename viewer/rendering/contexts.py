"""The seam between surfaces and GL: EGL (surfaceless), OSMesa, or an existing window context.

EGL and OSMesa share Mesa's dispatch library; use one backend per process.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable
from typing import TYPE_CHECKING

from viewer.errors import BackendError

if TYPE_CHECKING:
    import moderngl

BACKENDS = ("auto", "egl", "osmesa")
GL_REQUIRE = 330


def egl() -> moderngl.Context:
    """A surfaceless EGL context (Mesa's llvmpipe on a machine without a GPU)."""
    import moderngl

    try:
        # moderngl's stub types its **settings as dicts; glcontext takes these strings
        try:  # the sonames: glcontext's own lookup runs `ldconfig -p` twice (5-10 ms)
            ctx = moderngl.create_context(
                standalone=True,
                backend="egl",  # type: ignore[arg-type]
                require=GL_REQUIRE,
                libgl="libGL.so.1",  # type: ignore[arg-type]
                libegl="libEGL.so.1",  # type: ignore[arg-type]
            )
        except Exception:
            ctx = moderngl.create_context(
                standalone=True,
                backend="egl",  # type: ignore[arg-type]
                require=GL_REQUIRE,
            )
    except Exception as e:
        raise BackendError(
            f"EGL: cannot create an OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE % 100 // 10} context "
            f"({str(e).strip().splitlines()[0] if str(e) else type(e).__name__}); "
            "install libegl1 and libgl1-mesa-dri, or use --backend osmesa"
        ) from None
    ctx.extra = {"proc_address": _egl_proc_address}
    return ctx


def _egl_proc_address(name: str) -> int:
    lib = ctypes.CDLL("libEGL.so.1")
    lib.eglGetProcAddress.restype = ctypes.c_void_p
    lib.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    return lib.eglGetProcAddress(name.encode()) or 0


GL_PACK_INVERT_MESA = 0x8758


def pack_invert(ctx: moderngl.Context) -> Callable[[bool], None] | None:
    """A switch for GL_MESA_pack_invert (glReadPixels then returns the rows top first, so the
    read-back needs no flip copy: 0.3 ms a frame at 800x600), or None where the driver has no
    such extension or the context's function loader is not ours to ask."""
    extra = getattr(ctx, "extra", None)
    if not isinstance(extra, dict) or "proc_address" not in extra:
        return None  # not a context made here
    if "pack_invert" in extra:
        return extra["pack_invert"]
    switch = None
    proc = extra["proc_address"]
    if "GL_MESA_pack_invert" in ctx.extensions:
        address = proc("glPixelStorei")
        if address:
            store = ctypes.CFUNCTYPE(None, ctypes.c_uint, ctypes.c_int)(address)

            def switch(on: bool) -> None:
                store(GL_PACK_INVERT_MESA, 1 if on else 0)

    extra["pack_invert"] = switch
    return switch


class _OSMesaLoader:
    """moderngl loader over OSMesaGetProcAddress; keeps the OSMesa context alive."""

    OSMESA_FORMAT, OSMESA_RGBA, OSMESA_DEPTH_BITS = 0x22, 0x1908, 0x30
    OSMESA_PROFILE, OSMESA_CORE_PROFILE = 0x33, 0x34
    OSMESA_MAJOR, OSMESA_MINOR = 0x36, 0x37

    def __init__(self) -> None:
        import ctypes.util  # only here: it imports subprocess, which an EGL shot never needs

        name = ctypes.util.find_library("OSMesa")
        lib = None
        for cand in ([name] if name else []) + ["libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"]:
            try:
                lib = ctypes.CDLL(cand)
                break
            except OSError:
                continue
        if lib is None:
            raise BackendError("OSMesa: libOSMesa not found; install libosmesa6 (Debian/Ubuntu)")
        lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
        lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
        lib.OSMesaMakeCurrent.argtypes = [
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_uint,
            ctypes.c_int,
            ctypes.c_int,
        ]
        lib.OSMesaGetProcAddress.restype = ctypes.c_void_p
        lib.OSMesaGetProcAddress.argtypes = [ctypes.c_char_p]
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        attrs = (ctypes.c_int * 13)(
            self.OSMESA_FORMAT,
            self.OSMESA_RGBA,
            self.OSMESA_DEPTH_BITS,
            24,
            self.OSMESA_PROFILE,
            self.OSMESA_CORE_PROFILE,
            self.OSMESA_MAJOR,
            GL_REQUIRE // 100,
            self.OSMESA_MINOR,
            GL_REQUIRE % 100 // 10,
            0,
            0,
            0,
        )
        handle = lib.OSMesaCreateContextAttribs(attrs, None)
        if not handle:
            raise BackendError("OSMesa: cannot create an OpenGL 3.3 core context")
        # We draw into framebuffer objects; OSMesa still wants a (tiny) default buffer.
        self._buffer = (ctypes.c_ubyte * 16)()
        if not lib.OSMesaMakeCurrent(handle, self._buffer, 0x1401, 1, 1):  # GL_UNSIGNED_BYTE
            raise BackendError("OSMesa: cannot make the context current")
        self.lib, self.handle = lib, handle

    def __enter__(self) -> None:
        """moderngl's `ctx.__enter__` lands here: make this context current again."""
        if self.handle:
            self.lib.OSMesaMakeCurrent(self.handle, self._buffer, 0x1401, 1, 1)

    def __exit__(self, *exc: object) -> None:
        """Stay current: the next renderer to draw makes its own context current."""

    def load_opengl_function(self, name: str) -> int:
        return self.lib.OSMesaGetProcAddress(name.encode()) or 0

    def release(self) -> None:
        if self.handle:
            self.lib.OSMesaDestroyContext(self.handle)
            self.handle = None


def osmesa() -> moderngl.Context:
    """An OSMesa context (Mesa's software renderer, no display and no EGL needed)."""
    import moderngl

    loader = _OSMesaLoader()
    try:
        moderngl.init_context(loader=loader)
        ctx = moderngl.get_context()
    except Exception as e:
        loader.release()
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise BackendError(
            f"OSMesa: moderngl cannot use the context ({first}); install libosmesa6 (Debian/Ubuntu)"
        ) from None
    ctx.extra = {"osmesa_loader": loader, "proc_address": loader.load_opengl_function}
    return ctx


def create(backend: str = "auto") -> moderngl.Context:
    """A headless context: EGL, or OSMesa when EGL is unavailable or asked for."""
    if backend not in BACKENDS:
        raise BackendError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    from viewer.rendering import lifetime

    lifetime.check_not_forked()  # a child forked after a context was made would hang
    ctx = _create(backend)
    lifetime.made_context()
    return ctx


def _create(backend: str) -> moderngl.Context:
    if backend == "egl":
        return egl()
    if backend == "osmesa":
        return osmesa()
    try:
        return egl()
    except BackendError as e_egl:
        try:
            return osmesa()
        except BackendError as e_os:
            raise BackendError(
                f"no headless OpenGL context ({_reason(e_egl)}; {_reason(e_os)}): install "
                "libegl1 and libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa)"
            ) from None


def _reason(e: BackendError) -> str:
    """The failure without its own install advice, for the combined one-line message."""
    return str(e).split("; install", 1)[0]


def from_window() -> moderngl.Context:
    """The context of the current window (glfw made it current)."""
    import glfw
    import moderngl

    ctx = moderngl.create_context(require=GL_REQUIRE)
    ctx.extra = {"proc_address": lambda name: glfw.get_proc_address(name) or 0}
    return ctx


def describe(ctx: moderngl.Context) -> str:
    info = ctx.info
    return f"{info.get('GL_RENDERER', '?')} / {info.get('GL_VERSION', '?')}"


def target_problem(ctx: moderngl.Context, width: int, height: int, samples: int) -> str | None:
    """Why the context cannot hold a width x height target at `samples`, or None.

    The driver's own limits first (GL_MAX_RENDERBUFFER_SIZE, GL_MAX_SAMPLES), then memory: the
    colour and depth attachments (4 bytes each per sample), the resolve and the read-back,
    against what the machine has available (llvmpipe keeps them in system memory)."""
    limit = int(ctx.info.get("GL_MAX_RENDERBUFFER_SIZE") or 0)
    if limit and max(width, height) > limit:
        return f"{width}x{height} is larger than this context's {limit}x{limit} targets"
    n = max(samples, 1)
    need = width * height * (8 * n + 4 + 4 + 3)
    from viewer.geometry.readers import available_memory

    have = available_memory()
    if have and need > have:
        return (
            f"{width}x{height} at {n} sample(s) needs about {need / 2**30:.1f} GiB, more "
            f"than the {have / 2**30:.1f} GiB available"
        )
    return None
