"""Our own golden images (tests/golden/*.png), each verified against the numpy model first.

Every method on a sphere, a torus and a real mesh (bunny.ply), plus `viewer shot --shading
all`, 200x150, MSAA off. Before a render is compared with (or, with --update-goldens,
written as) its golden it must agree with independent numbers:
- viewer.reference (a mesh ray-caster shading with viewer.model): within 1 level on at least
  99.5% of the covered pixels one pixel in from the silhouette (measured: 99.8-100%);
- flat: every cell shows one colour, the model at its centre with its cell normal (+-1 level
  on at least 99.5% of the pixels in from the silhouette; measured 99.8-100%);
- Phong on the sphere and torus: the analytic surface ray-cast here per pixel (hit point and
  exact normal) and shaded with viewer.model; the tessellation leaves a few levels (measured
  max 4 on the sphere, 8 on the torus, 99.6% within 4), so: 99% within 4, none above 12.
So a golden is never merely what the code under test once produced.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES, ROOT
from PIL import Image

from viewer.checking import reference as ref
from viewer.checking.model import illuminate, to_pixels
from viewer.geometry.loading import load_scene_geometry
from viewer.rendering.frame import resolve_frame
from viewer.scene import spec as sc

pytestmark = pytest.mark.gpu  # every test here renders

W, H = 200, 150
LIGHTS = (
    sc.Light("directional", (-1.0, -1.0, -1.0)),
    sc.Light("point", (2.0, 1.5, 3.0), (0.5, 0.5, 0.5)),
)
TORUS_TILT = -60.0  # degrees about x, so the torus is seen from above its plane
MINOR = 0.35


def _rot_x(deg: float) -> np.ndarray:
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.fixture(scope="module")
def meshes(tmp_path_factory) -> dict[str, tuple[Path, np.ndarray, np.ndarray]]:
    """name -> (file, nodes, cells): the arrays the file holds, for the independent checks."""
    import trimesh

    folder = tmp_path_factory.mktemp("golden-meshes")
    nodes, cells = ref.icosphere(4)
    out = {"sphere": (ref.write_ply(folder / "sphere.ply", nodes, cells), nodes, cells)}
    nodes, cells = ref.torus(minor=MINOR)
    nodes = nodes @ _rot_x(TORUS_TILT).T
    out["torus"] = (ref.write_ply(folder / "torus.ply", nodes, cells), nodes, cells)
    m = trimesh.load(MESHES / "bunny.ply", process=False, force="mesh")
    out["bunny"] = (
        MESHES / "bunny.ply",
        np.asarray(m.vertices, np.float64),
        np.asarray(m.faces, np.int64),
    )
    return out


def _scene(path: Path) -> sc.Scene:
    return sc.Scene(
        # The lecture's node normals and linear output, stated: the goldens guard them.
        meshes=(sc.MeshSpec(path=path, normals="node"),),
        # Today's framing, stated: the front view fitted to the bounding sphere.
        camera=sc.Camera(view="front", fit="sphere"),
        lights=LIGHTS,
        render=sc.Render(width=W, height=H, samples=0, output="linear"),
    )


def _render(renderer, path: Path, method: str):
    s = _scene(path)
    frame = resolve_frame(s, load_scene_geometry(s), method)
    return renderer.render(s, frame=frame), s, frame


# --------------------------------------------------------------------------- verification


def _check_reference(img, s, frame) -> None:
    r = ref.render(
        frame.view, ref.surfaces_for_scene(s), W, H, frame.shading, frame.lights, s.ambient
    )
    e = ref.pixel_errors(img, r)
    assert e.size > 3000
    assert (e <= 1).mean() >= 0.995, f"{frame.shading}: {(e <= 1).mean():.4f} within 1 level"
    covered = img.max(axis=2) > 0  # the model's ambient term keeps every covered pixel > 0
    assert (covered ^ r.mask).sum() <= 0.03 * r.mask.sum()


def _check_flat_cells(img, nodes, cells, s, frame) -> None:
    """Each cell one colour: the model at its centre, cell normal turned to the eye."""
    view = frame.view
    cell, _, _, _ = ref.cast(view, nodes, cells, W, H)
    cell = cell.reshape(H, W)
    p = np.pad(cell, 1, constant_values=-1)
    inner = cell >= 0  # pixels whose 3x3 neighbourhood shows the same cell
    for dy in range(3):
        for dx in range(3):
            inner &= p[dy : dy + H, dx : dx + W] == cell
    tri = nodes[cells]
    centre = tri.mean(axis=1)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    V = view.eye - centre
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    n = np.where((np.einsum("ij,ij->i", n, V) < 0)[:, None], -n, n)
    expect = to_pixels(illuminate(centre, n, V, s.meshes[0].material, s.ambient, frame.lights))
    # Every covered pixel away from the silhouette shows its cell's colour (cells smaller
    # than a pixel too: the ray through the pixel centre names the cell GL samples there).
    seen = ref.erode(cell >= 0)
    err = np.abs(img[seen].astype(int) - expect[cell[seen]]).max(axis=1)
    assert (err <= 1).mean() >= 0.995, f"flat: {(err <= 1).mean():.4f} at the cell's colour"
    # One colour per cell: every inner pixel of a cell equals that cell's first inner pixel.
    ids, got = cell[inner], img[inner].astype(int)
    order = np.argsort(ids, kind="stable")
    ids_s, got_s = ids[order], got[order]
    first = np.r_[0, np.nonzero(np.diff(ids_s))[0] + 1] if len(ids_s) else np.zeros(0, int)
    start = np.repeat(first, np.diff(np.r_[first, len(ids_s)]))
    assert (got_s == got_s[start]).all(axis=1).mean() >= 0.995 if len(ids_s) else True
    return len(first)


def _rays(view, w: int, h: int) -> np.ndarray:
    f, u = view.forward, view.up
    r = np.cross(f, u)
    t = np.tan(np.radians(view.fov) / 2)
    x = ((np.arange(w) + 0.5) / w * 2 - 1)[None, :, None] * t * view.aspect
    y = (1 - (np.arange(h) + 0.5) / h * 2)[:, None, None] * t
    d = f + x * r + y * u
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _sphere_hits(view):
    """The unit sphere at the origin: |o + t d| = 1, nearest root; normal = hit point."""
    d, o = _rays(view, W, H), np.asarray(view.eye)
    b = d @ o
    disc = b * b - (o @ o - 1.0)
    hit = disc > 0
    P = o + (-b - np.sqrt(np.where(hit, disc, 0.0)))[..., None] * d
    return hit, P, P.copy()


def _torus_hits(view):
    """The tilted torus (major 1, minor MINOR about its local z): sphere tracing of its exact
    distance, in its own frame; normal from the nearest point of the centre circle."""
    R = _rot_x(TORUS_TILT)
    d, o = _rays(view, W, H) @ R, np.asarray(view.eye) @ R  # row vectors: R^T v

    def sdf(p):
        return np.hypot(np.hypot(p[..., 0], p[..., 1]) - 1.0, p[..., 2]) - MINOR

    t = np.zeros(d.shape[:2])
    for _ in range(300):
        t = t + sdf(o + t[..., None] * d)
    p = o + t[..., None] * d
    hit = np.abs(sdf(p)) < 1e-9
    ring = p.copy()
    ring[..., 2] = 0.0
    ring /= np.linalg.norm(ring, axis=-1, keepdims=True)
    n = p - ring
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return hit, p @ R.T, n @ R.T


def _check_analytic_phong(img, mesh, s, frame) -> None:
    hit, P, N = (_sphere_hits if mesh == "sphere" else _torus_hits)(frame.view)
    V = frame.view.eye - P
    V /= np.linalg.norm(V, axis=-1, keepdims=True)
    expect = to_pixels(illuminate(P, N, V, s.meshes[0].material, s.ambient, frame.lights))
    inside = ref.erode(hit & (img.max(axis=2) > 0), 2)
    e = np.abs(expect.astype(int) - img).max(axis=2)[inside]
    assert e.size > 3000
    assert (e <= 4).mean() >= 0.99 and e.max() <= 12, (mesh, e.max(), (e <= 4).mean())


# --------------------------------------------------------------------------- the goldens


@pytest.mark.parametrize("method", sc.SHADINGS)
@pytest.mark.parametrize("mesh", ["sphere", "torus", "bunny"])
def test_golden(renderer, meshes, mesh, method, assert_matches_golden):
    path, nodes, cells = meshes[mesh]
    img, s, frame = _render(renderer, path, method)
    _check_reference(img, s, frame)
    if method == "flat":
        cells_with_inner_pixels = _check_flat_cells(img, nodes, cells, s, frame)
        assert cells_with_inner_pixels > (100 if mesh != "bunny" else -1)
    if method == "phong" and mesh != "bunny":
        _check_analytic_phong(img, mesh, s, frame)
    assert_matches_golden(img, f"{mesh}-{method}")


def test_golden_shading_all(renderer, meshes, tmp_path, assert_matches_golden):
    """`viewer shot --shading all`: three panels, each the verified render of its method."""
    path = meshes["torus"][0]
    toml = tmp_path / "torus.toml"
    toml.write_text(sc.to_toml(_scene(path)))
    out = tmp_path / "all.png"
    r = subprocess.run(
        # --size is the whole figure's: three 200x150 panels over their 28-pixel labels
        [sys.executable, "-m", "viewer", "shot", str(toml), "--shading", "all", "--size", "600x178"]
        + ["-o", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > H and img.shape[1] == 3 * W
    for k, method in enumerate(sc.SHADINGS):
        single, s, frame = _render(renderer, path, method)
        _check_reference(single, s, frame)
        assert np.array_equal(img[:H, k * W : (k + 1) * W], single), method
    assert img[H:].max() > 200  # the labels are drawn in the strip below
    assert_matches_golden(img, "torus-all")
