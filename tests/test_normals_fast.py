"""Node normals by the faster method (column gathers and bincounts in two threads) equal the
plain one-pass implementation they replaced, and are bit-identical run to run."""

from __future__ import annotations

import numpy as np
import pytest
from datapaths import EXAMPLES, MESHES

from viewer.checking.exact import icosphere
from viewer.errors import ViewerError
from viewer.geometry import normals as N
from viewer.geometry.mesh import load_geometry
from viewer.geometry.readers import read_mesh


def _reference_unit_columns(nodes, a, b, c):
    """The one-pass implementation as it was (viewer 2026-12-14), verbatim but for names."""
    X, Y, Z = (np.ascontiguousarray(nodes[:, k]) for k in range(3))
    x0, y0, z0 = X.take(a), Y.take(a), Z.take(a)
    ux, uy, uz = X.take(b) - x0, Y.take(b) - y0, Z.take(b) - z0
    vx, vy, vz = X.take(c) - x0, Y.take(c) - y0, Z.take(c) - z0
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    area2 = np.sqrt((cx * cx + cz * cz) + cy * cy)
    ext = float(max(np.ptp(X), np.ptp(Y), np.ptp(Z))) if len(nodes) else 0.0
    ok = area2 > N.DEGENERATE_AREA * ext * ext
    if ok.all():
        return cx / area2, cy / area2, cz / area2, area2
    units = [np.divide(v, area2, out=np.zeros_like(v), where=ok) for v in (cx, cy, cz)]
    return units[0], units[1], units[2], np.where(ok, area2, 0.0)


def _reference_node_normals(nodes, cells, groups):
    n_groups = int(groups.max()) + 1 if len(groups) else 0
    cols = tuple(np.ascontiguousarray(cells[:, k], dtype=np.intp) for k in range(3))
    ux, uy, uz, area2 = _reference_unit_columns(nodes, *cols)
    identity = n_groups == len(groups) and np.array_equal(groups, np.arange(n_groups))
    corner = cols if identity else tuple(groups.take(c) for c in cols)
    acc = np.empty((n_groups, 3))
    for k, u in enumerate((ux, uy, uz)):
        acc[:, k] = sum(np.bincount(g, weights=u, minlength=n_groups) for g in corner)
    used = area2 > 0
    if used.all():
        count = sum(np.bincount(g, minlength=n_groups) for g in corner)
    else:
        count = sum(np.bincount(g[used], minlength=n_groups) for g in corner)
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    bad = length <= N.CANCELLED * np.maximum(count, 1.0)
    out = np.zeros_like(acc)
    good = ~bad
    if good.all():
        np.divide(acc, length[:, None], out=out)
    else:
        out[good] = acc[good] / length[good, None]
    if bad.any():
        out[bad] = (0.0, 0.0, 1.0)
        unit = np.stack([ux, uy, uz], axis=1)
        corner_group = np.stack(corner, axis=1).reshape(-1)
        corner_area = np.repeat(area2, 3)
        sel = np.nonzero(bad[corner_group] & (corner_area > 0))[0]
        if len(sel):
            order = np.lexsort((corner_area[sel], corner_group[sel]))
            sel = sel[order]
            g = corner_group[sel]
            last = np.r_[g[1:] != g[:-1], True]
            out[g[last]] = unit[sel[last] // 3]
    return out if identity else out[groups]


def _reference_position_groups(nodes):
    """position_groups as it was: two full argsorts and the union over every node."""
    n = len(nodes)
    lo = nodes.min(axis=0)
    span = float(np.ptp(nodes, axis=0).max())
    if span == 0.0:
        return np.zeros(n, np.int64), 1
    f = (nodes - lo) * (float(1 << N.MERGE_BITS) / span)
    bits = N.MERGE_BITS + 1

    def grid(offset):
        q = np.floor(f + offset).astype(np.int64)
        return (q[:, 0] << (2 * bits)) | (q[:, 1] << bits) | q[:, 2]

    a, order_a, starts_a = N._sorted_ids(grid(0.25))
    b, order_b, starts_b = N._sorted_ids(grid(0.75))
    if len(starts_a) == n and len(starts_b) == n:
        return np.arange(n, dtype=np.int64), n
    label = a
    for _ in range(64):
        via_b = np.minimum.reduceat(label[order_b], starts_b)[b]
        new = np.minimum.reduceat(via_b[order_a], starts_a)[a]
        if np.array_equal(new, label):
            break
        label = new
    present = np.zeros(len(starts_a), bool)
    present[label] = True
    remap = np.cumsum(present) - 1
    return remap[label], int(present.sum())


@pytest.mark.parametrize("threaded", [False, True])
def test_position_groups_equal_the_two_argsort_form_on_soups_and_near_copies(threaded, monkeypatch):
    """Exact copies (a soup) are grouped through one representative: same ids, same count,
    in one thread or two."""
    monkeypatch.setattr(N, "PARALLEL_CELLS", 1 if threaded else 10**12)
    rng = np.random.default_rng(7)
    soups = [read_mesh(MESHES / name).nodes for name in ("torus.STL", "teapot.stl", "soup.stl")]
    nodes, cells = icosphere(3)
    soups.append(np.asarray(nodes, np.float64)[np.asarray(cells).reshape(-1)])
    for n in list(soups):
        ext = float(np.ptp(n, axis=0).max())
        near = n.copy()
        moved = rng.random(len(n)) < 0.3  # near copies, below and around the tolerance
        near[moved] += rng.normal(0.0, ext * 2.0**-22, (int(moved.sum()), 3))
        soups.append(near)
    for n in soups:
        ref, k_ref = _reference_position_groups(n)
        for copies in (False, True):  # the hint changes which test runs first, not the result
            got, k = N.position_groups(n, copies=copies)
            assert k == k_ref and np.array_equal(got, ref)


def test_exact_copies_stay_exact_when_every_hash_collides(monkeypatch):
    """A zero multiplier hashes every position alike: the check against each run's first node
    keeps the grouping exact (only slower)."""
    nodes, cells = icosphere(2)
    soup = np.asarray(nodes, np.float64)[np.asarray(cells).reshape(-1)]
    ref = N.position_groups(soup, copies=True)
    heads = N._exact_heads(N._columns(soup))
    same = (soup == soup[heads]).all(axis=1)
    assert same.all() and (heads <= np.arange(len(soup))).all()
    monkeypatch.setattr(N, "_MIX", np.uint64(0))
    assert (N._exact_heads(N._columns(soup)) == np.arange(len(soup))).sum() > len(nodes)
    got = N.position_groups(soup, copies=True)
    assert got[1] == ref[1] and np.array_equal(got[0], ref[0])


MESH_FILES = sorted(
    p
    for folder in (MESHES, EXAMPLES)
    for p in folder.iterdir()
    if p.suffix.lower() in (".ply", ".stl", ".obj", ".off", ".glb", ".gltf")
)


def _geometries():
    for p in MESH_FILES:
        try:
            yield p.name, load_geometry(p, normals="node")
        except ViewerError:
            continue  # files with no cells: nothing to compare


def test_equal_to_the_one_pass_implementation_on_the_repo_meshes():
    """Same operations in the same order: equal bit for bit (1e-12 is the promise)."""
    seen = 0
    for name, geo in _geometries():
        for groups in (geo.groups, N.position_groups(geo.nodes)[0]):
            if groups is None:
                continue
            ref = _reference_node_normals(geo.nodes, geo.cells, groups)
            got = N.node_normals(geo.nodes, geo.cells, groups)
            assert np.abs(got - ref).max(initial=0.0) <= 1e-12, name
            assert np.array_equal(got, ref), name
        seen += 1
    assert seen >= 20


@pytest.mark.parametrize("threaded", [False, True])
def test_threads_do_not_change_a_bit(threaded, monkeypatch):
    """Above PARALLEL_CELLS the work runs in two threads; below it in one: same bits."""
    nodes, cells = icosphere(3)
    nodes = np.asarray(nodes, np.float64)
    rng = np.random.default_rng(3)
    nodes = nodes + rng.normal(0.0, 1e-3, nodes.shape)  # unequal cells
    cells = np.asarray(cells)[rng.permutation(len(cells))]
    cells[:5, 2] = cells[:5, 1]  # degenerate cells: the where-divide path
    groups = np.arange(len(nodes))
    ref = _reference_node_normals(nodes, cells, groups)
    monkeypatch.setattr(N, "PARALLEL_CELLS", 1 if threaded else 10**12)
    runs = [N.node_normals(nodes, cells, groups) for _ in range(3)]
    for got in runs:
        assert np.array_equal(got, ref)
    ux, uy, uz, area2 = N._unit_columns(nodes, *N._corner_columns(cells))
    rx, ry, rz, ra = _reference_unit_columns(nodes, *N._corner_columns(cells))
    for a, b in ((ux, rx), (uy, ry), (uz, rz), (area2, ra)):
        assert np.array_equal(a, b)


def test_soups_group_and_average_as_before(monkeypatch):
    """An STL's corners, unmerged: position groups, then normals over the groups."""
    raw = read_mesh(MESHES / "torus.STL")
    groups, n = N.position_groups(raw.nodes)
    assert n < len(raw.nodes)  # it is a soup
    monkeypatch.setattr(N, "PARALLEL_CELLS", 1)
    got = N.node_normals(raw.nodes, raw.cells, groups)
    assert np.array_equal(got, _reference_node_normals(raw.nodes, raw.cells, groups))
    # nodes at one position share one normal
    first = np.zeros(n, np.int64)
    first[groups] = np.arange(len(groups))
    assert np.array_equal(got, got[first][groups])


def test_distinct_nodes_are_their_own_groups_and_near_ones_merge():
    nodes, _ = icosphere(2)
    nodes = np.asarray(nodes, np.float64)
    groups, n = N.position_groups(nodes)
    assert n == len(nodes) and np.array_equal(groups, np.arange(len(nodes)))
    twin = np.vstack([nodes, nodes[7] + 1e-9])  # below the merge tolerance
    groups, n = N.position_groups(twin)
    assert n == len(nodes) and groups[-1] == groups[7]


def test_the_clean_mesh_shortcuts_keep_the_canonical_order_and_the_repairs(tmp_path):
    """build() skips the repair masks on a clean mesh and sorts cells a column at a time: the
    cells drawn do not depend on the file's cell order, and a damaged copy is still repaired."""
    from viewer.geometry.mesh import build
    from viewer.geometry.readers import RawMesh

    nodes, cells = icosphere(3)
    nodes, cells = np.asarray(nodes, np.float64), np.asarray(cells, np.int64)
    rng = np.random.default_rng(5)

    def geo(c, n=nodes):
        raw = RawMesh(nodes=n, cells=c, node_colors=None, cell_colors=None, file_normals=None)
        return build(raw, tmp_path / "m.ply", normals="node")

    ref = geo(cells)
    for _ in range(3):
        shuffled = cells[rng.permutation(len(cells))]
        rolled = np.roll(shuffled, rng.integers(0, 3), axis=1)  # same cells, other first node
        got = geo(rolled)
        assert np.array_equal(np.sort(got.cells, axis=1), np.sort(ref.cells, axis=1))
        # other first corners round the cross products otherwise; the mean is the same
        assert (
            np.abs(got.with_node_normals().normals() - ref.with_node_normals().normals()).max()
            < 1e-12
        )
        assert np.array_equal(geo(shuffled).cells, ref.cells)  # the same cells, same order
    damaged = np.vstack([cells, [[0, 1, 10**6]], cells[:4]])  # out of range, duplicates
    bad_nodes = nodes.copy()
    got = geo(damaged, bad_nodes)
    assert len(got.cells) == len(cells) and got.duplicates == 4
