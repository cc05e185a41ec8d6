"""Figures of several panels (viewer/scene/panels.py, viewer/figure.py): the grid's
arithmetic, figure files and their errors, and the pixels: each panel cropped from a figure
is the image its scene renders to on its own, the layout puts known background colours
where the test's own arithmetic says, and a grid PNG's scene shoots the same pixels."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import viewer
from viewer.errors import SceneError
from viewer.scene import spec as sc
from viewer.scene.panels import (
    LABEL_HEIGHT,
    figure_of_scenes,
    figure_to_toml,
    load_figure,
    panel_size,
    parse_grid,
)


def box_obj(path: Path, half: tuple[float, float, float] = (0.3, 0.2, 0.1)) -> Path:
    """An axis-aligned box of these half sizes, written here by test_traps' box_obj (12
    triangles; doubling then halving is exact, so the file's text is the same)."""
    from test_traps import box_obj as box_of_size

    hx, hy, hz = half
    return box_of_size(path, (2 * hx, 2 * hy, 2 * hz))


def run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "viewer", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=120)


def read(path: Path) -> tuple[np.ndarray, dict]:
    with Image.open(path) as im:
        return np.asarray(im), dict(im.text)


# --------------------------------------------------------------------------- arithmetic


@pytest.mark.parametrize(
    ("size", "grid", "labels"),
    [((161, 60), (2, 1), False), ((600, 400), (3, 2), True), ((7, 5), (7, 5), False)],
)
def test_panel_size_is_integer_division_less_the_strip(size, grid, labels):
    (width, height), (cols, rows) = size, grid
    w, h = panel_size(width, height, cols, rows, labels)
    assert w == width // cols
    assert h == height // rows - (28 if labels else 0)
    assert 0 <= width - cols * w < cols and 0 <= height - rows * (h + (28 if labels else 0)) < rows


def test_panel_too_small_is_one_line():
    with pytest.raises(SceneError, match=r"too small for a 2x1 grid and a 28-pixel label strip"):
        panel_size(100, 28, 2, 1, True)
    with pytest.raises(SceneError, match="too small for a 3x1 grid"):
        panel_size(2, 30, 3, 1, False)


@pytest.mark.parametrize(
    ("text", "problem"),
    [("0x2", "columns must be an integer in 1..64, got 0"), ("2x0", "rows must be"),
     ("2", "expected COLSxROWS"), ("ax1", "expected COLSxROWS"), ("65x1", "in 1..64")],
)  # fmt: skip
def test_bad_grid_is_one_line(text, problem):
    with pytest.raises(SceneError, match=problem):
        parse_grid(text)
    assert parse_grid(" 3X2 ") == (3, 2)


def test_figure_of_scenes_refuses_a_grid_too_small():
    s = sc.Scene(meshes=(sc.MeshSpec(path=Path("a.ply")),))
    with pytest.raises(SceneError, match="a 1x1 grid holds 1 panel, not 2"):
        figure_of_scenes([s, s], (1, 1))


# --------------------------------------------------------------------------- figure files


FIGURE = """
[render]
width = 200
height = 100
background = [0.0, 0.0, 1.0]
[camera]
fov = 40.0
[material]
kd = 0.25
[[mesh]]
path = "box.obj"
[grid]
columns = 2
rows = 1
[[panel]]
view = "top"
label = "from above"
[[panel]]
shading = "flat"
[panel.render]
background = [1.0, 0.0, 0.0]
[[panel.mesh]]
path = "other.obj"
"""


def test_figure_file_panels_inherit_and_override(tmp_path):
    box_obj(tmp_path / "box.obj")
    box_obj(tmp_path / "other.obj")
    (tmp_path / "fig.toml").write_text(FIGURE)
    fig = load_figure(tmp_path / "fig.toml")
    assert (fig.columns, fig.rows, fig.width, fig.height, fig.labels) == (2, 1, 200, 100, False)
    a, b = (p.scene for p in fig.panels)
    assert [p.label for p in fig.panels] == ["from above", "other.obj"]
    assert (a.render.width, a.render.height) == (100, 100) == (b.render.width, b.render.height)
    assert a.camera.view == "top" and a.camera.fov == 40.0 and b.camera.fov == 40.0
    assert a.render.background == (0.0, 0.0, 1.0) and b.render.background == (1.0, 0.0, 0.0)
    assert a.render.shading == "phong" and b.render.shading == "flat"
    assert a.meshes[0].path == tmp_path / "box.obj" and b.meshes[0].path == tmp_path / "other.obj"
    assert a.meshes[0].material.kd == 0.25 == b.meshes[0].material.kd
    # the writer's text reads back to the same figure
    (tmp_path / "again.toml").write_text(figure_to_toml(fig))
    again = load_figure(tmp_path / "again.toml")
    for p, q in zip(fig.panels, again.panels, strict=True):
        assert p.label == q.label
        assert dataclasses.replace(q.scene, source=p.scene.source) == p.scene
    assert dataclasses.replace(again, panels=fig.panels) == fig


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        (("[[panel]]\nview", "[[panel]]\ncolour = 1\nview"), "panel[0].colour: unknown key"),
        (("columns = 2\nrows = 1", "columns = 1\nrows = 1"), "grid: a 1x1 grid holds 1 panel"),
        (("columns = 2", "columns = 0"), "grid: columns must be an integer in 1..64, got 0"),
        (('view = "top"', 'view = "up"'), "panel[0]: camera.view: expected one of"),
        (("[panel.render]\n", "[panel.render]\nwidth = 50\n"), "panel[1].render.width: the"),
        (("width = 200", "width = 1"), "render: 1x100 is too small for a 2x1 grid"),
    ],
)
def test_figure_file_errors_name_the_file_and_panel(tmp_path, change, problem):
    box_obj(tmp_path / "box.obj")
    path = tmp_path / "fig.toml"
    path.write_text(FIGURE.replace(*change))
    with pytest.raises(SceneError) as e:
        load_figure(path)
    line = str(e.value)
    assert line.startswith(f"{path}: ") and problem in line and "\n" not in line


def test_a_figure_file_is_no_plain_scene(tmp_path):
    """A batch reads one scene: a figure file is one line, not panel 1."""
    path = tmp_path / "fig.toml"
    path.write_text(FIGURE)
    with pytest.raises(SceneError, match=r"fig.toml: panel: a figure of panels: `viewer shot`"):
        sc.load(path)


# --------------------------------------------------------------------------- pixels


def _lit_box(path: Path, background: tuple[float, float, float]) -> sc.Scene:
    scene = sc.load(box_obj(path))
    return scene.replace(render=dataclasses.replace(scene.render, background=background))


@pytest.mark.gpu
def test_each_panel_is_its_scene_rendered_alone(tmp_path):
    """Crop panel i of the figure == viewer.render(panel i's scene) at the panel's size,
    exactly; the figure's shape and each panel's background corner come from this test's
    own arithmetic and colours."""
    colors = [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)]
    scenes = [_lit_box(tmp_path / f"b{i}.obj", c) for i, c in enumerate(colors)]
    img, fig = viewer.render(scenes, grid=(2, 2), size=(101, 91), return_scene=True)
    w, h = 101 // 2, 91 // 2
    assert img.shape == (2 * h, 2 * w, 3)
    for i, c in enumerate(colors):
        y, x = (i // 2) * h, (i % 2) * w
        crop = img[y : y + h, x : x + w]
        alone = viewer.render(scenes[i], size=(w, h))
        np.testing.assert_array_equal(crop, alone)
        assert tuple(crop[0, 0]) == tuple(round(255 * v) for v in c)  # linear output
        assert crop.reshape(-1, 3).std(axis=0).max() > 0  # the box is drawn, not only sky
        np.testing.assert_array_equal(viewer.render(fig.panels[i].scene), alone)
    assert not img[h:, w:].any()  # the fourth cell has no panel: black


@pytest.mark.gpu
def test_views_are_one_row_labelled_with_their_names(tmp_path):
    scene = _lit_box(tmp_path / "b.obj", (0.0, 0.0, 0.0))
    views = ["front", "top", "iso"]
    img = viewer.render(scene, views=views, size=(240, 100), labels=True)
    w, h = 80, 100 - LABEL_HEIGHT
    assert img.shape == (100, 240, 3)
    for i, v in enumerate(views):
        alone = viewer.render(scene, view=v, size=(w, h))
        np.testing.assert_array_equal(img[:h, i * w : (i + 1) * w], alone)
        strip = img[h:, i * w : (i + 1) * w]
        assert strip.max() == 255 and strip.min() == 0  # white text on black
    with pytest.raises(SceneError, match="views: not with view="):
        viewer.render(scene, views=views, view="top")
    with pytest.raises(SceneError, match="labels: only with grid= or views="):
        viewer.render(scene, labels=True)
    with pytest.raises(SceneError, match=r"grid: expected \(columns, rows\), got 3"):
        viewer.render([scene], grid=3)


@pytest.mark.gpu
def test_cli_grid_is_one_figure_and_its_png_scene_shoots_the_same(tmp_path):
    a, b = box_obj(tmp_path / "a.obj"), box_obj(tmp_path / "b.obj", (0.1, 0.3, 0.2))
    out = tmp_path / "fig.png"
    r = run("shot", str(a), str(b), "--grid", "2x1", "--size", "161x60", "-o", str(out))
    assert r.returncode == 0, r.stderr
    img, text = read(out)
    assert img.shape == (60, 160, 3)
    for i, mesh in enumerate((a, b)):
        alone = viewer.render(mesh, size=(80, 60))
        np.testing.assert_array_equal(img[:, 80 * i : 80 * (i + 1)], alone)
    (tmp_path / "again.toml").write_text(text["viewer:scene"])
    assert "[[panel]]" in text["viewer:scene"] and "[grid]" in text["viewer:scene"]
    r = run("shot", str(tmp_path / "again.toml"), "-o", str(tmp_path / "again.png"))
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(read(tmp_path / "again.png")[0], img)


@pytest.mark.gpu
def test_triptych_is_the_grid_of_the_three_methods(tmp_path):
    """--shading all: each of its three panels is that method's render alone."""
    a = box_obj(tmp_path / "a.obj")
    out = tmp_path / "all.png"
    r = run(
        "shot", str(a), "--shading", "all", "--size", f"192x{48 + LABEL_HEIGHT}", "-o", str(out)
    )
    assert r.returncode == 0, r.stderr
    img = read(out)[0]
    assert img.shape == (48 + LABEL_HEIGHT, 3 * 64, 3)
    for i, m in enumerate(("flat", "gouraud", "phong")):
        alone = viewer.render(a, shading=m, size=(64, 48))
        np.testing.assert_array_equal(img[:48, 64 * i : 64 * (i + 1)], alone)
    assert np.abs(img[:48, :64].astype(int) - img[:48, 128:]).max() > 0  # flat is not Phong


@pytest.mark.gpu
def test_triptych_size_is_the_whole_figure_and_its_scene_reshoots(tmp_path):
    """--shading all is a figure: --size 161x100 gives three 53x72 panels (161 // 3 and
    100 - 28), and the PNG's scene, a figure file, shoots the very pixels again."""
    a = box_obj(tmp_path / "a.obj")
    out, again = tmp_path / "all.png", tmp_path / "again.png"
    r = run("shot", str(a), "--shading", "all", "--size", "161x100", "-o", str(out))
    assert r.returncode == 0, r.stderr
    img, text = read(out)
    assert img.shape == (100, 159, 3)
    for i, m in enumerate(("flat", "gouraud", "phong")):
        alone = viewer.render(a, shading=m, size=(53, 72))
        np.testing.assert_array_equal(img[:72, 53 * i : 53 * (i + 1)], alone)
    fig = tmp_path / "fig.toml"
    fig.write_text(text["viewer:scene"])
    assert [p.label for p in load_figure(fig).panels] == ["flat", "Gouraud", "Phong"]
    r = run("shot", str(fig), "-o", str(again))
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(read(again)[0], img)


@pytest.mark.gpu
def test_a_batch_of_triptychs_writes_each_single_shots_pixels(tmp_path):
    """--shading all in a batch (the worker's kept renderer): each item's PNG is the very
    triptych a single shot writes, and carries what --resume compares."""
    a = box_obj(tmp_path / "a.obj")
    b = box_obj(tmp_path / "b.obj", half=(0.1, 0.3, 0.2))
    size = ["--size", f"192x{48 + LABEL_HEIGHT}", "--shading", "all"]
    (tmp_path / "out").mkdir()
    r = run("shot", str(a), str(b), *size, "-o", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    for mesh in (a, b):
        single = tmp_path / f"{mesh.stem}-single.png"
        r = run("shot", str(mesh), *size, "-o", str(single))
        assert r.returncode == 0, r.stderr
        img, text = read(tmp_path / "out" / f"{mesh.stem}.png")
        assert "viewer:made-from" in text
        np.testing.assert_array_equal(img, read(single)[0])
        alone = viewer.render(mesh, shading="gouraud", size=(64, 48))
        np.testing.assert_array_equal(img[:48, 64:128], alone)


@pytest.mark.gpu  # runs `viewer shot` (conftest counts its subprocesses as contexts)
@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (["B", "B", "--grid", "1x1"], "--grid: a 1x1 grid holds 1 panel, not 2"),
        (["B", "--grid", "0x2"], "--grid: columns must be an integer in 1..64, got 0"),
        (["B", "--grid", "2x1", "--turntable", "3"], "--turntable: not with a figure"),
        (["B", "--views", "front,up"], "--views: expected names from"),
        (["B", "--views", "front", "--view", "top"], "--views: not with --view"),
        (["B", "--grid", "2x1", "--size", "1x50"], "--size: 1x50 is too small for a 2x1 grid"),
        (["F"], "panel[0].colour: unknown key"),
        (["B", "--panel-labels"], "--panel-labels: only with a figure"),
        (["B", "--grid", "2x1", "--shading", "all"], "--shading all: not with a figure"),
        (["B", "--shading", "all", "--mask", "m.png"], "--mask: give one shading method, not"),
        (["B", "--shading", "all", "--size", "20x20"], "--size: 20x20 is too small for a 3x1"),
    ],
)
def test_cli_figure_errors_are_one_line_and_no_file(tmp_path, args, problem):
    box = box_obj(tmp_path / "b.obj")
    fig = tmp_path / "f.toml"
    fig.write_text(FIGURE.replace("[[panel]]\nview", "[[panel]]\ncolour = 1\nview"))
    args = [str(box) if x == "B" else str(fig) if x == "F" else x for x in args]
    out = tmp_path / "out.png"
    r = run("shot", *args, "-o", str(out))
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert problem in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.obj", "f.toml"]


@pytest.mark.gpu  # runs `viewer show` (conftest counts its subprocesses as contexts)
def test_show_of_several_inputs_needs_a_grid(tmp_path):
    """`viewer show a b`: one line before any window (several inputs make one figure)."""
    a, b = box_obj(tmp_path / "a.obj"), box_obj(tmp_path / "b.obj")
    r = run("show", str(a), str(b))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert r.stderr.strip() == (
        "viewer show: error: one input, not 2 (several make one figure with --grid COLSxROWS)"
    )


def test_the_figure_file_of_docs_figures_md_parses(tmp_path):
    """The page's figure file (a `toml` block, shown only) reads as the page says."""
    import re

    from datapaths import ROOT

    page = (ROOT / "docs" / "figures.md").read_text(encoding="utf-8")
    block = [b for b in re.findall(r"```toml\n(.*?)```", page, re.DOTALL) if "[[panel]]" in b]
    (tmp_path / "fig.toml").write_text(block[0])
    fig = load_figure(tmp_path / "fig.toml")
    assert [p.label for p in fig.panels] == ["front", "Phong", "teapot.stl"]
    assert [p.scene.render.shading for p in fig.panels] == ["flat", "phong", "phong"]
    assert fig.panel_size() == (266, 300 - LABEL_HEIGHT)


@pytest.mark.gpu
def test_a_panel_that_shows_nothing_is_said(tmp_path):
    """As for one scene: exit 0 with an empty panel never goes unsaid, the panel named."""
    a, b = box_obj(tmp_path / "a.obj"), box_obj(tmp_path / "b.obj")
    fig = tmp_path / "fig.toml"
    fig.write_text(
        f'[[mesh]]\npath = "{a.name}"\n[[panel]]\n[[panel]]\n[[panel.mesh]]\npath = "{b.name}"\n'
        "[panel.camera]\neye = [0.0, 0.0, 5.0]\ntarget = [0.0, 0.0, 9.0]\n"
    )
    r = run("shot", str(fig), "--size", "64x32", "-o", str(tmp_path / "f.png"))
    assert r.returncode == 0, r.stderr
    assert "panel 1: nothing visible" in r.stderr and "panel 0" not in r.stderr, r.stderr
