"""Geometry: robust cell and node normals, merging, transforms, repair and refusal of input.

Expected values come from independent constructions (trimesh's primitives, analytic sphere
and ellipsoid normals, hand-written files), never from the code under test. The renders of
these cases are in test_stiff.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from datapaths import MESHES

from viewer.errors import MeshError
from viewer.geometry import readers as G
from viewer.geometry.mesh import build, load_geometry
from viewer.geometry.normals import cell_normals, node_normals
from viewer.geometry.plystrips import decode_strips, read_tristrips
from viewer.geometry.readers import RawMesh, read_mesh


def sphere(subdivisions: int = 2) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=subdivisions)


def write_obj(path: Path, nodes, faces, colors=None) -> Path:
    """Double-precision OBJ text (repr keeps every bit); faces are 0-based here."""
    lines = []
    for i, v in enumerate(np.asarray(nodes, np.float64).tolist()):
        c = "" if colors is None else " " + " ".join(repr(float(x)) for x in colors[i])
        lines.append("v " + " ".join(repr(x) for x in v) + c)
    lines += ["f " + " ".join(str(int(i) + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_ply(
    path: Path,
    nodes,
    *,
    faces=None,
    strips=None,
    normals=None,
    fmt: str = "ascii",
    dtype: str = "f4",
) -> Path:
    """A PLY written here from the format's definition (not by trimesh)."""
    order = {"ascii": "", "binary_little_endian": "<", "binary_big_endian": ">"}[fmt]
    ptype = {"f4": "float", "f8": "double"}[dtype]
    head = ["ply", f"format {fmt} 1.0", f"element vertex {len(nodes)}"]
    head += [f"property {ptype} {a}" for a in "xyz"]
    if normals is not None:
        head += [f"property {ptype} n{a}" for a in "xyz"]
    if strips is not None:
        head += [f"element tristrips {len(strips)}", "property list int int vertex_indices"]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    data = ("\n".join(head + ["end_header"]) + "\n").encode()
    cols = np.asarray(nodes, np.float64)
    if normals is not None:
        cols = np.hstack([cols, np.asarray(normals, np.float64)])
    lists = [(list(s), "i4") for s in strips or []] + [
        (list(f), "u1") for f in (faces if faces is not None else [])
    ]
    if not order:
        data += "".join(
            " ".join(repr(float(np.dtype(dtype).type(x))) for x in row) + "\n"
            for row in cols.tolist()
        ).encode()
        data += "".join(f"{len(s)} " + " ".join(map(str, s)) + "\n" for s, _ in lists).encode()
    else:
        data += cols.astype(order + dtype).tobytes()
        for s, count_type in lists:
            data += np.asarray([len(s)], order + count_type).tobytes()
            data += np.asarray(s, order + "i4").tobytes()
    path.write_bytes(data)
    return path


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def assert_unit_finite(n: np.ndarray) -> None:
    assert np.isfinite(n).all()
    assert np.abs(np.linalg.norm(n, axis=1) - 1.0).max() < 1e-9


def opposite_duplicates(cells: np.ndarray) -> int:
    """Node sets that appear with both windings."""
    c = np.asarray(cells, np.int64)
    k = np.argmin(c, axis=1)
    rot = np.stack([c[np.arange(len(c)), (k + i) % 3] for i in range(3)], axis=1)
    s = np.sort(c, axis=1)
    key = (s[:, 0] << 42) | (s[:, 1] << 21) | s[:, 2]
    ccw = rot[:, 1] == s[:, 1]
    _, inv = np.unique(key, return_inverse=True)
    a = np.bincount(inv, weights=ccw)
    b = np.bincount(inv, weights=~ccw)
    return int(((a > 0) & (b > 0)).sum())


def match_nodes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into b of the nearest node of each node of a (brute force: small meshes)."""
    d = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    return d.argmin(axis=1)


# --------------------------------------------------------------------------- cell normals


def test_zero_area_cells_have_zero_normal_and_no_nan():
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    cells = np.array([[0, 1, 2], [0, 0, 1], [0, 1, 3]])  # good, repeated node, collinear
    unit, area2 = cell_normals(nodes, cells)
    assert np.isfinite(unit).all()
    assert unit[0].tolist() == [0.0, 0.0, 1.0] and area2[0] == 1.0
    assert unit[1:].tolist() == [[0.0] * 3] * 2 and area2[1:].tolist() == [0.0, 0.0]
    n = node_normals(nodes, cells)
    assert_unit_finite(n)
    assert n[:3].tolist() == [[0.0, 0.0, 1.0]] * 3  # the degenerate cells do not tilt them


def test_duplicate_cells_are_dropped_and_do_not_tilt_node_normals():
    s = sphere()
    once = node_normals(s.vertices, s.faces)
    faces = np.vstack([s.faces, s.faces[:100], s.faces[100:150, [1, 2, 0]]]).astype(np.int64)
    tilted = node_normals(s.vertices, faces)
    assert angle_deg(once, tilted).max() > 1.0  # counted twice, they would tilt
    geo = build(RawMesh(s.vertices.copy(), faces, None, None, None), Path("dup.obj"))
    assert len(geo.cells) == len(s.faces) and geo.duplicates == 150
    assert angle_deg(once, geo.with_node_normals().normals()).max() < 1e-9


def test_opposite_wound_duplicates_fall_back_to_a_cell_normal():
    """A double-sided sheet: every node's adjacent normals cancel exactly."""
    g = trimesh.creation.box().faces  # reuse a triangulation pattern: a 4x4 grid sheet
    del g
    x, y = np.meshgrid(np.arange(4.0), np.arange(4.0))
    nodes = np.stack([x.ravel(), y.ravel(), np.zeros(16)], axis=1)
    q = np.array(
        [[i + 4 * j, i + 1 + 4 * j, i + 4 * (j + 1)] for j in range(3) for i in range(3)]
        + [
            [i + 1 + 4 * j, i + 1 + 4 * (j + 1), i + 4 * (j + 1)]
            for j in range(3)
            for i in range(3)
        ]
    )
    cells = np.vstack([q, q[:, ::-1]])
    assert opposite_duplicates(cells) == len(q)
    n = node_normals(nodes, cells)  # the bare function: fallback to the largest cell
    assert_unit_finite(n)
    assert np.allclose(np.abs(n[:, 2]), 1.0)  # +-z: the sheet's normal, one side or the other
    geo = build(RawMesh(nodes, cells, None, None, None), Path("sheet.obj"))
    assert len(geo.cells) == len(q)  # one cell per sheet triangle: two-sided lighting does
    assert np.allclose(
        geo.with_node_normals().normals(), [0.0, 0.0, 1.0]
    )  # the rest, no cancelling


@pytest.mark.parametrize("name, pairs", [("bunny.ply", 81), ("chair_model.obj", 3690)])
def test_real_files_with_cancelling_normals(name, pairs):
    raw = read_mesh(MESHES / name)
    assert (
        opposite_duplicates(raw.cells) == pairs
    )  # the files really are stiff (tests/data/meshes/README.md)
    tm = trimesh.Trimesh(raw.nodes, raw.cells, process=True)
    zero_in_trimesh = int((np.linalg.norm(tm.vertex_normals, axis=1) < 0.5).sum())
    assert zero_in_trimesh > 0  # trimesh leaves zero node normals here
    geo = load_geometry(MESHES / name)
    assert_unit_finite(geo.with_node_normals().normals())
    g = geo.groups[geo.cells.astype(np.int64)]
    assert opposite_duplicates(g) == 0  # each sheet drawn once, lit from both sides


def test_thresholds_are_relative_to_scale():
    """trimesh's absolute 1e-13 zeroes every normal of a sphere scaled by 1e-6; ours keep them."""
    s = sphere(3)
    ref = node_normals(s.vertices, s.faces)
    assert angle_deg(ref, s.vertices).max() < 3.0  # close to the analytic sphere normal
    tiny = s.copy()
    tiny.apply_scale(1e-6)
    assert (np.linalg.norm(tiny.vertex_normals, axis=1) < 0.5).sum() == len(tiny.vertices)
    for scale in (1e-6, 1e-12, 1e6, 1e12):
        n = node_normals(s.vertices * scale, s.faces)
        assert_unit_finite(n)
        assert angle_deg(n, ref).max() < 1e-6, scale


# --------------------------------------------------------------------------- merging


def test_stl_soup_is_merged_before_averaging(tmp_path):
    """Gouraud needs shared nodes: a binary STL soup loads like its indexed source."""
    s = sphere(2)
    p = tmp_path / "ball.stl"
    s.export(p)
    assert len(trimesh.load(p, process=False).vertices) == 3 * len(s.faces)  # a real soup
    geo = load_geometry(p)
    assert len(geo.nodes) == len(s.vertices) and len(geo.cells) == len(s.faces)
    ref = node_normals(s.vertices, s.faces)
    j = match_nodes(geo.nodes, s.vertices)
    assert len(set(j.tolist())) == len(s.vertices)
    assert np.abs(geo.nodes - s.vertices[j]).max() < 1e-6  # float32 STL rounding
    assert angle_deg(geo.with_node_normals().normals(), ref[j]).max() < 1e-3


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e4])
def test_merge_tolerance_is_relative(tmp_path, scale):
    """A float64 soup (every corner its own node, jittered by 1e-9 of the extent) merges
    to the indexed node count at any scale; distinct nodes never merge."""
    s = sphere(2)
    rng = np.random.default_rng(1)
    corners = s.vertices[s.faces].reshape(-1, 3)
    corners = (corners + rng.uniform(-1e-9, 1e-9, corners.shape)) * scale
    p = write_obj(tmp_path / "soup.obj", corners, np.arange(len(corners)).reshape(-1, 3))
    geo = load_geometry(p)
    assert len(geo.nodes) == len(s.vertices)
    assert len(geo.cells) == len(s.faces)
    assert_unit_finite(geo.with_node_normals().normals())


def test_corpus_soup_merges(tmp_path):
    geo = load_geometry(MESHES / "soup.stl")  # 100 disconnected triangles stay 300 nodes
    assert len(geo.nodes) == 300 and len(geo.cells) == 100
    geo = load_geometry(MESHES / "counter.unitsmm.STL")  # 251,250 corners -> 41,837 nodes
    assert len(geo.nodes) == 41837 and len(geo.cells) == 83750


# --------------------------------------------------------------------------- indices, transforms


def test_int64_faces_are_converted_to_uint32_not_reinterpreted():
    n = 70000  # more than 65,535 nodes: 16-bit indices would wrap
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    nodes = np.stack([np.cos(t), np.sin(t), np.zeros(n)], axis=1)
    nodes = np.vstack([nodes, [[0.0, 0.0, 1.0]]])
    cells = np.stack([np.arange(n), (np.arange(n) + 1) % n, np.full(n, n)], axis=1)
    assert cells.dtype == np.int64
    geo = build(RawMesh(nodes, cells, None, None, None), Path("ring.obj"))
    assert geo.cells.dtype == np.uint32
    assert int(geo.cells.max()) == n
    # The same cells, each with its winding (the renderer draws them in its own order).
    np.testing.assert_array_equal(
        np.unique(geo.cells.astype(np.int64), axis=0), np.unique(cells, axis=0)
    )
    np.testing.assert_array_equal(geo.nodes, nodes)


def test_negative_scale_flips_winding_to_keep_normals_outward():
    s = sphere(2)
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    geo = build(
        RawMesh(s.vertices.copy(), s.faces.astype(np.int64), None, None, None),
        Path("s.obj"),
        mirror,
    )
    centres = geo.nodes[geo.cells.astype(np.int64)].mean(axis=1)
    outward = np.einsum("ij,ij->i", geo.cell_normals(), centres)
    assert (outward > 0).all()
    drawn = geo.with_node_normals()
    assert (np.einsum("ij,ij->i", drawn.normals(), drawn.nodes) > 0).all()


def test_non_uniform_scale_uses_the_inverse_transpose_for_file_normals(tmp_path):
    """File normals of a unit sphere under scale (1, 3, 0.5): the ellipsoid's exact normals."""
    s = sphere(3)
    p = write_ply(tmp_path / "n.ply", s.vertices, faces=s.faces, normals=s.vertices, dtype="f8")
    scale = np.array([1.0, 3.0, 0.5])
    m = np.diag([*scale, 1.0])
    geo = load_geometry(p, m, file_normals=True)
    exact = geo.nodes / scale**2  # gradient of x^2/a^2 + y^2/b^2 + z^2/c^2
    err = angle_deg(geo.with_node_normals().normals(), exact)
    naive = angle_deg(s.vertices * scale, exact)  # M n instead of M^-T n
    assert err.max() < 1e-4, err.max()
    assert naive.max() > 45.0  # the error the inverse-transpose avoids (53 degrees at worst)
    computed = load_geometry(p, m).with_node_normals().normals()  # from world-space cells
    assert angle_deg(computed, exact).max() < 3.0


def test_file_normals_zero_or_denormal_fall_back(tmp_path):
    s = sphere(2)
    normals = s.vertices.copy()
    normals[:10] = 0.0
    normals[10:20] *= 1e-40  # float32 denormals: a GPU flushes them to zero
    normals[20:30] *= 1e-20  # normalize(vec3(1e-20)) is +inf on the GPU
    normals[30:40] = np.nan
    normals[40:50] = np.inf
    p = write_ply(tmp_path / "n.ply", s.vertices, faces=s.faces, normals=normals)
    geo = load_geometry(p, file_normals=True)
    n = geo.with_node_normals().normals()
    assert_unit_finite(n)
    assert angle_deg(n[10:30], s.vertices[10:30]).max() < 0.01  # renormalised in float64
    assert angle_deg(n, s.vertices).max() < 5.0  # the rest: computed normals


# --------------------------------------------------------------------------- awkward input


def test_binary_stl_whose_header_says_solid():
    assert (MESHES / "torus.STL").read_bytes()[:5] == b"solid"
    geo = load_geometry(MESHES / "torus.STL")
    assert len(geo.cells) == 8700 and len(geo.nodes) == 4350


@pytest.mark.parametrize(
    "name, cells",
    [
        ("polygonfaces.obj", 3),
        ("quadknot.obj", 2880),
        ("multibody.stl", 32),
        ("negative_indices.obj", 12),
        ("chair_model.obj", 12756),
        ("wallhole.obj", 66),
    ],
)
def test_awkward_corpus_files_load_every_cell(name, cells, capfd):
    """Every cell is read; the geometry keeps all but the duplicates and the warned-about."""
    assert len(read_mesh(MESHES / name).cells) == cells
    geo = load_geometry(MESHES / name)
    err = capfd.readouterr().err
    warned = int(err.split("dropped ")[1].split(" of")[0]) if "dropped" in err else 0
    assert len(geo.cells) + geo.duplicates + warned == cells


def test_obj_negative_indices_and_quads(tmp_path):
    nodes = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 1]], float)
    pos = tmp_path / "pos.obj"
    pos.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in nodes)
        + "f 1 2 3 4\nf 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\n"
    )
    neg = tmp_path / "neg.obj"
    neg.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in nodes)
        + "f -5 -4 -3 -2\nf -5 -4 -1\nf -4 -3 -1\nf -3 -2 -1\nf -2 -5 -1\n"
    )
    a, b = load_geometry(pos), load_geometry(neg)
    assert len(a.cells) == 6  # the quad became two cells
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_array_equal(a.nodes, b.nodes)
    _, area2 = cell_normals(a.nodes, a.cells.astype(np.int64))
    quad = a.cells.astype(np.int64).max(axis=1) <= 3
    assert abs(area2[quad].sum() / 2 - 1.0) < 1e-12  # the unit square, fully covered


def _grid(nx: int, ny: int) -> tuple[np.ndarray, np.ndarray, list[list[int]]]:
    """Nodes, cells and row strips of a grid, written independently of the decoder."""
    x, y = np.meshgrid(np.linspace(-1, 1, nx), np.linspace(-1, 1, ny))
    nodes = np.stack([x.ravel(), y.ravel(), 0.1 * np.sin(3 * x.ravel()) * y.ravel()], axis=1)

    def v(i: int, j: int) -> int:
        return i + nx * j

    cells, strips = [], []
    for j in range(ny - 1):
        strip = []
        for i in range(nx):
            strip += [v(i, j + 1), v(i, j)]
        for i in range(nx - 1):
            cells.append([v(i, j + 1), v(i, j), v(i + 1, j + 1)])
            cells.append([v(i + 1, j + 1), v(i, j), v(i + 1, j)])
        strips.append(strip)
    return nodes, np.array(cells), strips


def _cell_set(cells: np.ndarray) -> set:
    """Cells as rotation-normalised tuples (winding kept)."""
    out = set()
    for c in np.asarray(cells, np.int64).tolist():
        k = c.index(min(c))
        out.add(tuple(c[k:] + c[:k]))
    return out


@pytest.mark.parametrize("fmt", ["ascii", "binary_little_endian", "binary_big_endian"])
def test_tristrip_ply_decodes_to_the_triangle_version(tmp_path, fmt):
    nodes, cells, strips = _grid(7, 5)
    joined = [[*strips[0], -1, *strips[1]], *strips[2:]]  # -1 restarts too
    p = write_ply(tmp_path / "strips.ply", nodes, strips=joined, fmt=fmt)
    try:
        assert len(trimesh.load(p, force="mesh", process=False).faces) == 0  # trimesh: none
    except ValueError:
        assert fmt != "ascii"  # or, for binary, it cannot size the strips at all
    got = read_tristrips(p)
    assert got.dtype == np.int64 and got.shape == cells.shape
    assert _cell_set(got) == _cell_set(cells)
    geo = load_geometry(p)
    assert _cell_set(geo.cells) == _cell_set(cells)


def test_tristrip_parity_restarts_and_degenerate_joins():
    # 0 1 2 3 | restart | 4 5 6 ; then a strip joined by repeating 6 and 7 (degenerate)
    got = decode_strips([np.array([0, 1, 2, 3, -1, 4, 5, 6]), np.array([6, 7, 7, 8, 9, 10])])
    assert got.tolist() == [[0, 1, 2], [2, 1, 3], [4, 5, 6], [7, 8, 9], [9, 8, 10]]
    assert decode_strips([]).shape == (0, 3)
    assert decode_strips([np.array([1, 2])]).shape == (0, 3)


def test_ply_without_strips_or_faces_is_a_point_cloud(tmp_path):
    p = write_ply(tmp_path / "points.ply", np.eye(3))
    assert read_tristrips(p) is None
    geo = load_geometry(p)
    assert geo.kind == "points" and len(geo.nodes) == 3 and len(geo.cells) == 0


def test_truncated_binary_strips_are_refused(tmp_path):
    nodes, _, strips = _grid(4, 3)
    p = write_ply(tmp_path / "s.ply", nodes, strips=strips, fmt="binary_little_endian")
    p.write_bytes(p.read_bytes()[:-9])
    with pytest.raises(MeshError, match="truncated"):
        read_tristrips(p)


def test_nan_colours_are_dropped_with_one_warning(capfd):
    geo = load_geometry(MESHES / "nancolor.obj")
    err = capfd.readouterr().err.strip().splitlines()
    assert geo.node_colors is None and len(geo.cells) == 12
    assert len(err) == 1 and "nancolor.obj" in err[0] and "colours" in err[0]


def test_face_colours_of_polygon_faces_are_dropped_with_one_warning(tmp_path, capfd):
    # trimesh keeps 2 face colours for the 6 triangles of a hexagon and a quad: which colour
    # belongs to which cell is lost, so the colours are dropped (they used to become node
    # colours of the wrong length, silently).
    ply = tmp_path / "colored_polygons.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 8\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        "2 1 0\n1 1 0\n1 2 0\n0 2 0\n0 0 0\n2 0 0\n3 0 0\n3 1 0\n"
        "6 0 1 2 3 4 5 255 0 0\n4 0 5 6 7 0 0 255\n"
    )
    geo = load_geometry(ply)
    err = capfd.readouterr().err.strip().splitlines()
    assert geo.node_colors is None and len(geo.cells) == 6 and len(geo.nodes) == 8
    assert len(err) == 1 and "2 face colours for 6 cells" in err[0]


def test_finite_colours_are_kept(capfd):
    geo = load_geometry(MESHES / "cycloidal.ply")
    assert geo.node_colors is not None and np.isfinite(geo.node_colors).all()
    assert capfd.readouterr().err == ""


# --------------------------------------------------------------------------- repair


BAD_NODES = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0], [1, 1, 0], [np.inf, 1, 0]]
BAD_CELLS = [[0, 1, 2], [0, 1, 8], [0, 3, 2], [0, 0, 2], [1, 4, 2], [1, 5, 4]]


@pytest.mark.parametrize("ext", [".ply", ".obj"])
def test_bad_cells_are_dropped_with_one_warning_line(tmp_path, capfd, ext):
    p = tmp_path / f"bad{ext}"
    if ext == ".ply":
        write_ply(p, BAD_NODES, faces=BAD_CELLS)
    else:  # trimesh itself gives up on this OBJ; the plain reader lets us repair it
        p.write_text(
            "".join("v " + " ".join(str(c) for c in v) + "\n" for v in BAD_NODES)
            + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in BAD_CELLS)
        )
    geo = load_geometry(p)
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert str(p) in err[0]
    for part in (
        "dropped 4 of 6 cells",
        "1 out-of-range",
        "2 non-finite",
        "1 fewer than 3 distinct nodes",
    ):
        assert part in err[0], err[0]
    assert len(geo.cells) == 2 and np.isfinite(geo.nodes).all()
    assert sorted(map(tuple, geo.nodes.tolist())) == [(0, 0, 0), (0, 1, 0), (1, 0, 0), (1, 1, 0)]


def _refused(path, match: str, **kw) -> str:
    with pytest.raises(MeshError) as e:
        load_geometry(path, **kw)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    assert match in msg, msg
    return msg


def test_nothing_valid_left_is_refused(tmp_path):
    p = write_ply(tmp_path / "allbad.ply", BAD_NODES, faces=BAD_CELLS[1:4])
    _refused(p, "no valid cells left")


def test_empty_file_and_empty_mesh_are_refused(tmp_path):
    _refused(MESHES / "empty.stl", "nothing to draw")
    (tmp_path / "zero.obj").write_bytes(b"")
    _refused(tmp_path / "zero.obj", "empty")
    (tmp_path / "nofaces.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    assert load_geometry(tmp_path / "nofaces.obj").kind == "points"  # a point cloud: drawn


@pytest.mark.parametrize(
    "name, keep",
    [
        ("torus.STL", 200_000),
        ("teapot.stl", 84 + 50 * 10 + 7),
        ("cycloidal.ply", 300_000),
        ("cycloidal.ply", 600),
        ("bunny.ply", 300_000),
    ],
)
def test_truncated_files_are_refused(tmp_path, name, keep):
    p = tmp_path / name
    p.write_bytes((MESHES / name).read_bytes()[:keep])
    msg = _refused(p, "")
    assert any(w in msg for w in ("truncated", "cannot parse", "could not be read")), msg
    assert "re-" in msg  # says what to do


def test_unsupported_missing_and_directory_are_refused(tmp_path):
    (tmp_path / "m.step").write_text("ISO-10303-21;\n")
    _refused(tmp_path / "m.step", "unsupported mesh format")
    _refused(tmp_path / "none.obj", "no such mesh file")
    d = tmp_path / "dir.obj"
    d.mkdir()
    _refused(d, "is a directory")


def test_unreadable_file_is_refused(tmp_path, monkeypatch):
    p = write_obj(tmp_path / "locked.obj", np.eye(3), [[0, 1, 2]])
    if os.geteuid() != 0:  # as root (CI) chmod does not block reads: test the message path
        p.chmod(0)
        try:
            _refused(p, "permission denied")
        finally:
            p.chmod(0o644)
    monkeypatch.setattr(G.os, "access", lambda path, mode: False)
    _refused(p, "permission denied")
    monkeypatch.undo()

    def denied(*args, **kwargs):  # readable when checked, not when read
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(trimesh, "load", denied)
    monkeypatch.setattr("viewer.geometry.fastread.read_fast", lambda path: None)  # trimesh's
    _refused(p, "cannot read the file (Permission denied)")


def test_file_too_large_for_memory_is_refused(tmp_path, monkeypatch):
    p = write_obj(tmp_path / "big.obj", np.eye(3), [[0, 1, 2]])
    monkeypatch.setattr(G, "available_memory", lambda: 100)  # 100 bytes available
    _refused(p, "too large")


def test_available_memory_counts_reclaimable_cache():
    avail = G.available_memory()
    free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    assert avail >= 0.9 * free and avail > 0  # MemAvailable >= MemFree, give or take churn


def test_a_large_file_with_enough_memory_loads():
    assert len(load_geometry(MESHES / "ADIS16480.STL").cells) == 7436


@pytest.mark.gpu
@pytest.mark.parametrize("case", ["empty", "truncated", "unsupported", "directory"])
def test_cli_refuses_with_exit_2_one_line_and_no_png(tmp_path, case):
    src = {
        "empty": MESHES / "empty.stl",
        "truncated": tmp_path / "cut.STL",
        "unsupported": tmp_path / "m.step",
        "directory": tmp_path / "d.stl",
    }[case]
    if case == "truncated":
        src.write_bytes((MESHES / "torus.STL").read_bytes()[:5000])
    elif case == "unsupported":
        src.write_text("1 2 3\n")
    elif case == "directory":
        src.mkdir()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "x.png"
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(src), "-o", str(out), "--size", "32x24"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and str(src) in lines[0] and "Traceback" not in r.stderr, r.stderr
    assert list(out_dir.iterdir()) == []  # no PNG, no temp file


def test_draw_order_does_not_depend_on_the_file_order():
    """Cells overlapping at equal depth keep whichever is drawn first, so the renderer draws
    in an order of its own: any permutation of a file's cells builds the same cell array."""
    s = sphere(3)
    perm = np.random.default_rng(7).permutation(len(s.faces))
    a = build(RawMesh(s.vertices.copy(), s.faces.astype(np.int64), None, None, None), Path("a.obj"))
    b = build(
        RawMesh(s.vertices.copy(), s.faces[perm].astype(np.int64), None, None, None), Path("b.obj")
    )
    assert not np.array_equal(s.faces[perm], s.faces)
    np.testing.assert_array_equal(a.cells, b.cells)
    assert {tuple(c) for c in a.cells.tolist()} == {tuple(c) for c in s.faces.tolist()}
