"""The window's scalar bar, axes and bounds (issue #26: the bar on in the window, off in
viewer shot unless asked; `C`, `A` and `X` in the one binding table; a click prints the
field's value), in a real window under Xvfb driven by real key presses and clicks
(tests/test_window.py's harness). The window's read-back is held against viewer shot with
the same figures, the bar against matplotlib's viridis end entries, the printed value
against the node's z."""

from __future__ import annotations

import re

import numpy as np
import pytest
from matplotlib import colormaps
from test_window import Viewer, diff, display, shot_cli  # noqa: F401  (display: the fixture)

pytestmark = [pytest.mark.window, pytest.mark.gpu]

W, H = 320, 240
SCENE = """\
[[mesh]]
path = "field.ply"
scalars = "height"
[[light]]
type = "directional"
direction = [-1.0, -1.0, -1.0]
[render]
width = {w}
height = {h}
samples = 0
"""


def field_ply(path) -> None:
    """An icosphere with a node property `height` = z (ASCII PLY written here)."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2)
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
        f"property float z\nproperty float height\nelement face {len(f)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    rows = [f"{x:.6f} {y:.6f} {z:.6f} {z:.6f}" for x, y, z in v]
    rows += [f"3 {a} {b} {c}" for a, b, c in f]
    path.write_text(head + "\n".join(rows) + "\n")


def bar_block(img: np.ndarray) -> tuple[int, int, int, int]:
    """(top, bottom, left, right) of the pixels holding viridis' last and first entries
    exactly, right of the image's middle (where the bar's strip goes)."""
    ends = np.round(255 * np.asarray(colormaps["viridis"]([1.0, 0.0]))[:, :3]).astype(int)
    half = img[:, W // 2 :].astype(int)
    top = np.argwhere((half == ends[0]).all(axis=-1))
    bottom = np.argwhere((half == ends[1]).all(axis=-1))
    assert len(top) and len(bottom), "no viridis end entries right of the middle"
    assert set(top[:, 1]) == set(bottom[:, 1])  # one column run: the bar's width
    return (
        int(top[:, 0].min()),
        int(bottom[:, 0].max()),
        int(top[:, 1].min()) + W // 2,
        int(top[:, 1].max()) + W // 2,
    )


def test_the_windows_bar_is_on_at_start_and_c_and_a_toggle_as_shot_draws(display, tmp_path):  # noqa: F811
    field_ply(tmp_path / "field.ply")
    (tmp_path / "scene.toml").write_text(SCENE.format(w=W, h=H))
    v = Viewer(display, tmp_path)
    try:
        first, _ = v.shot()
        assert diff(first, shot_cli(tmp_path, "scene.toml", "--scalar-bar")) == 0  # on
        top, bottom, left, right = bar_block(first)
        assert bottom - top > H // 2 and right - left >= 8  # a tall bar at the right
        assert right < W - 4  # inside the image, with its margin
        v.keys("c")
        off, _ = v.shot()
        plain = shot_cli(tmp_path, "scene.toml")
        assert diff(off, plain) == 0  # C: off, and the object not shrunk for it
        with pytest.raises(AssertionError, match="no viridis end entries"):
            bar_block(plain)
        v.keys("a")
        axes, _ = v.shot()
        assert diff(axes, shot_cli(tmp_path, "scene.toml", "--axes")) == 0
        assert diff(axes, plain) > 100  # the triad's red, green, blue
        v.keys("x")
        boxed, toml = v.shot()
        # X keeps the window's camera (a shot with --bounds frames the box too): the shot of
        # the window's own scene file, its camera and toggles written out, is the same
        assert diff(boxed, shot_cli(tmp_path, str(toml))) == 0
        framed = shot_cli(tmp_path, "scene.toml", "--axes", "--bounds")
        assert diff(framed, boxed) > 0  # the shot's framing holds the whole box
        assert diff(boxed, axes) > 100  # the box's white lines and values
        v.xdo("mousemove", "--window", v.wid, str(W // 2), str(H // 2))
        v.xdo("click", "1")  # a click on the sphere: its node, position and field value
        line = v.line(v.out)
        m = re.fullmatch(r"pick: mesh 0 node \d+ at \((.*)\), value (\S+) \(cell .*\)", line)
        assert m, line
        node = [float(c) for c in m.group(1).split(", ")]
        assert float(m.group(2)) == pytest.approx(node[2], abs=1e-5)  # height = z
    finally:
        assert v.close() == 0, v.stderr()
