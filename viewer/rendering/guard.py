"""The thread/context guard: one thread at a time uses a renderer, with its GL context
current in that thread for the duration (EGL binds a context to one thread at a time).

A renderer may pass from thread to thread in turn; used from two threads at once it
raises `ViewerError` (IN_USE). A context passed in (the window's) is the caller's to make
current; one the renderer made is made current here and handed back when a use ends.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from viewer.errors import ViewerError

if TYPE_CHECKING:
    import moderngl

    from viewer.rendering import lifetime

IN_USE = "Renderer is in use by another thread; use one Renderer per thread, or take turns"

_bound = threading.local()  # .ctx: the moderngl context this module last made current here


def forget_bound(ctx: object) -> None:
    """`ctx` is released: it is no longer the one current in this thread."""
    if getattr(_bound, "ctx", None) is ctx:
        _bound.ctx = None


class ContextGuard:
    """One renderer's context and the lock that lets one thread use it at a time.

    `owns`: the context was made for the renderer (it binds and releases it); `life`: what
    the finalizer may release (lifetime.py), which also keeps the thread it is current in."""

    def __init__(self, ctx: moderngl.Context, owns: bool, life: lifetime.Life) -> None:
        self.ctx = ctx
        self.owns = owns
        self.released = False
        self.life = life
        self._lock = threading.Lock()  # held while a thread uses the renderer
        self._user: int | None = None  # that thread's ident
        self._depth = 0  # nested uses by that thread
        if owns:
            _bound.ctx = ctx  # creation made it current here
            self.current_in = threading.get_ident()
            self.hand_back()  # so that any thread may take it first

    @property
    def current_in(self) -> int | None:
        """The thread our own context is current in (kept where the finalizer sees it)."""
        return self.life.current_in

    @current_in.setter
    def current_in(self, ident: int | None) -> None:
        self.life.current_in = ident

    def bind(self) -> None:
        """Make our own context current in this thread, unless it already is. A context
        passed in (the window's) is the caller's to make current (`make_current`)."""
        if not self.owns or self.released or getattr(_bound, "ctx", None) is self.ctx:
            return
        me = threading.get_ident()
        held = self.current_in
        if held not in (None, me) and held in {t.ident for t in threading.enumerate()}:
            # EGL binds a context to one thread at a time; that thread took it outside
            # render() and has not handed it back (it is idle: the guard is free).
            raise ViewerError(
                "Renderer: its GL context is still current in another thread (used there "
                "outside render()); call release_thread() there first"
            )
        self.ctx.__enter__()  # moderngl makes the context current
        _bound.ctx = self.ctx
        self.current_in = me

    def hand_back(self) -> None:
        """Release our own context from this thread, so that another thread may take it."""
        if self.owns and not self.released and self.current_in == threading.get_ident():
            self.ctx.__exit__(None, None, None)
            self.current_in = None
            if getattr(_bound, "ctx", None) is self.ctx:  # (forget_bound, inline: per render)
                _bound.ctx = None

    def enter(self) -> None:
        """Take the renderer for this thread (nested uses by it count), its context current."""
        if self.life.pid != os.getpid():
            raise ViewerError(
                f"Renderer: made in process {self.life.pid}, used in {os.getpid()} forked "
                "from it; its GL context cannot cross a fork: make the Renderer in the child "
                "process, with the 'spawn' or 'forkserver' start method"
            )
        me = threading.get_ident()
        if self._user != me:
            if not self._lock.acquire(blocking=False):
                raise ViewerError(IN_USE)
            self._user = me
        self._depth += 1
        try:
            self.bind()
        except BaseException:
            self.leave()
            raise

    def leave(self, hand_back: bool = False) -> None:
        """Undo one `enter`; the last one lets the renderer go (and the context, if asked)."""
        self._depth -= 1
        if self._depth == 0:
            try:
                if hand_back:
                    self.hand_back()
            finally:
                self._user = None
                self._lock.release()

    @contextmanager
    def using(self, hand_back: bool = False) -> Iterator[None]:
        """One thread at a time; the context current in it for the duration."""
        self.enter()
        try:
            yield
        finally:
            self.leave(hand_back)

    def make_current(self) -> None:
        """Draw into this context (several renderers may live in one process)."""
        with self.using():
            if self.released:
                return
            self.ctx.__enter__()  # even if another renderer's context was made current
            _bound.ctx = self.ctx
            if self.owns:
                self.current_in = threading.get_ident()

    def release_context(self) -> None:
        """Under `using`: release a context we made (and its OSMesa loader); one passed in
        stays usable. Nothing is left for the finalizer either way."""
        owned, self.owns = self.owns, False
        self.released = owned
        self.life.released, self.life.ctx = True, None
        if owned:
            ctx = self.ctx
            loader = (getattr(ctx, "extra", None) or {}).get("osmesa_loader")
            ctx.release()
            forget_bound(ctx)
            self.current_in = None
            if loader is not None:
                loader.release()
