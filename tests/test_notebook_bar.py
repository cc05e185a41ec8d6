"""The notebook's scalar bar (issue #26 section 1): off unless asked, as viewer.render, and
the `C` key of the one binding table turns it on and off from the first press; the bar's
column holds matplotlib's viridis entries (the test's own table), bottom to top."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import colormaps

import viewer
from viewer.scene.memory import Mesh
from viewer.surfaces.notebook import View

NODES = np.array([[-1.0, -0.7, 0.0], [1.0, -0.7, 0.0], [1.0, 0.7, 0.0], [-1.0, 0.7, 0.0]])
CELLS = np.array([[0, 1, 2], [0, 2, 3]])
KW = dict(size=(240, 160), samples=0, scalars="s", shading="phong", backend="egl")


def strip() -> Mesh:
    return Mesh(NODES, CELLS, fields={"s": np.array([0.0, 1.0, 2.0, 3.0])})


def key(view: View, k: str) -> np.ndarray:
    assert view.handle_event({"type": "key_down", "key": k, "modifiers": ()})
    return view.frame()


def assert_bar_is_viridis(view: View, img: np.ndarray) -> None:
    bars = view.renderer.figure.bars if view.renderer.figure is not None else []
    assert len(bars) == 1
    bar = bars[0]
    column = img[bar.y : bar.y + bar.height, bar.x + bar.width // 2].astype(int)
    want = np.round(255 * np.asarray(colormaps["viridis"](np.linspace(0, 1, 256)))[:, :3])
    n = len(want)
    checked = 0
    for row in range(bar.height):  # row 0 at the top: the map's last entry
        f = (bar.height - (row + 0.5)) / bar.height
        if abs(f * n - round(f * n)) > 1e-3:  # not on a boundary between two entries
            assert (column[row] == want[min(int(f * n), n - 1)]).all(), row
            checked += 1
    assert checked > bar.height // 2


@pytest.mark.gpu
def test_the_notebook_bar_is_off_unless_asked_and_c_toggles_it_at_once():
    plain = viewer.render(strip(), **KW)
    with_bar = viewer.render(strip(), scalar_bar=True, **KW)
    assert not np.array_equal(plain, with_bar)
    view = View(strip(), **KW)
    try:
        assert np.array_equal(view.frame(), plain)  # off, as viewer.render
        on = key(view, "c")  # the first press shows it
        assert np.array_equal(on, with_bar)
        assert_bar_is_viridis(view, on)
        assert np.array_equal(key(view, "c"), plain)
    finally:
        view.release()
    asked = View(strip(), scalar_bar=True, **KW)
    try:
        first = asked.frame()
        assert np.array_equal(first, with_bar)
        assert_bar_is_viridis(asked, first)
        assert np.array_equal(key(asked, "c"), plain)  # the first press hides it
    finally:
        asked.release()
