"""The figures on pixels, against numbers computed here: ticks where this file's own
projection of the box's tick points puts them (orthographic from the camera's definition,
perspective from its eye, target, up and fov), labels at their projected points and hidden
behind the eye, the triad turning with the camera, the box's hidden edges hidden, and the
scalar bar's pixels equal to matplotlib's viridis entries (linear and sRGB output)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from cli_run import SMALL, viewer
from test_output import encode as srgb  # IEC 61966-2-1, checked against its table there

from viewer.checking import reference as ref
from viewer.rendering import figures
from viewer.scene.labels import Label
from viewer.scene.spec import Camera, Material, MeshSpec, Render, Scene

pytestmark = pytest.mark.gpu

W, H = 320, 240
LO, HI = np.array([-0.3, 0.1, 0.0]), np.array([1.7, 1.3, 0.5])  # the box mesh's bounds
HEIGHT = 2.4  # the orthographic view's height: 100 pixels per unit
CX, CY = 0.705, 0.705  # the view's centre: box corners and ticks fall on pixel centres
WHITE = (255, 255, 255)
MESH = np.array([204.0, 76.5, 51.0])  # 255 * Ca (ka 1, no lights), within 1 after rounding


def box_ply(path, lo=LO, hi=HI):
    n = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    cells = np.array([c for a, b, c_, d in quads for c in ((a, b, c_), (a, c_, d))])
    centre = (lo + hi) / 2
    for i, (a, b, c) in enumerate(cells):  # outward
        if np.dot(np.cross(n[b] - n[a], n[c] - n[a]), n[a] + n[b] + n[c] - 3 * centre) < 0:
            cells[i] = (a, c, b)
    return ref.write_ply(path, n, cells)


def ortho_px(x: float, y: float) -> tuple[float, float]:
    """World (x, y) -> pixel (x right, y down) for the front orthographic camera."""
    s = H / HEIGHT
    return (x - CX) * s + W / 2, H / 2 - (y - CY) * s


def front_scene(path, **render) -> Scene:
    return Scene(
        meshes=(MeshSpec(path=path, material=Material(ka=1.0)),),
        camera=Camera(
            eye=(CX, CY, 5.0),
            target=(CX, CY, 0.25),
            up=(0.0, 1.0, 0.0),
            projection="orthographic",
            height=HEIGHT,
        ),  # fmt: skip
        lights=(),
        render=Render(shading="flat", width=W, height=H, samples=0, **render),
    )


def look_at_rows(eye, target, up) -> np.ndarray:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    return np.stack([s, np.cross(s, f), -f])


def persp_px(points, cam, w=W, h=H) -> tuple[np.ndarray, np.ndarray]:
    """World points -> (pixels (n, 2), eye-space depth along the view (n,)), from the camera's
    eye, target, up and vertical fov alone."""
    rows = look_at_rows(cam.eye, cam.target, cam.up)
    e = (np.asarray(points, float).reshape(-1, 3) - np.asarray(cam.eye)) @ rows.T
    t = math.tan(math.radians(cam.fov) / 2)
    nx = e[:, 0] / -e[:, 2] / (t * w / h)
    ny = e[:, 1] / -e[:, 2] / t
    return np.stack([(nx + 1) / 2 * w, (1 - ny) / 2 * h], 1), -e[:, 2]


def clusters(mask: np.ndarray) -> list[float]:
    """The centres of the runs of True in a 1-D mask."""
    out, start = [], None
    for i, v in enumerate([*mask, False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            out.append((start + i - 1) / 2)
            start = None
    return out


def is_ink(img: np.ndarray) -> np.ndarray:
    return (img == WHITE).all(axis=-1)


def test_ticks_sit_at_the_projected_tick_points(renderer, tmp_path):
    img = renderer.render(front_scene(box_ply(tmp_path / "box.ply"), bounds=True)).astype(int)
    ink = is_ink(img)
    # x: the bottom edge (y = LO[1]), ticks pointing down; 0.0, 0.5, 1.0, 1.5 (step 0.5)
    xs = [ortho_px(t, LO[1])[0] for t in (0.0, 0.5, 1.0, 1.5)]
    _, bottom = ortho_px(0.0, LO[1])
    row = int(bottom) + 4  # 4 px below the edge, inside the 6 px ticks
    x0, x1 = ortho_px(LO[0], 0)[0], ortho_px(HI[0], 0)[0]
    found = clusters(ink[row, int(x0) + 2 : int(x1) - 1])
    assert np.allclose(np.array(found) + int(x0) + 2 + 0.5, xs, atol=1.0), (found, xs)
    # y: the left edge, ticks pointing left; 0.2 .. 1.2 (step 0.2)
    ys = sorted(ortho_px(LO[0], t)[1] for t in (0.2, 0.4, 0.6, 0.8, 1.0, 1.2))
    left, _ = ortho_px(LO[0], 0.0)
    col = int(left) - 4
    y0, y1 = ortho_px(0, HI[1])[1], ortho_px(0, LO[1])[1]
    found = clusters(ink[int(y0) + 2 : int(y1) - 1, col])
    assert np.allclose(np.array(found) + int(y0) + 2 + 0.5, ys, atol=1.0), (found, ys)
    # the box's outline itself: the bottom edge's row is ink from end to end
    assert ink[int(bottom), int(x0) + 1 : int(x1) - 1].all()
    # the labels: ink below the x ticks and left of the y ticks, none between the ticks
    assert ink[int(bottom) + 10 : int(bottom) + 30, int(xs[0]) - 8 : int(xs[0]) + 8].any()
    assert ink[int(ys[0]) - 8 : int(ys[0]) + 8, int(left) - 40 : int(left) - 9].any()
    assert not ink[int(bottom) + 2 : int(bottom) + 7, int(xs[0]) + 3 : int(xs[1]) - 2].any()


def test_hidden_edges_are_hidden_and_near_edges_drawn(renderer, tmp_path):
    path = box_ply(tmp_path / "cube.ply", np.array([-0.5] * 3), np.array([0.5] * 3))
    s = Scene(
        meshes=(MeshSpec(path=path, material=Material(ka=1.0)),),
        camera=Camera(eye=(2.0, 1.6, 2.4), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0), fov=40),
        lights=(),
        render=Render(shading="flat", width=W, height=H, samples=0, bounds=True),
    )
    img = renderer.render(s).astype(int)
    cam = renderer.last_scene.camera
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    _, depth = persp_px(corners, cam)
    far, near = corners[np.argmax(depth)], corners[np.argmin(depth)]
    for corner, hidden in ((far, True), (near, False)):
        for axis in range(3):
            other = corner.copy()
            other[axis] = -other[axis]
            ((x, y),), _ = persp_px((corner + other) / 2, cam)
            patch = img[int(y) - 1 : int(y) + 2, int(x) - 1 : int(x) + 2]
            if hidden:
                assert (np.abs(patch - MESH) <= 1).all(), (corner, axis, patch)
            else:
                assert is_ink(patch).any(), (corner, axis, patch)


def test_labels_at_their_projected_points_and_hidden_behind_the_eye(renderer, tmp_path):
    path = box_ply(tmp_path / "box.ply")
    green = (0.0, 1.0, 0.0)
    p = (0.2, 1.45, 0.25)  # above the box
    base = front_scene(path).replace(camera=Camera(fov=35.0, view="iso"))
    img = renderer.render(base.replace(labels=(Label("here", p, green),))).astype(int)
    cam = renderer.last_scene.camera
    ((x, y),), _ = persp_px(p, cam)
    i, j = int(math.floor(x)), int(math.floor(y))
    assert (img[j - 1 : j + 2, i - 1 : i + 2] == (0, 255, 0)).all()  # the 3 x 3 mark
    near = img[j - 8 : j + 9, i + 5 : i + 45]
    text = (near[..., 1] > 100) & (near[..., 0] < 60) & (near[..., 2] < 60)  # green ink
    assert text.sum() > 15  # the word beside it
    assert ((img == (0, 255, 0)).all(axis=-1)).sum() <= 9 + text.sum()  # and nothing else
    behind = tuple(2 * np.array(cam.eye) - np.array(cam.target))
    img = renderer.render(base.replace(labels=(Label("gone", behind, green),))).astype(int)
    assert not (img == (0, 255, 0)).all(axis=-1).any()


def test_title_at_the_top_centre(renderer, tmp_path):
    img = renderer.render(front_scene(box_ply(tmp_path / "b.ply"), title="Title")).astype(int)
    rows, cols = np.nonzero(is_ink(img))
    assert len(rows) > 30
    assert rows.min() >= figures.MARGIN_PX and rows.max() < figures.MARGIN_PX + 24
    assert abs((cols.min() + cols.max() + 1) / 2 - W / 2) <= 2


def test_triad_turns_with_the_camera(renderer, tmp_path):
    path = box_ply(tmp_path / "b.ply")
    red, green, blue = (255, 0, 0), (0, 255, 0), (0, 0, 255)
    cx, cy = figures.triad_centre(W, H)
    for eye in ((CX, CY, 5.0), (5.0, CY, 0.25), (3.0, 2.5, 4.0)):
        cam = Camera(eye=eye, target=(CX, CY, 0.25), up=(0.0, 1.0, 0.0), fov=35.0)
        img = renderer.render(front_scene(path, axes=True).replace(camera=cam)).astype(int)
        rows = look_at_rows(eye, (CX, CY, 0.25), (0.0, 1.0, 0.0))
        box = img[int(cy) - 70 : int(cy) + 70, max(int(cx) - 70, 0) : int(cx) + 70]
        for k, c in enumerate((red, green, blue)):
            want = np.array([rows[0, k], -rows[1, k]])  # screen x right, y down
            ys, xs = np.nonzero((box == c).all(axis=-1))
            if np.linalg.norm(want) < 0.2:  # seen end on: a few pixels at most
                assert len(xs) < 12, (eye, k, len(xs))
                continue
            off = np.stack([xs + max(int(cx) - 70, 0) + 0.5 - cx, ys + int(cy) - 70 + 0.5 - cy], 1)
            axis = off[np.linalg.norm(off, axis=1) < 0.9 * figures.triad_size(W, H)]
            mean = axis.mean(axis=0)
            cos = mean @ want / np.linalg.norm(mean) / np.linalg.norm(want)
            assert cos > 0.98, (eye, k, mean, want)


def viridis() -> np.ndarray:
    from matplotlib import colormaps

    return np.asarray(colormaps["viridis"].colors, dtype=np.float64)  # (256, 3)


@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_scalar_bar_is_the_maps_entries_beside_the_object(renderer, tmp_path, output):
    path = box_ply(tmp_path / "cube.ply", np.array([-0.5] * 3), np.array([0.5] * 3))
    table = viridis()
    s = front_scene(path, output=output).replace(camera=Camera(fov=35.0, view="iso"))
    plain = renderer.render(s).astype(int)
    renderer.legend = figures.scalar_bar(table, 0.0, 3.0, "speed")
    img = renderer.render(s.replace(render=replace(s.render, scalar_bar=True))).astype(int)
    bar = renderer.figure.bars[0]
    n = len(table)
    want = table if output == "linear" else srgb(table)
    for row in range(bar.y, bar.y + bar.height):
        f = (bar.y + bar.height - (row + 0.5)) / bar.height  # from the bottom
        idx = min(int(math.floor(f * n)), n - 1)
        if abs(f * n - round(f * n)) < 1e-3:  # on a boundary between entries: skip
            continue
        got = img[row, bar.x : bar.x + bar.width]
        exp = np.round(255 * want[idx]).astype(int)
        tol = 0 if output == "linear" else 1
        assert (np.abs(got - exp) <= tol).all(), (row, idx, got[0], exp)
    # where it went: the image scaled by s = (W - strip) / W about its left-middle point,
    # the strip (the bar's block and two margins, bar.x = W - 8 - block) right of it
    assert bar.x + bar.width <= W
    s_ = (bar.x - figures.MARGIN_PX) / W
    mesh = MESH if output == "linear" else 255 * srgb(MESH / 255)
    was = np.nonzero((np.abs(plain - mesh) <= 1).all(axis=-1))
    now = np.nonzero((np.abs(img - mesh) <= 1).all(axis=-1))
    assert now[1].max() < bar.x - figures.MARGIN_PX + 1  # the object is left of the strip
    for a, b, centre in ((was[1], now[1], 0.0), (was[0], now[0], H / 2)):
        for end, add in ((a.min(), 0), (a.max(), 1)):
            want = centre + s_ * (end + add - centre)  # the pixel edge, scaled
            got = b.min() if add == 0 else b.max() + 1
            assert abs(got - want) <= 1.5, (end, got, want)
    renderer.legend = None


def test_scalar_bar_bands_show_that_many_colours(renderer, tmp_path):
    path = box_ply(tmp_path / "cube.ply", np.array([-0.5] * 3), np.array([0.5] * 3))
    table = viridis()
    renderer.legend = figures.scalar_bar(table, 1.0, 1000.0, "", log=True, bands=5)
    s = front_scene(path, scalar_bar=True).replace(camera=Camera(fov=35.0, view="iso"))
    img = renderer.render(s).astype(int)
    bar = renderer.figure.bars[0]
    column = img[bar.y : bar.y + bar.height, bar.x + bar.width // 2]
    colours = {tuple(c) for c in column}
    expect = {
        tuple(np.round(255 * table[math.floor((i + 0.5) * 256 / 5)]).astype(int)) for i in range(5)
    }
    assert colours == expect
    renderer.legend = None


def test_a_scene_without_figures_compiles_and_draws_nothing_extra(tmp_path):
    from viewer.rendering.renderer import Renderer

    path = box_ply(tmp_path / "b.ply")
    with Renderer(backend="egl") as renderer:  # its own program cache
        _nothing_extra(renderer, path)


def _nothing_extra(renderer, path):
    renderer.render(front_scene(path))
    plain = list(renderer.programs.compiled)
    assert renderer.figure is None
    assert all(k.method != "text" for k in plain)
    renderer.render(front_scene(path, axes=True, title="T"))
    extra = renderer.programs.compiled[len(plain) :]
    assert [k.method for k in extra] == ["text"]  # the mesh's program is the same one
    assert renderer.figure is not None and renderer.figure.lines


def test_cli_flags_draw_and_a_bad_title_is_one_line(tmp_path):
    path = box_ply(tmp_path / "b.ply")
    out = tmp_path / "a.png"
    r = viewer("shot", str(path), "-o", str(out), *SMALL, "--axes", "--bounds", "--title", "T")
    assert r.returncode == 0 and out.exists(), r.stderr
    bad = tmp_path / "bad.png"
    r = viewer("shot", str(path), "-o", str(bad), *SMALL, "--title", "x" * 300)
    assert r.returncode == 2 and not bad.exists()
    assert r.stderr.strip().count("\n") == 0 and "--title" in r.stderr, r.stderr
    plain = viewer("shot", str(path), "-o", str(out), *SMALL, "--explain")
    assert "figures: left out (none asked): no text program" in plain.stdout, plain.stdout
    assert "program text" not in plain.stdout and "programs compiled: 1 " in plain.stdout
    asked = viewer("shot", str(path), "-o", str(out), *SMALL, "--explain", "--axes")
    assert "figures: axes; program text" in asked.stdout, asked.stdout
    assert "programs compiled: 2 " in asked.stdout


def test_a_frame_drawn_in_pieces_draws_its_figures_once_at_the_end(renderer, tmp_path):
    from viewer.rendering.frame import resolve_frame

    s = front_scene(box_ply(tmp_path / "b.ply"), axes=True, bounds=True, title="T")
    s = s.replace(labels=(Label("p", (0.2, 0.5, 0.5), (0.0, 1.0, 0.0)),))
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded)
    target = renderer.target(W, H, 0)
    total = renderer.draw_units(loaded, frame)
    renderer.draw(loaded, frame, target.fbo)
    whole = target.read(alpha=False)
    assert is_ink(whole).sum() > 100
    for lo, hi in ((0, 5), (5, total - 1)):
        renderer.draw(loaded, frame, target.fbo, cells=(lo, hi))
        assert renderer.figure is None  # not the last piece: no figures yet
    renderer.draw(loaded, frame, target.fbo, cells=(total - 1, total))
    assert renderer.figure is not None
    assert np.array_equal(target.read(alpha=False), whole)  # blended once, over the finished scene


def test_window_toggles_reach_the_render_keys():
    from viewer.surfaces import bindings
    from viewer.surfaces import state as st

    s0 = st.State.of(Scene(meshes=(MeshSpec(path="m.ply"),), render=Render(axes=True)))
    assert s0.axes and not s0.bounds and s0.scalar_bar  # the bar: on in the window
    keys = {bindings.lookup(k): k for k in ("a", "x", "c")}
    assert set(keys) == {"axes", "bounds", "scalar bar"}
    s1 = st.COMMANDS["bounds"](st.COMMANDS["axes"](st.COMMANDS["scalar bar"](s0)))
    r = st.render_scene(s1, Scene(meshes=(MeshSpec(path="m.ply"),))).render
    assert (r.axes, r.bounds, r.scalar_bar) == (False, True, False)


def test_notebook_view_draws_the_figures_and_its_keys_toggle_them(tmp_path):
    from viewer.surfaces.notebook import View

    path = box_ply(tmp_path / "b.ply")
    red = (255, 0, 0)
    view = View(path, axes=True, title="N", size=(W, H), samples=0, backend="egl")
    try:
        first = view.frame()
        assert (first == red).all(axis=-1).sum() > 10  # the triad's X axis
        assert np.array_equal(first, viewer_render(view))  # as viewer.render draws it
        assert view.handle_event({"type": "key_down", "key": "a", "modifiers": ()})
        off = view.frame()
        assert not (off == red).all(axis=-1).any()  # A: the axes off
        assert is_ink(off[: figures.MARGIN_PX + 24]).any()  # the title stays
    finally:
        view.release()


def viewer_render(view) -> np.ndarray:
    import viewer

    return viewer.render(view.scene_now(), backend="egl")


def test_text_over_a_transparent_background_is_premultiplied_as_the_scene_is(renderer, tmp_path):
    s = front_scene(box_ply(tmp_path / "b.ply"), title="Clear", background=None)
    rgba = renderer.render(s).astype(int)
    assert rgba.shape == (H, W, 4)
    top = rgba[: figures.MARGIN_PX + 24]  # the title's band, above the box
    a = top[..., 3]
    assert (a == 255).sum() > 10 and ((a > 0) & (a < 255)).sum() > 10  # ink and its edges
    # white over transparent black: each channel equals the coverage (premultiplied)
    assert (np.abs(top[..., :3] - a[..., None]) <= 1).all()


def test_bounds_framing_holds_the_whole_box(renderer, tmp_path):
    """With bounds, the fitted view holds the box's eight corners (projected here from the
    resolved camera alone), where the nodes' own fit of a sphere leaves corners out."""
    from viewer.checking.exact import icosphere
    from viewer.scene.memory import Mesh

    nodes, cells = icosphere(3)
    spec = MeshSpec(path=tmp_path / "sphere", data=Mesh(nodes, cells))
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    lo, hi = nodes.min(axis=0), nodes.max(axis=0)
    corners = lo + (corners + 1) / 2 * (hi - lo)
    inside = []
    for bounds in (False, True):
        s = Scene(meshes=(spec,), render=Render(width=W, height=H, samples=0, bounds=bounds))
        renderer.render(s)
        cam = renderer.last_scene.camera
        px, depth = persp_px(corners, cam)
        assert (depth > 0).all()
        inside.append(bool(((px >= 0) & (px <= [W, H])).all()))
    assert inside == [False, True]
