"""A Renderer's life outside its calls: a kept one never holds the caller's in-memory meshes,
a dropped one releases its context (weakref.finalize, on a thread and context where that is
safe), and a `fork` child after the parent rendered is one line instead of a hang. The memory
numbers are taken in child processes (RSS of a fresh interpreter)."""

from __future__ import annotations

import gc
import subprocess
import sys
import textwrap
import weakref

import numpy as np
import pytest
from datapaths import ROOT

import viewer

pytestmark = pytest.mark.gpu

BUNNY = str(ROOT / "examples" / "bunny.ply")
RSS = """
import gc, os, sys
import numpy as np
import viewer
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
"""


def child(code: str, timeout: float = 120) -> str:
    r = subprocess.run(
        [sys.executable, "-c", RSS + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_a_kept_renderer_lets_the_callers_meshes_go():
    r = viewer.Renderer()
    try:
        refs = []
        first = None
        for i in range(6):
            v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float) + i
            m = viewer.Mesh(v, [[0, 1, 2]])
            refs.append(weakref.ref(m))
            img = r.render(m, size=(32, 24), samples=0)
            first = img if first is None else first
            assert np.array_equal(img, first)  # the same triangle, framed alike
            del m
        gc.collect()
        # The last render's scene is kept (Renderer.last_scene); every earlier one is gone.
        assert [x() is not None for x in refs] == [False] * 5 + [True]
        assert len(r.geometry_cache) <= 2
        again = viewer.Mesh(np.eye(3), [[0, 1, 2]])
        r.render(again, size=(32, 24), samples=0)
        n = len(r.geometry_cache)
        r.render(again, size=(32, 24), samples=0)  # the same object: found, not built again
        assert len(r.geometry_cache) == n
    finally:
        r.release()


def test_renders_of_new_big_in_memory_meshes_keep_memory_bounded():
    """A 1M-node, one-cell array (24 MB of nodes) each time: was +23 MB a render."""
    out = child(
        """
        r = viewer.Renderer()
        def once(i):
            v = np.random.default_rng(i).random((1_000_000, 3))
            v[:3] = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
            r.render((v, np.array([[0, 1, 2]])), size=(32, 24), samples=0)
        for i in range(3):
            once(i)
        gc.collect(); a = rss()
        for i in range(3, 23):
            once(i)
        gc.collect(); b = rss()
        print(b - a, r.geometry_cache.bytes)
        """
    )
    grown, held = map(float, out.split())
    assert grown < 60, f"RSS grew {grown:.0f} MB over 20 renders (was some 460)"
    assert held < 1 << 20


def test_150_unreleased_renderers_add_at_most_60_mb():
    """Measured: +16 MB (released each: +12 MB; before the finalizer: +927 MB)."""
    out = child(
        f"""
        def one():
            r = viewer.Renderer()
            r.render({BUNNY!r}, size=(64, 48))
        for _ in range(20):
            one()
        gc.collect(); a = rss()
        for _ in range(150):
            one()
        gc.collect(); b = rss()
        print(b - a)
        """,
        timeout=240,
    )
    assert float(out) <= 60, f"+{float(out):.0f} MB"


def test_a_dropped_renderer_leaves_the_threads_context_alone():
    """The finalizer runs wherever the last reference goes: here, while another renderer's
    context is current in this thread (taken outside render()). That binding is back after,
    and the other renderer draws the same pixels."""
    import ctypes

    egl = ctypes.CDLL("libEGL.so.1")
    egl.eglGetCurrentContext.restype = ctypes.c_void_p
    keep = viewer.Renderer(backend="egl")
    try:
        before = keep.render(BUNNY, size=(48, 32))
        _ = keep.ctx  # current in this thread now, outside render()
        bound = egl.eglGetCurrentContext()
        assert bound
        dropped = viewer.Renderer(backend="egl")
        _ = keep.ctx
        assert egl.eglGetCurrentContext() == bound
        life = dropped._life
        del dropped  # no cycle: freed and finalized here and now
        assert life.released and life.ctx is None
        assert egl.eglGetCurrentContext() == bound
        assert np.array_equal(keep.render(BUNNY, size=(48, 32)), before)
    finally:
        keep.release()


def test_a_fork_child_after_the_parent_rendered_is_one_line_not_a_hang():
    out = child(
        f"""
        import multiprocessing as mp
        def fresh(_):
            try:
                viewer.render({BUNNY!r}, size=(32, 24))
                return "rendered"
            except viewer.ViewerError as e:
                return "ViewerError: " + str(e)
        def inherited(_):
            try:
                kept.render({BUNNY!r}, size=(32, 24))
                return "rendered"
            except viewer.ViewerError as e:
                return "ViewerError: " + str(e)
        kept = viewer.Renderer()
        kept.render({BUNNY!r}, size=(32, 24))
        with mp.get_context("fork").Pool(1) as p:
            for f in (fresh, inherited):
                print(p.apply_async(f, (0,)).get(timeout=30))
        print(kept.render({BUNNY!r}, size=(32, 24)).shape)  # the parent goes on
        """,
        timeout=90,
    )
    lines = out.strip().splitlines()
    assert lines[0].startswith("ViewerError: a GL context was made in process"), out
    assert "'spawn'" in lines[0]
    assert lines[1].startswith("ViewerError: Renderer: made in process"), out
    assert lines[2] == "(24, 32, 3)"
