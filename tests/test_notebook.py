"""The notebook widget without a browser (surfaces/notebook.py): jupyter_rfb's event dicts
in, frames out. Each gesture moves the camera by the controller's documented amounts
(0.4 degrees per pixel about the up axis, 1.1x per wheel notch), checked against numbers
computed here; each frame equals `viewer.render` of the widget's scene (camera explicit);
nothing is drawn when nothing changed."""

from __future__ import annotations

import contextlib
import math
import shutil
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from datapaths import ROOT

import viewer
from viewer.surfaces.notebook import View

pytestmark = pytest.mark.gpu

BUNNY = str(ROOT / "examples" / "bunny.ply")
SMALL = dict(size=(64, 48), samples=0)


def fresh(renderer) -> View:
    # The session's context, with values never compiled in (as the View's own renderer):
    # the shared renderer's streaks from earlier tests would freeze programs here, whose
    # pixels may differ from a single viewer.render by a level.
    from viewer.rendering.renderer import Renderer

    return View(BUNNY, renderer=Renderer(ctx=renderer.ctx, freeze_after=0), **SMALL)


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
    assert v.handle_event({"type": "key_down", "key": "j", "modifiers": ()}) is False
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
        assert w.css_width == "66px" and w.css_height == "50px"  # with the 1 px border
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


# ------------------------------------------------------------------ in a real browser

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
PIXELS_JS = """img => {
    // between frames jupyter_rfb swaps the <img>'s source: nothing decoded yet reads as 0x0
    if (!img.complete || img.naturalWidth === 0) return [0, 0, []];
    const c = document.createElement('canvas');
    c.width = img.naturalWidth; c.height = img.naturalHeight;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    return [c.width, c.height, Array.from(g.getImageData(0, 0, c.width, c.height).data)];
}"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def shown(page) -> np.ndarray:
    """The picture the widget's <img> shows, decoded by the browser, as (H, W, 3); (0, 0, 3)
    while its next frame is still loading (the callers poll again)."""
    img = page.locator("img.renderview-view").element_handle()
    w, h, data = page.evaluate(PIXELS_JS, img)
    return np.array(data, np.uint8).reshape(h, w, 4)[:, :, :3]


def wait_for(page, want: np.ndarray, seconds: float = 60.0) -> np.ndarray:
    """Poll until the widget shows `want` exactly: frames arrive as JPEG while they change
    and as a lossless PNG once they settle (jupyter_rfb), so the last one must match."""
    got = None
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        got = shown(page)
        if got.shape == want.shape and np.array_equal(got, want):
            return got
        page.wait_for_timeout(200)
    diff = (
        "shape " + str(got.shape)
        if got is None or got.shape != want.shape
        else (f"mean |diff| {np.abs(got.astype(int) - want.astype(int)).mean():.2f}")
    )
    raise AssertionError(f"the widget did not show the expected frame: {diff}")


SIZE = dict(size=(160, 120), samples=0)


def write_notebook(folder) -> None:
    import nbformat

    code = f"import viewer\nw = viewer.widget({BUNNY!r}, size=(160, 120), samples=0)\nw"
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nbformat.write(nb, folder / "widget.ipynb")


@contextlib.contextmanager
def served(folder, *argv: str):
    """A Jupyter server (`python -m voila|jupyterlab ...`) on a free port, stopped after."""
    port = free_port()
    log = open(folder / "server.log", "w")
    server = subprocess.Popen(
        [sys.executable, "-m", *argv, "--no-browser", f"--port={port}"],
        cwd=folder, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert server.poll() is None, (folder / "server.log").read_text()
                assert time.monotonic() < deadline, "the server did not start in 60 s"
                time.sleep(0.3)
        yield port
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()


def drive(page) -> None:
    """The first frame, the keys g and f, and a 25 px drag, each checked on the page."""
    page.wait_for_selector("img.renderview-view", timeout=120_000)
    wait_for(page, viewer.render(BUNNY, **SIZE))
    box = page.locator("img.renderview-view").bounding_box()
    x, y = box["x"] + 40, box["y"] + 60
    page.mouse.click(x, y)  # focus; a click moves nothing
    page.keyboard.press("g")
    wait_for(page, viewer.render(BUNNY, shading="gouraud", **SIZE))
    page.keyboard.press("f")
    flat = wait_for(page, viewer.render(BUNNY, shading="flat", **SIZE))
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 25, y, steps=5)
    page.mouse.up()
    # 25 px right: the eye turned by -10 degrees about +Y (several moves, each turned
    # alone: the same view to rounding, so compared within a pixel value)
    _, scene = viewer.render(BUNNY, return_scene=True, **SIZE)
    eye, target = np.array(scene.camera.eye), np.array(scene.camera.target)
    a = np.radians(-10.0)
    m = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    turned = viewer.render(
        BUNNY, shading="flat", eye=tuple(target + m @ (eye - target)), target=tuple(target),
        up=(0, 1, 0), **SIZE,
    )  # fmt: skip
    deadline = time.monotonic() + 60
    while True:
        got = shown(page)
        same = got.shape == turned.shape
        near = np.abs(got.astype(int) - turned.astype(int)) if same else None
        if near is not None and (near > 1).mean() < 0.002:
            break
        why = f"mean |diff| {near.mean():.2f}" if near is not None else f"shape {got.shape}"
        assert time.monotonic() < deadline, f"drag: {why}"
        page.wait_for_timeout(200)
    assert np.abs(got.astype(int) - flat.astype(int)).mean() > 2.0


def browser_test_needs(server: str) -> None:
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (apt-get install chromium)")
    extra = "pip install jupyterlab (not in the test extra: it keeps CI lean)"
    why = extra if server == "jupyterlab" else "pip install 'viewer[test]'"
    pytest.importorskip(server, reason=why)
    pytest.importorskip("playwright", reason="the test extra: pip install 'viewer[test]'")


@pytest.mark.slow
def test_in_voila_in_headless_chromium(tmp_path):
    """The widget in a real page, in CI: Voila runs a notebook that makes it, headless
    Chromium (driven by Playwright) shows it; the first frame and the keys show exactly the
    frame `viewer.render` gives for that state, a drag the turned view. About 20 s."""
    browser_test_needs("voila")
    from playwright.sync_api import sync_playwright

    write_notebook(tmp_path)
    with served(tmp_path, "voila", "widget.ipynb", "--Voila.ip=127.0.0.1") as port:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            try:
                page = browser.new_page(viewport={"width": 800, "height": 600})
                page.goto(f"http://127.0.0.1:{port}/", timeout=120_000)
                drive(page)
            finally:
                browser.close()


@pytest.mark.slow
def test_in_jupyterlab_in_headless_chromium(tmp_path):
    """The same in JupyterLab (not in the test extra: runs where jupyterlab is installed):
    the notebook opened, its cell run once the kernel is idle. About 30 s."""
    browser_test_needs("jupyterlab")
    from playwright.sync_api import sync_playwright

    write_notebook(tmp_path)
    argv = ["jupyterlab", "--ServerApp.ip=127.0.0.1", "--IdentityProvider.token=",
            "--ServerApp.password=", "--allow-root", "--LabApp.news_url=",
            "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate"]  # fmt: skip
    with served(tmp_path, *argv) as port:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            try:
                page = browser.new_page(viewport={"width": 1200, "height": 900})
                page.goto(f"http://127.0.0.1:{port}/lab/tree/widget.ipynb", timeout=120_000)
                # a cell run before the kernel's connection is up is dropped: wait for it
                page.wait_for_function(
                    "() => document.body.innerText.includes('(ipykernel) | Idle')",
                    timeout=120_000,
                )
                page.locator(".jp-Cell .jp-InputArea-editor").first.click()
                page.keyboard.press("Shift+Enter")
                drive(page)
            finally:
                browser.close()


def test_the_release_position_ends_a_throttled_drag(renderer):
    v = fresh(renderer)
    a0 = azimuth(v)
    v.handle_event(down(0, 0))
    v.handle_event(move(10, 0))  # jupyter_rfb sends moves at most every 20 ms
    assert v.handle_event({"type": "pointer_up", "x": 25, "y": 0, "button": 1, "modifiers": ()})
    assert azimuth(v) - a0 == pytest.approx(-10.0, abs=1e-9)
    assert v.drag is None


# ------------------------------------------------------------------ a figure in the widget

TEAPOT = str(ROOT / "examples" / "teapot.stl")
FIG = dict(size=(128, 48), samples=0)  # two 64x48 panels


def up(x, y):
    return {"type": "pointer_up", "x": x, "y": y, "button": 1, "modifiers": ()}


def fresh_figure(renderer):
    from viewer.figure import api_figure
    from viewer.rendering.renderer import Renderer
    from viewer.surfaces.notebookfigure import FigureView

    fig = api_figure([BUNNY, TEAPOT], (2, 1), None, False, dict(FIG))
    return FigureView(fig, renderer=Renderer(ctx=renderer.ctx, freeze_after=0))


def test_a_figure_widget_is_viewer_render_and_a_drag_turns_the_panel_under_it(renderer):
    v = fresh_figure(renderer)
    first = v.frame()
    assert v.size == (128, 48)
    assert np.array_equal(first, viewer.render([BUNNY, TEAPOT], grid=(2, 1), **FIG))
    assert v.handle_event(move(70, 20)) is False  # no button held: nothing
    assert v.handle_event(down(70, 20)) is False  # in the right panel (x >= 64)
    v.handle_event(move(80, 20))
    v.handle_event(move(120, 20))  # the drag stays with its panel, whatever the pointer
    v.handle_event(up(120, 20))
    img = v.frame()
    assert v.frames_drawn == 2
    assert np.array_equal(img[:, :64], first[:, :64])  # the left panel did not move
    assert not np.array_equal(img[:, 64:], first[:, 64:])
    now = v.figure_now()
    assert np.array_equal(img[:, 64:], viewer.render(now.panels[1].scene))
    assert np.array_equal(img[:, :64], viewer.render(now.panels[0].scene))


def test_a_figure_widget_keys_act_on_every_panel_and_clicks_pick(renderer):
    v = fresh_figure(renderer)
    before = v.frame()
    assert v.handle_event({"type": "key_down", "key": "f", "modifiers": ()}) is True
    img = v.frame()
    for i, path in enumerate((BUNNY, TEAPOT)):
        assert v.panels[i].state.shading == "flat"
        flat = viewer.render(path, shading="flat", size=(64, 48), samples=0)
        assert np.array_equal(img[:, 64 * i : 64 * (i + 1)], flat)
        assert not np.array_equal(flat, before[:, 64 * i : 64 * (i + 1)])
    assert v.handle_event({"type": "resize", "width": 300, "height": 300}) is False
    v.handle_event(down(1, 1))  # the left panel's corner: background
    v.handle_event(up(1, 1))
    v.handle_event(down(96, 24))  # the right panel's centre: the teapot
    v.handle_event(up(96, 24))
    assert v.printed[0] == "panel 0: pick: no surface under the cursor"
    assert v.printed[1].startswith("panel 1: pick: mesh 0 node "), v.printed


def test_the_widget_of_a_figure_file_shows_its_panels(tmp_path):
    pytest.importorskip("jupyter_rfb")
    fig = tmp_path / "fig.toml"
    fig.write_text(
        f'[render]\nwidth = 128\nheight = 76\nsamples = 0\n[[mesh]]\npath = "{BUNNY}"\n'
        "[grid]\ncolumns = 2\nrows = 1\nlabels = true\n"
        '[[panel]]\nview = "front"\n[[panel]]\nview = "top"\n'
    )
    w = viewer.widget(fig)
    try:
        img = w.get_frame()
        assert img.shape == (76, 128, 3)  # two 64x48 panels over a 28-pixel label strip
        for i, view in enumerate(("front", "top")):
            alone = viewer.render(BUNNY, view=view, size=(64, 48), samples=0)
            assert np.array_equal(img[:48, 64 * i : 64 * (i + 1)], alone), view
        assert img[48:].max() > 200  # the labels
    finally:
        w.close()
    with pytest.raises(viewer.ViewerError, match="a figure file takes no keywords"):
        viewer.widget(fig, size=(10, 10))
