"""Point clouds and polylines: points are screen-space discs of render.point_size pixels at
their projected pixels, lit by the lecture's model when the file has normals and unlit in
their colour otherwise; polylines are one-pixel lines in their colour. Checked against the
orthographic projection computed here and a numpy evaluation of the model."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from viewer.checking import model
from viewer.geometry.mesh import load_geometry
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

W, H = 200, 100
HEIGHT = 4.0  # orthographic view height: x spans 8 world units, y spans 4
POINTS = np.array([[-3.0, 1.0, 0.0], [0.0, 0.0, 0.0], [2.5, -1.25, 0.5], [1.0, 1.5, -0.5]])
COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 0]], np.uint8)


def _pixel(p: np.ndarray) -> tuple[float, float]:
    """(column, row) of world point p's projection, row 0 at the top."""
    return (p[0] / (2 * HEIGHT) + 0.5) * W, (0.5 - p[1] / HEIGHT) * H


def _scene(path, **render) -> Scene:
    return Scene(
        meshes=(MeshSpec(path=path, normals="node"),),
        camera=Camera(
            eye=(0.0, 0.0, 5.0),
            target=(0.0, 0.0, 0.0),
            projection="orthographic",
            height=HEIGHT,
            near=1.0,
            far=10.0,
        ),
        lights=(Light("directional", (0.0, 0.0, -1.0)),),
        render=Render(width=W, height=H, samples=0, output="linear", **render),
    )


def _ply(path, points, colors=None, normals=None, binary=False) -> None:
    props = ["property float x", "property float y", "property float z"]
    if normals is not None:
        props += ["property float nx", "property float ny", "property float nz"]
    if colors is not None:
        props += ["property uchar red", "property uchar green", "property uchar blue"]
    fmt = "binary_little_endian" if binary else "ascii"
    head = ["ply", f"format {fmt} 1.0", f"element vertex {len(points)}", *props, "end_header"]
    rows = []
    for i, p in enumerate(points):
        row = list(p) + (list(normals[i]) if normals is not None else [])
        rows.append((row, list(colors[i]) if colors is not None else []))
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode())
        for floats, bytes_ in rows:
            if binary:
                f.write(struct.pack(f"<{len(floats)}f{len(bytes_)}B", *floats, *bytes_))
            else:
                f.write((" ".join(f"{v:g}" for v in floats + bytes_) + "\n").encode())


def test_a_point_cloud_reads_as_points():
    geo = load_geometry(__import__("datapaths").MESHES / "points_ascii.ply")
    assert geo.kind == "points" and len(geo.nodes) == 5 and len(geo.cells) == 0


@pytest.mark.gpu
@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("size", [3.0, 7.0])
def test_unlit_points_are_discs_of_their_colour_at_their_projected_pixels(
    renderer, tmp_path, binary, size
):
    path = tmp_path / "cloud.ply"
    _ply(path, POINTS, colors=COLORS, binary=binary)
    img = renderer.render(_scene(path, point_size=size))
    cols, rows = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    covered = np.zeros((H, W), bool)
    for p, c in zip(POINTS, COLORS, strict=True):
        x, y = _pixel(p)
        d2 = (cols - x) ** 2 + (rows - y) ** 2
        inside = d2 <= (size / 2 - 0.75) ** 2  # well inside the disc (rasterisation rules)
        assert inside.any()
        assert (img[inside] == c).all(), (p, np.unique(img[inside].reshape(-1, 3), axis=0))
        covered |= d2 <= (size / 2 + 0.75) ** 2
    assert not img[~covered].any()  # nothing beyond the discs


@pytest.mark.gpu
def test_points_without_colours_take_the_material_colour(renderer, tmp_path):
    path = tmp_path / "plain.ply"
    _ply(path, POINTS)
    img = renderer.render(_scene(path, point_size=5.0))
    want = model.to_pixels(np.asarray(Material().diffuse_color))
    for p in POINTS:
        x, y = _pixel(p)
        assert (img[int(y), int(x)] == want).all()


@pytest.mark.gpu
def test_points_with_normals_are_lit_by_the_model(renderer, tmp_path):
    normals = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    path = tmp_path / "lit.ply"
    _ply(path, POINTS, normals=normals)
    m = Material(ks=0.0)
    s = _scene(path, point_size=5.0)
    s = s.replace(meshes=(MeshSpec(path=path, normals="node", material=m),))
    img = renderer.render(s)
    L = np.array([0.0, 0.0, 1.0])  # towards the light
    for p, n in zip(POINTS, normals, strict=True):
        if n @ np.array([0.0, 0.0, 1.0]) < 0:
            n = -n  # turned towards the viewer, as a cell seen from behind
        ndl = max(float(n @ L), 0.0)
        want = model.to_pixels(
            m.ka * np.asarray(m.ambient_color) + m.kd * np.asarray(m.diffuse_color) * ndl
        )
        x, y = _pixel(p)
        got = img[int(y), int(x)].astype(int)
        assert np.abs(got - want.astype(int)).max() <= 1, (p, got, want)


@pytest.mark.gpu
def test_polylines_are_one_pixel_lines_in_their_colour(renderer, tmp_path):
    path = tmp_path / "lines.obj"
    path.write_text("v -3 0 0\nv 3 0 0\nv 0 -1.5 0\nv 0 1.5 0\nl 1 2\nl 3 4\n")
    geo = load_geometry(path)
    assert geo.kind == "lines" and geo.segments.tolist() == [[0, 1], [2, 3]]
    img = renderer.render(_scene(path))
    want = model.to_pixels(np.asarray(Material().diffuse_color))
    lit = (img == want).all(axis=2)
    # the horizontal line: one row at y = 0 between x = -3 and 3 (columns 25..175)
    row = int(_pixel(np.zeros(3))[1])
    band = lit[row - 1 : row + 1, 30:170]
    # one pixel wide and unbroken (plus the vertical line's pixel where the two cross)
    assert band.any(axis=0).all() and band.sum() <= 140 + 2
    col = int(_pixel(np.zeros(3))[0])
    vband = lit[15:85, col - 1 : col + 1]
    assert vband.any(axis=1).all() and vband.sum() <= 70 + 2
    assert lit.sum() <= 150 + 75 + 4  # nothing else is drawn
