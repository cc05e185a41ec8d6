"""Camera helpers (azimuth, elevation, roll, zoom) against numpy's turns of the fitted view."""

from __future__ import annotations

import math

import numpy as np
import pytest

import viewer
from viewer.errors import SceneError
from viewer.rendering import camera as cam
from viewer.scene import spec as sc
from viewer.scene.overrides import apply_overrides
from viewer.scene.spec import Camera, Scene

# An asymmetric box: each view fits it at its own distance.
LO, HI = np.array([-1.0, -0.5, -1.5]), np.array([1.0, 0.5, 1.5])
CENTRE, RADIUS = (LO + HI) / 2, float(np.linalg.norm(HI - LO) / 2)


def framed(**kw: object) -> cam.View:
    return cam.frame(Camera(**kw), CENTRE, RADIUS, 4 / 3, bounds=(LO, HI))  # type: ignore[arg-type]


def direction(v: cam.View) -> np.ndarray:
    d = np.asarray(v.eye) - np.asarray(v.target)
    return d / np.linalg.norm(d)


def test_front_turned_90_is_the_right_view():
    a, b = framed(view="front", azimuth=90.0), framed(view="right")
    assert np.allclose(a.eye, b.eye, atol=1e-9) and np.allclose(a.target, b.target, atol=1e-9)
    assert np.allclose(a.up, b.up, atol=1e-12)
    # and not the front's distance: the box is deeper along x than z... it is fitted anew
    assert not np.allclose(a.eye, framed(view="front").eye)


@pytest.mark.parametrize("az,el", [(30.0, 0.0), (0.0, 30.0), (-45.0, 60.0), (120.0, -20.0)])
def test_azimuth_then_elevation_match_numpy(az, el):
    # y up, front = +z, right = +x: turned az about y, then raised el towards y
    a, e = math.radians(az), math.radians(el)
    want = np.array([math.cos(e) * math.sin(a), math.sin(e), math.cos(e) * math.cos(a)])
    got = direction(framed(view="front", azimuth=az, elevation=el))
    assert np.allclose(got, want, atol=1e-12)


def test_elevation_composes_with_a_named_view():
    # --view top, then elevation -90: back to the front (y up)
    assert np.allclose(direction(framed(view="top", elevation=-90.0)), [0, 0, 1], atol=1e-12)


def test_roll_turns_the_up_about_the_view_axis():
    v = framed(view="front", roll=90.0)
    assert np.allclose(direction(v), [0, 0, 1], atol=1e-12)
    # counterclockwise as the viewer (looking down -z, x to the right) sees it: +y -> -x
    assert np.allclose(v.up, [-1.0, 0.0, 0.0], atol=1e-12)
    assert np.allclose(framed(view="front", roll=180.0).up, [0, -1, 0], atol=1e-12)


def test_zoom_divides_the_fitted_distance_and_height():
    base, z = framed(view="front"), framed(view="front", zoom=2.0)
    d0 = np.linalg.norm(np.asarray(base.eye) - base.target)
    d1 = np.linalg.norm(np.asarray(z.eye) - z.target)
    assert d1 == pytest.approx(d0 / 2, rel=1e-12)
    o0 = framed(view="front", projection="orthographic")
    o1 = framed(view="front", projection="orthographic", zoom=2.0)
    assert o1.height == pytest.approx(o0.height / 2, rel=1e-12)
    # without bounds (the sphere's fit) too
    s0 = cam.frame(Camera(projection="orthographic"), CENTRE, 1.0, 1.0)
    s1 = cam.frame(Camera(projection="orthographic", zoom=4.0), CENTRE, 1.0, 1.0)
    assert s1.height == pytest.approx(s0.height / 4, rel=1e-12)


def test_neutral_helpers_are_the_fitted_view_bit_for_bit():
    a, b = framed(), framed(azimuth=0.0, elevation=0.0, roll=0.0, zoom=1.0)
    assert np.array_equal(a.eye, b.eye) and np.array_equal(a.up, b.up)


@pytest.mark.gpu  # viewer.render opens its context first
@pytest.mark.parametrize(
    "kw,msg",
    [
        ({"zoom": 0}, "zoom: must be > 0"),
        ({"zoom": -2.0}, "zoom: must be > 0"),
        ({"azimuth": float("nan")}, "azimuth: must be finite"),
        ({"roll": float("inf")}, "roll: must be finite"),
        ({"elevation": "up"}, "elevation: expected a number of degrees"),
        ({"zoom": True}, "zoom: expected a factor"),
        ({"azimuth": 30.0, "eye": (0, 0, 5)}, "azimuth: turns and zooms the fitted view"),
    ],
)
def test_bad_helpers_are_one_line(kw, msg):
    with pytest.raises(SceneError) as e:
        apply_overrides(Scene(meshes=()), **kw)  # type: ignore[arg-type]
    assert msg in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(SceneError, match=msg.split(":")[0]):
        viewer.render(size=(8, 8), samples=0, **kw)


def test_scene_keys_are_checked_and_read(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[[mesh]]\npath = "m.ply"\n[camera]\nview = "front"\nazimuth = 90\nzoom = 2\n')
    c = sc.load(p).camera
    assert (c.azimuth, c.elevation, c.roll, c.zoom) == (90.0, 0.0, 0.0, 2.0)
    for bad, msg in [("zoom = 0", "camera.zoom: must be > 0"), ("roll = nan", "finite")]:
        p.write_text(f'[[mesh]]\npath = "m.ply"\n[camera]\n{bad}\n')
        with pytest.raises(SceneError, match=msg):
            sc.load(p)
    p.write_text('[[mesh]]\npath = "m.ply"\n[camera]\neye = [0, 0, 5]\nroll = 3\n')
    with pytest.raises(SceneError, match=r"s.toml: camera.roll: turns and zooms"):
        sc.load(p)


def test_a_placed_eye_clears_the_helpers():
    s = apply_overrides(Scene(meshes=()), azimuth=30.0, zoom=2.0)
    moved = apply_overrides(s, eye=(0.0, 0.0, 5.0))  # an orbit's frame, a turntable's
    assert (moved.camera.azimuth, moved.camera.zoom) == (0.0, 1.0)


def _l_shape() -> tuple[np.ndarray, np.ndarray]:
    """An L in the z = 0 plane (no symmetry a 180 degree turn keeps)."""
    v = np.array([[0, 0, 0], [3, 0, 0], [3, 1, 0], [1, 1, 0], [1, 4, 0], [0, 4, 0]], np.float64)
    f = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
    return v, f


SMALL = {"size": (96, 72), "samples": 0, "ks": 0.0, "view": "front"}


@pytest.mark.gpu
def test_roll_180_flips_the_image(renderer):
    mesh = _l_shape()
    a = renderer.render(mesh, **SMALL).max(axis=2) > 0
    b = renderer.render(mesh, roll=180.0, **SMALL).max(axis=2) > 0
    assert 0.05 < a.mean() < 0.9
    flipped = a[::-1, ::-1]
    assert (b != flipped).mean() < 0.01  # edge pixels' tie rules only
    assert (b != a).mean() > 0.1  # the L is not symmetric: the test can fail


def _sphere(n: int = 48) -> tuple[np.ndarray, np.ndarray]:
    th, ph = np.meshgrid(np.linspace(0.01, np.pi - 0.01, n), np.linspace(0, 2 * np.pi, 2 * n))
    v = np.stack([np.sin(th) * np.cos(ph), np.cos(th), np.sin(th) * np.sin(ph)], -1)
    v = v.reshape(-1, 3)
    rows, cols = 2 * n, n
    f = []
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = i * cols + j, (i + 1) * cols + j, (i + 1) * cols + j + 1, i * cols + j + 1
            f += [[a, b, c], [a, c, d]]
    return v, np.array(f)


@pytest.mark.gpu
def test_zoom_2_doubles_a_spheres_projected_size(renderer):
    mesh = _sphere()
    kw = {**SMALL, "size": (128, 128), "projection": "orthographic"}
    widths = []
    for z in (0.25, 0.5, 1.0):  # the fitted sphere fills the frame: zoom out first
        cover = renderer.render(mesh, zoom=z, **kw).max(axis=2) > 0
        assert abs(int(cover.any(axis=1).sum()) - int(cover.any(axis=0).sum())) <= 1  # round
        widths.append(2.0 * math.sqrt(cover.sum() / math.pi))  # the disc's diameter, subpixel
    assert 20 < widths[0] < 40
    assert abs(widths[1] - 2 * widths[0]) <= 1 and abs(widths[2] - 2 * widths[1]) <= 1


@pytest.mark.gpu
def test_the_flags_are_the_keywords_and_name_the_flag(tmp_path, renderer):
    import subprocess
    import sys

    from PIL import Image

    out = tmp_path / "a.png"
    flags = ["--size", "64x48", "--samples", "0", "--view", "front", "--azimuth", "90"]
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", *flags, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    got = np.asarray(Image.open(out).convert("RGB"))
    right = renderer.render(None, size=(64, 48), samples=0, view="right")
    assert int(np.abs(got.astype(int) - right).max()) <= 1
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", "--zoom", "0", "-o", str(tmp_path / "b.png")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "--zoom: must be > 0" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "b.png").exists()


@pytest.mark.gpu
def test_turntable_starts_from_the_turned_view(renderer):
    kw = {"size": (48, 36), "samples": 0}
    frames = list(viewer.turntable(None, 2, renderer=renderer, view="front", azimuth=90, **kw))
    right = renderer.render(None, view="right", **kw)
    assert int(np.abs(frames[0].astype(int) - right).max()) == 0
    assert int(np.abs(frames[1].astype(int) - frames[0]).max()) > 0  # it turns on from there


@pytest.mark.gpu
def test_an_orthographic_scene_with_helpers_rerenders_from_its_png(tmp_path):
    import subprocess
    import sys

    from PIL import Image

    def shot(*args: str) -> tuple[np.ndarray, dict]:
        out = tmp_path / f"{len(list(tmp_path.iterdir()))}.png"
        r = subprocess.run(
            [sys.executable, "-m", "viewer", "shot", *args, "--size", "80x60", "-o", str(out)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        im = Image.open(out)
        return np.asarray(im.convert("RGB")), dict(im.text)  # type: ignore[attr-defined]

    scene = tmp_path / "s.toml"
    scene.write_text(
        '[camera]\nprojection = "orthographic"\nview = "iso"\nazimuth = 20\nroll = 30\nzoom = 1.7\n'
    )
    a, text = shot(str(scene))
    assert "zoom = 1.0" in text["viewer:scene"] and "roll = 0.0" in text["viewer:scene"]
    again = tmp_path / "again.toml"
    again.write_text(text["viewer:scene"])
    b, _ = shot(str(again))
    assert (a.max(axis=2) > 0).mean() > 0.1
    assert int(np.abs(a.astype(int) - b).max()) == 0
