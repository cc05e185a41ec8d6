"""`viewer show` in a real window under Xvfb, driven by real input (XTEST via xdotool).

The window's pixels come back through its own `S` binding (a read-back of the window's
framebuffer) and are held against `viewer shot` and against bounds from the model.
Without Xvfb these tests skip on a workstation; in CI (CI=true) a missing Xvfb fails.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from datapaths import ROOT
from PIL import Image

pytestmark = [pytest.mark.window, pytest.mark.gpu]

W, H = 320, 240
# Material of the scene below: the largest green value without the specular term is
# 255 * (ka Ca_g Ia + kd Cd_g max(N.L)) = 255 * (0.1 * 0.3 + 0.7 * 0.3) = 61.2.
NO_SPECULAR_G_MAX = 62
SCENE = """\
[mesh]
path = "sphere.ply"
[material]
ka = 0.1
kd = 0.7
ks = 0.5
n = 32.0
ambient_color = [0.8, 0.3, 0.2]
diffuse_color = [0.8, 0.3, 0.2]
[[light]]
type = "directional"
direction = [-1.0, -1.0, -1.0]
[render]
width = {w}
height = {h}
samples = 0
"""
VIEWER = [sys.executable, "-m", "viewer"]


def _tools() -> None:
    missing = [t for t in ("Xvfb", "xdotool") if shutil.which(t) is None]
    if missing:
        msg = f"window tests need {' and '.join(missing)} (apt-get install xvfb xdotool)"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture(scope="module")
def display():
    _tools()
    r, w = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(w), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
        pass_fds=(w,),
        stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as f:
        number = f.readline().strip()
    assert number, "Xvfb did not report a display number"
    yield f":{number}"
    proc.terminate()
    proc.wait(10)


class Viewer:
    """A running `viewer show` with its window id and its output lines."""

    def __init__(
        self,
        display: str,
        folder: Path,
        args: tuple[str, ...] = ("scene.toml",),
        title: str = r"^viewer: scene\.toml \|",
    ) -> None:
        self.env = {**os.environ, "DISPLAY": display}
        self.env.pop("WAYLAND_DISPLAY", None)
        self.folder = folder
        self.proc = subprocess.Popen(
            [*VIEWER, "show", *args],
            cwd=folder,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.out: queue.Queue[str] = queue.Queue()
        self.err: queue.Queue[str] = queue.Queue()
        for stream, q in ((self.proc.stdout, self.out), (self.proc.stderr, self.err)):
            threading.Thread(
                target=lambda s=stream, q=q: [q.put(x.rstrip("\n")) for x in s], daemon=True
            ).start()
        # The title gets its state (" | phong | ...") once the mesh has loaded and drawn.
        self.wid = self.xdo("search", "--sync", "--name", title).split()[0]
        self.xdo("windowfocus", "--sync", self.wid)

    def xdo(self, *args: str) -> str:
        r = subprocess.run(
            ["xdotool", *args], env=self.env, capture_output=True, text=True, timeout=20
        )
        assert r.returncode == 0, (args, r.stderr, self.stderr())
        return r.stdout

    def stderr(self) -> str:
        lines = []
        while not self.err.empty():
            lines.append(self.err.get())
        return "\n".join(lines)

    def keys(self, *keys: str) -> None:
        self.xdo("key", "--delay", "30", *keys)

    def line(self, q: queue.Queue, timeout: float = 20.0) -> str:
        try:
            return q.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"no output from viewer show; stderr: {self.stderr()}") from None

    def reload_line(self) -> str:
        """The next line on stderr about a reload ("reloaded ..." or "error: ...")."""
        other = []
        while True:
            line = self.line(self.err)
            if "reloaded" in line or "error" in line:
                return line
            other.append(line)
            assert len(other) < 50, other

    def shot(self) -> tuple[np.ndarray, Path]:
        """Press S: the window's framebuffer as a PNG, and the scene TOML beside it."""
        self.keys("s")
        png, toml = Path(self.line(self.out)), Path(self.line(self.out))
        assert png.parent == self.folder and toml.with_suffix(".png") == png
        return np.asarray(Image.open(png)).copy(), toml

    def drag(self, button: int, dx: int, dy: int, shift: bool = False) -> None:
        self.xdo("mousemove", "--window", self.wid, str(W // 2), str(H // 2))
        if shift:
            self.xdo("keydown", "shift")
        self.xdo("mousedown", str(button))
        for _ in range(1, 5):
            self.xdo("mousemove_relative", "--", str(dx // 4), str(dy // 4))
        self.xdo("mouseup", str(button))
        if shift:
            self.xdo("keyup", "shift")

    def close(self) -> int:
        if self.proc.poll() is None:
            self.keys("Escape")
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        return self.proc.wait()


@pytest.fixture(scope="module")
def viewer(display, tmp_path_factory):
    import trimesh

    folder = tmp_path_factory.mktemp("window")
    trimesh.creation.icosphere(subdivisions=2).export(folder / "sphere.ply")
    (folder / "scene.toml").write_text(SCENE.format(w=W, h=H))
    v = Viewer(display, folder)
    yield v
    assert v.close() == 0, v.stderr()


def shot_cli(folder: Path, *args: str) -> np.ndarray:
    out = folder / f"cli-{len(list(folder.glob('cli-*')))}.png"
    r = subprocess.run(
        [*VIEWER, "shot", *args, "-o", str(out)], cwd=folder, capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    return np.asarray(Image.open(out)).copy()


def diff(a: np.ndarray, b: np.ndarray) -> int:
    assert a.shape == b.shape
    return int(np.abs(a.astype(int) - b.astype(int)).max())


def highlight(img: np.ndarray) -> np.ndarray:
    """Pixels that only the specular term can make this bright in green."""
    return img[..., 1] > NO_SPECULAR_G_MAX + 2


def test_flat_gouraud_phong_keys_give_viewer_shot_pixels(viewer):
    ref = shot_cli(viewer.folder, "scene.toml", "--shading", "all", "--size", f"{3 * W}x{H + 28}")
    panels = {m: ref[:H, i * W : (i + 1) * W] for i, m in enumerate(("flat", "gouraud", "phong"))}
    for key, method in (("f", "flat"), ("g", "gouraud"), ("p", "phong")):
        viewer.keys(key)
        img, toml = viewer.shot()
        assert img.shape == (H, W, 3)
        assert f'shading = "{method}"' in toml.read_text()
        assert diff(img, panels[method]) <= 2, method
    assert diff(panels["flat"], panels["phong"]) > 20  # the three really differ


def test_specular_key_removes_the_highlight(viewer):
    viewer.keys("p")
    base, _ = viewer.shot()
    viewer.keys("3")
    off, _ = viewer.shot()
    viewer.keys("3")
    # At the highlight's peak R.V = 1 and N.L = cos(54.7 deg / 2): G = 255 * (0.03 + 0.21 *
    # 0.888 + 0.5) = 182, far above what the other terms reach.
    assert highlight(base).sum() > 20 and base[..., 1].max() >= 180
    assert highlight(off).sum() == 0 and off[..., 1].max() <= NO_SPECULAR_G_MAX + 2
    assert off.max() < base.max()


def test_plus_narrows_the_highlight(viewer):
    viewer.keys("p")
    n32, _ = viewer.shot()
    viewer.keys("plus")
    n64, toml = viewer.shot()
    viewer.keys("minus")
    assert "n = 64.0" in toml.read_text()
    a, b = highlight(n32).sum(), highlight(n64).sum()
    assert 0 < b < 0.8 * a, (a, b)  # the highlight's area goes roughly as 1/n


def _interior(img: np.ndarray) -> np.ndarray:
    m = img.any(axis=2)
    for axis in (0, 1):
        for s in (-2, 2):
            m = m & np.roll(m, s, axis=axis)
    return m


def test_w_adds_cell_edges(viewer):
    viewer.keys("p")
    base, _ = viewer.shot()
    viewer.keys("w")
    wire, toml = viewer.shot()
    viewer.keys("w")
    inside = _interior(base)
    # The darkest the surface gets is the ambient red, 255 * 0.1 * 0.8 = 20; edges are 13.
    dark = (wire[..., :3] <= 15).all(axis=2) & inside
    assert ((base[..., :3] <= 15).all(axis=2) & inside).sum() == 0
    assert dark.sum() > 300, dark.sum()
    assert "wireframe = true" in toml.read_text()
    assert diff(wire, shot_cli(viewer.folder, toml.name)) <= 2


def test_orbit_changes_the_view_and_r_restores_it(viewer):
    viewer.keys("p")
    home, _ = viewer.shot()
    viewer.drag(1, 80, 40)
    orbit, _ = viewer.shot()
    assert (orbit != home).any(axis=2).mean() > 0.02
    viewer.drag(3, 40, 0)  # pan
    viewer.xdo("click", "4")  # scroll: zoom in
    moved, _ = viewer.shot()
    assert (moved != orbit).any(axis=2).mean() > 0.02
    viewer.keys("r")
    back, _ = viewer.shot()
    assert np.array_equal(back, home)


def test_a_click_prints_the_node_under_it_and_i_turns_it_off(viewer):
    """The unit icosphere fills the centre: the click's node lies on the sphere (radius 1,
    as every icosphere node), the hit on a flat cell just inside it, facing the eye."""
    viewer.keys("r")
    viewer.xdo("mousemove", "--window", viewer.wid, str(W // 2), str(H // 2))
    viewer.xdo("click", "1")
    line = viewer.line(viewer.out)
    m = re.fullmatch(r"pick: mesh 0 node \d+ at \((.*)\) \(cell \d+, hit (.*)\)", line)
    assert m, line
    node = np.array([float(c) for c in m.group(1).split(", ")])
    hit = np.array([float(c) for c in m.group(2).split(", ")])
    assert abs(np.linalg.norm(node) - 1) < 1e-5 and 0.95 < np.linalg.norm(hit) <= 1 + 1e-5
    viewer.keys("i")
    viewer.xdo("click", "1")  # off: prints nothing
    viewer.keys("i")
    viewer.xdo("mousemove", "--window", viewer.wid, "2", "2")
    viewer.xdo("click", "1")  # on again, on the background: the next line is this click's
    assert viewer.line(viewer.out) == "pick: no surface under the cursor"


def test_screenshot_scene_reproduces_the_whole_state(viewer):
    """Keys, material changes, a headlight and an orbit: `viewer shot` on the TOML written
    beside the screenshot gives the window's pixels."""
    viewer.keys("g", "bracketright", "plus", "1", "L", "b")
    viewer.drag(1, -60, 30)
    img, toml = viewer.shot()
    viewer.keys("p", "bracketleft", "minus", "1", "L", "b", "r")
    text = toml.read_text()
    assert "ka = 0.0" in text and "ks = 0.6" in text and text.count("[[light]]") == 2
    assert diff(img, shot_cli(viewer.folder, toml.name)) <= 2


def test_reload_on_change_and_a_broken_file_keeps_the_last_good(viewer):
    scene = viewer.folder / "scene.toml"
    viewer.keys("p")
    before, _ = viewer.shot()
    good = SCENE.format(w=W, h=H).replace(
        "[0.8, 0.3, 0.2]\n[[light]]", "[0.2, 0.3, 0.8]\n[[light]]"
    )
    scene.write_text(good)
    assert "reloaded" in viewer.reload_line()
    blue, _ = viewer.shot()
    assert blue[..., 2].max() > before[..., 2].max() + 50
    assert diff(blue, shot_cli(viewer.folder, "scene.toml")) <= 2  # camera untouched: framing
    scene.write_text("[mesh\n")
    err = viewer.reload_line()
    assert "error" in err and "scene.toml" in err and "\n" not in err
    still, _ = viewer.shot()
    assert np.array_equal(still, blue)
    scene.write_text(SCENE.format(w=W, h=H))
    assert "reloaded" in viewer.reload_line()


@pytest.mark.parametrize("figure", [[], ["--views", "front,top"]], ids=["scene", "figure"])
def test_no_display_exits_2_pointing_at_viewer_shot(tmp_path, figure):
    """The mesh window and the figure window (window.require_display, start_glfw)."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for extra in ({}, {"DISPLAY": ":59999"}):
        r = subprocess.run(
            [*VIEWER, "show", str(ROOT / "assets" / "default.toml"), *figure],
            env={**env, **extra},
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert r.returncode == 2
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "viewer shot" in lines[0], r.stderr
        assert r.stdout == ""


def test_a_figure_window_is_the_shot_of_the_figure_and_a_drag_turns_one_panel(display, tmp_path):
    """`viewer show a.toml b.toml --grid 2x1`: one window whose read-back is `viewer shot`
    of the same figure (pixel for pixel), each panel's background where the layout says; a
    drag in the left panel turns that panel only, and the `S` figure file re-shoots it."""
    import trimesh

    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "sphere.ply")
    for name, bg in (("a", "[1.0, 0.0, 0.0]"), ("b", "[0.0, 0.0, 1.0]")):
        text = SCENE.format(w=W, h=H) + f"background = {bg}\n"
        (tmp_path / f"{name}.toml").write_text(text)
    fig = ("a.toml", "b.toml", "--grid", "2x1", "--size", "320x148", "--panel-labels")
    v = Viewer(display, tmp_path, fig, r"^viewer: 2 inputs \| figure 2x1")
    try:
        img, _ = v.shot()
        assert img.shape == (148, 320, 3)  # two 160x120 panels over a 28-pixel label strip
        assert diff(img, shot_cli(tmp_path, *fig)) == 0
        assert img[2, 2].tolist() == [255, 0, 0] and img[117, 157].tolist() == [255, 0, 0]
        assert img[2, 162].tolist() == [0, 0, 255] and img[117, 317].tolist() == [0, 0, 255]
        assert img[120:].max() > 200 and img[120:, :, 2].min() == 0  # labels on black
        v.xdo("mousemove", "--window", v.wid, "80", "60")
        v.xdo("mousedown", "1")
        for _ in range(4):
            v.xdo("mousemove_relative", "--", "10", "0")
        v.xdo("mouseup", "1")
        turned, toml = v.shot()
        assert diff(turned[:120, :160], img[:120, :160]) > 20  # the left panel turned
        assert diff(turned[:, 160:], img[:, 160:]) == 0  # the right one did not
        assert diff(shot_cli(tmp_path, toml.name), turned) == 0
    finally:
        assert v.close() == 0, v.stderr()
