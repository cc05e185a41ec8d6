"""`viewer show` of a scene with transparency (rendering/peeling.py) under Xvfb: the window's
framebuffer, read back by its `S` key, is `viewer shot`'s picture of the same scene (the
window draws with the same Renderer.draw, peeled whole in the first piece of a frame)."""

from __future__ import annotations

import numpy as np
import pytest
from test_window import SCENE, Viewer, diff, display, shot_cli  # noqa: F401 (a fixture)

pytestmark = [pytest.mark.window, pytest.mark.gpu]
W, H = 160, 120


def test_the_window_draws_a_transparent_scene_as_viewer_shot(display, tmp_path):  # noqa: F811
    import trimesh

    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "sphere.ply")
    inner = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    inner.export(tmp_path / "inner.ply")
    scene = SCENE.format(w=W, h=H).replace(
        'path = "sphere.ply"\n', 'path = "sphere.ply"\nopacity = 0.4\n'
    )
    scene += '\n[[mesh]]\npath = "inner.ply"\n'
    scene = scene.replace("[mesh]\n", "[[mesh]]\n", 1)
    (tmp_path / "scene.toml").write_text(scene)
    v = Viewer(display, tmp_path)
    try:
        img, toml = v.shot()
    finally:
        assert v.close() == 0, v.stderr()
    assert "opacity = 0.4" in toml.read_text()
    ref = shot_cli(tmp_path, "scene.toml")
    opaque = shot_cli(tmp_path, "scene.toml", "--opacity", "1")
    assert img.shape == ref.shape == (H, W, 3)
    assert diff(img, ref) <= 2
    assert diff(ref, opaque) > 20  # the glass shows the inner sphere: not the opaque picture
    assert np.abs(img.astype(int) - opaque.astype(int)).max(axis=2).mean() > 1
