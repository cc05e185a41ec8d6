"""Levels of detail in a real window under Xvfb, driven by real XTEST input (xdotool).

While a drag is held the window draws a proxy (its title says which level is on screen);
after the release it draws the full mesh, in pieces, and its pixels are `viewer shot`'s of
the same state exactly. A frame budget of 0 turns the proxies off. Timings are not tested
here: benchmarks/window_lod.py measures them.
"""

from __future__ import annotations

import re
import time

import pytest
import test_window
from test_window import Viewer, diff, shot_cli

display = test_window.display  # the module's Xvfb fixture, shared

pytestmark = [pytest.mark.window, pytest.mark.gpu]

W, H = 320, 240
SCENE = """\
[mesh]
path = "sphere.ply"
[render]
width = {w}
height = {h}
samples = 4
frame_budget_ms = {budget}
"""


def _start(display: str, folder, budget: float) -> Viewer:
    import trimesh

    if not (folder / "sphere.ply").exists():
        trimesh.creation.icosphere(subdivisions=6).export(folder / "sphere.ply")  # 81,920
    (folder / "scene.toml").write_text(SCENE.format(w=W, h=H, budget=budget))
    v = Viewer(display, folder)
    _title(v, r"\| full \|(?!.*loading)")  # the full mesh on screen, every proxy built
    return v


def _title(v: Viewer, pattern: str, timeout: float = 60.0) -> str:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        t = v.xdo("getwindowname", v.wid).strip()
        if re.search(pattern, t):
            return t
        time.sleep(0.05)
    raise AssertionError(f"the title never matched {pattern!r}: {t!r}; {v.stderr()}")


def _drag_and_hold(v: Viewer, moves: int = 6) -> None:
    v.xdo("mousemove", "--window", v.wid, str(W // 2), str(H // 2))
    v.xdo("mousedown", "1")
    for _ in range(moves):
        v.xdo("mousemove_relative", "--", "7", "3")


def test_a_drag_draws_a_proxy_and_the_still_frame_is_viewer_shots(display, tmp_path):
    # A budget below any frame's cost: the coarsest proxy while the camera moves; the full
    # frame at rest goes in pieces of the fewest cells (input is handled between them).
    v = _start(display, tmp_path, budget=0.01)
    try:
        _drag_and_hold(v)
        during = _title(v, r"\| proxy \d+k (half res )?\|", timeout=20)
        assert "full" not in during
        assert "half res" in during  # nothing fits: the coarsest proxy at half resolution
        v.xdo("mouseup", "1")
        _title(v, r"\| full \|", timeout=60)
        img, toml = v.shot()
        assert "frame_budget_ms = 0.01" in toml.read_text()
        assert diff(img, shot_cli(tmp_path, toml.name)) == 0  # max difference 0
        v.keys("h")  # H prints the bindings and the state: the level on screen
        for _ in range(100):  # the help lines, then the state line
            line = v.line(v.out)
            if line.startswith("state: "):
                break
        assert line.startswith("state: ") and "| full |" in line, line
    finally:
        assert v.close() == 0, v.stderr()


def test_a_budget_of_zero_draws_the_full_mesh_while_moving(display, tmp_path):
    v = _start(display, tmp_path, budget=0)
    try:
        _drag_and_hold(v)
        time.sleep(1.0)
        seen = v.xdo("getwindowname", v.wid)
        v.xdo("mouseup", "1")
        assert "proxy" not in seen and "| full |" in seen
        _title(v, r"\| full \|")
        img, toml = v.shot()
        assert diff(img, shot_cli(tmp_path, toml.name)) == 0
    finally:
        assert v.close() == 0, v.stderr()
