"""The first view centres what is drawn (issue 24, section 6): the default framing fits the
projection of the meshes' nodes, not of their bounding box's corners.

Measured on the rendered image: the bounds of the covered (non-background) pixels, whose
centre must lie within 8% of the frame's middle; and against a numpy projection of every node
through the view's own matrices (the nodes' projected bounds touch the margin and are centred).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from viewer.checking import reference as ref
from viewer.geometry.loading import load_scene_geometry
from viewer.rendering import camera as cam
from viewer.rendering.frame import resolve_frame
from viewer.rendering.framing import box_fit, support_nodes, view_direction
from viewer.rendering.upright import world_up
from viewer.scene import spec as sc

W, H = 200, 150


def _cone(path):
    m = trimesh.creation.cone(radius=0.5, height=2.0, sections=48)  # apex up (+z)
    return ref.write_ply(path, np.asarray(m.vertices), np.asarray(m.faces))


def _l_shape(path):
    a = trimesh.creation.box((2.0, 0.4, 0.6), trimesh.transformations.translation_matrix((1, 0, 0)))
    b = trimesh.creation.box((0.4, 2.0, 0.6), trimesh.transformations.translation_matrix((0, 1, 0)))
    m = trimesh.util.concatenate([a, b])
    return ref.write_ply(path, np.asarray(m.vertices), np.asarray(m.faces))


def _tall_thin(path):
    # A leaning mast: thin, tall, its top off to one side of the base (a sheared cylinder).
    m = trimesh.creation.cylinder(radius=0.05, height=3.0, sections=24)  # along z
    v = np.asarray(m.vertices)[:, [0, 2, 1]] * (1.0, 1.0, -1.0)  # along y (up), not mirrored
    v[:, 0] += 0.4 * (v[:, 1] + 1.5)  # shear: the top 1.2 to the right of the bottom
    return ref.write_ply(path, v, np.asarray(m.faces))


def _pyramid_corner(path):
    # A tetrahedron at a corner of its box: the box's projection is centred, its own is not.
    nodes = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    cells = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return ref.write_ply(path, nodes, cells)


MESHES = {"cone": _cone, "L": _l_shape, "tall-thin": _tall_thin, "corner": _pyramid_corner}


def _scene(path, **camera):
    return sc.Scene(
        meshes=(sc.MeshSpec(path=path),),
        camera=sc.Camera(**camera),
        render=sc.Render(width=W, height=H, samples=0, output="linear"),
    )


def _projected(view: cam.View, nodes: np.ndarray) -> np.ndarray:
    """Every node in pixel coordinates (x right, y down), by the view's own matrices."""
    m = view.projection_matrix() @ view.view_matrix()
    c = np.c_[nodes, np.ones(len(nodes))] @ m.T
    return np.stack([(c[:, 0] / c[:, 3] + 1) / 2 * W, (1 - c[:, 1] / c[:, 3]) / 2 * H], 1)


@pytest.mark.parametrize("name", list(MESHES))
@pytest.mark.parametrize(
    "camera", [{}, {"up": (0.0, 0.0, 1.0), "up_from": "given"}, {"projection": "orthographic"}]
)
def test_the_nodes_projection_is_centred_and_fills_the_margin(tmp_path, name, camera):
    """No GL: the framed view puts the nodes' projected bounds' centre in the frame's middle
    and their tighter side at the margin (1/1.05 of the frame)."""
    path = MESHES[name](tmp_path / f"{name}.ply")
    s = _scene(path, **camera)
    view = resolve_frame(s, load_scene_geometry(s)).view
    nodes = np.asarray(trimesh.load(path, process=False).vertices, np.float64)
    p = _projected(view, nodes)
    lo, hi = p.min(axis=0), p.max(axis=0)
    off = ((lo + hi) / 2 - (W / 2, H / 2)) / (W, H)  # the centre's offset, shares of the frame
    assert np.abs(off).max() <= 1e-6, off
    # The tighter side fills the frame less the margin, unless the eye was held back so
    # that the farthest node is at most 3 times as far as the nearest (camera.DEPTH_SPREAD).
    share = (hi - lo) / (W, H)
    depth = (nodes - view.eye) @ view.forward
    held_back = "projection" not in camera and depth.max() >= 3.0 * depth.min() * (1 - 1e-9)
    assert depth.max() <= 3.0 * depth.min() * (1 + 1e-9)
    if held_back:
        assert share.max() < 1 / 1.05, share
    else:
        assert share.max() == pytest.approx(1 / 1.05, rel=1e-6), share


@pytest.mark.gpu
@pytest.mark.parametrize("name", list(MESHES))
@pytest.mark.parametrize("view", ["auto", "front", "right", "iso"])
def test_what_is_drawn_is_centred_in_the_picture(renderer, tmp_path, name, view):
    """The covered pixels' bounds: their centre within 8% of the frame's middle (the box's
    fit left the cone and the corner tetrahedron 9-25% off)."""
    path = MESHES[name](tmp_path / f"{name}.ply")
    s = _scene(path, view=view)
    frame = resolve_frame(s, load_scene_geometry(s))
    img = renderer.render(s, frame=frame)
    ys, xs = np.nonzero(img.max(axis=2) > 0)
    assert len(xs) > 100
    cx = (xs.min() + xs.max() + 1) / 2
    cy = (ys.min() + ys.max() + 1) / 2
    assert abs(cx - W / 2) <= 0.08 * W and abs(cy - H / 2) <= 0.08 * H, (name, view, cx, cy)
    # ... and it is the margin's fill, not a smaller picture that happens to be centred,
    # unless the eye was held back (the cone seen apex-on; the mast seen from above by auto)
    fill = max((xs.max() - xs.min() + 1) / W, (ys.max() - ys.min() + 1) / H)
    nodes = np.asarray(trimesh.load(path, process=False).vertices, np.float64)
    depth = (nodes - frame.view.eye) @ frame.view.forward
    held_back = depth.max() >= 3.0 * depth.min() * (1 - 1e-9)
    assert fill >= (0.5 if held_back else 0.9), fill


def test_support_nodes_give_the_fit_of_all_nodes():
    """box_fit of the few support nodes equals box_fit of every node (random clouds, every
    mode frame() reads), and the support is a handful of nodes."""
    rng = np.random.default_rng(3)
    half_v = math.radians(15.0)
    for k in range(20):
        nodes = rng.standard_normal((5000, 3)) * rng.uniform(0.1, 3.0, 3) + rng.normal(size=3)
        d, up = view_direction(np.array([0.0, 1.0, 0.0]), 30.0 * k, 20.0 - 5 * k)
        for free in (True, False):
            for ortho in (False, True):
                target = nodes.mean(axis=0)
                s = support_nodes([nodes[:2000], nodes[2000:]], d, up, half_v, 4 / 3, free, ortho)
                assert len(s) <= 12
                full = box_fit(nodes - target, d, up, half_v, 4 / 3, free)
                few = box_fit(s - target, d, up, half_v, 4 / 3, free)
                if ortho:
                    np.testing.assert_allclose(few[2], full[2], rtol=1e-12)
                    np.testing.assert_allclose(few[4], full[4], rtol=1e-12, atol=1e-12)
                else:
                    np.testing.assert_allclose(few[0], full[0], rtol=1e-12)
                    np.testing.assert_allclose(few[1], full[1], rtol=1e-12, atol=1e-12)
                depth = (s - target) @ d, (nodes - target) @ d
                assert depth[0].max() == depth[1].max() and depth[0].min() == depth[1].min()


def test_the_windows_home_view_is_shots_framing(tmp_path):
    """The window's controller frames its home view (and a resize or reload) on the nodes
    as `viewer shot` does: the same eye and target as resolve_frame's."""
    from viewer.surfaces.controller import Controller

    path = _cone(tmp_path / "cone.ply")
    s = _scene(path)
    loaded = load_scene_geometry(s)
    shot = resolve_frame(s, loaded).view
    camera = world_up(s.camera, [m.path for m in s.meshes], loaded.bounds)
    c = Controller(camera, loaded.centre, loaded.radius, W / H, loaded.bounds, loaded.points)
    assert np.array_equal(c.home.eye, shot.eye) and np.array_equal(c.home.target, shot.target)
    c.rebound(camera, loaded.centre, loaded.radius, loaded.bounds, loaded.points)
    assert np.array_equal(c.home.eye, shot.eye)
    c.resize(2.0)  # a wider window: framed again, centred again
    wide = cam.frame(camera, loaded.centre, loaded.radius, 2.0, loaded.bounds, loaded.points)
    assert np.array_equal(c.home.eye, wide.eye)
    boxed = cam.frame(camera, loaded.centre, loaded.radius, W / H, loaded.bounds)
    assert not np.array_equal(boxed.target, shot.target)  # the box's framing is another
