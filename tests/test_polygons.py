"""Polygon faces: a non-convex face fanned by the reader is ear-clipped, everything else kept.

Expected areas come from the shoelace / Newell formula over the face's own corner list in the
file (independent of any triangulation); overlap is checked by orientation signs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from datapaths import MESHES
from hypothesis import given, settings
from hypothesis import strategies as st

from viewer.geometry.mesh import load_geometry
from viewer.geometry.polygons import ear_clip, fan_runs, folded_fans, refan


def newell_area(p: np.ndarray) -> float:
    """Area of a planar polygon from its corners in order (any shape, no triangulation)."""
    return 0.5 * float(np.linalg.norm(np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)))


def fan(n: int, start: int = 0) -> np.ndarray:
    return np.array([[start, start + k, start + k + 1] for k in range(1, n - 1)])


def doubled_areas(nodes: np.ndarray, cells: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Signed doubled areas of the cells along `normal` (negative: folded over)."""
    p = nodes[cells]
    return np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) @ normal


# An L-shaped hexagon in z = 0, counter-clockwise, starting next to the reflex corner (1, 1):
# its fan from corner 0 folds over (one cell comes out clockwise), the ear-clipping does not.
L_SHAPE = np.array([[2, 1, 0], [1, 1, 0], [1, 2, 0], [0, 2, 0], [0, 0, 0], [2, 0, 0]], float)


def test_fanned_non_convex_polygon_is_ear_clipped_without_overlap():
    cells = fan(6)
    z = np.array([0.0, 0.0, 1.0])
    assert (doubled_areas(L_SHAPE, cells, z) < 0).any()  # the reader's fan folds over
    assert folded_fans(L_SHAPE, cells) == [(0, 4)]
    fixed, n, _ = refan(L_SHAPE, cells)
    assert n == 1 and fixed.shape == cells.shape
    a = doubled_areas(L_SHAPE, fixed, z)
    assert (a >= 0).all()  # wound like the polygon: nothing folded, so nothing overlaps
    assert math.isclose(a.sum() / 2, newell_area(L_SHAPE)) and newell_area(L_SHAPE) == 3.0
    assert set(fixed.reshape(-1)) == set(range(6))  # every corner still used (no T-junction)


def test_convex_curved_and_ring_fans_are_left_alone():
    hexagon = np.array(
        [[math.cos(t), math.sin(t), 0.0] for t in np.linspace(0, 2 * math.pi, 7)[:-1]]
    )
    assert folded_fans(hexagon, fan(6)) == []
    # A cap of a sphere fanned from its pole: curved, so the cells are the surface.
    ring = [
        [0.5 * math.cos(t), 0.5 * math.sin(t), math.sqrt(0.75)]
        for t in np.linspace(0, 2 * math.pi, 9)[:-1]
    ]
    cap = np.array([[0.0, 0.0, 1.0]] + ring)
    assert fan_runs(fan(9)) == [(0, 7)] and folded_fans(cap, fan(9)) == []
    # A closed ring around a node repeats a corner: not one polygon.
    closed = np.array([[0, k, k % 8 + 1] for k in range(1, 9)])
    assert folded_fans(cap, closed) == []
    # The L shape fanned from a corner that sees the whole polygon (the reflex one) is right.
    rolled = np.roll(L_SHAPE, -1, axis=0)
    assert folded_fans(rolled, fan(6)) == []
    # A folded fan in a non-planar polygon is real geometry, not a triangulation.
    bent = L_SHAPE.copy()
    bent[3, 2] = 0.3
    assert folded_fans(bent, fan(6)) == []


def test_next_face_chained_from_the_same_corner_does_not_hide_the_fold():
    # The L shape, then a quad in another plane listed from the same first corner and
    # starting on the L's last edge: the reader's cells chain on, but the fold is still found.
    nodes = np.r_[L_SHAPE, [[3, 0, 1], [3, 1, 1]]]
    cells = np.r_[fan(6), [[0, 5, 6], [0, 6, 7]]]
    assert fan_runs(cells) == [(0, 6)]  # one chain by indices alone
    assert folded_fans(nodes, cells) == [(0, 4)]
    fixed, n, _ = refan(nodes, cells)
    assert n == 1 and np.array_equal(fixed[4:], cells[4:])
    assert (doubled_areas(nodes, fixed[:4], np.array([0.0, 0.0, 1.0])) >= 0).all()


def test_huge_folded_polygon_is_left_fanned_with_one_warning(tmp_path, capfd):
    # A comb with 2 x 150 teeth corners: folded when fanned from its first corner.
    teeth = 150
    top = [[2 * k + dx, 2.0 if dx else 1.0, 0.0] for k in range(teeth) for dx in (0, 1)]
    corners = np.array([[2.0 * teeth, 0.0, 0.0]] + top[::-1] + [[0.0, 0.0, 0.0]])
    n = len(corners)
    assert n > 256
    obj = tmp_path / "comb.obj"
    obj.write_text(
        "".join(f"v {x} {y} {z}\n" for x, y, z in corners)
        + "f "
        + " ".join(str(i + 1) for i in range(n))
        + "\n"
    )
    assert folded_fans(corners, fan(n)) == [(0, n - 2)]
    geo = load_geometry(obj)
    err = capfd.readouterr().err
    assert geo.refanned == 0 and err.count("\n") == 1
    assert "1 non-convex polygon faces with more than 256 corners left fan-triangulated" in err


def test_self_intersecting_polygon_keeps_its_fan():
    # A planar polygon whose boundary crosses itself: no ear-clipping exists; keep the file's.
    bow = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [1, -1, 0], [0, 2, 0]], float)
    cells = fan(5)
    fixed, n, _ = refan(bow, cells)
    assert n == 0 and np.array_equal(fixed, cells)


def test_straight_corners_become_zero_area_cells():
    # A notched rectangle with collinear corners, like wallhole.obj's walls.
    p = np.array(
        [
            [0, 0, 0],
            [1, 0, 0],
            [2, 0, 0],
            [2, 2, 0],
            [1.5, 2, 0],
            [1.5, 1, 0],
            [0.5, 1, 0],
            [0.5, 2, 0],
            [0, 2, 0],
            [0, 1, 0],
        ],
        float,
    )
    tris = ear_clip(p, np.array([0.0, 0.0, 1.0]))
    assert tris is not None and len(tris) == len(p) - 2
    a = doubled_areas(p, tris, np.array([0.0, 0.0, 1.0]))
    assert (a >= -1e-12).all() and math.isclose(a.sum() / 2, newell_area(p))


@settings(max_examples=60, deadline=None)
@given(st.integers(5, 24), st.integers(0, 2**32 - 1))
def test_ear_clipping_tiles_random_simple_polygons(n, seed):
    """Star-shaped about an inner point (so simple), fanned from a corner (often folded)."""
    rng = np.random.default_rng(seed)
    angles = np.sort(rng.uniform(0, 2 * math.pi, n))
    gaps = np.diff(np.r_[angles, angles[0] + 2 * math.pi])
    if gaps.min() < 1e-3 or gaps.max() > math.pi - 1e-3:
        return  # nearly coincident rays, or the inner point outside: not simple for sure
    r = rng.uniform(0.2, 1.0, n)
    p = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros(n)], axis=1)
    normal = np.array([0.0, 0.0, 1.0])
    tris = ear_clip(p, normal)
    assert tris is not None and len(tris) == n - 2
    a = doubled_areas(p, tris, normal)
    assert (a >= -1e-9).all()
    assert math.isclose(a.sum() / 2, newell_area(p), rel_tol=1e-9)


def _obj_faces(path) -> list[list[int]]:
    """The face corner lists of an OBJ, read here (with '\\' line continuations)."""
    text = path.read_bytes().decode().replace("\\\r\n", " ").replace("\\\n", " ")
    return [
        [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
        for line in text.splitlines()
        if line.startswith("f ")
    ]


def test_wallhole_cells_tile_its_faces_exactly():
    """wallhole.obj's notched walls: the cells' area equals the faces' own area; fanned, it
    did not (the fans cover the hole twice over)."""
    path = MESHES / "wallhole.obj"
    v = np.array(
        [
            [float(x) for x in line.split()[1:4]]
            for line in path.read_text().splitlines()
            if line.startswith("v ")
        ]
    )
    true_area = sum(newell_area(v[f]) for f in _obj_faces(path))
    raw = trimesh.load(path, process=False, force="mesh")
    fanned = float(raw.area)
    geo = load_geometry(path)
    p = geo.nodes[geo.cells.astype(np.int64)]
    ours = 0.5 * float(np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum())
    assert geo.refanned == 2
    assert fanned > true_area + 1.0  # the reader's fans fold over
    assert ours == pytest.approx(true_area, rel=1e-12)
