"""Picking: the surface point under a pixel, by a float64 ray cast against the geometry.

The window's click without drag (docs/window.md, `I` toggles it) asks `pick` for the point
of its view under the cursor: the ray from the eye through the pixel's position (the view's
inverse projection, so perspective and orthographic alike), the nearest cell it hits in
front of the near plane (both faces: what is drawn without culling), that cell's nearest
node, and the field value there (`field_value`). A CPU ray cast rather than a read of the
depth pass: it names the cell and the node, needs no GL context, and costs one vectorized
pass over the cells (7 ms for bunny.ply's 16k cells; 0.25 s for the test of a million random
cells, plus 0.15-0.5 s gathering their corners, on this project's 2-core machine).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from viewer.rendering.camera import View


@dataclass(frozen=True)
class Pick:
    """What a click found: mesh and cell hit, the hit point, its cell's nearest node."""

    mesh: int  # index into the scene's geometries
    cell: int
    point: tuple[float, float, float]  # the hit, world coordinates
    node: int  # the hit cell's node nearest the hit
    position: tuple[float, float, float]  # that node, world coordinates
    distance: float  # from the ray's origin (the near plane) to the hit
    value: float | None = None  # the field drawn at the node; None: no field drawn

    def line(self) -> str:
        """The one line the window prints."""
        xyz = ", ".join(f"{c:.6g}" for c in self.position)
        hit = ", ".join(f"{c:.6g}" for c in self.point)
        value = "" if self.value is None else f", value {self.value:.6g}"
        where = f"pick: mesh {self.mesh} node {self.node} at ({xyz}){value}"
        return f"{where} (cell {self.cell}, hit {hit})"


def field_value(geometry: Any, node: int) -> float | None:
    """The scalar field's value drawn at `node` (a cell field's on its cell's corners), or
    None while no field is drawn."""
    from viewer.geometry.fields import field_value as drawn_value

    return drawn_value(geometry, node)


def pixel_ray(view: View, x: float, y: float, width: int, height: int) -> tuple[np.ndarray, ...]:
    """(origin, unit direction), float64 world: the ray through window position (x, y),
    pixels from the top left (a pixel's centre at +0.5), from the near plane towards far."""
    ndc = np.array([2.0 * x / width - 1.0, 1.0 - 2.0 * y / height])
    inv = np.linalg.inv(view.projection_matrix() @ view.view_matrix())
    ends = []
    for z in (-1.0, 1.0):  # the near and far planes in normalized device coordinates
        p = inv @ np.array([ndc[0], ndc[1], z, 1.0])
        ends.append(p[:3] / p[3])
    d = ends[1] - ends[0]
    return ends[0], d / np.linalg.norm(d)


def ray_hits(
    origin: np.ndarray, direction: np.ndarray, triangles: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Möller-Trumbore for every triangle ((N, 3, 3) float64) at once: (t, u, v), t = inf
    where the ray misses or the triangle lies behind the origin or is degenerate."""
    a = triangles[:, 0]
    e1, e2 = triangles[:, 1] - a, triangles[:, 2] - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-300
    inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0) & (t >= 0.0)
    return np.where(hit, t, np.inf), u, v


def pick(
    geometries: Sequence[Any], view: View, x: float, y: float, width: int, height: int
) -> Pick | None:
    """The nearest cell under window position (x, y) of a `width` x `height` view, its
    nearest node and the field value there; None where the ray hits no cell (the
    background, or a point cloud: no cells to hit)."""
    origin, direction = pixel_ray(view, x, y, width, height)
    best: Pick | None = None
    for i, geo in enumerate(geometries):
        cells = np.asarray(geo.cells, np.int64).reshape(-1, 3)
        if not len(cells):
            continue
        nodes = np.asarray(geo.nodes, np.float64)
        t, _, _ = ray_hits(origin, direction, nodes[cells])
        k = int(np.argmin(t))
        if not np.isfinite(t[k]) or (best is not None and t[k] >= best.distance):
            continue
        point = origin + t[k] * direction
        corners = cells[k]
        node = int(corners[np.argmin(np.linalg.norm(nodes[corners] - point, axis=1))])
        best = Pick(
            mesh=i,
            cell=k,
            point=(float(point[0]), float(point[1]), float(point[2])),
            node=node,
            position=(float(nodes[node, 0]), float(nodes[node, 1]), float(nodes[node, 2])),
            distance=float(t[k]),
            value=field_value(geo, node),
        )
    return best
