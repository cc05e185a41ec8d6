"""An independent reference renderer: one ray per pixel centre, written from the definitions.

Nothing here comes from the GLSL or the GL pipeline: a ray is cast through each pixel
centre of the resolved camera, the nearest cell is found by Möller–Trumbore (float64, only
over the pixels inside each cell's screen bounding box), and the hit is shaded with the
numpy model (`viewer.model.illuminate`) the way the lecture defines flat, Gouraud and Phong
shading. Node normals are computed here from their definition, not by `viewer.geometry`.
Tests and accuracy reports compare the GL renderer's pixels against this.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from viewer.checking.model import illuminate, to_pixels
from viewer.rendering.camera import View
from viewer.scene.spec import Light, Material, Scene

RGB = tuple[float, float, float]
PAIRS_PER_CHUNK = 1 << 21  # pixel x cell candidate pairs evaluated at once


@dataclass
class ReferenceImage:
    """Float image (unclamped I), coverage mask and the id of the cell seen at each pixel."""

    I: np.ndarray  # (H, W, 3) float64, unclamped; background where not covered
    mask: np.ndarray  # (H, W) bool
    cell: np.ndarray  # (H, W) int64, -1 where not covered (ids over all meshes, in order)
    mesh: np.ndarray  # (H, W) int64, -1 where not covered
    output: str = "linear"  # the pixel encoding (render.output, resolved)

    @property
    def pixels(self) -> np.ndarray:
        """pixel = round(255 * encode(clamp(I, 0, 1))), the background not encoded."""
        px = to_pixels(self.I, self.output)
        if self.output != "linear":  # the background is an output colour already
            px[~self.mask] = to_pixels(self.I[~self.mask])
        return px


@dataclass
class Surface:
    """One triangle mesh in world space with its material (what the reference draws)."""

    nodes: np.ndarray  # (N, 3) float64
    cells: np.ndarray  # (M, 3) int64
    material: Material = field(default_factory=Material)
    node_colors: np.ndarray | None = None  # (N, 3): replace Ca and Cd


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def camera_basis(view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """right, up, forward: an orthonormal frame (up made perpendicular to forward)."""
    f = _unit(np.asarray(view.target, np.float64) - np.asarray(view.eye, np.float64))
    u = np.asarray(view.up, np.float64)
    u = _unit(u - f * np.dot(u, f))
    return np.cross(f, u), u, f


def pixel_ndc(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """NDC of pixel centres, (H, W) each; row 0 is the top of the view."""
    j = np.arange(width, dtype=np.float64)
    i = np.arange(height, dtype=np.float64)
    x = (j + 0.5) / width * 2.0 - 1.0
    y = 1.0 - (i + 0.5) / height * 2.0
    return np.broadcast_to(x[None, :], (height, width)), np.broadcast_to(
        y[:, None], (height, width)
    )


def _half_extents(view: View) -> tuple[float, float, bool]:
    """Half width and height of the view at unit depth (perspective) or in world units."""
    aspect = float(view.aspect)
    if view.projection == "orthographic":
        hh = float(view.height) / 2.0
        return hh * aspect, hh, True
    t = math.tan(math.radians(view.fov) / 2.0)
    return t * aspect, t, False


def rays(view: View, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and unit directions through the pixel centres, each (H*W, 3)."""
    r, u, f = camera_basis(view)
    x, y = pixel_ndc(width, height)
    hx, hy, ortho = _half_extents(view)
    x, y = x.reshape(-1, 1), y.reshape(-1, 1)
    eye = np.asarray(view.eye, np.float64)
    if ortho:
        origins = eye + x * hx * r + y * hy * u
        dirs = np.broadcast_to(f, origins.shape).copy()
    else:
        dirs = _unit(f + x * hx * r + y * hy * u)
        origins = np.broadcast_to(eye, dirs.shape).copy()
    return origins, dirs


def _screen_boxes(view: View, tri: np.ndarray, width: int, height: int) -> np.ndarray:
    """Per cell: the pixel box (j0, j1, i0, i1) inclusive that can hold its hits."""
    r, u, f = camera_basis(view)
    d = tri - np.asarray(view.eye, np.float64)  # (M, 3, 3)
    ex, ey, ez = d @ r, d @ u, d @ f
    hx, hy, ortho = _half_extents(view)
    full = np.array([0, width - 1, 0, height - 1], np.int64)
    boxes = np.broadcast_to(full, (len(tri), 4)).copy()
    if ortho:
        nx, ny = ex / hx, ey / hy
        ok = np.ones(len(tri), bool)
    else:
        ok = (ez > 0).all(axis=1)  # a cell crossing the eye plane keeps the full box
        z = np.where(ez > 0, ez, 1.0)
        nx, ny = ex / (z * hx), ey / (z * hy)
    # ndc -> pixel index whose centre is there: j = (x+1)/2*W - 0.5, i = (1-y)/2*H - 0.5
    jx = (nx + 1.0) * 0.5 * width - 0.5
    iy = (1.0 - ny) * 0.5 * height - 0.5
    lo_j = np.floor(jx.min(axis=1)) - 1
    hi_j = np.ceil(jx.max(axis=1)) + 1
    lo_i = np.floor(iy.min(axis=1)) - 1
    hi_i = np.ceil(iy.max(axis=1)) + 1
    b = np.stack(
        [
            np.clip(lo_j, 0, width - 1),
            np.clip(hi_j, 0, width - 1),
            np.clip(lo_i, 0, height - 1),
            np.clip(hi_i, 0, height - 1),
        ],
        axis=1,
    )
    outside = (hi_j < 0) | (lo_j > width - 1) | (hi_i < 0) | (lo_i > height - 1)
    b = b.astype(np.int64)
    boxes[ok] = b[ok]
    boxes[ok & outside] = (0, -1, 0, -1)  # empty
    return boxes


def cast(
    view: View, nodes: np.ndarray, cells: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit per pixel: cell id (-1 none), ray parameter t, barycentrics (b1, b2).

    Möller–Trumbore in float64 over (pixel, cell) pairs restricted to each cell's screen box;
    hits are kept between the near and far planes (depth along the view direction).
    """
    origins, dirs = rays(view, width, height)
    npix = width * height
    best_t = np.full(npix, np.inf)
    best_c = np.full(npix, -1, np.int64)
    best_b = np.zeros((npix, 2))
    tri = nodes[cells]  # (M, 3, 3)
    boxes = _screen_boxes(view, tri, width, height)
    nj = np.maximum(boxes[:, 1] - boxes[:, 0] + 1, 0)
    ni = np.maximum(boxes[:, 3] - boxes[:, 2] + 1, 0)
    count = nj * ni
    _, _, f = camera_basis(view)
    ends = np.cumsum(count)
    start_cell = 0
    while start_cell < len(cells):
        base = ends[start_cell - 1] if start_cell else 0
        stop = int(np.searchsorted(ends, base + PAIRS_PER_CHUNK, side="right"))
        stop = max(stop, start_cell + 1)
        sel = np.arange(start_cell, stop)
        start_cell = stop
        cnt = count[sel]
        if cnt.sum() == 0:
            continue
        c = np.repeat(sel, cnt)
        first = np.repeat(np.cumsum(cnt) - cnt, cnt)
        k = np.arange(len(c)) - first  # index inside the cell's box
        w = nj[c]
        pix = (boxes[c, 2] + k // w) * width + boxes[c, 0] + k % w
        o, dvec = origins[pix], dirs[pix]
        p0 = tri[c, 0]
        e1 = tri[c, 1] - p0
        e2 = tri[c, 2] - p0
        pv = np.cross(dvec, e2)
        det = np.einsum("ij,ij->i", e1, pv)
        ok = det != 0.0
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        s = o - p0
        b1 = np.einsum("ij,ij->i", s, pv) * inv
        q = np.cross(s, e1)
        b2 = np.einsum("ij,ij->i", dvec, q) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        depth = t * (dvec @ f)
        hit = (
            ok & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (depth >= view.near) & (depth <= view.far)
        )
        if not hit.any():
            continue
        pix, c, t, b1, b2 = pix[hit], c[hit], t[hit], b1[hit], b2[hit]
        order = np.lexsort((t, pix))
        pix, c, t, b1, b2 = pix[order], c[order], t[order], b1[order], b2[order]
        firsts = np.r_[True, pix[1:] != pix[:-1]]
        pix, c, t, b1, b2 = pix[firsts], c[firsts], t[firsts], b1[firsts], b2[firsts]
        better = t < best_t[pix]
        pix = pix[better]
        best_t[pix] = t[better]
        best_c[pix] = c[better]
        best_b[pix] = np.stack([b1[better], b2[better]], axis=1)
    return best_c, best_t, best_b[:, 0], best_b[:, 1]


def reference_cell_normals(nodes: np.ndarray, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit cross product of two edges, and which cells are non-degenerate."""
    tri = nodes[cells]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(cr, axis=1)
    ok = length > 0
    return np.divide(cr, length[:, None], out=np.zeros_like(cr), where=ok[:, None]), ok


def reference_node_normals(nodes: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Normalised mean of the adjacent unit cell normals; nodes at one position share it."""
    _, group = np.unique(nodes, axis=0, return_inverse=True)
    group = group.reshape(-1)
    n_groups = int(group.max()) + 1
    unit, ok = reference_cell_normals(nodes, cells)
    acc = np.zeros((n_groups, 3))
    for corner in range(3):
        np.add.at(acc, group[cells[ok, corner]], unit[ok])
    return _unit(acc)[group]


def _view_vectors(view: View, P: np.ndarray) -> np.ndarray:
    """V: unit, from P towards the eye (perspective) or towards the viewer (orthographic)."""
    if view.projection == "orthographic":
        return np.broadcast_to(-camera_basis(view)[2], P.shape)
    return _unit(np.asarray(view.eye, np.float64) - P)


def _shade_surface(
    view: View,
    s: Surface,
    ambient: RGB,
    lights: tuple[Light, ...] | list[Light],
    shading: str,
    cell: np.ndarray,
    b1: np.ndarray,
    b2: np.ndarray,
    P: np.ndarray,
    dirs: np.ndarray,
) -> np.ndarray:
    """I at hit pixels of one surface (cell ids local to it)."""
    tri = s.cells[cell]  # (K, 3) node ids
    bary = np.stack([1.0 - b1 - b2, b1, b2], axis=1)[:, :, None]  # (K, 3, 1)
    unit, _ = reference_cell_normals(s.nodes, s.cells)
    Nc = unit[cell]
    # The side seen: the cell's winding as seen from the eye (its normal against the ray).
    back = np.einsum("ij,ij->i", Nc, dirs) > 0
    sign = np.where(back, -1.0, 1.0)[:, None]
    colors = None if s.node_colors is None else s.node_colors[:, :3]  # RGB (no node alpha)
    m = s.material
    if shading == "flat":
        centre = s.nodes[s.cells].mean(axis=1)[cell]
        C = None if colors is None else np.asarray(colors, np.float64)[tri].mean(axis=1)
        return illuminate(
            centre, sign * Nc, _view_vectors(view, centre), m, ambient, lights, Ca=C, Cd=C
        )
    nn = reference_node_normals(s.nodes, s.cells)
    if shading == "gouraud":
        Vn = _view_vectors(view, s.nodes)
        C = None if colors is None else np.asarray(colors, np.float64)
        front = illuminate(s.nodes, nn, Vn, m, ambient, lights, Ca=C, Cd=C)
        behind = illuminate(s.nodes, -nn, Vn, m, ambient, lights, Ca=C, Cd=C)
        I_f = (front[tri] * bary).sum(axis=1)
        I_b = (behind[tri] * bary).sum(axis=1)
        return np.where(back[:, None], I_b, I_f)
    if shading == "phong":
        N = _unit((nn[tri] * bary).sum(axis=1)) * sign
        C = None if colors is None else (np.asarray(colors, np.float64)[tri] * bary).sum(axis=1)
        return illuminate(P, N, _view_vectors(view, P), m, ambient, lights, Ca=C, Cd=C)
    raise ValueError(f"unknown shading {shading!r}")


def render(
    view: View,
    surfaces: list[Surface] | Surface,
    width: int,
    height: int,
    shading: str,
    lights: tuple[Light, ...] | list[Light],
    ambient: RGB = (1.0, 1.0, 1.0),
    background: RGB = (0.0, 0.0, 0.0),
    output: str = "linear",
) -> ReferenceImage:
    """The reference picture of `surfaces` (world space) seen through `view`; `output`:
    "linear" or "srgb", the pixel encoding (a scene's `Scene.output`)."""
    if isinstance(surfaces, Surface):
        surfaces = [surfaces]
    offsets = np.cumsum([0] + [len(s.cells) for s in surfaces])
    nodes = np.concatenate([s.nodes for s in surfaces]).astype(np.float64)
    node_off = np.cumsum([0] + [len(s.nodes) for s in surfaces])
    cells = np.concatenate(
        [np.asarray(s.cells, np.int64) + node_off[k] for k, s in enumerate(surfaces)]
    )
    cell, t, b1, b2 = cast(view, nodes, cells, width, height)
    origins, dirs = rays(view, width, height)
    I = np.broadcast_to(np.asarray(background, np.float64), (width * height, 3)).copy()
    mesh = np.full(width * height, -1, np.int64)
    for k, s in enumerate(surfaces):
        px = np.nonzero((cell >= offsets[k]) & (cell < offsets[k + 1]))[0]
        if len(px) == 0:
            continue
        mesh[px] = k
        P = origins[px] + t[px, None] * dirs[px]
        I[px] = _shade_surface(
            view, s, ambient, lights, shading, cell[px] - offsets[k], b1[px], b2[px], P, dirs[px]
        )
    return ReferenceImage(
        I=I.reshape(height, width, 3),
        mask=(cell >= 0).reshape(height, width),
        cell=cell.reshape(height, width),
        mesh=mesh.reshape(height, width),
        output=output,
    )


def surfaces_for_scene(scene: Scene) -> list[Surface]:
    """The scene's meshes in world space (read with viewer.geometry, normals not used)."""
    from viewer.geometry.mesh import load_geometry

    out = []
    for spec in scene.meshes:
        m = None if spec.transform.is_identity else spec.transform.matrix()
        g = load_geometry(spec.path, m, use_file_colors=spec.material.file_colors)
        out.append(
            Surface(
                np.asarray(g.nodes, np.float64),
                np.asarray(g.cells, np.int64),
                spec.material,
                g.node_colors,
            )
        )
    return out


# --------------------------------------------------------------------------- comparison


def erode(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    """Pixels whose whole 3x3 neighbourhood is in the mask (one pixel in from its edge)."""
    m = mask.copy()
    for _ in range(steps):
        p = np.pad(m, 1, constant_values=False)
        out = np.ones_like(m)
        for di in range(3):
            for dj in range(3):
                out &= p[di : di + m.shape[0], dj : dj + m.shape[1]]
        m = out
    return m


def pixel_errors(image: np.ndarray, ref: ReferenceImage) -> np.ndarray:
    """Largest channel difference (in 1/255 levels) over the eroded reference coverage."""
    inside = erode(ref.mask)
    d = np.abs(image[..., :3].astype(np.int64) - ref.pixels.astype(np.int64)).max(axis=2)
    return d[inside]


def error_stats(image: np.ndarray, ref: ReferenceImage) -> dict[str, float]:
    """mean, max, share within 2 levels and pixel count of the per-pixel largest difference."""
    e = pixel_errors(image, ref)
    if e.size == 0:
        return {"mean": float("nan"), "max": float("nan"), "within2": float("nan"), "pixels": 0}
    return {
        "mean": float(e.mean()),
        "max": float(e.max()),
        "within2": float((e <= 2).mean()),
        "pixels": int(e.size),
    }


# --------------------------------------------------------------------------- test meshes


def icosphere(
    subdivisions: int, radius: float = 1.0, centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's icosphere: 20 * 4**subdivisions cells, wound outwards."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, np.float64) + np.asarray(centre, np.float64), np.asarray(
        m.faces, np.int64
    )


def torus(
    major: float = 1.0, minor: float = 0.35, n_major: int = 48, n_minor: int = 24
) -> tuple[np.ndarray, np.ndarray]:
    """A parametric torus about z: 2 * n_major * n_minor cells, wound outwards."""
    u = np.arange(n_major) * (2.0 * np.pi / n_major)
    v = np.arange(n_minor) * (2.0 * np.pi / n_minor)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rad = major + minor * np.cos(vv)
    nodes = np.stack([rad * np.cos(uu), rad * np.sin(uu), minor * np.sin(vv)], -1).reshape(-1, 3)
    a = np.arange(n_major)[:, None]
    b = np.arange(n_minor)[None, :]
    an, bn = (a + 1) % n_major, (b + 1) % n_minor

    def idx(i: np.ndarray, j: np.ndarray) -> np.ndarray:
        return np.broadcast_to(i * n_minor + j, (n_major, n_minor)).reshape(-1)

    q00, q10, q11, q01 = idx(a, b), idx(an, b), idx(an, bn), idx(a, bn)
    cells = np.concatenate([np.stack([q00, q10, q11], 1), np.stack([q00, q11, q01], 1)])
    # Wind outwards: the cell normal must point away from the tube's centre line.
    tri = nodes[cells]
    cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    c = tri.mean(axis=1)
    ring = c.copy()
    ring[:, 2] = 0.0
    ring = _unit(ring) * major
    if np.einsum("ij,ij->i", cr, c - ring).mean() < 0:
        cells = cells[:, [0, 2, 1]]
    return nodes, cells


def write_ply(
    path: str | Path,
    nodes: np.ndarray,
    cells: np.ndarray,
    colors: np.ndarray | None = None,
    *,
    single: bool = False,
) -> Path:
    """Binary little-endian PLY with float64 nodes (no precision lost before the renderer;
    `single`: float32, as most tools write them) and, if given, per-node colours as bytes."""
    path = Path(path)
    kind, code = ("float", "<f4") if single else ("double", "<f8")
    props = "".join(f"property {kind} {axis}\n" for axis in "xyz")
    vdtype = [("p", code, (3,))]
    if colors is not None:
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        vdtype.append(("c", "u1", (3,)))
    header = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(nodes)}\n{props}"
        f"element face {len(cells)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    verts = np.zeros(len(nodes), dtype=vdtype)
    verts["p"] = nodes
    if colors is not None:
        verts["c"] = colors
    rec = np.zeros(len(cells), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    rec["n"] = 3
    rec["i"] = cells
    with open(path, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(verts.tobytes())
        f.write(rec.tobytes())
    return path


def write_obj(path: str | Path, nodes: np.ndarray, cells: np.ndarray) -> Path:
    """Plain OBJ (repr precision, 1-based indices)."""
    path = Path(path)
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in np.asarray(nodes, np.float64).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in np.asarray(cells).tolist()]
    path.write_text("\n".join(lines) + "\n")
    return path


def temp_mesh(
    nodes: np.ndarray, cells: np.ndarray, suffix: str = ".ply", folder: str | Path | None = None
) -> Path:
    """Write a mesh to a new temporary PLY or OBJ file (for CLI tests)."""
    fd, name = tempfile.mkstemp(suffix=suffix, dir=folder)
    import os

    os.close(fd)
    return (write_obj if suffix == ".obj" else write_ply)(name, nodes, cells)
