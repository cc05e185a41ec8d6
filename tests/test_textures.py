"""Diffuse textures (issue #14, section 2): OBJ `map_Kd` and glTF `baseColorTexture` give Cd
(and Ca) per point. A generated texture of distinct random texels on a grid of cells under an
orthographic camera (so a pixel centre's UV is linear in its position) is checked pixel by
pixel against a numpy sampling of the same UVs (nearest and bilinear, repeat wrap, texel
centres at (i + 0.5) / W, no mipmaps), for flat (the model at the cell centre's UV),
Gouraud (factor * T(uv) + rest, both interpolated) and Phong (the model at the fragment's UV).
Real files: capsule.obj (+ capsule.mtl, capsule0.jpg) and CesiumMilkTruck.glb, probed at
pixels whose surface point a numpy ray cast finds. Alpha modes; side-file rules.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES
from PIL import Image
from test_materials import encode, glb_json, glb_texture, gltf_instances
from test_materials import write_glb as write_glb_json

from viewer.geometry import materials as file_materials
from viewer.geometry.mesh import load_geometry
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

AMBIENT_ONLY = Material(ka=1.0, kd=0.0, ks=0.0)
SIZE = (96, 64)  # pixels
VIEW_HEIGHT = 1.6  # world units: the view is 2.4 x 1.6
# The grid: NX x NY quads (two cells each, split along the a-c diagonal) over X x Y, UVs
# linear in position over U x V (beyond 0..1: repeat wrap is exercised).
NX, NY = 5, 4
X, Y = (-1.3, 1.3), (-0.9, 0.9)
U, V = (-0.3, 1.4), (-0.2, 1.15)


def decode(c):
    """sRGB-encoded 0..1 -> linear (IEC 61966-2-1)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def checker(w: int = 16, h: int = 8, seed: int = 14, alpha=None) -> np.ndarray:
    """(h, w, 4) uint8 of distinct random texels, row 0 at the top of the image."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    a = np.full((h, w, 1), 255, np.uint8) if alpha is None else alpha[:, :, None]
    return np.concatenate([rgb, a.astype(np.uint8)], axis=2)


# --------------------------------------------------------------------------- sampling


def texel_rows(tex: np.ndarray) -> np.ndarray:
    """The image with row 0 at v = 0 (OBJ's and GL's t = 0 is the image's bottom row)."""
    return tex[::-1].astype(np.float64)


def sample(tex: np.ndarray, uv: np.ndarray, filt: str, srgb: bool = False) -> np.ndarray:
    """T(uv) in 0..1 (RGBA): nearest or bilinear, repeat wrap, texel centres at (i+0.5)/W;
    sRGB-encoded texels decoded to linear before filtering."""
    t = texel_rows(tex) / 255.0
    if srgb:
        t[..., :3] = decode(t[..., :3])
    h, w = t.shape[:2]
    u, v = uv[..., 0] * w, uv[..., 1] * h
    if filt == "nearest":
        return t[np.floor(v).astype(int) % h, np.floor(u).astype(int) % w]
    x, y = u - 0.5, v - 0.5
    i0, j0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - i0)[..., None], (y - j0)[..., None]
    i1, j1 = (i0 + 1) % w, (j0 + 1) % h
    i0, j0 = i0 % w, j0 % h
    top = t[j0, i0] * (1 - fx) + t[j0, i1] * fx
    bottom = t[j1, i0] * (1 - fx) + t[j1, i1] * fx
    return top * (1 - fy) + bottom * fy


def near_texel_edge(tex: np.ndarray, uv: np.ndarray, margin: float = 0.02) -> np.ndarray:
    """Where nearest sampling is ambiguous (within `margin` texels of a texel boundary)."""
    h, w = tex.shape[:2]
    fu, fv = (uv[..., 0] * w) % 1.0, (uv[..., 1] * h) % 1.0
    return (np.minimum(fu, 1 - fu) < margin) | (np.minimum(fv, 1 - fv) < margin)


# --------------------------------------------------------------------------- the grid


def grid():
    """Nodes (N, 3), cells (M, 3) 0-based, UVs (N, 2), normals (N, 3) varying over it."""
    xs, ys = np.linspace(*X, NX + 1), np.linspace(*Y, NY + 1)
    gx, gy = np.meshgrid(xs, ys)  # [j, i]
    nodes = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    uv = np.stack(
        [
            U[0] + (nodes[:, 0] - X[0]) / (X[1] - X[0]) * (U[1] - U[0]),
            V[0] + (nodes[:, 1] - Y[0]) / (Y[1] - Y[0]) * (V[1] - V[0]),
        ],
        1,
    )
    normals = np.stack([0.35 * nodes[:, 0], -0.3 * nodes[:, 1], np.ones(len(nodes))], 1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    cells = []
    for j in range(NY):
        for i in range(NX):
            a, b = j * (NX + 1) + i, j * (NX + 1) + i + 1
            c, d = b + NX + 1, a + NX + 1
            cells += [(a, b, c), (a, c, d)]
    return nodes, np.array(cells), uv, normals


def pixel_centres(size=SIZE, view_height=VIEW_HEIGHT) -> np.ndarray:
    """World (x, y) of each pixel centre, (H, W, 2), row 0 at the top."""
    w, h = size
    vw = view_height * w / h
    x = ((np.arange(w) + 0.5) / w - 0.5) * vw
    y = (0.5 - (np.arange(h) + 0.5) / h) * view_height
    return np.stack(np.meshgrid(x, y), axis=2)


def locate(nodes, cells, xy):
    """Per pixel: its cell (front-most along -z; -1 for none), barycentrics, and its
    distance in pixels from the cell's nearest edge (a numpy rasteriser for the probes)."""
    P = xy.reshape(-1, 2)
    best = np.full(len(P), -1)
    bary = np.zeros((len(P), 3))
    depth = np.full(len(P), -np.inf)
    for k, (a, b, c) in enumerate(cells):
        A, B, C = nodes[a, :2], nodes[b, :2], nodes[c, :2]
        den = (B[1] - C[1]) * (A[0] - C[0]) + (C[0] - B[0]) * (A[1] - C[1])
        if abs(den) < 1e-12:
            continue
        l0 = ((B[1] - C[1]) * (P[:, 0] - C[0]) + (C[0] - B[0]) * (P[:, 1] - C[1])) / den
        l1 = ((C[1] - A[1]) * (P[:, 0] - C[0]) + (A[0] - C[0]) * (P[:, 1] - C[1])) / den
        lam = np.stack([l0, l1, 1 - l0 - l1], 1)
        inside = (lam >= 0).all(axis=1)
        z = lam @ nodes[[a, b, c], 2]
        take = inside & (z > depth)
        best[take], bary[take], depth[take] = k, lam[take], z[take]
    return best.reshape(xy.shape[:2]), bary.reshape(xy.shape[:2] + (3,))


def edge_pixels(nodes, cells, cell, bary, size=SIZE, view_height=VIEW_HEIGHT, margin=0.6):
    """Pixels within `margin` pixels of their cell's edges (which cell covers them is the
    rasteriser's tie rule: flat's one value per cell is not defined there)."""
    px = view_height / size[1]  # world units per pixel
    out = np.ones(cell.shape, bool)
    ok = cell >= 0
    tri = nodes[cells[cell[ok]]][:, :, :2]  # (K, 3, 2)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    lengths = np.stack(
        [np.linalg.norm(tri[:, (k + 2) % 3] - tri[:, (k + 1) % 3], axis=1) for k in range(3)], 1
    )
    heights = area2[:, None] / lengths  # distance of node k from its opposite edge
    dist = (bary[ok] * heights).min(axis=1)
    out[ok] = dist < margin * px
    return out


# --------------------------------------------------------------------------- files


def write_obj(folder: Path, tex: np.ndarray, mtl_extra: str = "", normals: bool = True) -> Path:
    nodes, cells, uv, nrm = grid()
    Image.fromarray(tex, "RGBA").save(folder / "checker.png")
    (folder / "grid.mtl").write_text(
        f"newmtl checker\nKa 1 1 1\nKd 1 1 1\nKs 0.4 0.4 0.4\nNs 8\n{mtl_extra}map_Kd checker.png\n"
    )
    lines = ["mtllib grid.mtl", "usemtl checker"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in nodes]
    lines += [f"vt {u:.9g} {v:.9g}" for u, v in uv]
    if normals:
        lines += [f"vn {a:.9g} {b:.9g} {c:.9g}" for a, b, c in nrm]
        lines += [f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in cells + 1]
    else:
        lines += [f"f {a}/{a} {b}/{b} {c}/{c}" for a, b, c in cells + 1]
    path = folder / "grid.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_ply(folder: Path, tex: np.ndarray) -> Path:
    """The grid as an ASCII PLY with s, t per vertex and `comment TextureFile checker.png`."""
    nodes, cells, uv, _n = grid()
    Image.fromarray(tex, "RGBA").save(folder / "checker.png")
    head = [
        "ply",
        "format ascii 1.0",
        "comment TextureFile checker.png",
        f"element vertex {len(nodes)}",
        *(f"property float {k}" for k in ("x", "y", "z", "s", "t")),
        f"element face {len(cells)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    rows = np.hstack([nodes, uv])
    body = [" ".join(f"{c:.9g}" for c in row) for row in rows]
    body += [f"3 {a} {b} {c}" for a, b, c in cells]
    path = folder / "grid.ply"
    path.write_text("\n".join(head + body) + "\n")
    return path


def write_glb(path: Path, tex: np.ndarray, alpha_mode: str = "OPAQUE") -> Path:
    import trimesh
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    nodes, cells, uv, nrm = grid()
    m = PBRMaterial(
        baseColorTexture=Image.fromarray(tex, "RGBA"),
        baseColorFactor=(255, 255, 255, 255),
        metallicFactor=0.0,
        roughnessFactor=1.0,
        alphaMode=alpha_mode,
        alphaCutoff=0.5 if alpha_mode == "MASK" else None,
    )
    mesh = trimesh.Trimesh(nodes, cells, vertex_normals=nrm, process=False)
    mesh.visual = TextureVisuals(uv=uv, material=m)
    path.write_bytes(trimesh.Scene(mesh).export(file_type="glb"))
    return path


def render(renderer, path, shading, filt, output="linear", material=AMBIENT_ONLY, lights=(),
           background=(0.0, 0.0, 0.0), normals="file", back=False,
           distance=None):  # fmt: skip
    """`distance`: a perspective eye at (0, 0, distance) whose view of the plane z = 0 is
    the orthographic one's (the plane parallel to the image: UVs still linear in pixels)."""
    if distance is None:
        camera = Camera(
            eye=(0.0, 0.0, -5.0 if back else 5.0),
            target=(0.0, 0.0, 0.0),
            projection="orthographic",
            height=VIEW_HEIGHT,
        )
    else:
        fov = 2 * np.degrees(np.arctan(VIEW_HEIGHT / 2 / distance))
        camera = Camera(eye=(0.0, 0.0, distance), target=(0.0, 0.0, 0.0), fov=float(fov))
    s = Scene(
        meshes=(MeshSpec(Path(path), material=material, normals=normals),),
        camera=camera,
        lights=tuple(lights),
        render=Render(
            shading=shading,
            width=SIZE[0],
            height=SIZE[1],
            samples=0,
            output=output,
            texture_filter=filt,
            background=background,
        ),
    )
    return renderer.render(s).astype(np.float64)


def expected_grid(tex, shading, filt, srgb=False, mat=AMBIENT_ONLY, light=None, Cs=(0.4,) * 3,
                  n=8.0, back=False, eye=None):  # fmt: skip
    """The model per pixel on the grid (Ka = Kd = 1: Ca = Cd = T), and the pixels where it is
    defined (off cell edges for flat, off texel edges for nearest). `back`: seen from -z
    (the image mirrored in x), where the side facing the viewer has the normals -N. `eye`:
    a perspective eye on the z axis (V = unit(eye - P) per point), framed like the view."""
    nodes, cells, uv, nrm = grid()
    side = -1.0 if back else 1.0
    nrm = side * nrm
    xy = pixel_centres()
    if back:
        xy = xy * [-1.0, 1.0]  # the camera's right is -x
    cell, bary = locate(nodes, cells, xy)
    assert (cell >= 0).all()  # the grid covers the view
    corners = cells[cell]  # (H, W, 3)
    L = V = None
    if light is not None:
        d, Ii = light
        L = -np.asarray(d, float) / np.linalg.norm(d)
        Ii = np.asarray(Ii, float)
        V = np.array([0.0, 0.0, side])  # orthographic: towards the viewer

    def terms(N, P):
        """(diffuse factor without T, specular) of the light at normals N, points P."""
        if light is None:
            return 0.0, 0.0
        ndl = N @ L
        R = 2 * ndl[..., None] * N - L
        W = V
        if eye is not None:
            W = np.asarray(eye, float) - P
            W = W / np.linalg.norm(W, axis=-1, keepdims=True)
        spec = np.where(ndl > 0, np.maximum((R * W).sum(axis=-1), 0.0) ** n, 0.0)[..., None]
        return (Ii * mat.kd * np.maximum(ndl, 0.0)[..., None], Ii * mat.ks * np.asarray(Cs) * spec)

    ok = np.ones(cell.shape, bool)
    if shading == "flat":
        cuv = uv[cells].mean(axis=1)[cell]  # the cell centre's UV
        T = sample(tex, cuv, filt, srgb)[..., :3]
        centre = nodes[cells].mean(axis=1)[cell]
        diff, spec = terms(np.array([0.0, 0.0, side]), centre)  # planar: cell normal +-z
        I = mat.ka * T + diff * T + spec
        ok &= ~edge_pixels(nodes, cells, cell, bary)
        if filt == "nearest":
            ok &= ~near_texel_edge(tex, cuv)
        return I, ok
    puv = (uv[corners] * bary[..., None]).sum(axis=2)
    T = sample(tex, puv, filt, srgb)[..., :3]
    if filt == "nearest":
        ok &= ~near_texel_edge(tex, puv)
    if shading == "gouraud":
        diff, spec = terms(nrm, nodes)  # per node
        factor = mat.ka + (diff if light is not None else 0.0)
        factor = np.broadcast_to(factor, (len(nrm), 3))
        rest = np.broadcast_to(spec, (len(nrm), 3))
        f = (factor[corners] * bary[..., None]).sum(axis=2)
        r = (rest[corners] * bary[..., None]).sum(axis=2)
        return f * T + r, ok
    N = (nrm[corners] * bary[..., None]).sum(axis=2)
    N /= np.linalg.norm(N, axis=2, keepdims=True)
    P = (nodes[corners] * bary[..., None]).sum(axis=2)
    diff, spec = terms(N, P)
    return mat.ka * T + diff * T + spec, ok


def to_pixel(I, output="linear"):
    c = np.clip(I, 0.0, 1.0)
    return np.round(255.0 * (encode(c) if output == "srgb" else c))


def check(img, I, ok, output="linear", tol=2.0, min_share=0.7):
    want = to_pixel(I, output)
    err = np.abs(img[..., :3] - want).max(axis=2)
    assert ok.mean() >= min_share, ok.mean()  # most pixels were checked
    bad = ok & (err > tol)
    assert not bad.any(), (
        f"{int(bad.sum())} of {int(ok.sum())} pixels off by up to {err[ok].max():.0f}/255, "
        f"first at {tuple(np.argwhere(bad)[0])}"
    )


# --------------------------------------------------------------------------- the checker


def test_numpy_sampler_matches_the_definitions():
    """The reference itself: texel centres give the texel with both filters; halfway between
    two texel centres bilinear gives their mean; UVs wrap."""
    tex = checker(4, 2)
    t = texel_rows(tex) / 255
    centres = np.array([[(0.5 + i) / 4, (0.5 + j) / 2] for j in range(2) for i in range(4)])
    for filt in ("nearest", "linear"):
        assert np.allclose(sample(tex, centres, filt), t.reshape(-1, 4))
        assert np.allclose(sample(tex, centres + 1.0, filt), t.reshape(-1, 4))
    mid = sample(tex, np.array([[1 / 4, 0.25]]), "linear")[0]
    assert np.allclose(mid, (t[0, 0] + t[0, 1]) / 2)
    assert np.allclose(sample(tex, np.array([[0.0, 0.25]]), "linear")[0], (t[0, 0] + t[0, 3]) / 2)


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_obj_checker_is_the_texture(renderer, tmp_path, shading, filt):
    """ka = 1, Ia = 1, kd = ks = 0, no lights: every pixel is T(uv) (flat: T at the cell
    centre's UV), within 2/255 of the numpy sampling."""
    tex = checker()
    img = render(renderer, write_obj(tmp_path, tex), shading, filt)
    I, ok = expected_grid(tex, shading, filt)
    check(img, I, ok, min_share=0.4 if shading == "flat" else 0.7)
    if shading == "flat":  # one colour per cell
        nodes, cells, _uv, _n = grid()
        cell, _b = locate(nodes, cells, pixel_centres())
        for k in np.unique(cell[ok]):
            assert len(np.unique(img[ok & (cell == k)], axis=0)) == 1, k


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_obj_checker_lit(renderer, tmp_path, shading, filt):
    """Under a directional light, with the file's node normals (varying over the grid):
    flat: the model at the cell centre (cell normal, T at its UV); Gouraud: per node
    factor = ka*Ia + Ii*kd*max(N.L, 0) and rest = Ii*ks*Cs*max(V.R, 0)^n interpolated,
    factor * T(uv) + rest; Phong: the model with the interpolated normal and T(uv)."""
    tex = checker()
    mat = Material(ka=0.3, kd=0.8, ks=0.5, n=32.0)  # n: the MTL's Ns = 8
    light = ((0.3, -0.2, -1.0), (0.9, 0.9, 0.9))
    img = render(renderer, write_obj(tmp_path, tex), shading, filt, material=mat,
                 lights=[Light("directional", *light)])  # fmt: skip
    I, ok = expected_grid(tex, shading, filt, mat=mat, light=light)
    check(img, I, ok, min_share=0.4 if shading == "flat" else 0.7)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_obj_checker_lit_from_behind(renderer, tmp_path, shading):
    """The back side (seen from -z, lit from behind): its own illumination with -N
    (Gouraud keeps the front's and the back's factor and rest apart)."""
    tex = checker()
    mat = Material(ka=0.3, kd=0.8, ks=0.5, n=32.0)
    light = ((0.3, -0.2, 1.0), (0.9, 0.9, 0.9))
    img = render(renderer, write_obj(tmp_path, tex), shading, "linear", material=mat,
                 lights=[Light("directional", *light)], back=True)  # fmt: skip
    I, ok = expected_grid(tex, shading, "linear", mat=mat, light=light, back=True)
    check(img, I, ok)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_obj_checker_lit_in_perspective(renderer, tmp_path, shading):
    """A perspective eye 3 units in front (V = unit(E - P) per point, node or pixel)."""
    tex = checker()
    mat = Material(ka=0.2, kd=0.6, ks=0.8, n=32.0)
    light = ((-0.2, 0.1, -1.0), (1.0, 1.0, 1.0))
    img = render(renderer, write_obj(tmp_path, tex), shading, "linear", material=mat,
                 lights=[Light("directional", *light)], distance=3.0)  # fmt: skip
    I, ok = expected_grid(tex, shading, "linear", mat=mat, light=light, eye=(0.0, 0.0, 3.0))
    check(img, I, ok)


@pytest.mark.gpu
def test_each_group_has_its_own_texture(renderer, tmp_path):
    """Two usemtl groups with different map_Kd images: each part samples its own."""
    tex_a, tex_b = checker(seed=1), checker(8, 4, seed=2)
    path = write_obj(tmp_path, tex_a)
    Image.fromarray(tex_b, "RGBA").save(tmp_path / "other.png")
    mtl = (tmp_path / "grid.mtl").read_text()
    (tmp_path / "grid.mtl").write_text(mtl + mtl.replace("checker", "other"))
    lines = path.read_text().splitlines()
    faces = [ln for ln in lines if ln.startswith("f ")]
    rest = [ln for ln in lines if not ln.startswith(("f ", "usemtl"))]
    half = len(faces) // 2  # cells in row order: the bottom half of the grid first
    path.write_text("\n".join(rest + ["usemtl checker", *faces[:half], "usemtl other",
                                       *faces[half:]]) + "\n")  # fmt: skip
    img = render(renderer, path, "phong", "nearest")
    nodes, cells, _uv, _n = grid()
    cell, _b = locate(nodes, cells, pixel_centres())
    lower = cell < half
    for tex, where in ((tex_a, lower), (tex_b, ~lower)):
        I, ok = expected_grid(tex, "phong", "nearest")
        check(img, I, ok & where, min_share=0.3)


@pytest.mark.gpu
def test_texture_rewritten_on_disk_is_read_again(renderer, tmp_path):
    """The same renderer, the texture file replaced: the next render shows the new one."""
    path = write_obj(tmp_path, checker(seed=3))
    render(renderer, path, "phong", "nearest")
    tex = checker(seed=4)
    Image.fromarray(tex, "RGBA").save(tmp_path / "checker.png")
    import os

    st = os.stat(tmp_path / "checker.png")
    os.utime(tmp_path / "checker.png", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    img = render(renderer, path, "phong", "nearest")
    I, ok = expected_grid(tex, "phong", "nearest")
    check(img, I, ok)


def folded_obj(folder: Path, tex: np.ndarray) -> Path:
    """The grid folded along x = 0 (z = 0.8 |x|: a 77-degree crease), UVs as on the grid,
    no vn: normals "auto" split its nodes at the crease, and the UVs must follow."""
    path = write_obj(folder, tex, normals=False)
    out = []
    for ln in path.read_text().splitlines():
        if ln.startswith("v "):
            _v, x, y, _z = ln.split()
            ln = f"v {x} {y} {0.8 * abs(float(x)):.9g}"
        out.append(ln)
    path.write_text("\n".join(out) + "\n")
    return path


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["gouraud", "phong"])
def test_crease_split_nodes_keep_their_uvs(renderer, tmp_path, shading):
    """Ambient only, normals "auto" on a folded grid (nodes split at the crease): the pixel
    is T at the surface point's UV, from a numpy ray cast."""
    tex = checker()
    path = folded_obj(tmp_path, tex)
    geo = load_geometry(path, normals="auto")
    n_before = len(geo.nodes)
    assert len(geo.with_node_normals().nodes) > n_before  # the crease split happened
    img = render(renderer, path, shading, "nearest", normals="auto")
    nodes, cells, uv, _n = grid()
    nodes[:, 2] = 0.8 * np.abs(nodes[:, 0])
    err = probe_render(img, nodes, cells, uv, tex, False, VIEW_HEIGHT, 3)
    assert (err <= 2).all(), np.sort(err)[-10:]


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_glb_checker_srgb_output_gives_the_texel(renderer, tmp_path, shading, filt):
    """glTF's base colour texture is sRGB-encoded: decoded before filtering, the model in
    linear, the pixel encoded again; with nearest filtering the pixel is the texel."""
    tex = checker()
    img = render(renderer, write_glb(tmp_path / "grid.glb", tex), shading, filt, output="srgb")
    I, ok = expected_grid(tex, shading, filt, srgb=True)
    check(img, I, ok, output="srgb", min_share=0.4 if shading == "flat" else 0.7)
    if filt == "nearest" and shading != "flat":
        nodes, cells, uv, _n = grid()
        cell, bary = locate(nodes, cells, pixel_centres())
        puv = (uv[cells[cell]] * bary[..., None]).sum(axis=2)
        raw = sample(tex, puv, "nearest")[..., :3] * 255
        assert np.abs(img - raw)[ok].max() <= 1


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_glb_factor_times_texture_plus_emission(renderer, tmp_path, shading):
    """Cd = Ca = baseColorFactor * decode(T), Ie = emissiveFactor: with ka = 1 and no lights
    the pixel is encode(factor * decode(T) + Ie)."""
    tex = checker()
    j, binary = glb_json(write_glb(tmp_path / "grid.glb", tex))
    factor, emissive = [0.5, 1.0, 0.25], [0.0, 0.02, 0.1]
    j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [*factor, 1.0]
    j["materials"][0]["emissiveFactor"] = emissive
    path = write_glb_json(tmp_path / "tinted.glb", j, binary)
    img = render(renderer, path, shading, "nearest", output="srgb")
    I, ok = expected_grid(tex, shading, "nearest", srgb=True)
    check(img, I * factor + emissive, ok, output="srgb", min_share=0.4)


@pytest.mark.gpu
def test_gltf_with_an_external_image(renderer, tmp_path):
    """A .gltf with its buffer and PNG beside it: drawn as the GLB is (output "auto" is
    srgb for .gltf too)."""
    import trimesh

    tex = checker()
    glb = trimesh.load(write_glb(tmp_path / "grid.glb", tex), process=False)
    for name, data in glb.export(file_type="gltf").items():
        (tmp_path / name).write_bytes(data)
    path = tmp_path / "model.gltf"
    j = json.loads(path.read_text())
    j["images"] = [{"uri": "checker.png"}]  # the image as its own file (trimesh embeds it)
    path.write_text(json.dumps(j))
    Image.fromarray(tex, "RGBA").save(tmp_path / "checker.png")
    (tmp_path / "grid.glb").unlink()
    img = render(renderer, path, "phong", "nearest", output="auto")
    I, ok = expected_grid(tex, "phong", "nearest", srgb=True)
    check(img, I, ok, output="srgb")


@pytest.mark.gpu
def test_gltf_image_outside_its_folder_is_not_read(renderer, tmp_path, caplog):
    """images[0].uri = "../checker.png": one warning line naming it; the part is drawn with
    its baseColorFactor (white here), not black."""
    import trimesh

    inner = tmp_path / "inner"
    inner.mkdir()
    tex = checker()
    glb = trimesh.load(write_glb(tmp_path / "grid.glb", tex), process=False)
    for name, data in glb.export(file_type="gltf").items():
        (inner / name).write_bytes(data)
    path = inner / "model.gltf"
    j = json.loads(path.read_text())
    j["images"] = [{"uri": "../checker.png"}]
    path.write_text(json.dumps(j))
    Image.fromarray(tex, "RGBA").save(tmp_path / "checker.png")
    with caplog.at_level(logging.WARNING, logger="viewer"):
        geo = load_geometry(path)
    lines = [r.getMessage() for r in caplog.records]
    assert not geo.textured
    assert len([m for m in lines if "checker.png" in m]) == 1, lines
    img = render(renderer, path, "phong", "nearest", output="srgb")
    assert (img == 255).all()


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
def test_glb_checker_linear_output_gives_the_decoded_texel(renderer, tmp_path, filt):
    """Output linear: the pixel is the model's value, Cd = decode(texel)."""
    tex = checker()
    img = render(renderer, write_glb(tmp_path / "grid.glb", tex), "phong", filt, output="linear")
    I, ok = expected_grid(tex, "phong", filt, srgb=True)
    check(img, I, ok, output="linear")


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
def test_ply_texture_file_is_the_texture(renderer, tmp_path, filt):
    """PLY `comment TextureFile`: the texture alone gives Ca = Cd = T."""
    tex = checker()
    img = render(renderer, write_ply(tmp_path, tex), "phong", filt, normals="auto")
    I, ok = expected_grid(tex, "phong", filt)
    check(img, I, ok)


@pytest.mark.gpu
@pytest.mark.parametrize("name", ["textures/checker.png", "textures/my checker.png"])
def test_map_kd_in_a_subfolder(renderer, tmp_path, name):
    """map_Kd naming a file below the mesh's folder (a space in its name too) is drawn."""
    tex = checker()
    path = write_obj(tmp_path, tex)
    (tmp_path / "textures").mkdir()
    (tmp_path / "checker.png").rename(tmp_path / name)
    mtl = (tmp_path / "grid.mtl").read_text()
    (tmp_path / "grid.mtl").write_text(mtl.replace("map_Kd checker.png", f"map_Kd {name}"))
    img = render(renderer, path, "phong", "nearest")
    I, ok = expected_grid(tex, "phong", "nearest")
    check(img, I, ok)


@pytest.mark.gpu
def test_map_kd_with_options(renderer, tmp_path):
    """`map_Kd -s 1 1 1 checker.png` (an identity scale, as exporters write it): drawn."""
    tex = checker()
    path = write_obj(tmp_path, tex)
    mtl = (tmp_path / "grid.mtl").read_text()
    (tmp_path / "grid.mtl").write_text(mtl.replace("map_Kd ", "map_Kd -s 1 1 1 "))
    img = render(renderer, path, "phong", "nearest")
    I, ok = expected_grid(tex, "phong", "nearest")
    check(img, I, ok)


@pytest.mark.gpu
def test_obj_texture_times_its_colours(renderer, tmp_path):
    """map_Kd multiplies Ka (and Kd): Ka = (0.5, 1, 0.25) gives Ka * T."""
    tex = checker()
    path = write_obj(tmp_path, tex)
    mtl = (tmp_path / "grid.mtl").read_text().replace("Ka 1 1 1", "Ka 0.5 1 0.25")
    (tmp_path / "grid.mtl").write_text(mtl)
    img = render(renderer, path, "phong", "nearest")
    I, ok = expected_grid(tex, "phong", "nearest")
    check(img, I * [0.5, 1.0, 0.25], ok)


@pytest.mark.gpu
def test_file_colors_false_draws_no_texture(renderer, tmp_path):
    mat = Material(ka=1.0, kd=0.0, ks=0.0, ambient_color=(0.2, 0.4, 0.6), file_colors=False)
    img = render(renderer, write_obj(tmp_path, checker()), "phong", "linear", material=mat)
    assert np.abs(img - [51, 102, 153]).max() <= 1


# --------------------------------------------------------------------------- alpha


def alpha_checker() -> np.ndarray:
    """Texel alphas around the cutoff 0.5: 0, 100, 127 are below it, 128, 200, 255 are not."""
    h, w = 8, 16
    levels = np.array([0, 100, 127, 128, 200, 255])
    i, j = np.meshgrid(np.arange(w), np.arange(h))
    return checker(w, h, seed=5, alpha=levels[(i + 2 * j) % len(levels)])


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_alpha_mask_shows_the_background(renderer, tmp_path, shading):
    """alphaMode MASK, cutoff 0.5: where T.a < 0.5 (flat: at the cell centre's UV) the
    background shows, elsewhere the texel (sRGB output, nearest)."""
    tex = alpha_checker()
    bg = (0.0, 1.0, 1.0)
    path = write_glb(tmp_path / "mask.glb", tex, "MASK")
    img = render(renderer, path, shading, "nearest", output="srgb", background=bg)
    I, ok = expected_grid(tex, shading, "nearest", srgb=True)
    nodes, cells, uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    at = uv[cells].mean(axis=1)[cell] if shading == "flat" else (
        (uv[cells[cell]] * bary[..., None]).sum(axis=2))  # fmt: skip
    masked = sample(tex, at, "nearest")[..., 3] < 0.5
    assert 0.2 < masked[ok].mean() < 0.8
    check(img, I, ok & ~masked, output="srgb", min_share=0.15)
    assert np.array_equal(np.unique(img[ok & masked], axis=0), [[0, 255, 255]])


@pytest.mark.gpu
def test_alpha_mask_cutoff_is_on_texel_alpha_times_the_factors(renderer, tmp_path):
    """baseColorFactor alpha 128/255 halves the texel's: only alpha 255 reaches the cutoff."""
    tex = alpha_checker()
    j, binary = glb_json(write_glb(tmp_path / "mask.glb", tex, "MASK"))
    j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1.0, 1.0, 1.0, 128 / 255]
    path = write_glb_json(tmp_path / "half.glb", j, binary)
    img = render(renderer, path, "phong", "nearest", output="srgb", background=(0.0, 1.0, 1.0))
    I, ok = expected_grid(tex, "phong", "nearest", srgb=True)
    nodes, cells, uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    alpha = sample(tex, (uv[cells[cell]] * bary[..., None]).sum(axis=2), "nearest")[..., 3]
    kept = alpha * (128 / 255) >= 0.5
    assert 0.05 < kept[ok].mean() < 0.5
    check(img, I, ok & kept, output="srgb", min_share=0.05)
    assert np.array_equal(np.unique(img[ok & ~kept], axis=0), [[0, 255, 255]])


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_alpha_blend_blends_texel_alpha_times_the_factor(renderer, tmp_path, capfd, shading):
    """alphaMode BLEND: the texel's alpha (flat: at the cell centre's UV) times
    baseColorFactor's alpha 0.8 is the surface's opacity; the texel is blended over the
    background on linear values, then sRGB-encoded (numpy: a*I + (1-a)*decode(bg)). No
    warning any more."""
    tex = alpha_checker()
    j, binary = glb_json(write_glb(tmp_path / "blend.glb", tex, "BLEND"))
    j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [1.0, 1.0, 1.0, 0.8]
    path = write_glb_json(tmp_path / "blend8.glb", j, binary)
    capfd.readouterr()
    bg = (0.0, 1.0, 0.5)
    img = render(renderer, path, shading, "nearest", output="srgb", background=bg)
    assert capfd.readouterr().err.strip() == ""
    I, ok = expected_grid(tex, shading, "nearest", srgb=True)
    nodes, cells, uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    at = uv[cells].mean(axis=1)[cell] if shading == "flat" else (
        (uv[cells[cell]] * bary[..., None]).sum(axis=2))  # fmt: skip
    a = 0.8 * sample(tex, at, "nearest")[..., 3:4]
    assert a.min() == 0.0 and a.max() == 0.8  # from none to the factor
    blended = a * np.clip(I, 0.0, 1.0) + (1.0 - a) * decode(bg)
    check(img, blended, ok, output="srgb", min_share=0.5)
    # Blending the encoded values instead is visibly different where a is in between.
    wrong = a * encode(np.clip(I, 0.0, 1.0)) + (1.0 - a) * np.asarray(bg)
    mid = ok[..., None] & (a > 0.2) & (a < 0.7)
    assert np.abs(np.round(255 * wrong) - to_pixel(blended, "srgb"))[mid[..., 0]].max() > 8


# --------------------------------------------------------------------------- real files


def probe_surface(nodes, cells, uv, xy):
    """Ray-cast probes along -z (nodes in camera coordinates, z towards the eye): pixel
    centres `xy` (K, 2) -> (hit, uv, ok), ok off cell edges, nearly edge-on cells and
    near-coincident surfaces."""
    tri = nodes[cells]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    n = np.cross(e1, e2)
    nz = n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
    den = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    good = np.abs(den) > 1e-14
    den = np.where(good, den, 1.0)
    hits, uvs, oks = [], [], []
    for p in xy:
        d = p[None, :] - tri[:, 0, :2]
        b1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / den
        b2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / den
        b0 = 1 - b1 - b2
        inside = good & (b0 >= 0) & (b1 >= 0) & (b2 >= 0)
        hits.append(bool(inside.any()))
        if not hits[-1]:
            uvs.append((0.0, 0.0))
            oks.append(True)
            continue
        z = np.where(inside, b0 * tri[:, 0, 2] + b1 * tri[:, 1, 2] + b2 * tri[:, 2, 2], -np.inf)
        k = int(np.argmax(z))
        second = np.sort(z)[-2] if inside.sum() > 1 else -np.inf
        lam = np.array([b0[k], b1[k], b2[k]])
        uvs.append(lam @ uv[cells[k]])
        oks.append(lam.min() > 0.05 and abs(nz[k]) > 0.3 and z[k] - second > 1e-3 * np.ptp(nodes))
    return np.array(hits), np.array(uvs), np.array(oks)


def probe_render(img, cam_nodes, cells, uv, tex, srgb, view_height, seed, count=400):
    """`count` random pixels of `img` against the numpy ray cast (`cam_nodes`: the nodes in
    camera coordinates, x right, y up, z towards the eye) and nearest sampling of `tex` (v
    up). Returns the probes' errors in 1/255 where the probe is well defined."""
    h, w = img.shape[:2]
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(0, h, count), rng.integers(0, w, count)
    vw = view_height * w / h
    xy = np.stack([((cols + 0.5) / w - 0.5) * vw, (0.5 - (rows + 0.5) / h) * view_height], 1)
    finite = np.isfinite(uv).all(axis=1)
    hit, puv, ok = probe_surface(cam_nodes, cells, np.nan_to_num(uv), xy)
    got = img[rows, cols, :3].astype(float)
    assert hit.mean() > 0.1
    # No surface: the background (but where the silhouette crosses the pixel's centre).
    if not hit.all():
        assert (got[~hit] == 0).all(axis=1).mean() > 0.95
    # Probes on an untextured part (NaN UVs there) are not about the texture.
    _h, raw, _o = probe_surface(cam_nodes, cells, np.where(finite[:, None], uv, np.nan), xy)
    ok &= hit & np.isfinite(raw).all(axis=1) & ~near_texel_edge(tex, puv, 0.1)
    want = to_pixel(sample(tex, puv, "nearest", srgb=srgb)[:, :3], "srgb" if srgb else "linear")
    err = np.abs(got - want).max(axis=1)[ok]
    assert ok.sum() > 30, int(ok.sum())
    return err


def side_view(eye, up, height):
    return Camera(eye=eye, target=(0.0, 0.0, 0.0), up=up, projection="orthographic",
                  height=height)  # fmt: skip


@pytest.mark.gpu
def test_capsule_shows_its_texture(renderer, caplog):
    """capsule.obj with capsule.mtl's map_Kd capsule0.jpg (Ka = 1), seen from +x, ambient
    only: the pixel is T at the surface point's UV (Phong); flat shows the texture's spread."""
    path = MESHES / "capsule.obj"
    with caplog.at_level(logging.WARNING, logger="viewer"):
        geo = load_geometry(path)
    assert not [r for r in caplog.records if "texture" in r.getMessage()]
    assert geo.textured
    import trimesh

    mesh = trimesh.load(path, process=False)
    nodes, cells = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    uv = np.asarray(mesh.visual.uv, float)
    tex = np.asarray(Image.open(MESHES / "capsule0.jpg").convert("RGBA"))
    vh = 2.2 * float(np.abs(nodes).max())
    cam = side_view((10.0, 0.0, 0.0), (0.0, 1.0, 0.0), vh)  # right = -z, up = +y
    imgs = {}
    for shading in ("flat", "phong"):
        imgs[shading] = renderer.render(
            Scene(
                meshes=(MeshSpec(path, material=AMBIENT_ONLY),),
                camera=cam,
                lights=(),
                render=Render(
                    shading=shading,
                    width=160,
                    height=160,
                    samples=0,
                    output="linear",
                    texture_filter="nearest",
                ),  # fmt: skip
            )
        )
        covered = imgs[shading].max(axis=2) > 0
        assert covered.mean() > 0.1
        spread = imgs[shading][covered].std(axis=0).mean()
        assert spread > 0.5 * tex[..., :3].std(axis=(0, 1)).mean()  # not one colour
    cam_nodes = np.stack([-nodes[:, 2], nodes[:, 1], nodes[:, 0]], 1)
    err = probe_render(imgs["phong"], cam_nodes, cells, uv, tex, False, vh, 1)
    assert (err <= 2).mean() > 0.9, np.sort(err)[-10:]


@pytest.mark.gpu
def test_truck_shows_its_texture(renderer):
    """CesiumMilkTruck.glb from the side, ambient only, sRGB output (glTF's): where a probe's
    ray hits the body or a wheel the pixel is the texel at its UV."""
    path = MESHES / "CesiumMilkTruck.glb"
    inst = gltf_instances(path)
    textured = [i for i in inst if i["uv"] is not None]
    tex = glb_texture(path, textured[0]["material"])  # body and wheels share one image
    offset, nodes, cells, uv = 0, [], [], []
    for i in inst:  # the untextured glass and trim occlude: they stay in, with NaN UVs
        nodes.append(i["pos"])
        cells.append(i["cells"] + offset)
        if i["uv"] is None:
            uv.append(np.full((len(i["pos"]), 2), np.nan))
        else:  # glTF's UV origin is the image's top left: v up is 1 - v
            uv.append(np.stack([i["uv"][:, 0], 1.0 - i["uv"][:, 1]], 1))
        offset += len(i["pos"])
    nodes, cells, uv = np.concatenate(nodes), np.concatenate(cells), np.concatenate(uv)
    centre = (nodes.min(axis=0) + nodes.max(axis=0)) / 2
    vh = 1.1 * float(np.ptp(nodes, axis=0).max())
    img = renderer.render(
        Scene(
            meshes=(MeshSpec(path, material=AMBIENT_ONLY),),
            camera=Camera(
                eye=tuple(centre + [0, 0, 10]),
                target=tuple(centre),
                projection="orthographic",
                height=vh,
            ),  # fmt: skip
            lights=(),
            render=Render(
                shading="phong",
                width=200,
                height=200,
                samples=0,
                output="srgb",
                texture_filter="nearest",
            ),  # fmt: skip
        )
    )
    err = probe_render(img, nodes - centre, cells, uv, tex, True, vh, 2)
    assert (err <= 2).mean() > 0.9, np.sort(err)[-10:]


# --------------------------------------------------------------------------- side files


def test_texture_outside_the_mesh_folder_is_not_read(renderer, tmp_path, caplog):
    """map_Kd ../checker.png: not read (one warning line naming it); the mesh is drawn
    with its MTL colours (Ka), not black."""
    inner = tmp_path / "inner"
    inner.mkdir()
    path = write_obj(inner, checker())
    (inner / "checker.png").rename(tmp_path / "checker.png")
    mtl = (inner / "grid.mtl").read_text().replace("Ka 1 1 1", "Ka 0.2 0.4 0.6")
    (inner / "grid.mtl").write_text(mtl.replace("map_Kd checker.png", "map_Kd ../checker.png"))
    with caplog.at_level(logging.WARNING, logger="viewer"):
        geo = load_geometry(path)
    lines = [r.getMessage() for r in caplog.records]
    img = render(renderer, path, "phong", "linear")
    assert not geo.textured
    about = [m for m in lines if "checker.png" in m]
    assert len(about) == 1, lines
    assert "\n" not in about[0]
    assert np.abs(img - [51, 102, 153]).max() <= 1


def test_texture_over_the_size_limit_is_not_drawn(renderer, tmp_path, caplog, monkeypatch):
    """A texture beyond MAX_TEXTURE_PIXELS (patched down to 100 here): one warning, drawn
    without it (its Ka)."""
    monkeypatch.setattr(file_materials, "MAX_TEXTURE_PIXELS", 100)
    path = write_obj(tmp_path, checker())  # 16 x 8 = 128 pixels
    mtl = (tmp_path / "grid.mtl").read_text().replace("Ka 1 1 1", "Ka 0.2 0.4 0.6")
    (tmp_path / "grid.mtl").write_text(mtl)
    with caplog.at_level(logging.WARNING, logger="viewer"):
        img = render(renderer, path, "phong", "linear")
    lines = [r.getMessage() for r in caplog.records if "texture" in r.getMessage()]
    assert len(lines) == 1 and "16 x 8" in lines[0], lines
    assert np.abs(img - [51, 102, 153]).max() <= 1
