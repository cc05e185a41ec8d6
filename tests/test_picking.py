"""Window picking (viewer/rendering/picking.py) against this test's own ray cast: rays built
from the camera's basis (not the inverse projection), each triangle's hit solved as a 3x3
linear system (not Moller-Trumbore), on a mesh the test writes; and the `I` toggle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from viewer.geometry.loading import load_scene_geometry
from viewer.rendering.camera import View
from viewer.rendering.picking import Pick, field_value, pick
from viewer.scene import spec as sc
from viewer.surfaces import bindings, commands, state


def two_boxes_obj(path: Path) -> Path:
    """A box and a smaller one in front of it (towards +z), so that some rays pass the
    near box's cells on their way: the nearest hit must win."""
    lines, cells, n = [], [], 0
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for centre, half in (((0.0, 0.0, 0.0), (0.5, 0.4, 0.3)), ((0.1, 0.05, 0.5), (0.2, 0.15, 0.1))):
        for x in (-1, 1):
            for y in (-1, 1):
                for z in (-1, 1):
                    p = [c + s * h for c, s, h in zip(centre, (x, y, z), half, strict=True)]
                    lines.append("v {} {} {}".format(*p))
        cells += [(n + a, n + b, n + c, n + d) for a, b, c, d in quads]
        n += 8
    lines += [f"f {a + 1} {b + 1} {c + 1}\nf {a + 1} {c + 1} {d + 1}" for a, b, c, d in cells]
    path.write_text("\n".join(lines) + "\n")
    return path


def view(projection: str) -> View:
    return View(
        eye=np.array([0.7, 0.9, 3.0]),
        target=np.array([0.05, -0.02, 0.1]),
        up=np.array([0.0, 1.0, 0.0]),
        fov=40.0,
        projection=projection,
        near=0.5,
        far=10.0,
        height=1.6,
        aspect=4 / 3,
    )


def reference_ray(v: View, x: float, y: float, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    """The ray through window position (x, y) from the camera's own basis."""
    f = (v.target - v.eye) / np.linalg.norm(v.target - v.eye)
    r = np.cross(f, v.up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    nx, ny = 2 * x / w - 1, 1 - 2 * y / h
    if v.projection == "orthographic":
        return v.eye + nx * v.height / 2 * v.aspect * r + ny * v.height / 2 * u, f
    t = np.tan(np.radians(v.fov) / 2)
    d = f + nx * t * v.aspect * r + ny * t * u
    return v.eye, d / np.linalg.norm(d)


def reference_hit(nodes, cells, o, d):
    """(cell, point) of the nearest hit by solving o + t d = a + s (b - a) + q (c - a)."""
    best = (None, None, np.inf)
    for k, (ia, ib, ic) in enumerate(cells):
        a, b, c = nodes[ia], nodes[ib], nodes[ic]
        m = np.column_stack([-d, b - a, c - a])
        if abs(np.linalg.det(m)) < 1e-12:
            continue
        t, s, q = np.linalg.solve(m, o - a)
        if s >= 0 and q >= 0 and s + q <= 1 and 0 < t < best[2]:
            best = (k, o + t * d, t)
    return best[0], best[1]


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_pick_is_the_nearest_hit_and_its_nearest_node(tmp_path, projection):
    scene = sc.load(two_boxes_obj(tmp_path / "boxes.obj"))
    geo = load_scene_geometry(scene).geometries[0]
    nodes, cells = np.asarray(geo.nodes, np.float64), np.asarray(geo.cells, np.int64)
    v, w, h = view(projection), 80, 60
    hits = misses = near_box = 0
    for y in np.arange(0.5, h, 2.0):
        for x in np.arange(0.5, w, 2.0):
            got = pick([geo], v, x, y, w, h)
            cell, point = reference_hit(nodes, cells, *reference_ray(v, x, y, w, h))
            if cell is None:
                assert got is None, (x, y, got)
                misses += 1
                continue
            assert got is not None, (x, y)
            hits += 1
            near_box += point[2] > 0.35  # on the small box (the big one ends at z 0.3)
            np.testing.assert_allclose(got.point, point, rtol=0, atol=1e-9)
            corners = cells[cell]
            want = corners[np.argmin(np.linalg.norm(nodes[corners] - point, axis=1))]
            assert got.node == want and got.position == tuple(nodes[want])
            assert got.mesh == 0 and got.value is None
            # the cell may differ only where the ray meets an edge two cells share
            if got.cell != cell:
                assert set(cells[got.cell]) & set(cells[cell]), (x, y)
    assert hits > 150 and misses > 500 and near_box > 30  # the cases all came up


def test_pick_takes_the_nearest_of_several_meshes(tmp_path):
    scene = sc.load(two_boxes_obj(tmp_path / "boxes.obj"))
    geo = load_scene_geometry(scene).geometries[0]
    v = view("perspective")
    one = pick([geo], v, 40.5, 30.5, 80, 60)
    assert one is not None
    both = pick([geo, geo], v, 40.5, 30.5, 80, 60)  # the same mesh twice: the first wins ties
    assert both is not None and both.mesh == 0 and both.point == one.point

    class Points:  # a point cloud: no cells to hit
        nodes = np.zeros((3, 3))
        cells = np.zeros((0, 3), np.uint32)

    again = pick([Points(), geo], v, 40.5, 30.5, 80, 60)
    assert again is not None and again.mesh == 1 and again.node == one.node
    assert pick([Points()], v, 40.5, 30.5, 80, 60) is None


def test_the_line_names_node_position_and_value():
    p = Pick(mesh=0, cell=7, point=(1.0, 2.0, 3.0), node=5, position=(1.5, 2.0, 3.25), distance=2)
    assert p.line() == "pick: mesh 0 node 5 at (1.5, 2, 3.25) (cell 7, hit 1, 2, 3)"
    with_value = Pick(0, 7, (1.0, 2.0, 3.0), 5, (1.5, 2.0, 3.25), 2.0, 0.125)
    assert "at (1.5, 2, 3.25), value 0.125 (cell 7" in with_value.line()


def test_a_pick_on_a_field_reports_the_picked_nodes_value():
    """The field drawn is x + 10 y at each node: the line's value is that of its node."""
    from viewer.geometry.memory import raw_from_data
    from viewer.geometry.mesh import build
    from viewer.scene.memory import Mesh

    nodes = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
    mesh = Mesh(nodes, [[0, 1, 2], [0, 2, 3]], fields={"s": nodes[:, 0] + 10 * nodes[:, 1]})
    geo = build(raw_from_data(mesh, "<m>"), Path("<m>"), scalars="s")
    v = View(
        eye=np.array([0.0, 0.0, 4.0]),
        target=np.zeros(3),
        up=np.array([0.0, 1.0, 0.0]),
        fov=40.0,
        projection="perspective",
        near=0.5,
        far=10.0,
        height=1.6,
        aspect=1.0,
    )
    hit = pick([geo], v, 60.5, 20.5, 80, 80)  # near the (1, 1) corner
    assert hit is not None
    x, y, _ = hit.position
    assert hit.value == pytest.approx(x + 10 * y) and hit.value == pytest.approx(11.0)
    assert field_value(build(raw_from_data(mesh, "<m>"), Path("<m>")), 0) is None


def test_i_toggles_picking():
    assert bindings.lookup("i") == "picking"

    class Host:
        def __init__(self) -> None:
            self.state = state.State(shading="phong", materials=())

    host = Host()
    assert host.state.picking  # on at start
    commands.run(host, "picking")  # type: ignore[arg-type]
    assert not host.state.picking
    commands.run(host, "picking")  # type: ignore[arg-type]
    assert host.state.picking
