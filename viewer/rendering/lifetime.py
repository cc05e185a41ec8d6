"""A Renderer's life outside its own calls: released when dropped, refused after a fork.

Dropped without `release()`: each Renderer's context (llvmpipe: some 4.6 MB) stayed until
the process ended. `watch` gives it a `weakref.finalize` that holds only the context, never
the renderer, and releases it where that is safe: on the thread the collector runs in,
with the context made current for its own release and the thread's previous context current
again afterwards (EGL), so no other renderer's context ever gets its calls. Where that cannot
be done (the context is still current in another live thread, or OSMesa with another
context current here) the release waits in `_orphans` for the next Renderer made or dropped.

Forked: Mesa's llvmpipe keeps worker threads per process; a child forked after its parent
made a context inherits the driver's state without those threads, and its first draw waits
for them for ever (`ctx.finish()` in a `fork` multiprocessing pool). `os.register_at_fork`
notes the fork; a context made, or a Renderer used, in such a child is one line instead.
"""

from __future__ import annotations

import ctypes
import os
import threading
import weakref
from dataclasses import dataclass, field
from typing import Any

from viewer.errors import BackendError

_made_in: set[int] = set()  # the pids that made a headless context
_forked_from: int | None = None  # this process's parent pid, if it forked after one
_orphans: list[Life] = []
_lock = threading.Lock()


def _after_fork_in_child() -> None:
    global _forked_from
    if _made_in:
        _forked_from = next(iter(_made_in))
    _made_in.clear()
    _orphans.clear()  # the parent's to release, not ours


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def forked_message() -> str:
    return (
        f"a GL context was made in process {_forked_from} before it forked this one "
        f"({os.getpid()}): Mesa's threads do not survive a fork, so a context here would hang; "
        "use multiprocessing's 'spawn' or 'forkserver' start method "
        "(multiprocessing.get_context('spawn').Pool), or render only in the children"
    )


def check_not_forked() -> None:
    """Raise BackendError in a child forked after its parent made a context."""
    if _forked_from is not None:
        raise BackendError(forked_message())


def made_context() -> None:
    """Called once a headless context exists in this process."""
    _made_in.add(os.getpid())


@dataclass
class Life:
    """What a Renderer's finalizer may touch: its own context, never the renderer."""

    ctx: Any = None  # the moderngl context, when the renderer made it
    pid: int = field(default_factory=os.getpid)
    current_in: int | None = None  # the thread our context is current in
    released: bool = False


def watch(owner: object, life: Life) -> weakref.finalize:
    """Release `life.ctx` once `owner` is collected without `release()`."""
    f = weakref.finalize(owner, _dropped, life)
    f.atexit = False  # at exit the process's contexts go with it; no GL calls then
    return f


def _dropped(life: Life) -> None:
    with _lock:
        pending = [life, *_orphans]
        _orphans.clear()
    for one in pending:
        if not release_here(one):
            with _lock:
                _orphans.append(one)


def retry_orphans() -> None:
    """A release that had to wait: tried again (a Renderer is being made)."""
    if _orphans:
        _dropped(Life(released=True))


def release_here(life: Life) -> bool:
    """Release the context in this thread if that is safe; False when it must wait."""
    if life.released or life.ctx is None or life.pid != os.getpid():
        life.released = True
        return True
    me = threading.get_ident()
    held = life.current_in
    if held not in (None, me) and held in {t.ident for t in threading.enumerate()}:
        return False  # current in a live thread: EGL binds a context to one thread at once
    ctx = life.ctx
    extra = getattr(ctx, "extra", None) or {}
    loader = extra.get("osmesa_loader")
    if loader is not None:
        return _release_osmesa(life, loader)
    saved = _egl_current()
    try:
        ctx.__enter__()  # its own release's calls go to it, not to the thread's context
        ctx.release()
    except Exception:  # noqa: BLE001 (a finalizer must not raise; the context is lost anyway)
        pass
    finally:
        _egl_restore(saved)
    life.released, life.ctx = True, None
    from viewer.rendering.guard import forget_bound

    forget_bound(ctx)
    return True


def _release_osmesa(life: Life, loader: Any) -> bool:
    lib = getattr(loader, "lib", None)
    current = None
    if lib is not None:
        lib.OSMesaGetCurrentContext.restype = ctypes.c_void_p
        current = lib.OSMesaGetCurrentContext()
    if current and current != getattr(loader, "handle", None):
        return False  # another OSMesa context is current here: not ours to unbind
    try:
        loader.__enter__()  # its own release's calls go to it
        life.ctx.release()
        loader.release()
    except Exception:  # noqa: BLE001 (a finalizer must not raise)
        pass
    life.released, life.ctx = True, None
    return True


def _egl() -> Any:
    lib = ctypes.CDLL("libEGL.so.1")
    for name in ("eglGetCurrentDisplay", "eglGetCurrentContext", "eglGetCurrentSurface"):
        getattr(lib, name).restype = ctypes.c_void_p
    lib.eglGetCurrentSurface.argtypes = [ctypes.c_int]
    lib.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    return lib


def _egl_current() -> tuple | None:
    """This thread's EGL binding (display, draw, read, context), or None without EGL."""
    try:
        lib = _egl()
    except OSError:
        return None
    return (
        lib.eglGetCurrentDisplay(),
        lib.eglGetCurrentSurface(0x3059),  # EGL_DRAW
        lib.eglGetCurrentSurface(0x305A),  # EGL_READ
        lib.eglGetCurrentContext(),
    )


def _egl_restore(saved: tuple | None) -> None:
    """The thread's binding as it was; with none, nothing current (so the released context,
    kept alive by EGL while current, is really destroyed)."""
    if saved is None:
        return
    lib = _egl()
    display, draw, read, context = saved
    if context:
        lib.eglMakeCurrent(display, draw, read, context)
        return
    now = lib.eglGetCurrentDisplay()
    if now:
        lib.eglMakeCurrent(now, None, None, None)
