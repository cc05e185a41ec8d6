"""Stiff and extreme cases, rendered: every image is checked for non-finite pixels (the
renderer's debug switch paints them magenta) and against independent expected values
(viewer/model.py evaluated on exact surfaces, or the same scene posed so the answer is known).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from datapaths import MESHES

from viewer.checking import model
from viewer.errors import SceneError, ViewerError
from viewer.rendering.frame import resolve_frame
from viewer.scene.spec import Light, Material, parse_scene

METHODS = ("flat", "gouraud", "phong")
W, H = 96, 72
MAT = Material()


# --------------------------------------------------------------------------- helpers


def magenta(img: np.ndarray) -> int:
    return int(((img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 255)).sum())


def covered(img: np.ndarray) -> np.ndarray:
    return img[..., :3].max(axis=2) > 0


def write_obj(path: Path, nodes, faces) -> Path:
    lines = ["v " + " ".join(repr(float(x)) for x in v) for v in np.asarray(nodes).tolist()]
    lines += ["f " + " ".join(str(int(i) + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def grid(n: int, z=lambda x, y: 0.0 * x):
    """An n x n grid over [-1, 1]^2 (z = f(x, y)), cells wound counter-clockwise from +z."""
    x, y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    nodes = np.stack([x.ravel(), y.ravel(), z(x.ravel(), y.ravel())], axis=1)
    cells = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = i + n * j, i + 1 + n * j, i + 1 + n * (j + 1), i + n * (j + 1)
            cells += [[a, b, c], [a, c, d]]
    return nodes, np.array(cells)


def sphere_obj(path: Path, subdivisions: int = 3, offset=(0.0, 0.0, 0.0), scale: float = 1.0):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return write_obj(path, s.vertices * scale + np.asarray(offset), s.faces), s


def scene(
    mesh: Path | list[dict],
    *,
    lights=None,
    camera=None,
    material=None,
    render=None,
    ambient=None,
    transform=None,
    normals=None,
):
    meshes = mesh if isinstance(mesh, list) else [{"path": str(mesh)}]
    for m in meshes:
        if material is not None:
            m.setdefault("material", material)
        if transform is not None:
            m.setdefault("transform", transform)
        if normals is not None:
            m.setdefault("normals", normals)
    d: dict = {
        "mesh": meshes,
        "render": {
            "width": W,
            "height": H,
            "samples": 0,
            "debug_nonfinite": True,
            **(render or {}),
        },
    }
    if lights is not None:
        d["light"] = lights
    if camera is not None:
        d["camera"] = camera
    if ambient is not None:
        d["ambient"] = {"intensity": ambient}
    return parse_scene(d, "stiff.toml", Path("/"))


def render(renderer, sc, method: str) -> np.ndarray:
    img = renderer.render(sc, shading=method)
    assert magenta(img) == 0, f"{method}: {magenta(img)} non-finite pixels"
    return img


ORTHO = {
    "eye": [0, 0, 3],
    "target": [0, 0, 0],
    "up": [0, 1, 0],
    "projection": "orthographic",
    "height": 1.4,
}


def ortho_points(height: float = 1.4) -> np.ndarray:
    """World (x, y) of each pixel centre under ORTHO (row 0 at the top)."""
    w = height * W / H
    x = ((np.arange(W) + 0.5) / W - 0.5) * w
    y = (0.5 - (np.arange(H) + 0.5) / H) * height
    X, Y = np.meshgrid(x, y)
    return np.stack([X, Y, np.zeros_like(X)], axis=-1)


def mat(**kw) -> Material:
    return Material(**{**MAT.__dict__, **kw})


def mat_toml(m: Material) -> dict:
    keys = m.__dict__.items()  # `given` records which keys a scene set: not a key itself
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in keys if k != "given"}


def lights_of(toml_lights: list[dict]) -> list[Light]:
    out = []
    for t in toml_lights:
        kind = t.get("type", "directional")
        vec = t["direction"] if kind == "directional" else t["position"]
        out.append(Light(kind, tuple(vec), tuple(t.get("intensity", (1.0, 1.0, 1.0)))))
    return out


def interpolate_on_quad_cells(nodes, cells, node_values, pts) -> np.ndarray:
    """Per pixel: barycentric interpolation (in the z = 0 plane) of node values over cells."""
    out = np.full(pts.shape[:2] + (3,), np.nan)
    P = pts[..., :2]
    for c in cells:
        a, b, d = nodes[c, :2]
        T = np.array([b - a, d - a]).T
        lam = np.linalg.solve(T, (P - a).reshape(-1, 2).T).T.reshape(P.shape)
        l1, l2 = lam[..., 0], lam[..., 1]
        l0 = 1 - l1 - l2
        inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
        v = (
            l0[..., None] * node_values[c[0]]
            + l1[..., None] * node_values[c[1]]
            + l2[..., None] * node_values[c[2]]
        )
        out[inside] = v[inside]
    return out


def assert_close(img, expected, where, tol: int = 1, share: float = 1.0, what: str = ""):
    d = np.abs(img[..., :3].astype(int) - expected.astype(int)).max(axis=2)[where]
    ok = (d <= tol).mean()
    assert ok >= share, f"{what}: {ok:.4f} of pixels within {tol} (max diff {d.max()})"


# --------------------------------------------------------------------------- shading maths


@pytest.fixture
def quad(tmp_path):
    nodes, cells = grid(2)
    return write_obj(tmp_path / "quad.obj", nodes, cells), nodes, cells


def _flat_quad_expected(m: Material, lights, ambient=(1.0, 1.0, 1.0), N=(0.0, 0.0, 1.0)):
    P = ortho_points()
    I = model.illuminate(
        P, np.broadcast_to(N, P.shape), np.broadcast_to((0, 0, 1.0), P.shape), m, ambient, lights
    )
    return model.to_pixels(I)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("case", ["front", "grazing", "behind"])
def test_specular_exponent_zero(renderer, tmp_path, method, case):
    """n = 0: the factor max(V.R,0)^0 is 1 wherever N.L > 0, also where V.R < 0 (pow(0,0) is
    0 at run time), and the specular term is 0 where N.L <= 0. A tilted plane, so that V
    (orthographic, +z) differs from N and V.R < 0 happens with N.L > 0."""
    nodes, cells, normal = _tilted_plane(3)
    path = write_obj(tmp_path / "tilted.obj", nodes, cells)
    d = {"front": (-normal).tolist(), "grazing": [0, 0.62, -0.84], "behind": normal.tolist()}[case]
    m = mat(n=0.0, ks=0.3, kd=0.4)
    light = [{"type": "directional", "direction": d}]
    img = render(renderer, scene(path, lights=light, camera=ORTHO, material=mat_toml(m)), method)
    expected = _flat_quad_expected(m, lights_of(light), N=normal)
    L = -np.asarray(d) / np.linalg.norm(d)
    R = 2 * (normal @ L) * normal - L
    if case == "grazing":
        assert normal @ L > 0 and R[2] < 0  # lit, and V.R < 0: the factor is still 1
    cov = covered(img)
    assert cov.mean() > 0.5
    assert_close(img, expected, cov, what=f"{method} {case}")
    if case == "behind":
        assert (img[cov] == model.to_pixels(m.ka * np.asarray(m.ambient_color))).all()


def _perspective_plane_points(eye_z: float, fov: float) -> np.ndarray:
    """Where each pixel's ray through its centre meets the plane z = 0 (exact, float64)."""
    t = math.tan(math.radians(fov) / 2)
    x = (2 * (np.arange(W) + 0.5) / W - 1) * t * W / H
    y = (1 - 2 * (np.arange(H) + 0.5) / H) * t
    X, Y = np.meshgrid(x, y)
    return np.stack([X * eye_z, Y * eye_z, np.zeros_like(X)], axis=-1)


def test_huge_exponent_gives_a_tiny_finite_highlight(renderer, tmp_path):
    """n = 1e4: pow(x, 1e4) of x near 1 is a few pixels wide and finite; Phong against the
    model per pixel, flat against the model at each cell centre."""
    nodes, cells = grid(2)
    path = write_obj(tmp_path / "q.obj", nodes, cells)
    m = mat(n=1e4, ks=0.8, kd=0.3)
    light = [{"type": "directional", "direction": [0, 0, -1]}]
    cam = {"eye": [0, 0, 3], "target": [0, 0, 0], "up": [0, 1, 0], "fov": 20}
    sc = scene(
        path, lights=light, camera=cam, material=mat_toml(m), render={"width": W, "height": H}
    )
    P = _perspective_plane_points(3.0, 20)
    V = np.array([0, 0, 3.0]) - P
    V /= np.linalg.norm(V, axis=-1, keepdims=True)
    N = np.broadcast_to((0, 0, 1.0), P.shape)
    I = model.illuminate(P, N, V, m, (1, 1, 1), lights_of(light))
    expected = model.to_pixels(I)
    img = render(renderer, sc, "phong")
    assert_close(img, expected, np.ones((H, W), bool), tol=2, what="phong n=1e4")
    diffuse_only = model.to_pixels(
        model.illuminate(P, N, V, mat(ks=0.0, kd=0.3), (1, 1, 1), lights_of(light))
    )
    hot_model = (expected.astype(int) - diffuse_only > 2).any(axis=2)
    hot = (img.astype(int) - diffuse_only > 2).any(axis=2)
    assert 0 < hot_model.sum() < 0.05 * H * W  # tiny, but there
    assert abs(int(hot.sum()) - int(hot_model.sum())) <= max(2, 0.1 * hot_model.sum())
    centre = img[H // 2 - 1 : H // 2 + 1, W // 2 - 1 : W // 2 + 1].astype(int)
    assert (centre[..., 1] - diffuse_only[H // 2, W // 2, 1] > 150).all()  # R = V: ks fully
    # flat: once per cell at its centre, far from the highlight (both centres alike here)
    flat = render(renderer, sc, "flat")
    for c in cells:
        centre = nodes[c].mean(axis=0)
        v = np.array([0, 0, 3.0]) - centre
        e = model.to_pixels(
            model.illuminate(
                centre, np.array([0, 0, 1.0]), v / np.linalg.norm(v), m, (1, 1, 1), lights_of(light)
            )
        )
        assert (np.abs(flat.astype(int) - e).max(axis=2) <= 1).all()


@pytest.mark.parametrize("method", METHODS)
def test_point_light_exactly_on_a_surface_node(renderer, tmp_path, method):
    """L = 0 at that node: the light contributes nothing there (not NaN), and nothing
    elsewhere on a convex surface (it lies below every other tangent plane)."""
    path, s = sphere_obj(tmp_path / "s.obj", 3)
    top = s.vertices[np.argmax(s.vertices[:, 2])]  # the node facing the eye
    light = [{"type": "point", "position": top.tolist(), "intensity": [1, 1, 1]}]
    cam = {"eye": [0, 0, 4], "target": [0, 0, 0], "up": [0, 1, 0], "fov": 40}
    img = render(renderer, scene(path, lights=light, camera=cam), method)
    ambient = model.to_pixels(
        model.illuminate(
            top, np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), MAT, (1, 1, 1), lights_of(light)
        )
    )
    assert (ambient == model.to_pixels(MAT.ka * np.asarray(MAT.ambient_color))).all()
    cov = covered(img)
    assert cov.mean() > 0.2
    off = (np.abs(img.astype(int) - ambient).max(axis=2) > 1) & cov
    if method == "phong":
        # Per pixel, P lies on the cells' chords around the node and N is interpolated, so
        # the light is just above a few pixels' tangent planes: only around the node itself.
        rows, cols = np.nonzero(off)
        assert off.mean() < 0.02 and (np.hypot(rows - H / 2, cols - W / 2) < 8).all()
    else:
        assert not off.any(), f"{method}: {off.sum()} pixels lit by the light on the surface"


def _tilted_plane(n: int = 5):
    """A plane through the origin with unit normal (0, 0.6, 0.8), as a grid."""
    nodes, cells = grid(n)
    nodes[:, 2] = -0.75 * nodes[:, 1]  # 0.6 y + 0.8 z = 0
    return nodes, cells, np.array([0.0, 0.6, 0.8])


def _ply_with_normals(path: Path, nodes, cells, normals) -> Path:
    head = (
        f"ply\nformat binary_little_endian 1.0\nelement vertex {len(nodes)}\n"
        + "".join(f"property float {a}\n" for a in ("x", "y", "z", "nx", "ny", "nz"))
        + f"element face {len(cells)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    body = np.hstack([nodes, normals]).astype("<f4").tobytes()
    for c in cells:
        body += b"\x03" + np.asarray(c, "<i4").tobytes()
    path.write_bytes(head.encode() + body)
    return path


@pytest.mark.parametrize("method", ["gouraud", "phong"])
def test_zero_denormal_and_nan_file_normals(renderer, tmp_path, method):
    """normals = "file" with zero, denormal (1e-40), tiny (1e-20: +inf once normalised on a
    GPU) and NaN normals: normalised in float64 or replaced by computed ones; the plane is
    lit with its true normal everywhere (a +z fallback would be visibly wrong here)."""
    nodes, cells, normal = _tilted_plane(5)
    fn = np.tile(normal, (len(nodes), 1))
    fn[0:5] = 0.0
    fn[5:10] *= 1e-40
    fn[10:15] *= 1e-20
    fn[15:20] = np.nan
    path = _ply_with_normals(tmp_path / "n.ply", nodes, cells, fn)
    light = [{"type": "directional", "direction": [-0.3, -0.5, -1.0]}]
    img = render(renderer, scene(path, lights=light, camera=ORTHO, normals="file"), method)
    expected = _flat_quad_expected(MAT, lights_of(light), N=normal)
    cov = covered(img)
    assert cov.mean() > 0.5
    assert_close(img, expected, cov, tol=1, what=method)


@pytest.mark.parametrize("method", METHODS)
def test_intensities_above_one_saturate_per_channel(renderer, quad, method):
    path, _, _ = quad
    light = [{"type": "directional", "direction": [0.2, -0.1, -1], "intensity": [3.0, 0.4, 0.0]}]
    m = mat(ks=0.2)
    img = render(
        renderer,
        scene(path, lights=light, camera=ORTHO, material=mat_toml(m), ambient=[2.0, 0.0, 0.0]),
        method,
    )
    expected = _flat_quad_expected(m, lights_of(light), ambient=(2.0, 0.0, 0.0))
    assert expected[0, 0, 0] == 255 and 0 < expected[0, 0, 1] < 255 and expected[0, 0, 2] == 0
    assert_close(img, expected, covered(img) | True, what=method)


def test_gouraud_interpolates_unclamped_and_clamps_per_pixel(renderer, quad):
    """Node values above 1 are interpolated as they are; only the pixel is clamped."""
    path, nodes, cells = quad
    light = [{"type": "point", "position": [-1.2, -1.2, 0.4], "intensity": [4.0, 1.5, 0.3]}]
    m = mat(ks=0.0)
    img = render(renderer, scene(path, lights=light, camera=ORTHO, material=mat_toml(m)), "gouraud")
    Lnodes = model.illuminate(
        nodes,
        np.tile([0, 0, 1.0], (4, 1)),
        np.tile([0, 0, 1.0], (4, 1)),
        m,
        (1, 1, 1),
        lights_of(light),
    )
    assert Lnodes.max() > 1.5 and Lnodes.min() < 0.5
    pts = ortho_points()
    unclamped = interpolate_on_quad_cells(nodes, cells, Lnodes, pts)
    early = interpolate_on_quad_cells(nodes, cells, np.clip(Lnodes, 0, 1), pts)
    expected, wrong = model.to_pixels(unclamped), model.to_pixels(early)
    inner = np.abs(pts[..., 0] - pts[..., 1]) > 0.03  # off the shared diagonal
    assert_close(img, expected, inner, tol=2, what="unclamped")
    d_wrong = np.abs(img.astype(int) - wrong).max(axis=2)[inner]
    assert (d_wrong > 5).mean() > 0.2  # clamping the nodes first would be visibly different


@pytest.mark.parametrize("method", METHODS)
def test_many_lights_match_the_model(renderer, quad, method):
    """24 lights (12 directional, 12 point): every one is in the sum."""
    path, nodes, cells = quad
    rng = np.random.default_rng(7)
    lights = []
    for i in range(12):
        d = rng.normal(size=3)
        d[2] = -abs(d[2]) - 0.3
        lights.append(
            {
                "type": "directional",
                "direction": d.tolist(),
                "intensity": rng.uniform(0.0, 0.08, 3).tolist(),
            }
        )
        lights.append(
            {
                "type": "point",
                "position": [*rng.uniform(-1.5, 1.5, 2), 0.5 + i * 0.1],
                "intensity": rng.uniform(0.0, 0.08, 3).tolist(),
            }
        )
    m = mat(ks=0.3, n=8.0)
    sc = scene(path, lights=lights, camera=ORTHO, material=mat_toml(m))
    img = render(renderer, sc, method)
    L = lights_of(lights)
    pts = ortho_points()
    up = np.broadcast_to((0, 0, 1.0), pts.shape)
    if method == "phong":
        expected = model.to_pixels(model.illuminate(pts, up, up, m, (1, 1, 1), L))
        where = np.ones((H, W), bool)
    elif method == "gouraud":
        In = model.illuminate(
            nodes, np.tile([0, 0, 1.0], (4, 1)), np.tile([0, 0, 1.0], (4, 1)), m, (1, 1, 1), L
        )
        expected = model.to_pixels(interpolate_on_quad_cells(nodes, cells, In, pts))
        where = np.abs(pts[..., 0] - pts[..., 1]) > 0.03
    else:
        expected = np.zeros_like(img)
        for c in cells:
            centre = nodes[c].mean(axis=0)
            e = model.to_pixels(
                model.illuminate(
                    centre, np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), m, (1, 1, 1), L
                )
            )
            mask = interpolate_on_quad_cells(nodes, [c], np.ones((4, 3)), pts)[..., 0] > 0.5
            expected[mask] = e
        where = np.abs(pts[..., 0] - pts[..., 1]) > 0.03
    assert_close(img, expected, where, tol=2, what=method)
    # leaving any one light out changes the image: all 24 are summed
    assert (
        np.abs(
            img.astype(int)
            - render(
                renderer,
                scene(path, lights=lights[:-1], camera=ORTHO, material=mat_toml(m)),
                method,
            )
        ).max()
        > 0
    )


def test_light_count_beyond_the_uniform_limit_is_one_clear_error(renderer, quad):
    """The GL's uniform arrays hold about 2000 lights (GL_MAX_*_UNIFORM_VECTORS / 2);
    beyond them the program does not link: one ViewerError line, no crash."""
    path, _, _ = quad
    vectors = int(renderer.ctx.info["GL_MAX_FRAGMENT_UNIFORM_VECTORS"])
    n = vectors + 10
    lights = [{"type": "directional", "direction": [0, 0, -1], "intensity": [1e-4] * 3}] * n
    with pytest.raises(ViewerError) as e:
        renderer.render(scene(path, lights=lights, camera=ORTHO), shading="phong")
    assert "\n" not in str(e.value)


# --------------------------------------------------------------------------- depth, precision


@pytest.mark.parametrize("fitted", [True, False])
def test_unit_mesh_at_distance_1e5_has_no_z_fighting(renderer, tmp_path, fitted):
    """Two quads 0.01 apart seen from 1e5: fitted near/far keeps every pixel on the front
    one; the naive near 0.01 / far 1e6 is the control (it z-fights)."""
    back, cells = grid(2)
    front = back.copy()
    front[:, 2] = 0.01
    pb = write_obj(tmp_path / "back.obj", back, cells)
    pf = write_obj(tmp_path / "front.obj", front, cells)
    red = mat_toml(mat(ka=0.0, kd=0.0, ks=0.0, emission=(1.0, 0.0, 0.0)))
    blue = mat_toml(mat(ka=0.0, kd=0.0, ks=0.0, emission=(0.0, 0.0, 1.0)))
    cam = {
        "eye": [0, 0, 1e5],
        "target": [0, 0, 0],
        "up": [0, 1, 0],
        "fov": math.degrees(2 * math.atan(0.7 / 1e5)),
    }
    if not fitted:
        cam |= {"near": 0.01, "far": 1e6}
    sc = scene(
        [{"path": str(pb), "material": blue}, {"path": str(pf), "material": red}], camera=cam
    )
    img = render(renderer, sc, "flat")
    wrong = (img[..., 2] > 0).mean()
    if fitted:
        assert (img == [255, 0, 0]).all(), f"{wrong:.3f} of pixels show the back quad"
    else:
        assert wrong > 0.2, wrong  # 80-100% measured on llvmpipe


def test_fitted_near_far_bracket_the_mesh(renderer, tmp_path):
    path, _ = sphere_obj(tmp_path / "s.obj", 2)
    sc = scene(path, camera={"eye": [0, 0, 1e5], "target": [0, 0, 0], "up": [0, 1, 0]})
    view = resolve_frame(sc, renderer.load(sc)).view
    assert 1e5 - 1.0 - 1e3 < view.near < 1e5 - 1.0 and 1e5 + 1.0 < view.far < 1e5 + 1.0 + 2e3


def _images(renderer, sc) -> dict:
    return {m: render(renderer, sc, m) for m in METHODS}


def _same(a: np.ndarray, b: np.ndarray, share: float = 0.995, tol: int = 2) -> float:
    d = np.abs(a.astype(int) - b.astype(int)).max(axis=2)
    ok = (d <= tol).mean()
    assert ok >= share, f"{ok:.4f} of pixels agree (max diff {d.max()})"
    return ok


@pytest.mark.parametrize("how", ["file", "translate"])
def test_unit_sphere_at_1e7_renders_like_the_one_at_the_origin(renderer, tmp_path, how):
    """float32 has a step of 1.0 at 1e7: camera-relative upload keeps the sphere round."""
    assert (
        np.unique(np.float32(1e7 + trimesh.creation.icosphere(3).vertices), axis=0).shape[0] < 30
    )  # what a float32 upload of world positions would leave of the sphere
    ref_path, _ = sphere_obj(tmp_path / "s.obj", 3)
    light = [{"type": "point", "position": [3, 4, 6]}]
    ref = _images(renderer, scene(ref_path, lights=light))
    off = np.array([1e7, -1e7, 1e7])
    if how == "file":
        p, _ = sphere_obj(tmp_path / "far.obj", 3, offset=off)
        sc = scene(p, lights=[{"type": "point", "position": (off + [3, 4, 6]).tolist()}])
    else:
        sc = scene(
            ref_path,
            transform={"translate": off.tolist()},
            lights=[{"type": "point", "position": (off + [3, 4, 6]).tolist()}],
        )
    for m, img in _images(renderer, sc).items():
        assert covered(img).mean() > 0.2
        _same(img, ref[m])


@pytest.mark.parametrize("scale", [1e-6, 1e-9, 1e6, 1e15])
def test_scaled_sphere_renders_like_the_unit_sphere(renderer, tmp_path, scale):
    """1e-6 (and beyond, both ways): relative thresholds, scale-free flat cell normals."""
    ref_path, _ = sphere_obj(tmp_path / "s.obj", 3)
    ref = _images(renderer, scene(ref_path, lights=[{"type": "point", "position": [3, 4, 6]}]))
    p, _ = sphere_obj(tmp_path / "t.obj", 3, scale=scale)
    sc = scene(p, lights=[{"type": "point", "position": [3 * scale, 4 * scale, 6 * scale]}])
    for m, img in _images(renderer, sc).items():
        _same(img, ref[m])


def test_extent_float32_cannot_shade_is_refused(renderer, tmp_path):
    path, _ = sphere_obj(tmp_path / "s.obj", 1)
    for scale in (1e-13, 1e20):
        with pytest.raises(ViewerError, match="rescale it") as e:
            renderer.render(scene(path, transform={"scale": scale}))
        assert "\n" not in str(e.value)


def _ellipsoid_expected(axes, lights, m: Material, eye, fov):
    """Ray-cast the exact ellipsoid: P and its true normal per pixel, then the model."""
    t = math.tan(math.radians(fov) / 2)
    x = (2 * (np.arange(W) + 0.5) / W - 1) * t * W / H
    y = (1 - 2 * (np.arange(H) + 0.5) / H) * t
    X, Y = np.meshgrid(x, y)
    D = np.stack([X, Y, -np.ones_like(X)], axis=-1)  # eye on +z looking at the origin
    D /= np.linalg.norm(D, axis=-1, keepdims=True)
    E = np.asarray(eye, float)
    a = np.asarray(axes, float)
    d, e = D / a, E / a
    A = (d * d).sum(-1)
    B = 2 * (d * e).sum(-1)
    C = (e * e).sum() - 1
    disc = B * B - 4 * A * C
    hit = disc > 0
    tt = (-B - np.sqrt(np.where(hit, disc, 0))) / (2 * A)
    P = E + tt[..., None] * D
    N = P / a**2
    N /= np.linalg.norm(N, axis=-1, keepdims=True)
    V = -D
    return model.to_pixels(model.illuminate(P, N, V, m, (1, 1, 1), lights)), hit


@pytest.mark.parametrize("normals", ["file", "node"])
def test_non_uniform_scale_normals(renderer, tmp_path, normals):
    """Scale (1, 1.6, 0.6): file normals through the inverse-transpose, computed normals from
    world-space cells; Phong against the exact ellipsoid, ray-cast per pixel."""
    s = trimesh.creation.icosphere(subdivisions=5)
    path = _ply_with_normals(tmp_path / "s.ply", s.vertices, s.faces, s.vertices)
    axes = (1.0, 1.6, 0.6)
    light = [{"type": "directional", "direction": [-0.4, -0.6, -1.0]}]
    cam = {"eye": [0, 0, 6], "target": [0, 0, 0], "up": [0, 1, 0], "fov": 40}
    sc = scene(path, lights=light, camera=cam, transform={"scale": list(axes)}, normals=normals)
    img = render(renderer, sc, "phong")
    expected, hit = _ellipsoid_expected(axes, lights_of(light), MAT, cam["eye"], 40)
    inner = hit & covered(img)
    inner[1:-1, 1:-1] &= inner[:-2, 1:-1] & inner[2:, 1:-1] & inner[1:-1, :-2] & inner[1:-1, 2:]
    d = np.abs(img.astype(int) - expected).max(axis=2)[inner]
    assert np.median(d) <= 1 and np.percentile(d, 99) <= 6, (np.median(d), d.max())
    # the control: a normal transformed by M itself, not M^-T, is this wrong here
    n_wrong = s.vertices * axes
    n_right = (s.vertices * axes) / np.asarray(axes) ** 2
    cos = (
        (n_wrong * n_right).sum(1)
        / np.linalg.norm(n_wrong, axis=1)
        / np.linalg.norm(n_right, axis=1)
    )
    assert np.degrees(np.arccos(cos.min())) > 30


@pytest.mark.parametrize("cull", [False, True])
def test_negative_scale_mirrors_the_image(renderer, tmp_path, cull):
    """A mesh mirrored in x, lit by the mirrored light, is the mirror image of the original:
    winding is flipped so front faces (culling) and cross-product normals stay outward."""
    mesh = MESHES / "bunny.ply"
    cam = {"eye": [0, 0.1, 0.3], "target": [0, 0.1, 0], "up": [0, 1, 0], "fov": 40}
    d = [-0.5, -0.4, -1.0]
    base = scene(
        mesh,
        lights=[{"type": "directional", "direction": d}],
        camera=cam,
        render={"cull_back": cull},
    )
    mirrored = scene(
        mesh,
        lights=[{"type": "directional", "direction": [0.5, -0.4, -1.0]}],
        camera=cam,
        transform={"scale": [-1, 1, 1]},
        render={"cull_back": cull},
    )
    for m in METHODS:
        a = render(renderer, base, m)
        b = render(renderer, mirrored, m)[:, ::-1]
        assert covered(a).mean() > 0.1
        _same(a, b, share=0.99, tol=3)


def test_more_than_65535_nodes_use_32_bit_indices(renderer, tmp_path):
    nodes, cells = grid(300)  # 90,000 nodes
    assert len(nodes) > 65535
    path = write_obj(tmp_path / "big.obj", nodes, cells)
    light = [{"type": "directional", "direction": [0.2, -0.1, -1]}]
    img = render(renderer, scene(path, lights=light, camera=ORTHO), "phong")
    assert covered(img).all()
    assert_close(img, _flat_quad_expected(MAT, lights_of(light)), covered(img), what="90k")
    sizes = {k: v for k, v in renderer.uploaded.items() if k.startswith("big.obj:cells")}
    assert list(sizes.values()) == [4 * cells.size]


# --------------------------------------------------------------------------- merging, strips


def test_stl_soup_gouraud_matches_its_indexed_version(renderer, tmp_path):
    s = trimesh.creation.icosphere(subdivisions=2)
    stl = tmp_path / "ball.stl"
    s.export(stl)
    obj = write_obj(tmp_path / "ball.obj", s.vertices, s.faces)
    up = {"up": [0, 0, 1]}  # the same view of both (an STL's default up is +Z, an OBJ's +Y)
    for m in ("gouraud", "phong"):
        a = render(renderer, scene(stl), m)
        b = render(renderer, scene(obj, camera=up), m)
        _same(a, b, share=0.998, tol=2)
    flat = render(renderer, scene(stl), "flat")
    d = np.abs(flat.astype(int) - render(renderer, scene(obj, camera=up), "gouraud")).max(axis=2)
    assert (d > 4).mean() > 0.05  # the control: an unmerged soup would look like this


def test_cell_order_does_not_change_the_picture(renderer, tmp_path):
    """Two coplanar cells overlap at equal depth, with different node normals (one shares
    nodes with a tilted cell): the depth test keeps whichever is drawn first, so the
    renderer must draw in an order of its own, not the file's."""
    nodes = np.array(
        [
            [-1, -1, 0],
            [1, -1, 0],
            [1, 1, 0],
            [-1, 1, 0],  # a flat quad
            [-0.8, -0.8, 0],
            [0.8, -0.8, 0],
            [0.0, 0.8, 0],  # a triangle on it
            [0.0, 1.6, -0.9],
        ],
        float,
    )  # bent away behind the triangle's top node
    cells = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [6, 5, 7]])
    a = write_obj(tmp_path / "a.obj", nodes, cells)
    b = write_obj(tmp_path / "b.obj", nodes, cells[[2, 3, 0, 1]])
    cam = {"eye": [0.0, 0.0, 4.0], "target": [0.0, 0.0, 0.0], "up": [0, 1, 0]}
    lights = [{"type": "directional", "direction": [0.3, -0.5, -1.0]}]
    for m in ("gouraud", "phong"):
        ia = render(renderer, scene(a, camera=cam, lights=lights), m)
        ib = render(renderer, scene(b, camera=cam, lights=lights), m)
        assert np.array_equal(ia, ib), (
            f"{m}: {(np.abs(ia.astype(int) - ib).max(axis=2) > 0).sum()} px"
        )


def test_strip_ply_renders_like_its_triangle_version(renderer, tmp_path):
    nodes, _ = grid(9, z=lambda x, y: 0.3 * np.sin(2 * x) * np.cos(2 * y))
    n = 9
    strips = []
    for j in range(n - 1):
        strip: list[int] = []
        for i in range(n):
            strip += [i + n * (j + 1), i + n * j]
        strips.append(strip)

    def ply(path: Path, element: str, lists, count_type: str) -> Path:
        head = (
            f"ply\nformat binary_big_endian 1.0\nelement vertex {len(nodes)}\n"
            "property double x\nproperty double y\nproperty double z\n"
            f"element {element} {len(lists)}\nproperty list {count_type} int "
            "vertex_indices\nend_header\n"
        )
        body = nodes.astype(">f8").tobytes()
        for r in lists:
            body += np.asarray([len(r)], ">u1" if count_type == "uchar" else ">i4").tobytes()
            body += np.asarray(r, ">i4").tobytes()
        path.write_bytes(head.encode() + body)
        return path

    # With a = (i, j), b = (i+1, j), c = (i+1, j+1), d = (i, j+1), each quad of a strip is
    # (d, a, c) then (c, a, b): written here in that order, the images must be bit-identical.
    faces = []
    for j in range(n - 1):
        for i in range(n - 1):
            a, b, c, d = i + n * j, i + 1 + n * j, i + 1 + n * (j + 1), i + n * (j + 1)
            faces += [[d, a, c], [c, a, b]]
    tri = ply(tmp_path / "tri.ply", "face", faces, "uchar")
    strip = ply(tmp_path / "strip.ply", "tristrips", strips, "int")
    light = [{"type": "directional", "direction": [-0.3, -0.5, -1.0]}]
    cam = {"eye": [0.5, -2.0, 2.5], "target": [0, 0, 0], "up": [0, 0, 1], "fov": 50}
    for m in METHODS:
        a = render(renderer, scene(tri, lights=light, camera=cam, render={"cull_back": True}), m)
        b = render(renderer, scene(strip, lights=light, camera=cam, render={"cull_back": True}), m)
        assert covered(a).mean() > 0.2
        assert (a == b).all(), f"{m}: {(a != b).any(axis=2).sum()} pixels differ"


# --------------------------------------------------------------------------- camera


def test_camera_eye_equal_to_target_is_a_clear_error(renderer, tmp_path):
    path, _ = sphere_obj(tmp_path / "s.obj", 1)
    with pytest.raises(SceneError, match="eye"):
        scene(path, camera={"eye": [1, 2, 3], "target": [1, 2, 3]})
    with pytest.raises(SceneError, match="eye equals target"):  # target fitted to the centre
        renderer.render(scene(path, camera={"eye": [0, 0, 0]}))


def test_up_parallel_to_the_view_falls_back_with_one_warning(renderer, tmp_path, capfd):
    path, _ = sphere_obj(tmp_path / "s.obj", 3)
    light = [{"type": "directional", "direction": [-0.5, -0.3, -1]}]
    good = scene(
        path, lights=light, camera={"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0]}
    )
    bad = scene(path, lights=light, camera={"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 0, 2]})
    ref = _images(renderer, good)
    capfd.readouterr()
    for m, img in _images(renderer, bad).items():
        assert (img == ref[m]).all()
    err = capfd.readouterr().err.strip().splitlines()
    assert err and all("up is parallel" in e for e in err)


@pytest.mark.parametrize("fov", [0, -5, 180, 200, float("nan")])
def test_fov_outside_0_180_is_refused(tmp_path, fov):
    path, _ = sphere_obj(tmp_path / "s.obj", 1)
    with pytest.raises(SceneError, match="fov"):
        scene(path, camera={"fov": fov})


def test_zero_size_is_refused(tmp_path):
    path, _ = sphere_obj(tmp_path / "s.obj", 1)
    for size in ({"width": 0}, {"height": 0}):
        with pytest.raises(SceneError, match="width|height"):
            scene(path, render=size)


def test_eye_almost_at_target_and_inside_the_mesh_stay_finite(renderer, tmp_path):
    path, _ = sphere_obj(tmp_path / "s.obj", 3)
    for cam in (
        {"eye": [0, 0, 1e-9], "target": [0, 0, 0]},  # inside, looking at the centre
        {"eye": [0, 0, 3], "target": [0, 0, 3 - 1e-12]},
    ):
        sc = scene(path, camera=cam)
        view = resolve_frame(sc, renderer.load(sc)).view
        assert np.isfinite(view.view_matrix()).all()
        assert np.isfinite(view.projection_matrix()).all()
        for m in METHODS:
            render(renderer, sc, m)


@pytest.mark.parametrize(
    "args",
    [["--fov", "0"], ["--fov", "180"], ["--size", "0x10"], ["--eye", "0,0,0", "--target", "0,0,0"]],
)
@pytest.mark.gpu
def test_cli_camera_errors_exit_2_with_one_line_and_no_png(tmp_path, args):
    path, _ = sphere_obj(tmp_path / "s.obj", 1)
    out = tmp_path / "o" / "x.png"
    out.parent.mkdir()
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(path), "-o", str(out), *args],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert list(out.parent.iterdir()) == []


# --------------------------------------------------------------------------- repaired input


@pytest.mark.parametrize("method", METHODS)
def test_repaired_mesh_renders_what_is_left(renderer, tmp_path, capfd, method):
    """Cells with a NaN, an inf or an out-of-range node and a repeated node are dropped; the
    two good cells (the unit square) render exactly as the model says, nothing else shows."""
    nodes = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [np.nan, 0, 0], [1, 1, 0], [np.inf, 1, 0]]
    cells = [[0, 1, 2], [0, 1, 8], [0, 3, 2], [0, 0, 2], [1, 4, 2], [1, 5, 4]]
    path = tmp_path / "bad.obj"
    path.write_text(
        "".join("v " + " ".join(str(c) for c in v) + "\n" for v in nodes)
        + "".join("f " + " ".join(str(i + 1) for i in f) + "\n" for f in cells)
    )
    light = [{"type": "directional", "direction": [0.2, -0.1, -1]}]
    cam = dict(ORTHO, eye=[0.5, 0.5, 3], target=[0.5, 0.5, 0])
    renderer.geometry_cache.clear()
    img = render(renderer, scene(path, lights=light, camera=cam), method)
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "dropped 4 of 6 cells" in err[0]
    pts = ortho_points() + [0.5, 0.5, 0.0]
    inside = (pts[..., 0] > 0) & (pts[..., 0] < 1) & (pts[..., 1] > 0) & (pts[..., 1] < 1)
    edge = (np.abs(pts[..., 0] - 0.5) > 0.49) | (np.abs(pts[..., 1] - 0.5) > 0.49)
    assert (covered(img) == inside)[~edge].all()
    assert_close(img, _flat_quad_expected(MAT, lights_of(light)), inside, what=method)


def test_nan_colours_are_dropped_entirely(renderer, capfd):
    """nancolor.obj: not one node black (trimesh's cast of NaN), the material everywhere."""
    renderer.geometry_cache.clear()
    sc = scene(MESHES / "nancolor.obj")
    plain = scene([{"path": str(MESHES / "nancolor.obj"), "material": {"file_colors": False}}])
    for m in METHODS:
        img = render(renderer, sc, m)
        assert covered(img).mean() > 0.1
        assert (img == render(renderer, plain, m)).all()
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "colours" in err[0]
