"""The shading methods' defining properties, checked on rendered pixels (MSAA off).

Flat: one colour per cell. Gouraud: the perspective-correct (world-space barycentric) blend
of the node illuminations. Phong vs Gouraud: a highlight inside a cell. Orientation: row 0
is the top of the view. Defaults: docs/scene.md's framing rule, default light and material.
Expected values come from the numpy model and the ray-cast reference, never from the GL path.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from viewer.checking import reference as ref
from viewer.checking.model import illuminate, to_pixels
from viewer.rendering.camera import View
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

pytestmark = pytest.mark.gpu  # every test here renders


def _scene(
    path: Path,
    shading: str,
    w: int,
    h: int,
    camera: Camera,
    lights,
    material: Material | None = None,
    background=(0.0, 0.0, 0.0),
) -> Scene:
    return Scene(
        meshes=(MeshSpec(path=path, material=material or Material()),),
        camera=camera,
        lights=tuple(lights),
        render=Render(shading=shading, width=w, height=h, samples=0, background=background),
    )


def _view(camera: Camera, w: int, h: int) -> View:
    return View(
        eye=np.array(camera.eye, float),
        target=np.array(camera.target, float),
        up=np.array(camera.up, float),
        fov=camera.fov,
        projection=camera.projection,
        near=1e-3,
        far=1e3,
        height=camera.height or 0.0,
        aspect=w / h,
    )


def _interior(cell: np.ndarray) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood all sees the same cell (away from cell edges)."""
    p = np.pad(cell, 1, constant_values=-1)
    same = cell >= 0
    for di in range(3):
        for dj in range(3):
            same &= p[di : di + cell.shape[0], dj : dj + cell.shape[1]] == cell
    return same


# --------------------------------------------------------------------------- flat


def test_flat_gives_one_colour_per_cell(renderer, tmp_path):
    w, h = 320, 240
    path = ref.write_ply(tmp_path / "sphere.ply", *ref.icosphere(2))
    cam = Camera(eye=(1.5, 1.0, 3.2), target=(0.0, 0.0, 0.0))
    lights = [Light("point", (1.5, 2.0, 2.0)), Light("directional", (0.5, -1.0, -1.0), (0.3,) * 3)]
    img = renderer.render(_scene(path, "flat", w, h, cam, lights))
    R = ref.render(
        _view(cam, w, h),
        ref.surfaces_for_scene(_scene(path, "flat", w, h, cam, lights)),
        w,
        h,
        "flat",
        lights,
    )
    inside = _interior(R.cell)
    cells = R.cell[inside]
    packed = img[inside].astype(np.int64) @ np.array([1 << 16, 1 << 8, 1])
    pairs = np.unique(np.stack([cells, packed], 1), axis=0)
    colours_per_cell = np.bincount(pairs[:, 0])[np.unique(cells)]
    assert len(colours_per_cell) > 80  # most of the visible cells were checked
    assert colours_per_cell.max() == 1, int((colours_per_cell > 1).sum())
    # ... and that colour is the model at the cell centre (the reference's flat value).
    assert np.abs(img[inside].astype(int) - R.pixels[inside].astype(int)).max() <= 1


# --------------------------------------------------------------------------- Gouraud


def test_gouraud_single_triangle_is_the_perspective_correct_blend(renderer, tmp_path):
    """One large cell leaning away from the eye: its pixels are the world-space barycentric
    blend of its three corner illuminations, not the screen-space (affine) blend."""
    w, h = 240, 180
    nodes = np.array([[-1.4, -1.1, 0.6], [1.6, -0.6, -4.0], [-0.6, 1.4, -1.0]])
    cells = np.array([[0, 1, 2]])
    path = ref.write_ply(tmp_path / "tri.ply", nodes, cells)
    cam = Camera(eye=(0.0, 0.0, 2.5), target=(0.0, 0.0, -1.0), fov=60.0)
    mat = Material(
        ka=0.1,
        kd=0.8,
        ks=0.3,
        n=4.0,
        ambient_color=(0.2, 0.2, 0.2),
        diffuse_color=(0.9, 0.6, 0.3),
        specular_color=(1.0, 1.0, 1.0),
    )
    lights = [Light("point", (-1.2, -0.9, 1.2), (0.9, 0.9, 0.9))]
    img = renderer.render(_scene(path, "gouraud", w, h, cam, lights, mat))
    view = _view(cam, w, h)
    # Corner colours: the model at each corner with the node normal (= the cell normal here).
    n = np.cross(nodes[1] - nodes[0], nodes[2] - nodes[0])
    n /= np.linalg.norm(n)
    assert np.dot(n, view.eye - nodes[0]) > 0  # the front side faces the eye
    V = (view.eye - nodes) / np.linalg.norm(view.eye - nodes, axis=1, keepdims=True)
    corner = illuminate(nodes, np.broadcast_to(n, (3, 3)), V, mat, (1.0, 1.0, 1.0), lights)
    assert corner.max() < 1.0 and np.ptp(corner[:, 0]) > 0.3  # unclamped, clearly different
    cell, _, b1, b2 = ref.cast(view, nodes, cells, w, h)
    hit = (cell >= 0).reshape(h, w)
    inside = ref.erode(hit)
    assert inside.sum() > 0.15 * w * h
    bary = np.stack([1.0 - b1 - b2, b1, b2], 1).reshape(h, w, 3)
    expected = to_pixels(bary @ corner)
    err = np.abs(img.astype(int) - expected.astype(int)).max(axis=2)[inside]
    assert err.max() <= 1, err.max()
    # The affine (screen-space) blend is visibly different: the test tells them apart.
    r_, u_, f_ = ref.camera_basis(view)
    d = nodes - view.eye
    t = math.tan(math.radians(cam.fov) / 2)
    sx = (d @ r_) / ((d @ f_) * t * view.aspect)
    sy = (d @ u_) / ((d @ f_) * t)
    x, y = ref.pixel_ndc(w, h)
    m = np.array([[sx[1] - sx[0], sx[2] - sx[0]], [sy[1] - sy[0], sy[2] - sy[0]]])
    s = np.linalg.solve(m, np.stack([x.ravel() - sx[0], y.ravel() - sy[0]]))
    affine = np.stack([1.0 - s[0] - s[1], s[0], s[1]], 1).reshape(h, w, 3)
    wrong = np.abs(img.astype(int) - to_pixels(affine @ corner).astype(int)).max(axis=2)[inside]
    assert (wrong > 3).mean() > 0.3, (wrong > 3).mean()


# --------------------------------------------------------------------------- Phong vs Gouraud


def test_phong_and_gouraud_differ_where_a_highlight_falls_inside_a_cell(renderer, tmp_path):
    w, h = 240, 180
    nodes, cells = ref.icosphere(1)
    path = ref.write_ply(tmp_path / "coarse.ply", nodes, cells)
    cam = Camera(eye=(0.0, 0.0, 4.0), target=(0.0, 0.0, 0.0))
    view = _view(cam, w, h)
    # The light mirrored about a cell's normal at its centre into the eye: the highlight's peak.
    centre = nodes[cells].mean(axis=1)
    k = int(np.argmax(centre[:, 2] / np.linalg.norm(centre, axis=1) - 0.2 * centre[:, 0]))
    nc, _ = ref.reference_cell_normals(nodes, cells)
    V = (view.eye - centre[k]) / np.linalg.norm(view.eye - centre[k])
    L = 2.0 * np.dot(nc[k], V) * nc[k] - V
    lights = [Light("directional", tuple(-L))]
    mat = Material(ks=0.8, n=64.0)
    imgs, refs = {}, {}
    for method in ("gouraud", "phong"):
        sc = _scene(path, method, w, h, cam, lights, mat)
        imgs[method] = renderer.render(sc).astype(int)
        refs[method] = ref.render(view, ref.surfaces_for_scene(sc), w, h, method, lights)
        assert ref.error_stats(imgs[method], refs[method])["within2"] >= 0.995
    # The renderer draws cells in its own (canonical) order: find cell k there by its nodes.
    drawn = ref.surfaces_for_scene(sc)[0]
    same = (np.sort(drawn.cells, axis=1) == np.sort(cells[k])).all(axis=1)
    assert same.sum() == 1 and np.allclose(drawn.nodes[drawn.cells[same][0]].mean(0), centre[k])
    k = int(np.argmax(same))
    in_cell = _interior(refs["phong"].cell) & (refs["phong"].cell == k)
    assert in_cell.sum() > 50
    phong, gouraud = imgs["phong"][in_cell], imgs["gouraud"][in_cell]
    assert phong.min(axis=1).max() >= 230  # a near-white highlight inside the cell ...
    assert gouraud.min(axis=1).max() < 150  # ... that the node values never reach
    peak = np.unravel_index(np.argmax(imgs["phong"].sum(axis=2)), (h, w))
    assert refs["phong"].cell[peak] == k


# --------------------------------------------------------------------------- orientation


def _shot(args: list[str]) -> np.ndarray:
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    return np.asarray(Image.open(args[args.index("-o") + 1]).convert("RGB")).astype(int)


@pytest.mark.parametrize("up,travel", [("y", [-1.0, -1.0, -1.0]), ("z", [-1.0, 1.0, -1.0])])
def test_light_from_the_upper_right_lights_the_upper_right(tmp_path, up, travel):
    """The front view (today's framing, stated: view front, fit sphere) looks along -z (y up)
    or +y (z up); right is +x in both."""
    ref.write_ply(tmp_path / "sphere.ply", *ref.icosphere(3))
    toml = tmp_path / "s.toml"
    toml.write_text(
        f'[mesh]\npath = "sphere.ply"\n[material]\nks = 0.0\n'
        '[camera]\nview = "front"\nfit = "sphere"\n'
        f"[[light]]\ndirection = {travel}\n"
        "[render]\nwidth = 160\nheight = 120\nsamples = 0\n"
    )
    img = _shot([str(toml), "-o", str(tmp_path / "o.png"), "--up", up]).sum(axis=2)
    hh, ww = img.shape[0] // 2, img.shape[1] // 2
    upper_right, lower_left = img[:hh, ww:].mean(), img[hh:, :ww].mean()
    assert upper_right > 2.0 * lower_left, (upper_right, lower_left)
    peak = np.unravel_index(np.argmax(img), img.shape)
    assert peak[0] < hh and peak[1] >= ww, peak


# --------------------------------------------------------------------------- defaults


@pytest.mark.parametrize("up", ["y", "z"])
def test_bare_mesh_gets_the_readme_defaults(tmp_path, up):
    """The framing before issue 14 (now view = "front", fit = "sphere", stated in the
    scene): target = bounding-box centre, eye along +z (y up) or -y (z up) at 1.05 r / sin(half
    the narrower fov); the default kit's key travels (-1,-1,-1) in eye coordinates, its fill
    (2,1,-1) at a third of the key."""
    w, h = 200, 150
    nodes, cells = ref.icosphere(3, radius=0.7, centre=(0.3, -0.2, 0.5))
    nodes = nodes * np.array([1.0, 1.3, 0.8])  # not a sphere: r is the farthest node
    path = ref.write_ply(tmp_path / "blob.ply", nodes, cells)
    toml = tmp_path / "blob.toml"
    toml.write_text(f'[mesh]\npath = "{path.name}"\n[camera]\nview = "front"\nfit = "sphere"\n')
    img = _shot(
        [
            str(toml),
            "-o",
            str(tmp_path / "o.png"),
            "--shading",
            "all",
            "--size",
            f"{3 * w}x{h + 28}",  # the whole figure's: 3 panels of w x h over their labels
            "--samples",
            "0",
            "--up",
            up,
        ]
    )
    centre = (nodes.min(axis=0) + nodes.max(axis=0)) / 2.0
    r = np.linalg.norm(nodes - centre, axis=1).max()
    d = 1.05 * r / math.sin(math.radians(15.0))  # fov 30 is the narrower one at 4:3
    back, upv = (
        (np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]))
        if up == "y"
        else (np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    )
    view = View(
        eye=centre + d * back,
        target=centre,
        up=upv,
        fov=30.0,
        projection="perspective",
        near=1e-3,
        far=1e3,
        height=0.0,
        aspect=w / h,
    )
    right = np.cross(-back, upv)
    travel = -right - upv - back  # the key: (-1, -1, -1) in eye coordinates
    fill = 2 * right + upv - back  # the fill: (2, 1, -1) in eye coordinates, at 1/3
    lights = [
        Light("directional", tuple(travel / np.linalg.norm(travel)), (1.0, 1.0, 1.0)),
        Light("directional", tuple(fill / np.linalg.norm(fill)), (1 / 3, 1 / 3, 1 / 3)),
    ]
    mat = Material(
        ka=0.1,
        kd=0.7,
        ks=0.5,
        n=32.0,
        ambient_color=(0.8, 0.3, 0.2),
        diffuse_color=(0xCC / 255, 0x4D / 255, 0x33 / 255),
        specular_color=(1.0, 1.0, 1.0),
    )
    surface = ref.Surface(nodes, cells, mat)
    for i, method in enumerate(("flat", "gouraud", "phong")):
        R = ref.render(view, surface, w, h, method, lights)
        s = ref.error_stats(img[:h, i * w : (i + 1) * w], R)
        mean_max, share = (0.6, 0.98) if method == "flat" else (0.25, 0.995)
        assert s["pixels"] > 0.2 * w * h
        assert s["mean"] <= mean_max and s["within2"] >= share, (method, s)


def test_moving_only_the_camera_of_a_scene_drawn_before_is_the_remade_scene(monkeypatch):
    """render(scene, eye=, target=, up=) of a Scene drawn before frames the new eye without
    remaking the scene: the same pixels and last_scene as the scene remade with those keys
    (keyword_overrides, then a fresh renderer), and the same refusals."""
    from datapaths import EXAMPLES

    from viewer.errors import SceneError
    from viewer.rendering.renderer import Renderer
    from viewer.scene.overrides import apply_overrides, as_scene

    scene = apply_overrides(as_scene(str(EXAMPLES / "bunny.ply")), size=(64, 48), samples=0)
    moves = [
        {"eye": (0.3, 0.2, 0.4)},
        {"eye": (0.1, 0.3, -0.3), "target": (0.0, 0.1, 0.0)},
        {"eye": (0.3, 0.0, 0.3), "up": (0.0, 0.0, 1.0)},
        {"target": (0.01, 0.1, 0.0)},
        {"eye": (0.2, 0.25, 0.3), "up": "auto"},
    ]
    with Renderer() as r, Renderer() as fresh:
        r.render(scene)
        prepared = []
        real = r._prepare
        monkeypatch.setattr(r, "_prepare", lambda *a, **k: prepared.append(a) or real(*a, **k))
        for kw in moves:
            got = r.render(scene, **kw)
            want = fresh.render(apply_overrides(scene, **kw))
            assert np.array_equal(got, want), kw
            assert r.last_scene == fresh.last_scene, kw
        assert prepared == []  # neither checked nor looked up again: only framed
        for kw, fragment in (
            ({"eye": (0.0, 0.1, 0.0), "target": (0.0, 0.1, 0.0)}, "eye equals target"),
            ({"eye": (1.0, float("nan"), 0.0)}, "eye: expected 3 finite numbers"),
            ({"up": (0.0, 0.0, 0.0)}, "up: must not be the zero vector"),
        ):
            with pytest.raises(SceneError, match=fragment):
                r.render(scene, **kw)
        assert np.array_equal(r.render(scene), fresh.render(scene))  # the scene is as it was


def test_an_orbited_scene_let_go_of_is_not_held():
    """After an orbit of scene A and a render of scene B, dropping A frees A's geometry (the
    renderer keeps recent scenes of the geometries drawn now only)."""
    import gc
    import weakref

    from datapaths import EXAMPLES

    from viewer.rendering.renderer import Renderer
    from viewer.scene.overrides import apply_overrides, as_scene

    small = {"size": (32, 24), "samples": 0}
    with Renderer() as r:
        a = apply_overrides(as_scene(str(EXAMPLES / "bunny.ply")), **small)
        r.render(a)
        r.render(a, eye=(0.3, 0.2, 0.4))
        geo = weakref.ref(r.last_frame[0].geometries[0])
        r.geometry_cache.clear()
        b = apply_overrides(as_scene(str(EXAMPLES / "xyz-cube.stl")), **small)
        r.render(b)
        del a
        gc.collect()
        assert geo() is None
