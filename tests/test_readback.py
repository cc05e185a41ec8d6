"""The read-back: with GL_MESA_pack_invert (Mesa, every backend we make) glReadPixels gives
the rows top first; without it the rows are flipped by a copy. RGB is read as RGBA and its
channels copied (in two threads above SPLIT_PIXELS): the same bytes as GL's own RGB packing.
Every way gives the same pixels, each render its own array. (Which row is the top is what the
reference-pixel tests check, against an independent projection, on the inverted read the
renderer uses by default.)"""

from __future__ import annotations

import subprocess
import sys

import pytest
from datapaths import EXAMPLES

pytestmark = pytest.mark.gpu

CHECK = """
import sys
import numpy as np
from viewer.rendering import contexts
from viewer.rendering.renderer import Renderer
from viewer.scene.overrides import apply_overrides, as_scene

backend, mesh = sys.argv[1], sys.argv[2]
# RGB and RGBA reads; at 67x41 the channels are copied in one thread, at 640x480 in two
grey = (0.2, 0.3, 0.4)
for size, background in (((67, 41), grey), ((67, 41), None), ((640, 480), grey)):
    w, h = size
    scene = apply_overrides(as_scene(mesh), size=size, samples=4, background=background)
    with Renderer(backend=backend) as r:
        assert contexts.pack_invert(r.ctx) is not None  # Mesa's, through our own loader
        a = r.render(scene)
        b = r.render(scene)
        assert a is not b and a.flags.c_contiguous and a.flags.writeable
        a[:] = 0  # the caller owns it: the next render is not this array
        target = r._last[2]
        r.ctx  # current again (render() hands the context back)
        # GL's own packing of the same framebuffer, rows flipped here: what read() gives
        c = 4 if background is None else 3
        gl = np.frombuffer(target.resolve().read(components=c, alignment=1), np.uint8)
        assert np.array_equal(b, gl.reshape(h, w, c)[::-1])
        target._invert = None  # the fallback: rows flipped by a copy
        c = r.render(scene)
    assert np.array_equal(b, c) and c.shape == (h, w, 4 if background is None else 3)
# Two renderers reading at once in two threads: the helper serves one, the other copies alone
import threading

scene = apply_overrides(as_scene(mesh), size=(640, 480), samples=0)
want, got = Renderer(backend=backend).render(scene), []

def shots():
    with Renderer(backend=backend) as r:
        got.extend(r.render(scene) for _ in range(20))

threads = [threading.Thread(target=shots) for _ in range(2)]
[t.start() for t in threads]
[t.join() for t in threads]
assert len(got) == 40 and all(np.array_equal(g, want) for g in got)
if backend == "egl":  # a context passed in without our loader (a user's): the copy
    import moderngl

    raw = moderngl.create_context(standalone=True, backend="egl", require=330)
    assert contexts.pack_invert(raw) is None
    raw.release()
print("ok")
"""


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_inverted_read_is_the_flipped_one(backend):
    """In a process of its own: EGL and OSMesa share Mesa's dispatch (one per process), and a
    raw context made current here would be current under the session renderer's feet."""
    got = subprocess.run(
        [sys.executable, "-c", CHECK, backend, str(EXAMPLES / "bunny.ply")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert got.returncode == 0 and got.stdout.strip() == "ok", got.stderr[-2000:]
