"""A first view that shows the object (#14, section 4): the default view turned and raised
about the up axis, the frame fitted to the bounding box's projection, named views, the up
axis from the format or the shape; today's framing kept as view = "front", fit = "sphere"."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from datapaths import MESHES

from viewer.errors import SceneError
from viewer.geometry.loading import load_scene_geometry
from viewer.rendering import camera as cam
from viewer.rendering.frame import resolve_frame
from viewer.rendering.framing import FRAME_MARGIN, view_direction
from viewer.rendering.upright import FORMAT_UP, world_up
from viewer.scene import spec as sc
from viewer.scene.overrides import apply_overrides

FLAT_PART = (100.0, 60.0, 4.0)  # a tray or plate
LONG_PART = (200.0, 10.0, 10.0)  # a rod


def _box_file(tmp_path, extents, name):
    path = tmp_path / name
    trimesh.creation.box(extents).export(path)
    return path


def _frame(path, **overrides):
    s = apply_overrides(sc.load(path), **overrides)
    return resolve_frame(s, load_scene_geometry(s)), s


def _dir(view: cam.View) -> np.ndarray:
    d = view.eye - view.target
    return d / np.linalg.norm(d)


# --------------------------------------------------------------------------- no GPU


def test_default_view_is_turned_and_raised_about_up():
    c = sc.Camera()
    assert (c.view, c.fit, c.up_from) == ("auto", "box", "format")
    d, pic_up = view_direction(np.array([0.0, 1.0, 0.0]), 30.0, 20.0)
    assert math.isclose(math.degrees(math.asin(d[1])), 20.0)  # raised 20 degrees
    assert math.isclose(math.degrees(math.atan2(d[0], d[2])), 30.0)  # turned 30 to the right
    # Z up (CAD): the front is -y, the right +x, raised towards +z.
    d, _ = view_direction(np.array([0.0, 0.0, 1.0]), 30.0, 20.0)
    assert d[2] > 0 and d[0] > 0 and d[1] < 0


@pytest.mark.parametrize(
    "name, expected",
    [
        ("front", (0, 0, 1)),
        ("back", (0, 0, -1)),
        ("right", (1, 0, 0)),
        ("left", (-1, 0, 0)),
        ("top", (0, 1, 0)),
        ("bottom", (0, -1, 0)),
    ],
)
def test_named_views_relative_to_up(tmp_path, name, expected):
    path = _box_file(tmp_path, (1.0, 2.0, 3.0), "b.ply")  # +Y up (an STL is +Z)
    f, _ = _frame(path, view=name)
    assert np.allclose(_dir(f.view), expected, atol=1e-12)
    # Relative to the up axis: with Z up the front is -y and the top +z.
    zup = {"front": (0, -1, 0), "back": (0, 1, 0), "right": (1, 0, 0), "left": (-1, 0, 0)}
    zup.update({"top": (0, 0, 1), "bottom": (0, 0, -1)})
    f, _ = _frame(path, view=name, up=(0.0, 0.0, 1.0))
    assert np.allclose(_dir(f.view), zup[name], atol=1e-12)
    # Looking along up, the picture's up is the back: the front at the bottom of the picture.
    if name == "top":
        assert np.allclose(f.view.up, (0, 1, 0), atol=1e-12)


def test_iso_view_along_the_diagonal(tmp_path):
    f, _ = _frame(_box_file(tmp_path, (1.0, 1.0, 1.0), "c.ply"), view="iso")
    assert np.allclose(_dir(f.view), np.ones(3) / math.sqrt(3.0), atol=1e-12)


def test_front_sphere_is_todays_framing(tmp_path):
    """view = "front", fit = "sphere" gives the framing from before this issue, bit for bit:
    the eye along default_direction(up) at FRAME_MARGIN r / sin(half the narrower fov)."""
    for path in (MESHES / "bunny.ply", MESHES / "teapot.stl"):
        s = sc.load(path)
        s = dataclasses.replace(s, camera=sc.Camera(view="front", fit="sphere"))
        loaded = load_scene_geometry(s)
        v = resolve_frame(s, loaded).view
        up = world_up(sc.Camera(), [path])  # the format's: +Y for PLY, +Z for STL
        old = cam.frame(up, loaded.centre, loaded.radius, 800 / 600)  # no box: today's
        for k in ("eye", "target", "up"):
            assert np.array_equal(getattr(v, k), getattr(old, k)), k
        assert (v.near, v.far, v.height) == (old.near, old.far, old.height)
        half = math.radians(15.0)  # the narrower half field of view at 4:3 is the vertical
        dist = FRAME_MARGIN * loaded.radius / math.sin(half)
        front = [0.0, 0.0, dist] if path.suffix == ".ply" else [0.0, -dist, 0.0]
        assert np.allclose(old.eye - old.target, front, rtol=1e-12)


def test_box_fit_keeps_every_corner_in_view(tmp_path):
    for ext in (FLAT_PART, LONG_PART, (1.0, 1.0, 1.0)):
        path = _box_file(tmp_path, ext, "p.stl")
        for projection in ("perspective", "orthographic"):
            f, s = _frame(path, projection=projection)
            loaded = load_scene_geometry(s)
            lo, hi = loaded.bounds
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            v = f.view
            m = v.projection_matrix() @ v.view_matrix()
            clip = np.c_[corners, np.ones(8)] @ m.T
            ndc = clip[:, :3] / clip[:, 3:]
            assert np.abs(ndc[:, :2]).max() <= 1.0 / FRAME_MARGIN + 1e-9
            assert np.abs(ndc[:, :2]).max() >= 1.0 / FRAME_MARGIN - 1e-6  # fills it
            assert (ndc[:, 2] > -1).all() and (ndc[:, 2] < 1).all()  # within near and far


def test_up_from_format_and_shape(tmp_path):
    ups = FORMAT_UP
    assert ups[".glb"] == ups[".gltf"] == (0.0, 1.0, 0.0) and ups[".3mf"] == (0.0, 0.0, 1.0)
    c = world_up(sc.Camera(), ["a.3mf"])
    assert c.up == (0.0, 0.0, 1.0) and c.up_from == "given"
    assert world_up(sc.Camera(), ["a.stl"]).up == (0.0, 0.0, 1.0)  # slicers' +Z
    assert world_up(sc.Camera(), ["a.STL", "b.3mf"]).up == (0.0, 0.0, 1.0)
    assert world_up(sc.Camera(), ["a.ply"]).up == (0.0, 1.0, 0.0)
    assert world_up(sc.Camera(), ["a.3mf", "b.glb"]).up == (0.0, 1.0, 0.0)  # no one format
    given = sc.Camera(up=(1.0, 0.0, 0.0), up_from="given")
    assert world_up(given, ["a.3mf"]) is given
    # up = "auto": the thinnest axis of a flat part; a part that is not flat keeps the format's.
    shape = sc.Camera(up_from="shape")
    bounds = (np.zeros(3), np.array(FLAT_PART))
    assert world_up(shape, ["t.stl"], bounds).up == (0.0, 0.0, 1.0)
    bounds = (np.zeros(3), np.array([10.0, 12.0, 11.0]))
    assert world_up(shape, ["t.3mf"], bounds).up == (0.0, 0.0, 1.0)
    assert world_up(shape, ["t.ply"], bounds).up == (0.0, 1.0, 0.0)
    f, _ = _frame(_box_file(tmp_path, (100.0, 4.0, 60.0), "y.stl"), up="auto")
    assert f.view.up[1] > 0.5  # +y, the plate's thin axis, is up (raised 20-60 degrees)


def test_scene_keys_and_flags(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(
        f'[mesh]\npath = "{MESHES / "teapot.stl"}"\n[camera]\nview = "top"\nup = "auto"\n'
        'fit = "sphere"\n'
    )
    s = sc.load(p)
    assert (s.camera.view, s.camera.up_from, s.camera.fit) == ("top", "shape", "sphere")
    p.write_text(f'[mesh]\npath = "{MESHES / "teapot.stl"}"\n[camera]\nview = "side"\n')
    with pytest.raises(SceneError, match="camera.view"):
        sc.load(p)
    s = apply_overrides(sc.load(MESHES / "teapot.stl"), view="left", up=(0.0, 0.0, 1.0))
    assert (s.camera.view, s.camera.up, s.camera.up_from) == ("left", (0.0, 0.0, 1.0), "given")
    # A scene written out reads back to the same camera.
    (tmp_path / "w.toml").write_text(sc.to_toml(s))
    assert sc.load(tmp_path / "w.toml").camera == s.camera


def test_stiff_far_scene_keeps_exact_offset(tmp_path):
    # Far from the origin the framed eye is the target plus an exact float64 offset.
    v0, f0 = trimesh.creation.box(LONG_PART).vertices, trimesh.creation.box(LONG_PART).faces
    lo, hi = v0.min(axis=0) + 1e7, v0.max(axis=0) + 1e7
    c = (lo + hi) / 2
    view = cam.frame(sc.Camera(), c, float(np.linalg.norm(hi - lo) / 2), 4 / 3, (lo, hi))
    assert view.offset is not None and np.linalg.norm(view.offset) > 0
    assert view.near > 0 and view.far > view.near
    del f0


# --------------------------------------------------------------------------- pictures


def _coverage(img: np.ndarray) -> float:
    return float((img.max(axis=2) > 0).mean())


@pytest.mark.gpu
@pytest.mark.parametrize(
    "name, extents",
    # An STL is +Z up: the rod along y lies along the front view's depth (one along z stands
    # upright, a column a 4:3 frame cannot fill).
    [("tray", FLAT_PART), ("rod", LONG_PART), ("rod along y", (10.0, 200.0, 10.0))],
)
@pytest.mark.parametrize("up", [None, "auto"])
def test_flat_and_long_parts_fill_the_view(renderer, tmp_path, name, extents, up):
    path = _box_file(tmp_path, extents, "part.stl")
    kw = {} if up is None else {"up": up}
    img = renderer.render(path, size=(400, 300), **kw)  # every other default
    assert _coverage(img) >= 0.15, f"{name}: {_coverage(img):.3f}"


COVERED = [
    "20mm-xyz-cube.stl",
    "ADIS16480.STL",
    "counter.unitsmm.STL",
    "bunny.ply",
    "teapot.stl",
    "torus.STL",
    "CesiumMilkTruck.glb",
    "simple_pole.glb",
    "mode5.gltf",
    "counterXP.3MF",
    "pyramids.3mf",
]


@pytest.mark.gpu
@pytest.mark.parametrize("name", COVERED)
def test_repo_files_fill_the_view(renderer, name):
    img = renderer.render(MESHES / name, size=(400, 300))
    assert _coverage(img) >= 0.15, f"{name}: {_coverage(img):.3f}"


@pytest.mark.gpu
def test_todays_framing_renders_todays_pixels(renderer):
    """With view = "front", fit = "sphere" the picture is that of the explicit camera the old
    framing fitted (eye, target, up, fov, near, far)."""
    s = sc.load(MESHES / "bunny.ply")
    s = dataclasses.replace(s, camera=sc.Camera(view="front", fit="sphere"))
    loaded = load_scene_geometry(s)
    old = cam.frame(sc.Camera(), loaded.centre, loaded.radius, 800 / 600)
    explicit = dataclasses.replace(
        s,
        camera=sc.Camera(
            eye=tuple(map(float, old.eye)),
            target=tuple(map(float, old.target)),
            up=tuple(map(float, old.up)),
            near=old.near,
            far=old.far,
            up_from="given",
        ),
    )
    a = renderer.render(s, size=(160, 120), samples=0)
    b = renderer.render(explicit, size=(160, 120), samples=0)
    assert np.array_equal(a, b)
