"""A clean file pays only for the checks that can fail on it (#28), with the same results.

The canonical cell order read back out of sorted keys (repair._sorted_cells) and the bounds
taken a column at a time (mesh._bounds_and_sphere) must give exactly what the general code
gave: the expected arrays are made here from the definitions (cells sorted by their largest,
smallest and middle node, each as the file wound it; numpy's axis reductions), never by the
code under test. A clean mesh in another tool's order must not take the argsort and row
gather.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewer.geometry import mesh as M
from viewer.geometry import repair as R
from viewer.geometry.mesh import build, load_geometry
from viewer.geometry.raw import RawMesh


def canonical(cells: np.ndarray) -> np.ndarray:
    """The canonical order by its definition: by the largest, then the smallest, then the
    middle node, the file's winding kept (the triples here are distinct)."""
    s = np.sort(cells, axis=1)
    return cells[np.lexsort((s[:, 1], s[:, 0], s[:, 2]))]


def random_cells(rng: np.random.Generator, n_nodes: int, n_cells: int) -> np.ndarray:
    """Distinct cells of three distinct nodes, in random order and windings (all six)."""
    c = rng.integers(0, n_nodes, (3 * n_cells, 3))
    c = c[(c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2])]
    _, first = np.unique(np.sort(c, axis=1), axis=0, return_index=True)
    c = c[np.sort(first)][:n_cells]
    return c[rng.permutation(len(c))]


@pytest.mark.parametrize("n_nodes", [4, 50, 5000, (1 << 20) - 1])
def test_sorted_cells_are_the_canonical_order_with_each_winding(n_nodes):
    rng = np.random.default_rng(n_nodes)
    cells = random_cells(rng, n_nodes, 300_000 if n_nodes > 4 else 4)
    windings = {tuple(np.argsort(c)) for c in cells[:2000].tolist()}
    assert len(windings) == (6 if n_nodes > 4 else len(windings))  # every corner order
    got = R._sorted_cells(cells)
    assert got is not None
    np.testing.assert_array_equal(got, canonical(cells))
    assert got.dtype == cells.dtype


def test_sorted_cells_keep_the_dtype_and_an_ordered_file_as_it_is():
    rng = np.random.default_rng(3)
    cells = canonical(random_cells(rng, 900, 1000)).astype(np.uint32)
    assert R._sorted_cells(cells) is cells  # already canonical: no copy, no decode
    shuffled = cells[rng.permutation(len(cells))]
    got = R._sorted_cells(shuffled)
    assert got is not None and got.dtype == np.uint32
    np.testing.assert_array_equal(got, cells)


def test_sorted_cells_leave_duplicates_and_large_indices_to_the_general_path():
    cells = np.array([[0, 1, 2], [2, 3, 0], [1, 2, 0]], np.int64)  # [1,2,0] repeats [0,1,2]
    assert R._sorted_cells(cells) is None
    opposite = np.array([[0, 1, 2], [2, 1, 0]], np.int64)  # either winding is a duplicate
    assert R._sorted_cells(opposite) is None
    big = np.array([[0, 1, 1 << 20], [0, 1, 2]], np.int64)
    assert R._sorted_cells(big) is None
    # and the general path still drops them (the first in file order kept)
    m = R.Repair("x", np.zeros((3, 3)), cells, 3, group_cells=cells)
    out = R.canonical_order(m)
    assert out.duplicates == 1
    np.testing.assert_array_equal(out.cells, [[0, 1, 2], [2, 3, 0]])


def test_a_clean_shuffled_mesh_takes_neither_argsort_nor_gather(monkeypatch, tmp_path):
    """trimesh's icosphere with its cells shuffled, as binary PLY: the load sorts key values
    only, and builds the same cells as the definition's order."""
    s = trimesh.creation.icosphere(subdivisions=4)
    rng = np.random.default_rng(5)
    faces = s.faces[rng.permutation(len(s.faces))]
    path = tmp_path / "shuffled.ply"
    trimesh.Trimesh(s.vertices, faces, process=False).export(path)

    def refuse(*a, **k):
        raise AssertionError("the general canonical order ran on a clean mesh")

    monkeypatch.setattr(R, "_canonical_unique", refuse)
    geo = load_geometry(path, normals="node")
    np.testing.assert_array_equal(geo.cells, canonical(faces).astype(np.uint32))
    assert geo.duplicates == 0


def test_colour_seams_still_take_the_general_path(monkeypatch):
    """Cells whose nodes were split from their position groups (per-cell colours) need the
    indices of the order: the general path gives them, and the same cells as before."""
    s = trimesh.creation.icosphere(subdivisions=2)
    faces = s.faces[::-1].astype(np.int64)
    plain = build(RawMesh(s.vertices.copy(), faces, None, None, None), Path("a.ply"))
    np.testing.assert_array_equal(plain.cells, canonical(faces))
    calls = []
    general = R._canonical_unique
    monkeypatch.setattr(R, "_canonical_unique", lambda g: calls.append(1) or general(g))
    colors = np.tile(np.float32([0.2, 0.4, 0.6]), (len(faces), 1))
    seams = build(RawMesh(s.vertices.copy(), faces, None, colors, None), Path("b.ply"))
    assert calls == [1]
    got = {tuple(map(tuple, t)) for t in seams.nodes[seams.cells].tolist()}
    assert got == {tuple(map(tuple, t)) for t in s.vertices[faces].tolist()}


@pytest.mark.parametrize("seed", range(4))
def test_bounds_and_sphere_are_the_axis_reductions_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    n = [1, 2, 7, 100_003][seed]
    v = rng.standard_normal((n, 3)) * rng.uniform(1e-3, 1e6, (n, 1)) + rng.normal(0, 1e3, 3)
    (lo, hi), (centre, radius) = M._bounds_and_sphere(v)
    np.testing.assert_array_equal(lo, v.min(axis=0))
    np.testing.assert_array_equal(hi, v.max(axis=0))
    want_c = (v.min(axis=0) + v.max(axis=0)) * 0.5
    np.testing.assert_array_equal(centre, want_c)
    assert radius == float(np.sqrt(((v - want_c) ** 2).sum(axis=1).max()))
    columns = np.asfortranarray(v)  # a reader may give columns (fastread's STL)
    assert M._bounds_and_sphere(columns)[1][1] == radius


def _strip(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n cells along a line (zero area: collinear), then one real triangle at the end."""
    nodes = np.zeros((n + 3, 3))
    nodes[: n + 2, 0] = np.arange(n + 2)
    nodes[n + 2] = (0.0, 1.0, 0.0)
    cells = np.stack([np.arange(n), np.arange(1, n + 1), np.arange(2, n + 2)], axis=1)
    return nodes, np.vstack([cells, [[0, 1, n + 2]]]).astype(np.int64)


@pytest.mark.parametrize("n", [1, 255, 256, 5000])
def test_nothing_to_draw_agrees_with_every_cell_normal(n):
    """The probe (a few cells first) decides as the whole cell-normal array would: a mesh
    whose one non-degenerate cell is last is drawable; without it, it is refused."""
    from viewer.geometry.normals import any_cell_area, cell_normals
    from viewer.rendering.plan import nothing_to_draw

    nodes, cells = _strip(n)
    assert any_cell_area(nodes, cells) == bool(np.any(cell_normals(nodes, cells)[0])) is True
    flat = cells[:-1]
    assert any_cell_area(nodes, flat) == bool(np.any(cell_normals(nodes, flat)[0])) is False
    geo = M.Geometry(nodes=nodes, cells=flat.astype(np.uint32), name="strip")
    assert "have zero area" in nothing_to_draw(geo)
    assert nothing_to_draw(M.Geometry(nodes=nodes, cells=cells.astype(np.uint32))) is None


def test_a_drawable_mesh_is_not_asked_for_every_cell_normal(monkeypatch):
    from viewer.geometry import normals as N
    from viewer.rendering.plan import nothing_to_draw

    s = trimesh.creation.icosphere(subdivisions=4)
    geo = M.Geometry(nodes=s.vertices.copy(), cells=s.faces.astype(np.uint32))
    seen = []
    unit = N._unit_columns
    monkeypatch.setattr(
        N, "_unit_columns", lambda nodes, *c: seen.append(len(c[0])) or unit(nodes, *c)
    )
    monkeypatch.setattr(M.Geometry, "cell_normals", lambda self: 1 / 0)
    assert nothing_to_draw(geo) is None
    assert seen == [256]  # the probe only, not the 5,120 cells


def test_a_clean_file_is_checked_for_finite_nodes_and_bounded_once(monkeypatch, tmp_path):
    """drop_unusable's finite pass and check_extent's bounds serve the rest of the load: the
    bounds the Geometry holds are check_extent's, and the same numbers as numpy's."""
    s = trimesh.creation.icosphere(subdivisions=3)
    path = tmp_path / "ico.ply"
    s.export(path)
    finite_calls = []
    isfinite = np.isfinite

    def counted(x, *a, **k):
        if getattr(x, "shape", ())[-1:] == (3,) and len(x) == len(s.vertices):
            finite_calls.append(1)
        return isfinite(x, *a, **k)

    monkeypatch.setattr(R.np, "isfinite", counted)
    geo = load_geometry(path, normals="node")
    monkeypatch.undo()
    assert finite_calls == [1]
    assert geo._sphere is not None and geo._sphere[0] is geo.nodes  # set by build()
    lo, hi = geo.bounds
    np.testing.assert_array_equal(lo, geo.nodes.min(axis=0))
    np.testing.assert_array_equal(hi, geo.nodes.max(axis=0))
    centre, radius = geo.bounding_sphere()
    assert radius == float(np.sqrt(((geo.nodes - centre) ** 2).sum(axis=1).max()))


def test_a_transform_or_a_non_finite_node_is_still_checked(tmp_path):
    """The finite flag is the record's, reset by a transform: an overflowing scale and a
    NaN node are refused or dropped as before."""
    from viewer.errors import MeshError

    s = trimesh.creation.icosphere(subdivisions=1)
    path = tmp_path / "ico.ply"
    s.export(path)
    huge = np.eye(4)
    huge[:3, :3] *= 1e308
    huge[:3, 3] = 1e308  # finite entries, nodes beyond float64 after the transform
    with pytest.raises(MeshError, match="overflow"), np.errstate(over="ignore", invalid="ignore"):
        load_geometry(path, huge)
    nodes = s.vertices.copy()
    nodes[3] = np.nan
    geo = build(RawMesh(nodes, s.faces.astype(np.int64), None, None, None), Path("n.ply"))
    assert np.isfinite(geo.nodes).all() and len(geo.cells) < len(s.faces)
