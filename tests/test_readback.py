"""The read-back: with GL_MESA_pack_invert (Mesa, every backend we make) glReadPixels gives
the rows top first into the caller's own array; without it the rows are flipped by a copy.
Both give the same pixels, each render its own array. (Which row is the top is what the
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
for background in ((0.2, 0.3, 0.4), None):  # RGB and RGBA reads
    scene = apply_overrides(as_scene(mesh), size=(67, 41), samples=4, background=background)
    with Renderer(backend=backend) as r:
        assert contexts.pack_invert(r.ctx) is not None  # Mesa's, through our own loader
        a = r.render(scene)
        b = r.render(scene)
        assert a is not b and a.flags.c_contiguous and a.flags.writeable
        a[:] = 0  # the caller owns it: the next render is not this array
        r._last[2]._invert = None  # the fallback: rows flipped by a copy
        c = r.render(scene)
    assert np.array_equal(b, c) and c.shape == (41, 67, 4 if background is None else 3)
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
