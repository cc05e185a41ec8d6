"""Exact surfaces for `viewer accuracy`: analytic ray casts, analytic normals, tessellations.

The exact image must not share code with the mesh path: rays are cast per pixel in numpy
(float64) against the true sphere or torus, the normal is the surface's own gradient, and
`viewer.model` evaluates the lecture's model there. The tessellations put every node on the
true surface, so the only differences left in a render are the method's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from viewer.rendering.camera import View


@dataclass(frozen=True)
class Hits:
    """Per pixel (H, W): covered mask; P and outward unit N (NaN where not covered)."""

    mask: np.ndarray
    P: np.ndarray
    N: np.ndarray


# --------------------------------------------------------------------------- rays


def pixel_rays(view: View, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) or (H, W, 3) and unit directions (H, W, 3) through pixel centres, row 0 top.

    Pixel centres are where GL samples coverage and varyings with MSAA off.
    """
    f = view.forward
    u = view.up
    r = np.cross(f, u)
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0)[None, :, None]
    y = (1.0 - 2.0 * (np.arange(height) + 0.5) / height)[:, None, None]
    if view.projection == "orthographic":
        hh = view.height / 2.0
        origin = view.eye + x * hh * view.aspect * r + y * hh * u
        d = np.broadcast_to(f, (height, width, 3)).copy()
        return origin, d
    t = math.tan(math.radians(view.fov) / 2.0)
    d = f + x * (t * view.aspect) * r + y * t * u
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return np.broadcast_to(view.eye, d.shape), d


def _empty(shape: tuple[int, int]) -> Hits:
    nan = np.full((*shape, 3), np.nan)
    return Hits(np.zeros(shape, bool), nan, nan.copy())


# --------------------------------------------------------------------------- sphere


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 1.0

    name = "sphere"

    @property
    def bounds(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.centre, np.float64), float(self.radius)

    def normal(self, P: np.ndarray) -> np.ndarray:
        return (P - np.asarray(self.centre)) / self.radius

    def cast(self, origin: np.ndarray, d: np.ndarray) -> Hits:
        """Nearest t >= 0 of |o + t d - c|^2 = r^2 (the stable form of the quadratic)."""
        shape = d.shape[:-1]
        oc = origin - np.asarray(self.centre)
        b = np.einsum("...i,...i->...", oc, d)
        c = np.einsum("...i,...i->...", oc, oc) - self.radius**2
        disc = b * b - c
        mask = disc >= 0.0
        sq = np.sqrt(np.where(mask, disc, 0.0))
        q = -b - np.copysign(sq, b)  # no cancellation
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = q, np.where(q != 0, c / q, 0.0)
        t_near, t_far = np.minimum(t1, t2), np.maximum(t1, t2)
        t = np.where(t_near >= 0, t_near, t_far)
        mask &= t >= 0
        out = _empty(shape)
        P = origin + t[..., None] * d
        out.P[mask] = P[mask]
        out.N[mask] = self.normal(P[mask])
        out.mask[...] = mask
        return out

    def tessellate(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        """Icosphere with 20 * 4**level cells; every node on the sphere."""
        nodes, cells = icosphere(level)
        return nodes * self.radius + np.asarray(self.centre), cells


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: each level splits every cell in four (shared midpoints), renormalised."""
    p = (1.0 + math.sqrt(5.0)) / 2.0
    nodes = np.array(
        [
            [-1, p, 0],
            [1, p, 0],
            [-1, -p, 0],
            [1, -p, 0],
            [0, -1, p],
            [0, 1, p],
            [0, -1, -p],
            [0, 1, -p],
            [p, 0, -1],
            [p, 0, 1],
            [-p, 0, -1],
            [-p, 0, 1],
        ],
        np.float64,
    )
    cells = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        np.int64,
    )
    nodes /= np.linalg.norm(nodes, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(cells[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
        key = edges[:, 0] * len(nodes) + edges[:, 1]
        uniq, inv = np.unique(key, return_inverse=True)
        a, b = uniq // len(nodes), uniq % len(nodes)
        mid = nodes[a] + nodes[b]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inv.reshape(-1, 3) + len(nodes)
        v0, v1, v2 = cells[:, 0], cells[:, 1], cells[:, 2]
        m01, m12, m20 = m[:, 0], m[:, 1], m[:, 2]
        cells = np.concatenate(
            [
                np.stack([v0, m01, m20], 1),
                np.stack([v1, m12, m01], 1),
                np.stack([v2, m20, m12], 1),
                np.stack([m01, m12, m20], 1),
            ]
        )
        nodes = np.concatenate([nodes, mid])
    return nodes, cells.astype(np.uint32)


# --------------------------------------------------------------------------- torus


@dataclass(frozen=True)
class Torus:
    """Tube of radius `minor` around a circle of radius `major` about `axis` through `centre`."""

    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.8, 0.6)
    major: float = 1.0
    minor: float = 0.4

    name = "torus"

    @property
    def frame(self) -> np.ndarray:
        """Rows e1, e2, a: world -> local (a = unit axis)."""
        a = np.asarray(self.axis, np.float64)
        a = a / np.linalg.norm(a)
        h = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(a, h)
        e1 /= np.linalg.norm(e1)
        return np.stack([e1, np.cross(a, e1), a])

    @property
    def bounds(self) -> tuple[np.ndarray, float]:
        return np.asarray(self.centre, np.float64), float(self.major + self.minor)

    def _local(self, P: np.ndarray) -> np.ndarray:
        return (P - np.asarray(self.centre)) @ self.frame.T

    def sdf(self, P: np.ndarray) -> np.ndarray:
        """Exact signed distance: |(rho - R, z)| - r."""
        q = self._local(P)
        rho = np.hypot(q[..., 0], q[..., 1])
        return np.hypot(rho - self.major, q[..., 2]) - self.minor

    def normal(self, P: np.ndarray) -> np.ndarray:
        """Gradient of the distance: from the nearest point of the core circle to P."""
        q = self._local(P)
        rho = np.hypot(q[..., 0], q[..., 1])[..., None]
        core = q * np.array([1.0, 1.0, 0.0]) * (self.major / rho)
        n = q - core
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return n @ self.frame

    def quartic(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Coefficients (..., 5), highest first, of the implicit torus along o + t d (|d| = 1).

        (|p|^2 + R^2 - r^2)^2 - 4 R^2 (x^2 + y^2) in local coordinates.
        """
        o, d = self._local(o), d @ self.frame.T
        R2, r2 = self.major**2, self.minor**2
        od = np.einsum("...i,...i->...", o, d)
        oo = np.einsum("...i,...i->...", o, o)
        k = oo + R2 - r2
        c4 = np.ones_like(od)
        c3 = 4.0 * od
        c2 = 2.0 * k + 4.0 * od * od - 4.0 * R2 * (d[..., 0] ** 2 + d[..., 1] ** 2)
        c1 = 4.0 * k * od - 8.0 * R2 * (o[..., 0] * d[..., 0] + o[..., 1] * d[..., 1])
        c0 = k * k - 4.0 * R2 * (o[..., 0] ** 2 + o[..., 1] ** 2)
        return np.stack([c4, c3, c2, c1, c0], axis=-1)

    def cast(self, origin: np.ndarray, d: np.ndarray, max_steps: int = 400) -> Hits:
        """First hit: sphere tracing on the exact distance (it never steps through the surface),
        then Newton on the quartic for full float64 precision, vectorised over rays."""
        shape = d.shape[:-1]
        o = np.broadcast_to(origin, d.shape).reshape(-1, 3)
        dd = d.reshape(-1, 3)
        c, rb = self.bounds
        # Start at the bounding sphere: rays that miss it miss the torus.
        oc = o - c
        b = np.einsum("ij,ij->i", oc, dd)
        disc = b * b - (np.einsum("ij,ij->i", oc, oc) - rb * rb)
        idx = np.nonzero(disc > 0)[0]
        sq = np.sqrt(disc[idx])
        t = np.maximum(-b[idx] - sq, 0.0)
        t_exit = -b[idx] + sq
        eps = 1e-7 * rb
        hit_t = np.full(len(o), np.nan)
        for _ in range(max_steps):
            if len(idx) == 0:
                break
            dist = self.sdf(o[idx] + t[:, None] * dd[idx])
            done = dist < eps
            hit_t[idx[done]] = t[done]
            alive = ~done & (t + dist <= t_exit)
            idx, t, t_exit = idx[alive], (t + dist)[alive], t_exit[alive]
        hit = np.nonzero(np.isfinite(hit_t))[0]
        th = hit_t[hit]
        coef = self.quartic(o[hit], dd[hit])
        for _ in range(4):  # Newton on the quartic from just outside the first root
            p = _polyval(coef, th)
            dp = _polyval(coef[:, :4] * np.array([4.0, 3.0, 2.0, 1.0]), th)
            step = np.divide(p, dp, out=np.zeros_like(p), where=np.abs(dp) > 0)
            th = th - np.clip(step, -eps * 10, eps * 10)
        out = _empty(shape)
        mask = out.mask.reshape(-1)
        mask[hit] = True
        P = o[hit] + th[:, None] * dd[hit]
        out.P.reshape(-1, 3)[hit] = P
        out.N.reshape(-1, 3)[hit] = self.normal(P)
        return out

    def tessellate(self, level: int) -> tuple[np.ndarray, np.ndarray]:
        """(10 * 2**level) x (4 * 2**level) grid of quads -> 80 * 4**level cells, nodes on the
        surface; the long way round is split 2.5x more often (R / r = 2.5)."""
        nu, nv = 10 << level, 4 << level
        u = np.arange(nu) * (2.0 * math.pi / nu)
        v = np.arange(nv) * (2.0 * math.pi / nv)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        rho = self.major + self.minor * np.cos(vv)
        local = np.stack([rho * np.cos(uu), rho * np.sin(uu), self.minor * np.sin(vv)], -1)
        nodes = local.reshape(-1, 3) @ self.frame + np.asarray(self.centre)
        return nodes, periodic_grid_cells(nu, nv).astype(np.uint32)


def _polyval(coef: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Horner per row: coef (n, k) highest first, t (n,)."""
    acc = coef[:, 0].copy()
    for k in range(1, coef.shape[1]):
        acc = acc * t + coef[:, k]
    return acc


SURFACES: dict[str, Sphere | Torus] = {"sphere": Sphere(), "torus": Torus()}


def periodic_grid_cells(nu: int, nv: int) -> np.ndarray:
    """Two cells per quad of an nu x nv grid that wraps in both directions (a torus's
    parametrisation); node (i, j) is i * nv + j."""
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    e = i * nv + (j + 1) % nv
    return np.concatenate(
        [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, e], -1).reshape(-1, 3)]
    )
