"""The two bounds that let "auto" normals skip whole passes over the cells (creases.py's
_no_odd_corner, slivers.corner_weights' `longest`): where they answer "nothing to do", an
independent numpy computation of every corner's angle must agree, and where a mesh has a
crease or a sliver they must not answer it. Each bound is also shown to fire on the smooth
meshes it exists for, so the tests can fail both ways."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from viewer.geometry import creases, slivers
from viewer.geometry.normals import node_normals_and_cells, position_groups


def _arrays(m: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    v = np.asarray(m.vertices, np.float64)
    f = np.asarray(m.faces, np.int64)
    return v, f, position_groups(v)[0]


def _corner_cos(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per corner, the cosine between its unit cell normal and the plain mean of the unit
    normals of the cells at its node (written here with np.cross and np.add.at)."""
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    acc = np.zeros_like(v)
    for k in range(3):
        np.add.at(acc, f[:, k], n)
    acc /= np.linalg.norm(acc, axis=1, keepdims=True)
    return np.stack([np.einsum("ij,ij->i", acc[f[:, k]], n) for k in range(3)], 1)


def _smallest_angle(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per cell, its smallest corner angle in degrees (arccos of normalised edges)."""
    out = []
    for k in range(3):
        p, q, r = v[f[:, k]], v[f[:, (k + 1) % 3]], v[f[:, (k + 2) % 3]]
        e1, e2 = q - p, r - p
        c = np.einsum("ij,ij->i", e1, e2)
        c /= np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.min(out, axis=0)


def _bounds(v, f, g, angle: float = 30.0) -> tuple[bool, bool]:
    """(no odd corner proven, no sliver proven) as split_creases asks them."""
    sums: dict = {}
    _, cols, (_, _, _, area2) = node_normals_and_cells(v, f, g, sums)
    lowest = min(angle, creases.FACET_ANGLE)
    no_odd = creases._no_odd_corner(sums, math.cos(math.radians(lowest) / 2.0))
    no_sliver = slivers.corner_weights(v, cols, area2, sums["longest"]) is None
    return no_odd, no_sliver


def _noisy_sphere(seed: int, sub: int, noise: float) -> trimesh.Trimesh:
    m = trimesh.creation.icosphere(subdivisions=sub)
    rng = np.random.default_rng(seed)
    v = m.vertices + noise * rng.standard_normal((len(m.vertices), 3))
    return trimesh.Trimesh(v, m.faces, process=False)


@pytest.mark.parametrize("sub", [3, 5])
def test_both_bounds_fire_on_icospheres(sub):
    v, f, g = _arrays(trimesh.creation.icosphere(subdivisions=sub))
    assert _bounds(v, f, g) == (True, True)
    # the independent numbers: every corner within 15 degrees, no cell under 10 degrees
    assert _corner_cos(v, f).min() >= math.cos(math.radians(15.0))
    assert _smallest_angle(v, f).min() >= slivers.SLIVER_ANGLE


def test_no_odd_bound_refuses_creases():
    for m in (trimesh.creation.box(), trimesh.creation.cylinder(radius=1.0, height=2.0)):
        v, f, g = _arrays(m)
        assert not _bounds(v, f, g)[0]
        assert _corner_cos(v, f).min() < math.cos(math.radians(15.0))


def test_no_sliver_bound_refuses_a_sliver():
    # one 5-degree sliver among equilateral cells: the bound must send it to the exact test
    h = math.sqrt(3.0) / 2.0
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, h, 0], [1.5, h, 0], [0.5, math.tan(0.0873) / 2, 0]])
    f = np.array([[0, 1, 2], [1, 3, 2], [0, 4, 1]])
    v = v.astype(np.float64)
    g = position_groups(v)[0]
    assert _smallest_angle(v, f).min() < slivers.SLIVER_ANGLE
    assert not _bounds(v, f, g)[1]


@pytest.mark.parametrize("seed", range(6))
def test_bounds_never_claim_what_numpy_denies(seed):
    """Noisy spheres from barely to very rough: whenever a bound answers, the direct
    computation agrees; and over the range each answer occurs (both ways)."""
    noise = [1e-4, 3e-3, 1e-2, 3e-2, 6e-2, 0.15][seed]
    v, f, g = _arrays(_noisy_sphere(seed, 3, noise))
    no_odd, no_sliver = _bounds(v, f, g)
    if no_odd:
        assert _corner_cos(v, f).min() >= math.cos(math.radians(15.0)) - 1e-12
    if no_sliver:
        assert _smallest_angle(v, f).min() >= slivers.SLIVER_ANGLE - 1e-9
    if seed == 0:
        assert no_odd and no_sliver
    if seed == 5:
        assert not no_odd and not no_sliver


@pytest.mark.parametrize("seed", range(4))
def test_split_is_the_same_with_the_bounds_off(seed, monkeypatch):
    """split_creases with both bounds disabled (every corner and cell through the exact
    tests, as before the bounds) gives the same arrays, bit for bit."""
    noise = [1e-4, 1e-2, 6e-2, 0.15][seed]
    v, f, g = _arrays(_noisy_sphere(seed, 3, noise))
    fast = creases.split_creases(v, f, g, 30.0)
    monkeypatch.setattr(creases, "_no_odd_corner", lambda sums, c: False)
    exact_weights = slivers.corner_weights
    monkeypatch.setattr(
        creases, "corner_weights", lambda nodes, cols, a2, longest: exact_weights(nodes, cols, a2)
    )
    slow = creases.split_creases(v, f, g, 30.0)
    for a, b in zip(fast, slow, strict=True):
        assert a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.parametrize("cells", [1_000, 250_000])  # one pass, and the two threads' runs
def test_longest_edge_leaves_the_cell_normals_as_they_were(cells):
    """_unit_columns with `longest` gives the same normals and areas bit for bit, and each
    cell's longest squared edge as numpy computes it from the three edges."""
    from viewer.geometry.normals import _corner_columns, _unit_columns

    rng = np.random.default_rng(7)
    v = rng.standard_normal((cells // 2 + 3, 3))
    f = rng.integers(0, len(v), (cells, 3))
    cols = _corner_columns(f)
    longest = np.empty(cells)
    with_l = _unit_columns(v, *cols, longest=longest)
    without = _unit_columns(v, *cols)
    for a, b in zip(with_l, without, strict=True):
        assert np.array_equal(a, b)
    e = [v[f[:, (k + 1) % 3]] - v[f[:, k]] for k in range(3)]
    want = np.max([np.einsum("ij,ij->i", x, x) for x in e], axis=0)
    np.testing.assert_allclose(longest, want, rtol=1e-12)
