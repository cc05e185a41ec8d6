"""Crease-aware node normals ("auto", geometry/creases.py): planar faces keep their own
normal, the lecture's coarse smooth objects and scans keep the node normals exactly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from datapaths import MESHES

from viewer.checking.reference import torus, write_ply
from viewer.geometry import creases
from viewer.geometry.creases import split_creases
from viewer.geometry.mesh import load_geometry
from viewer.geometry.normals import cell_normals, node_normals, position_groups
from viewer.scene.spec import DEFAULT_CREASE_ANGLE, Light, load

ANGLE = DEFAULT_CREASE_ANGLE


def _mesh(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.asarray(m.vertices, np.float64)
    f = np.asarray(m.faces, np.uint32)
    g, _ = position_groups(v)
    return v, f, g


def _corner_dev(v, f, out) -> np.ndarray:
    """Per corner, the angle (degrees) between the output node normal and its cell normal."""
    source, cells, normals = out
    cn, _ = cell_normals(v[source], cells)
    cos = np.einsum("ijk,ik->ij", normals[cells], cn)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _plain(v, f, g, out) -> bool:
    source, cells, normals = out
    return (
        np.array_equal(source, np.arange(len(v)))
        and cells is f
        and np.array_equal(normals, node_normals(v, f, g))
    )


def _intended(v: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Per node, the intended "auto" mean without creases, written from the rule (issue 24):
    the normalised sum over the node's position group of w * unit cell normal, w = corner
    angle / 60 degrees (at most 1) on cells whose smallest angle is under 10 degrees, 1
    elsewhere; the plain mean where that sum points away from it. Angles by arccos of unit
    edge vectors (the code uses atan2 of area and dot)."""
    p = v[f].astype(np.float64)  # (M, 3 corners, 3)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    ang = np.empty((len(f), 3))
    for k in range(3):
        e1 = p[:, (k + 1) % 3] - p[:, k]
        e2 = p[:, (k + 2) % 3] - p[:, k]
        e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
        e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
        ang[:, k] = np.arccos(np.clip(np.einsum("ij,ij->i", e1, e2), -1, 1))
    sliver = ang.min(axis=1) < math.radians(10.0)
    w = np.where(sliver[:, None], np.minimum(ang / (math.pi / 3), 1.0), 1.0)
    acc = np.zeros((int(g.max()) + 1, 3))
    mean = np.zeros_like(acc)
    for k in range(3):
        np.add.at(acc, g[f[:, k]], w[:, k : k + 1] * n)
        np.add.at(mean, g[f[:, k]], n)
    fold = np.einsum("ij,ij->i", acc, mean) <= 0  # turned over by the weights: the plain mean
    acc[fold] = mean[fold]
    with np.errstate(invalid="ignore"):  # nodes with no cell here: NaN, never compared
        acc /= np.linalg.norm(acc, axis=1, keepdims=True)
    return acc[g]


def _plain_mean(v: np.ndarray, f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Per node, the lecture's plain mean written from its rule: the normalised sum of the
    unit normals of the cells around the node's position group (cross products of the
    corners, no weights). Used only where no sum cancels, so no fallback is needed."""
    p = v[f].astype(np.float64)
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    acc = np.zeros((int(g.max()) + 1, 3))
    for k in range(3):
        np.add.at(acc, g[f[:, k]], n)
    with np.errstate(invalid="ignore"):  # groups with no cell: NaN, never compared
        acc /= np.linalg.norm(acc, axis=1, keepdims=True)
    return acc[g]


def test_cube_every_node_normal_is_its_face_normal():
    v, f, g = _mesh(trimesh.creation.box((2.0, 1.0, 0.5)))
    out = split_creases(v, f, g, ANGLE)
    source, cells, normals = out
    assert len(v) == 8 and len(source) == 24  # each corner node split into its 3 faces
    assert _corner_dev(v, f, out).max() < 1e-9
    assert np.array_equal(v[source][cells], v[f])  # the same triangles, re-indexed
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)


@pytest.mark.parametrize(
    "name",
    ["icosahedron", "torus 16x8", "icosphere(3)", "torus.STL"],
)
def test_smooth_objects_are_exactly_node(name):
    if name == "icosahedron":
        v, f, g = _mesh(trimesh.creation.icosahedron())
    elif name == "torus 16x8":
        nodes, cells = torus(1.0, 0.35, 16, 8)  # neighbouring normals 44.2-45.8 degrees apart
        v, f = nodes, cells.astype(np.uint32)
        g, _ = position_groups(v)
    elif name == "icosphere(3)":
        v, f, g = _mesh(trimesh.creation.icosphere(3))
    else:
        geo = load_geometry(MESHES / "torus.STL", normals="node")
        v, f, g = geo.nodes, geo.cells, geo.groups
    out = split_creases(v, f, g, ANGLE)
    assert _plain(v, f, g, out)  # bit for bit: (arange(N), the same cells, node_normals)


def test_icosahedron_and_torus_split_below_their_angles():
    v, f, g = _mesh(trimesh.creation.icosahedron())
    assert len(split_creases(v, f, g, 40.0)[0]) == 60  # 41.8 > 40: every face by itself
    nodes, cells = torus(1.0, 0.35, 16, 8)
    g, _ = position_groups(nodes)
    assert len(split_creases(nodes, cells.astype(np.uint32), g, 45.0)[0]) > len(nodes)


@pytest.mark.parametrize("sides", [16, 32, 64])
def test_cylinder_sharp_caps_smooth_sides(sides):
    v, f, g = _mesh(trimesh.creation.cylinder(radius=1.0, height=2.0, sections=sides))
    out = split_creases(v, f, g, ANGLE)
    source, cells, normals = out
    rim = np.abs(np.abs(v[:, 2]) - 1.0) < 1e-9
    rim &= np.hypot(v[:, 0], v[:, 1]) > 0.5
    assert len(source) == len(v) + rim.sum()  # each rim node: one cap node, one side node
    cn, _ = cell_normals(v, f)
    side = np.abs(cn[:, 2]) < 1e-9
    # Caps: exactly +-z. Sides: the smooth mean of the side cells alone (horizontal), the
    # slivers among them (the 32- and 64-gon's, 5.6 and 2.8 degrees) by their corner angles.
    assert np.allclose(np.abs(normals[cells[~side]][..., 2]), 1.0, atol=1e-12)
    side_only = _intended(v, f[side], g)
    side_nodes = np.unique(cells[side])
    assert np.allclose(normals[side_nodes], side_only[source[side_nodes]], atol=1e-12)
    assert np.abs(normals[side_nodes][:, 2]).max() < 1e-12


@pytest.mark.parametrize("sides", [6, 8])
def test_prisms_are_faceted_at_45_and_60_degrees(sides):
    # The 45-degree conflict: an octagonal prism's walls meet at 45 degrees, as the 16 x 8
    # torus's cells do; walls are planar facets (coplanar pairs, no gentle neighbour) and stay
    # crisp while the torus (gently bent the other way) stays smooth.
    v, f, g = _mesh(trimesh.creation.cylinder(radius=1.0, height=0.5, sections=sides))
    out = split_creases(v, f, g, ANGLE)
    assert _corner_dev(v, f, out).max() < 1e-9


def test_groups_seams_are_not_edges():
    # A smooth object with every cell's corners as separate nodes (a colour/UV seam everywhere):
    # edges are found on position groups, so nothing splits and nodes at one position share
    # one normal, node_normals' with groups exactly.
    m = trimesh.creation.icosphere(2)
    v = np.asarray(m.vertices[m.faces.reshape(-1)], np.float64)
    f = np.arange(len(v), dtype=np.uint32).reshape(-1, 3)
    g, _ = position_groups(v)
    out = split_creases(v, f, g, ANGLE)
    assert _plain(v, f, g, out)
    # A cube with its corners unshared: 36 nodes in 8 groups; every node keeps its index (one
    # fan each) and nodes at one position in one fan (a face's two cells) share one normal.
    b = trimesh.creation.box()
    v = np.asarray(b.vertices[b.faces.reshape(-1)], np.float64)
    f = np.arange(len(v), dtype=np.uint32).reshape(-1, 3)
    g, _ = position_groups(v)
    source, cells, normals = out = split_creases(v, f, g, ANGLE)
    assert np.array_equal(source, np.arange(36)) and np.array_equal(cells, f)
    assert _corner_dev(v, f, out).max() < 1e-9
    key = np.round(np.concatenate([v, normals], axis=1), 9)
    assert len(np.unique(key, axis=0)) == 24  # 8 positions x 3 faces


def test_group_split_gives_distinct_nodes_per_fan():
    # One position group holding several nodes that end in different fans: each (node, fan)
    # becomes its own output node, copying its input node.
    v, f, g = _mesh(trimesh.creation.box())
    g2 = g.copy()
    source, cells, normals = split_creases(v, f, g2, ANGLE)
    assert np.array_equal(np.bincount(source, minlength=len(v)), np.full(len(v), 3))
    assert (np.unique(cells).size == len(source)) and (source[cells] == f).all()


def test_deterministic_and_cell_order_kept():
    v, f, g = _mesh(trimesh.creation.cylinder(radius=1.0, height=2.0, sections=24))
    a = split_creases(v, f, g, ANGLE)
    b = split_creases(v.copy(), f.copy(), g.copy(), ANGLE)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert a[1].dtype == f.dtype and a[1].shape == f.shape


def test_degenerate_and_cancelling_cells():
    # A zero-area cell joins nothing and takes no part in any normal; a cube with one sliver
    # on its top face still gives the face normals.
    v, f, g = _mesh(trimesh.creation.box())
    top = np.flatnonzero(np.isclose(v[:, 2], 0.5))[:2]
    mid = (v[top[0]] + v[top[1]]) / 2.0
    v2 = np.vstack([v, mid])
    f2 = np.vstack([f, [[top[0], top[1], len(v)]]]).astype(np.uint32)
    g2, _ = position_groups(v2)
    out = split_creases(v2, f2, g2, ANGLE)
    cn, area2 = cell_normals(v2[out[0]], out[1])
    cos = np.einsum("ijk,ik->ij", out[2][out[1]], cn)[area2 > 0]
    assert cos.min() > 1 - 1e-12
    assert np.isfinite(out[2]).all()


def test_fast_path_costs_little():
    # The sufficient test (every corner within angle/2 of its node normal) skips edge building.
    v, f, g = _mesh(trimesh.creation.icosphere(5))
    assert _plain(v, f, g, split_creases(v, f, g, ANGLE))
    assert 0.0 < creases.FLAT_ANGLE < creases.FACET_ANGLE < 41.8


def test_auto_is_the_default_and_splits_cad_files():
    assert load(MESHES / "20mm-xyz-cube.stl").meshes[0].normals == "auto"  # the default
    assert load(MESHES / "20mm-xyz-cube.stl").meshes[0].crease_angle == ANGLE
    unsplit = load_geometry(MESHES / "20mm-xyz-cube.stl", normals="auto")
    geo = unsplit.with_node_normals()  # a new geometry: the nodes split at the creases
    assert geo is not unsplit and geo is unsplit.with_node_normals()  # made once
    assert len(unsplit.nodes) < len(geo.nodes) and unsplit.drawn() is geo
    nn = geo.normals()
    cn = geo.cell_normals()
    cos = np.einsum("ijk,ik->ij", nn[geo.cells], cn)
    assert cos.min() > math.cos(math.radians(0.1))  # float32 nodes: planar to ~0.05 degree
    node = load_geometry(MESHES / "20mm-xyz-cube.stl", normals="node")
    assert len(geo.nodes) > len(node.nodes) and len(unsplit.nodes) == len(node.nodes)
    assert node.with_node_normals() is node  # "node" never splits
    want = _plain_mean(node.nodes, node.cells.astype(np.int64), node.groups)
    np.testing.assert_allclose(node.normals(), want, atol=1e-12)


# --------------------------------------------------------------------------- pictures

# Planar faces throughout; the counter's curved holes and countersinks fall inside the edge mask.
CAD = ["20mm-xyz-cube.stl", "multibody.stl", "ADIS16480.STL", "counter.unitsmm.STL"]
LIGHT = (Light("directional", (-0.4, -0.7, -0.6)),)


def _lit(path, **kw):
    s = load(path)
    meshes = tuple(
        dataclasses.replace(m, material=dataclasses.replace(m.material, ks=0.0)) for m in s.meshes
    )
    return dataclasses.replace(s, meshes=meshes, lights=LIGHT), kw


def face_pixels(flat: np.ndarray) -> np.ndarray:
    """Pixels inside a face: not background, and every pixel within 2 px (a 5 x 5 window)
    has the flat picture's colour. Flat shading gives one colour per planar face under a
    directional light with ks = 0, so this masks the face edges, silhouettes and the MSAA
    blend along them."""
    img = flat.astype(np.int16)
    h, w = img.shape[:2]
    pad = np.pad(img, ((2, 2), (2, 2), (0, 0)), mode="edge")
    same = np.ones((h, w), bool)
    for dy in range(5):
        for dx in range(5):
            same &= (pad[dy : dy + h, dx : dx + w] == img).all(axis=2)
    return same & (img > 0).any(axis=2)


@pytest.mark.gpu
@pytest.mark.parametrize("name", CAD)
def test_cad_phong_equals_flat_on_faces(renderer, name):
    scene, _ = _lit(MESHES / name)
    # Every other default (auto normals, the default view) but up +Y, the view this was
    # measured in: from the Z-up default counter.unitsmm.STL's round rim shows facets wide
    # enough for the face mask, where Phong rightly smooths what flat draws faceted.
    kw = dict(size=(320, 240), up=(0.0, 1.0, 0.0))
    flat = renderer.render(scene, shading="flat", **kw)
    phong = renderer.render(scene, shading="phong", **kw)
    mask = face_pixels(flat)
    assert mask.sum() > 1000
    diff = np.abs(phong.astype(int) - flat).max(axis=2)[mask]
    assert diff.max() <= 2, f"{(diff > 2).sum()} face pixels differ, up to {diff.max()}"
    node = renderer.render(scene, shading="phong", normals="node", **kw)
    assert np.abs(node.astype(int) - flat).max(axis=2)[mask].max() > 20  # what auto fixes


@pytest.mark.gpu
@pytest.mark.parametrize("name", ["bunny.ply", "torus.STL", "icosahedron", "torus 16x8"])
@pytest.mark.parametrize("shading", ["phong", "gouraud"])
def test_smooth_objects_look_as_node(renderer, tmp_path, name, shading):
    import viewer

    if name == "icosahedron":
        m = trimesh.creation.icosahedron()
        path = write_ply(tmp_path / "ico.ply", m.vertices, m.faces)
    elif name == "torus 16x8":
        path = write_ply(tmp_path / "torus.ply", *torus(1.0, 0.35, 16, 8))
    else:
        path = MESHES / name
    kw = dict(size=(320, 240), shading=shading)  # every other default
    auto = renderer.render(path, **kw)
    node = renderer.render(path, normals="node", **kw)
    if name == "bunny.ply":
        # Its 95 sliver cells (of 16,214) count by their corner angles under "auto": within
        # 2/255 of "node" on at least 97% of the object's pixels (measured 98.9-99.0%), not
        # identical (angle-weighting every cell moves 11% by more).
        obj = (auto.max(axis=2) > 0) | (node.max(axis=2) > 0)
        d = np.abs(auto.astype(int) - node).max(axis=2)[obj]
        assert obj.sum() > 10_000
        assert (d <= 2).mean() >= 0.97, (d <= 2).mean()
        assert d.max() > 2
        return
    verdict = viewer.compare(node, auto)
    assert verdict.passed, verdict.reason


def _polar_dome(seed: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """A smooth dome z = 0.3 (1 - r^2) on a polar grid whose spokes crowd on one side: the
    pole's fan and the inner rings are slivers (1-4 degree corners) on that side only."""
    rng = np.random.default_rng(seed)
    crowded = np.linspace(0.0, 0.6 * math.pi, 60, endpoint=False)
    sparse = np.linspace(0.6 * math.pi, 2.0 * math.pi, 14, endpoint=False)
    phi = np.sort(np.r_[crowded, sparse] + rng.uniform(-0.002, 0.002, 74))
    rings = np.array([0.15, 0.3, 0.45, 0.6, 0.75, 0.9])
    k = len(phi)
    pts = [(0.0, 0.0)] + [(r * math.cos(a), r * math.sin(a)) for r in rings for a in phi]
    xy = np.array(pts)
    nodes = np.c_[xy, 0.3 * (1.0 - (xy**2).sum(axis=1))]
    cells = [(0, 1 + j, 1 + (j + 1) % k) for j in range(k)]
    for i in range(len(rings) - 1):
        for j in range(k):
            a, b = 1 + i * k + j, 1 + i * k + (j + 1) % k
            cells += [(a, a + k, b + k), (a, b + k, b)]
    return nodes, np.array(cells, np.uint32)


def test_sliver_cells_count_by_their_corner_angles(tmp_path):
    """ "auto" on a smooth mesh with slivers (no crease): every node normal is the intended
    weighting computed here in numpy, the slivers no longer pull the pole's normal towards
    their side, and "node" stays the lecture's plain mean bit for bit."""
    v, f = _polar_dome()
    g, _ = position_groups(v)
    cn, _ = cell_normals(v, f)
    p = v[f]
    ang = np.stack(
        [
            np.arccos(
                np.einsum(
                    "ij,ij->i",
                    *(
                        (e := p[:, (c + d) % 3] - p[:, c]) / np.linalg.norm(e, axis=1)[:, None]
                        for d in (1, 2)
                    ),
                )
            )
            for c in range(3)
        ],
        1,
    )
    assert (ang.min(axis=1) < math.radians(10)).sum() > 60  # slivers there are
    source, cells, normals = split_creases(v, f, g, ANGLE)
    assert np.array_equal(source, np.arange(len(v))) and cells is f  # no crease: no split
    want = _intended(v, f, g)
    np.testing.assert_allclose(normals, want, atol=1e-12)
    plain = _plain_mean(v, f, g)
    assert np.degrees(np.arccos(np.clip((plain * normals).sum(1), -1, 1))).max() > 1.0
    # The pole: the true normal is +z. The plain mean leans towards the 60 crowded slivers
    # (each counts as much as one of the 14 wide cells on the other side).
    err_plain = math.degrees(math.acos(plain[0, 2]))
    err_auto = math.degrees(math.acos(normals[0, 2]))
    assert err_auto < 0.5 * err_plain, (err_auto, err_plain)  # measured 0.60 against 1.61
    # "node" is the lecture's plain mean, bit for bit; "auto" is not.
    path = write_ply(tmp_path / "dome.ply", v, f)
    node = load_geometry(path, normals="node")
    np.testing.assert_allclose(
        node.normals(),
        _plain_mean(node.nodes, node.cells.astype(np.int64), node.groups),
        atol=1e-12,
    )
    auto = load_geometry(path, normals="auto")
    assert not np.array_equal(auto.with_node_normals().normals(), node.normals())


@pytest.mark.gpu
def test_drawing_normals_leaves_the_loaded_geometry_as_read(renderer, tmp_path):
    """Issue 25: the crease split is a new geometry. A Phong frame after a flat one draws
    the split (its own buffers), while the loaded geometry keeps the arrays it was read
    with, so buffers uploaded from it stay valid."""
    path = str(tmp_path / "cube.stl")  # a new file: no earlier test has drawn it
    (tmp_path / "cube.stl").write_bytes((MESHES / "20mm-xyz-cube.stl").read_bytes())
    renderer.render(path, shading="flat", size=(64, 48), samples=0)
    geo = renderer.last_frame[0].geometries[0]
    nodes, cells = geo.nodes, geo.cells
    assert not geo.has_node_normals and geo.drawn() is geo  # flat never splits
    renderer.render(path, shading="phong", size=(64, 48), samples=0)
    assert renderer.last_frame[0].geometries[0] is geo  # the geometry cache's, reused
    assert geo.nodes is nodes and geo.cells is cells  # not mutated
    split = geo.drawn()
    assert split is not geo and split is geo.with_node_normals() and geo.has_node_normals
    assert len(split.nodes) > len(nodes) and np.array_equal(split.cells.shape, cells.shape)
    # the same cells at the same positions, in the same order: only the node ids differ
    np.testing.assert_array_equal(split.nodes[split.cells], nodes[cells])
    assert id(geo) in renderer.gpu.meshes and id(split) in renderer.gpu.meshes
