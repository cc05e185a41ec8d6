"""The notebook widget without a browser (surfaces/notebook.py): jupyter_rfb's event dicts
in, frames out. Each gesture moves the camera by the controller's documented amounts
(0.4 degrees per pixel about the up axis, 1.1x per wheel notch), checked against numbers
computed here; each frame equals `viewer.render` of the widget's scene (camera explicit);
nothing is drawn when nothing changed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from datapaths import ROOT

import viewer
from viewer.surfaces.notebook import View

pytestmark = pytest.mark.gpu

BUNNY = str(ROOT / "examples" / "bunny.ply")
SMALL = dict(size=(64, 48), samples=0)


@pytest.fixture(scope="module")
def view():
    v = View(BUNNY, **SMALL)
    yield v
    v.release()


def fresh(renderer) -> View:
    return View(BUNNY, renderer=renderer, **SMALL)


def down(x, y, button=1, modifiers=()):
    return {"type": "pointer_down", "x": x, "y": y, "button": button, "modifiers": modifiers}


def move(x, y):
    return {"type": "pointer_move", "x": x, "y": y, "button": 0, "modifiers": ()}


def azimuth(v: View) -> float:
    """The eye's angle about +Y, from the target, in degrees."""
    d = v.controller.view.eye - v.controller.view.target
    return math.degrees(math.atan2(d[0], d[2]))


def test_first_frame_is_viewer_render(renderer):
    v = fresh(renderer)
    assert np.array_equal(v.frame(), viewer.render(BUNNY, **SMALL))
    assert v.frames_drawn == 1


def test_drag_orbits_by_the_controllers_rate_and_frames_equal_render(renderer):
    v = fresh(renderer)
    a0, dist0 = azimuth(v), v.controller.distance
    assert v.handle_event(down(10, 20)) is False  # pressing moves nothing
    assert v.handle_event(move(35, 20)) is True
    v.handle_event({"type": "pointer_up", "x": 35, "y": 20, "button": 1, "modifiers": ()})
    # drag right by 25 px: the eye turns by -25 * 0.4 degrees about +Y (the scene turns right)
    assert azimuth(v) - a0 == pytest.approx(-10.0, abs=1e-9)
    assert v.controller.distance == pytest.approx(dist0, rel=1e-12)
    img = v.frame()
    assert v.frames_drawn == 2
    assert np.array_equal(img, viewer.render(v.scene_now()))
    c = v.controller.view
    same = viewer.render(BUNNY, eye=tuple(c.eye), target=tuple(c.target), up=(0, 1, 0), **SMALL)
    assert np.array_equal(img, same)
    assert not np.array_equal(img, viewer.render(BUNNY, **SMALL))


def test_nothing_changed_nothing_drawn(renderer):
    v = fresh(renderer)
    first = v.frame()
    assert v.handle_event(move(5, 5)) is False  # no button held
    assert v.handle_event({"type": "key_down", "key": "x", "modifiers": ()}) is False
    assert v.frame() is first and v.frames_drawn == 1


def test_wheel_zooms_one_notch_per_100_px(renderer):
    v = fresh(renderer)
    d0 = v.controller.distance
    assert v.handle_event({"type": "wheel", "dx": 0, "dy": -100, "x": 5, "y": 5, "modifiers": ()})
    assert v.controller.distance == pytest.approx(d0 / 1.1, rel=1e-12)
    v.handle_event({"type": "wheel", "dx": 0, "dy": 200, "x": 5, "y": 5, "modifiers": ()})
    assert v.controller.distance == pytest.approx(d0 * 1.1, rel=1e-12)
    assert np.array_equal(v.frame(), viewer.render(v.scene_now()))


def test_shift_drag_pans_and_right_drag_pans(renderer):
    v = fresh(renderer)
    t0 = v.controller.view.target.copy()
    v.handle_event(down(10, 10, modifiers=("Shift",)))
    v.handle_event(move(20, 10))
    moved = v.controller.view.target - t0
    per_px = v.controller.world_per_pixel(48)
    right = np.cross(v.controller.view.forward, v.controller.view.up)
    assert np.allclose(moved, -10 * per_px * right, atol=1e-12)  # the scene follows the cursor
    v.handle_event({"type": "pointer_up", "x": 20, "y": 10, "button": 1, "modifiers": ()})
    a0 = azimuth(v)
    v.handle_event(down(10, 10, button=2))
    v.handle_event(move(10, 30))
    assert azimuth(v) == pytest.approx(a0, abs=1e-9)  # a pan, not an orbit


def test_keys_run_the_bindings_table(renderer):
    v = fresh(renderer)
    phong = v.frame()
    assert v.handle_event({"type": "key_down", "key": "g", "modifiers": ()})
    assert v.state.shading == "gouraud"
    g = v.frame()
    assert not np.array_equal(g, phong)
    assert np.array_equal(g, viewer.render(BUNNY, shading="gouraud", **SMALL))
    v.handle_event({"type": "key_down", "key": "1", "modifiers": ()})  # ambient off
    assert v.scene_now().meshes[0].material.ka == 0.0
    assert np.array_equal(v.frame(), viewer.render(v.scene_now()))
    v.handle_event({"type": "key_down", "key": "o", "modifiers": ()})
    assert v.controller.view.projection == "orthographic"
    v.handle_event({"type": "key_down", "key": "L", "modifiers": ("Shift",)})
    assert v.state.headlight
    v.handle_event({"type": "key_down", "key": "Tab", "modifiers": ()})
    assert v.state.shading == "phong"
    assert np.array_equal(v.frame(), viewer.render(v.scene_now()))
    v.handle_event({"type": "key_down", "key": "r", "modifiers": ()})
    assert v.controller.view is v.controller.home
    v.handle_event({"type": "key_down", "key": "h", "modifiers": ()})
    assert "camera" in v.printed[-1]


def test_resize_renders_at_the_pixel_ratio(renderer):
    v = fresh(renderer)
    assert v.handle_event({"type": "resize", "width": 80, "height": 50, "ratio": 2.0})
    img = v.frame()
    assert img.shape == (100, 160, 3)
    assert np.array_equal(img, viewer.render(v.scene_now()))


def test_the_jupyter_rfb_widget_routes_its_messages(capsys):
    pytest.importorskip("jupyter_rfb")
    w = viewer.widget(BUNNY, **SMALL)
    try:
        assert w.css_width == "64px" and w.css_height == "48px"
        first = w.get_frame()
        assert np.array_equal(first, viewer.render(BUNNY, **SMALL))
        # as the browser sends them: through jupyter_rfb's own message handler
        w._rfb_handle_msg(w, {"type": "key_down", "key": "f", "modifiers": []}, [])
        assert w.view.state.shading == "flat"
        assert w._rfb_draw_requested  # a draw was asked for, not made
        assert np.array_equal(w.get_frame(), viewer.render(BUNNY, shading="flat", **SMALL))
        w._rfb_handle_msg(w, {"type": "pointer_down", "x": 1, "y": 1, "button": 1}, [])
        w._rfb_handle_msg(w, {"type": "pointer_move", "x": 11, "y": 1, "button": 0}, [])
        assert np.array_equal(w.get_frame(), viewer.render(w.view.scene_now()))
    finally:
        w.close()
