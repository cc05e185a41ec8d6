"""The window's camera controller, without a display: each gesture against geometry worked
out here from the definitions (rotation angles, pixel footprints, projected points)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from viewer.rendering import camera as cam
from viewer.scene.spec import Camera
from viewer.surfaces.controller import ORBIT_RAD_PER_PX, POLE_MARGIN, ZOOM_STEP, Controller

CENTRE = np.array([1.0, 2.0, -3.0])
RADIUS = 0.5
ASPECT = 4 / 3


def ctl(**camera) -> Controller:
    return Controller(Camera(**camera), CENTRE, RADIUS, ASPECT)


def ndc(view: cam.View, p: np.ndarray) -> np.ndarray:
    q = view.projection_matrix() @ view.view_matrix() @ np.append(p, 1.0)
    return q[:3] / q[3]


def test_home_is_the_framing_and_float64():
    c = ctl()
    assert c.view is c.home
    ref = cam.frame(Camera(), CENTRE, RADIUS, ASPECT)
    np.testing.assert_array_equal(c.view.eye, ref.eye)
    assert c.view.eye.dtype == np.float64 and c.view.target.dtype == np.float64


def test_reset_restores_the_framing_exactly():
    c = ctl()
    home = c.view
    c.orbit(37.0, -12.5)
    c.pan(5.0, 3.0, 240)
    c.zoom(2.0)
    c.toggle_projection()
    assert not np.array_equal(c.view.eye, home.eye)
    v = c.reset()
    assert v is home
    for f in ("eye", "target", "up"):
        np.testing.assert_array_equal(getattr(v, f), getattr(home, f))
    assert (v.near, v.far, v.projection) == (home.near, home.far, home.projection)


def test_orbit_right_turns_the_eye_left_about_up_by_the_angle():
    c = ctl(up=(0.0, 1.0, 0.0))
    d0 = c.distance
    px = 90.0 / math.degrees(ORBIT_RAD_PER_PX)  # a quarter turn
    v = c.orbit(px, 0.0)
    np.testing.assert_array_equal(v.target, CENTRE)
    # The framing eye is at +z from the target (y-up); a drag right moves it to -x.
    np.testing.assert_allclose(v.eye - v.target, [-d0, 0.0, 0.0], atol=1e-12 * d0)
    assert math.isclose(c.distance, d0, rel_tol=1e-14)


def test_orbit_down_raises_the_eye_and_stops_short_of_the_pole():
    c = ctl()
    d0 = c.distance
    v = c.orbit(0.0, 30.0 / math.degrees(ORBIT_RAD_PER_PX))  # 30 degrees
    off = (v.eye - v.target) / c.distance
    assert math.isclose(math.degrees(math.asin(off[1])), 30.0, abs_tol=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = c.orbit(0.0, 1e6)  # far past the pole
    off = (v.eye - v.target) / c.distance
    assert math.isclose(math.acos(off[1]), POLE_MARGIN, abs_tol=1e-9)
    assert math.isclose(c.distance, d0, rel_tol=1e-12)
    assert abs(float(np.dot(v.up, v.forward))) < 1e-12 and math.isclose(
        float(np.linalg.norm(v.up)), 1.0, rel_tol=1e-12
    )


def test_pan_moves_the_target_point_with_the_cursor():
    c = ctl()
    before = c.view
    h_px = 240
    v = c.pan(30.0, 12.0, h_px)
    np.testing.assert_allclose(v.eye - before.eye, v.target - before.target, atol=1e-14)
    # The old target, seen in the new view, sits 30 px right and 12 px down of the centre
    # (NDC spans 2 over the window height in y; over height*aspect in x).
    p = ndc(v, before.target)
    assert math.isclose(p[0] * h_px * ASPECT / 2.0, 30.0, rel_tol=1e-9)
    assert math.isclose(-p[1] * h_px / 2.0, 12.0, rel_tol=1e-9)


def test_zoom_scales_the_distance_towards_the_target():
    c = ctl()
    d0, f0 = c.distance, c.view.forward
    c.zoom(3)
    assert math.isclose(c.distance, d0 / ZOOM_STEP**3, rel_tol=1e-12)
    np.testing.assert_allclose(c.view.forward, f0, atol=1e-14)
    c.zoom(-3)
    assert math.isclose(c.distance, d0, rel_tol=1e-12)


def test_near_far_bracket_the_sphere_after_moves():
    c = ctl()
    for _ in range(5):
        c.zoom(4)
        c.orbit(13, 7)
        d = float(np.dot(CENTRE - c.view.eye, c.view.forward))
        assert c.view.near <= max(d - RADIUS, c.view.far * 1e-4) + 1e-12
        assert c.view.far >= d + RADIUS


def test_orthographic_keeps_what_is_seen_at_the_target_depth():
    c = ctl()
    p = c.view.target + c.view.up * 0.2 + np.cross(c.view.forward, c.view.up) * 0.1
    persp = ndc(c.view, p)
    v = c.toggle_projection()
    assert v.projection == "orthographic"
    np.testing.assert_allclose(ndc(v, p)[:2], persp[:2], rtol=1e-12)
    h = v.height
    c.zoom(1)
    assert math.isclose(c.view.height, h / ZOOM_STEP, rel_tol=1e-12)
    assert c.toggle_projection().projection == "perspective"


def test_resize_keeps_the_eye_and_reframes_home():
    c = ctl()
    c.orbit(10, 0)
    eye = c.view.eye.copy()
    v = c.resize(2.0)
    np.testing.assert_array_equal(v.eye, eye)
    assert v.aspect == 2.0
    ref = cam.frame(Camera(), CENTRE, RADIUS, 2.0)
    np.testing.assert_array_equal(c.reset().eye, ref.eye)


def test_rebound_keeps_the_view_and_refits_far():
    c = ctl()
    c.orbit(20, 5)
    eye = c.view.eye.copy()
    v = c.rebound(Camera(), CENTRE, RADIUS * 3)
    np.testing.assert_allclose(v.eye, eye, rtol=1e-15)
    d = float(np.dot(CENTRE - v.eye, v.forward))
    assert v.far == pytest.approx(1.01 * (d + 3 * RADIUS), rel=1e-12)
