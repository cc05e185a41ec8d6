"""render()'s replay of a settled draw (Renderer._replay): the Scene the last render() drew,
again as it was or with only its camera moved, draws its recorded calls without the set-up.
Every check compares against a fresh Renderer, which has no record to replay: the same
pixels and last_scene; and the record must give way wherever it no longer holds."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from datapaths import EXAMPLES

from viewer.rendering.renderer import Renderer
from viewer.scene.overrides import apply_overrides, as_scene, keyword_overrides
from viewer.scene.spec import Light

pytestmark = pytest.mark.gpu

SMALL = {"size": (64, 48), "samples": 0}
FIXED = (Light("directional", (-1.0, -1.0, -1.0)),)  # fixed in the world: an orbit replays
EYES = [(0.3, 0.2, 0.4), (0.1, 0.3, -0.3), (-0.35, 0.1, 0.2), (0.0, 0.4, 0.25)]


def _scene(path, shading="phong", lights=FIXED):
    s = apply_overrides(as_scene(str(path)), shading=shading, **SMALL)
    return s if lights is None else s.__class__(**{**vars(s), "lights": lights})


def _counting(monkeypatch, r: Renderer) -> list:
    """The full draws `r` makes (its _draw): a replay makes none."""
    drawn: list = []
    real = r._draw
    monkeypatch.setattr(r, "_draw", lambda *a, **k: drawn.append(1) or real(*a, **k))
    return drawn


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_steady_frames_replay_to_the_same_pixels(monkeypatch, shading):
    scene = _scene(EXAMPLES / "bunny.ply", shading)
    with Renderer() as r, Renderer() as fresh:
        want = fresh.render(scene)
        first = [r.render(scene) for _ in range(4)]  # settles: frozen programs chosen
        drawn = _counting(monkeypatch, r)
        again = [r.render(scene) for _ in range(3)]
        assert drawn == []  # replayed
        for img in first + again:
            assert np.array_equal(img, want)
        assert r.last_scene == fresh.last_scene
        assert r.timings["draw"] > 0 and r.timings["read-back"] > 0


@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_an_orbit_with_fixed_lights_replays_to_the_remade_scenes_pixels(monkeypatch, shading):
    scene = _scene(EXAMPLES / "bunny.ply", shading)
    with Renderer() as r, Renderer() as fresh:
        for _ in range(4):
            r.render(scene)
        drawn = _counting(monkeypatch, r)
        for eye in EYES:
            got = r.render(scene, eye=eye, target=(0.0, 0.1, 0.0))
            remade = apply_overrides(scene, eye=eye, target=(0.0, 0.1, 0.0))
            assert np.array_equal(got, fresh.render(remade)), eye
            assert r.last_scene == fresh.last_scene, eye
        assert drawn == []
        # back to the scene's own framing: its fitted frame's uniforms written again
        assert np.array_equal(r.render(scene), fresh.render(scene))


def test_default_lights_follow_the_eye_so_an_orbit_takes_the_full_path(monkeypatch):
    scene = _scene(EXAMPLES / "bunny.ply", lights=None)
    with Renderer() as r, Renderer() as fresh:
        for _ in range(4):
            r.render(scene)
        drawn = _counting(monkeypatch, r)
        for eye in EYES[:2]:
            got = r.render(scene, eye=eye)
            assert np.array_equal(got, fresh.render(apply_overrides(scene, eye=eye)))
        assert len(drawn) == 2


def test_an_orbit_of_a_scene_never_drawn_still_is_prepared_once(monkeypatch):
    """Camera-only keywords on a Scene not drawn before: the Scene itself is checked and
    loaded once (not a remade scene per frame), and the frames equal the remade scenes'."""
    scene = _scene(EXAMPLES / "bunny.ply")
    with Renderer() as r, Renderer() as fresh:
        prepared: list = []
        real = r._prepare
        monkeypatch.setattr(r, "_prepare", lambda *a, **k: prepared.append(1) or real(*a, **k))
        for eye in EYES * 2:
            got = r.render(scene, eye=eye)
            assert np.array_equal(got, fresh.render(apply_overrides(scene, eye=eye)))
        assert prepared == [1]


def test_a_file_rewritten_between_replays_is_read_again(tmp_path):
    path = tmp_path / "mesh.stl"
    shutil.copy(EXAMPLES / "teapot.stl", path)
    scene = _scene(path)
    with Renderer() as r, Renderer() as fresh:
        for _ in range(4):
            before = r.render(scene)
        shutil.copy(EXAMPLES / "xyz-cube.stl", path)  # another mesh at the same path
        st = os.stat(path)
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        after = r.render(scene)
        assert not np.array_equal(after, before)
        assert np.array_equal(after, fresh.render(_scene(path)))


@pytest.mark.parametrize("freeze_after", [2, 0])
def test_what_happens_between_two_replays_does_not_leak_into_them(monkeypatch, freeze_after):
    """Another scene drawn with the same programs (other uniform values; with freeze_after=0
    no program has values compiled in), an orbit's frame, another size (the target remade),
    a frame budget, released uploads, a draw() of another frame: each next render() of the
    scene still gives its own pixels."""
    scene = _scene(EXAMPLES / "bunny.ply", "phong")
    other = keyword_overrides(scene, {"color": (0.2, 0.9, 0.3)})
    bigger = apply_overrides(scene, size=(80, 60))
    with Renderer(freeze_after=freeze_after) as r, Renderer() as fresh:
        want = fresh.render(scene)
        for _ in range(4):
            r.render(scene)
        assert not np.array_equal(r.render(other), want)
        assert np.array_equal(r.render(scene), want)
        assert not np.array_equal(r.render(scene, eye=EYES[0]), want)
        assert np.array_equal(r.render(scene), want)
        assert r.render(bigger).shape == (60, 80, 3)
        assert np.array_equal(r.render(scene), want)
        for _ in range(3):
            r.render(scene)
        r.frame_budget_ms = 1e6  # a budget: the full path measures every draw
        drawn = _counting(monkeypatch, r)
        assert np.array_equal(r.render(scene), want) and drawn == [1]
        r.frame_budget_ms = 0.0
        r.release_uploads()
        assert np.array_equal(r.render(scene), want)
        loaded, frame, target = r.last_frame
        # a draw() of another frame into the same programs between renders
        for _ in range(3):
            r.render(scene)
        import dataclasses

        moved = dataclasses.replace(frame, lights=(Light("directional", (1.0, 0.0, 0.0)),))
        r.draw(loaded, moved, target.fbo)
        assert np.array_equal(r.render(scene), want)


def test_a_replaying_renderer_still_passes_between_threads():
    import threading

    scene = _scene(EXAMPLES / "bunny.ply")
    with Renderer() as r:
        for _ in range(4):
            want = r.render(scene)
        out: list = []
        t = threading.Thread(target=lambda: out.append(r.render(scene)))
        t.start()
        t.join()
        assert np.array_equal(out[0], want)
        assert np.array_equal(r.render(scene, eye=EYES[0]), r.render(scene, eye=EYES[0]))
