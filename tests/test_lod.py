"""Levels of detail (rendering/lod.py) and the full frame drawn in pieces.

A proxy is held against the full mesh's own picture, drawn by the same renderer at rest:
its silhouette within 1 px and its interior within 4/255 on average (a sphere, a cube with
sharp edges), every part's colour where the full picture has it (a two-material glTF), the
subsampled point cloud's colours; the pieces of a full frame against one whole draw (max
difference 0). `Budget`, the window's choice of level, is pure and tested without GL.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES

from viewer.rendering import lod
from viewer.rendering.frame import resolve_frame
from viewer.rendering.lights import default_lights
from viewer.rendering.lod import Budget
from viewer.scene import spec as sc

W, H = 400, 300


def _scene(path: Path, **render) -> sc.Scene:
    s = sc.load(path)
    return s.replace(render=dataclasses.replace(s.render, width=W, height=H, **render))


def _draw(renderer, loaded, frame) -> np.ndarray:
    t = renderer.target(W, H, loaded.scene.render.samples)
    renderer.draw(loaded, frame, t.fbo)
    return t.read(alpha=False).astype(int)


def _dilate(m: np.ndarray, k: int = 1) -> np.ndarray:
    for _ in range(k):
        m = m | np.roll(m, 1, 0) | np.roll(m, -1, 0) | np.roll(m, 1, 1) | np.roll(m, -1, 1)
    return m


def _erode(m: np.ndarray, k: int) -> np.ndarray:
    return ~_dilate(~m, k)


def _full_and_proxy(renderer, path: Path, target: int, **render):
    s = _scene(path, samples=0, **render)
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded)
    p = lod.proxy(loaded.geometries[0], target, s.meshes[0])
    proxy = dataclasses.replace(loaded, geometries=[p])
    return _draw(renderer, loaded, frame), _draw(renderer, proxy, frame), loaded, p


def _within(a: np.ndarray, b: np.ndarray, px: int) -> bool:
    """Each mask lies within `px` pixels of the other."""
    return not (a & ~_dilate(b, px)).any() and not (b & ~_dilate(a, px)).any()


@pytest.mark.gpu
def test_a_sphere_proxy_keeps_the_silhouette_within_1px_and_the_shading(renderer, tmp_path):
    import trimesh

    path = tmp_path / "sphere.ply"
    trimesh.creation.icosphere(subdivisions=6).export(path)  # 81,920 cells
    full, proxy, loaded, p = _full_and_proxy(renderer, path, 5000)
    assert len(p.cells) < len(loaded.geometries[0].cells) / 10
    fm, pm = full.any(axis=2), proxy.any(axis=2)
    assert fm.sum() > 0.2 * W * H  # the sphere fills the frame: the test means something
    assert _within(fm, pm, 1)
    inside = _erode(fm & pm, 3)
    assert np.abs(full - proxy)[inside].mean() <= 4.0


@pytest.mark.gpu
def test_a_cube_proxy_keeps_its_sharp_edges(renderer, tmp_path):
    """'auto' normals split the proxy at its creases too: the faces stay flat-shaded."""
    import trimesh

    box = trimesh.creation.box()
    for _ in range(5):
        box = box.subdivide()  # 12,288 cells, coplanar in each face
    path = tmp_path / "cube.ply"
    box.export(path)
    s = _scene(path, samples=0).replace(
        camera=sc.Camera(eye=(2.0, 1.6, 2.4), target=(0.0, 0.0, 0.0))
    )
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded)
    # One light, the default kit's key: the fill's faint highlight tail would vary a face by a
    # level or two (8 colours on three faces), which is not what this test is about.
    s = s.replace(lights=default_lights(frame.view)[:1])
    frame = resolve_frame(s, loaded)
    p = lod.proxy(loaded.geometries[0], 1500, s.meshes[0])
    assert len(p.cells) < 3000
    full = _draw(renderer, loaded, frame)
    proxy = _draw(renderer, dataclasses.replace(loaded, geometries=[p]), frame)
    fm, pm = full.any(axis=2), proxy.any(axis=2)
    assert _within(fm, pm, 1)
    inside = _erode(fm & pm, 3)
    assert np.abs(full - proxy)[inside].mean() <= 4.0
    # three faces in view, each one colour in the full picture: so in the proxy's
    colors = {tuple(c) for c in full[inside].reshape(-1, 3)}
    assert len(colors) <= 6, len(colors)


def _two_materials(path: Path) -> None:
    """A sphere whose upper half is red and lower half blue: two glTF primitives."""
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=5)
    up = s.triangles_center[:, 1] > 0
    scene = trimesh.Scene()
    for mask, rgba in ((up, [230, 20, 20, 255]), (~up, [20, 20, 230, 255])):
        m = s.submesh([np.flatnonzero(mask)], append=True)
        m.visual = trimesh.visual.TextureVisuals(
            material=trimesh.visual.material.PBRMaterial(baseColorFactor=rgba)
        )
        scene.add_geometry(m)
    scene.export(path)


@pytest.mark.gpu
def test_a_proxy_keeps_every_parts_colour(renderer, tmp_path):
    path = tmp_path / "two.glb"
    _two_materials(path)
    full, proxy, loaded, p = _full_and_proxy(renderer, path, 2000)
    g = loaded.geometries[0]
    assert len(g.parts) == 2 and len(p.cells) < len(g.cells) / 4
    assert [q.material for q in p.parts] == [q.material for q in g.parts]
    fm = full.any(axis=2)
    inside = _erode(fm & proxy.any(axis=2), 3)
    # the seam may move by a voxel: its size in pixels (the unit sphere's radius in pixels)
    radius_px = np.sqrt(fm.sum() / np.pi)
    voxel_px = int(np.ceil(lod.voxel_size(g.nodes, 2000) * radius_px))
    red = lambda im: im[..., 0] > im[..., 2] + 20  # noqa: E731
    blue = lambda im: im[..., 2] > im[..., 0] + 20  # noqa: E731
    for hue in (red, blue):
        a, b = hue(full) & inside, hue(proxy) & inside
        assert a.sum() > 0.2 * inside.sum()
        assert abs(int(a.sum()) - int(b.sum())) < 0.1 * a.sum()  # the seam: within a voxel
        assert not (a & ~_dilate(b, voxel_px)).any() and not (b & ~_dilate(a, voxel_px)).any()


def test_small_parts_are_kept_whole_and_every_part_stays():
    """simple_pole.glb: eleven parts, seven of 12 cells; none vanishes in the voxels."""
    from viewer.geometry.mesh import load_geometry

    g = load_geometry(MESHES / "simple_pole.glb", normals="auto")
    p = lod.proxy(g, 100)
    assert [q.material for q in p.parts] == [q.material for q in g.parts]
    assert all(q.count > 0 for q in p.parts)
    small = [(a, b) for a, b in zip(g.parts, p.parts, strict=True) if a.count <= lod.SMALL_PART]
    assert small and all(a.count == b.count for a, b in small)


def test_texture_coordinates_stay_apart_at_a_seam():
    """CesiumMilkTruck.glb is textured: its proxy keeps UVs within the file's range."""
    from viewer.geometry.mesh import load_geometry

    g = load_geometry(MESHES / "CesiumMilkTruck.glb", normals="auto")
    p = lod.proxy(g, 1000)
    assert p.uv is not None and len(p.uv) == len(p.nodes)
    assert (p.uv.min(axis=0) >= g.uv.min(axis=0) - 1e-6).all()
    assert (p.uv.max(axis=0) <= g.uv.max(axis=0) + 1e-6).all()
    assert [q.material for q in p.parts] == [q.material for q in g.parts]


def test_a_point_cloud_is_subsampled_with_its_colours():
    from viewer.geometry.mesh import Geometry

    rng = np.random.default_rng(1)
    nodes = rng.normal(size=(10_000, 3))
    colors = rng.random((10_000, 3)).astype(np.float32)
    g = Geometry(nodes=nodes, cells=np.zeros((0, 3), np.uint32), node_colors=colors, kind="points")
    p = lod.proxy(g, 1000)
    assert p.kind == "points" and 900 <= len(p.nodes) <= 1000
    i = np.flatnonzero((nodes[:, None, :] == p.nodes[None, :5, :]).all(axis=2).any(axis=1))
    assert np.array_equal(colors[i], p.node_colors[:5])


def test_levels_come_coarsest_first_and_small_meshes_are_shared(tmp_path):
    import trimesh

    from viewer.geometry.loading import load_scene_geometry

    trimesh.creation.icosphere(subdivisions=6).export(tmp_path / "big.ply")  # 81,920
    trimesh.creation.icosphere(subdivisions=2).export(tmp_path / "small.ply")  # 320
    scene = sc.Scene(
        meshes=(sc.MeshSpec(path=tmp_path / "big.ply"), sc.MeshSpec(path=tmp_path / "small.ply"))
    )
    loaded = load_scene_geometry(scene)
    levels = list(lod.levels(loaded, (5000, 20_000, 80_000)))
    assert [lv.full for lv in levels] == [False, False]  # 80k: nothing to gain
    assert levels[0].cells < levels[1].cells < lod.full_level(loaded).cells
    for lv in levels:
        assert lv.loaded.geometries[1] is loaded.geometries[1]
        assert lv.loaded.centre is loaded.centre and lv.loaded.origin is loaded.origin
        assert lv.label.startswith("proxy ")


@pytest.mark.gpu
@pytest.mark.parametrize(
    "name, render",
    [
        ("bunny.ply", {"samples": 4}),
        ("simple_pole.glb", {"samples": 4, "wireframe": True}),
        ("CesiumMilkTruck.glb", {"samples": 0, "node_normals": True}),
        ("points_cloudcompare.xyz", {"samples": 0}),
    ],
)
def test_a_frame_drawn_in_pieces_equals_one_draw(renderer, name, render):
    s = _scene(MESHES / name, **render)
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded)
    # The second draw: the first draws with uniforms, the later ones with the values frozen
    # in (test_freeze: within 1 level of it; the bunny's default frame has one such pixel).
    _draw(renderer, loaded, frame)
    whole = _draw(renderer, loaded, frame)
    n = renderer.draw_units(loaded, frame)
    assert n > 0
    t = renderer.target(W, H, s.render.samples)
    for pieces in (2, 7):
        cuts = np.linspace(0, n, pieces + 1).astype(int)
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            renderer.draw(loaded, frame, t.fbo, cells=(int(lo), int(hi)))
        assert np.abs(t.read(alpha=False).astype(int) - whole).max() == 0, pieces


def test_budget_picks_the_finest_level_that_fits():
    b = Budget(33.0)
    cands = [(1_000_000, 4), (1_000_000, 0), (80_000, 0), (20_000, 0)]
    assert b.pick(cands) == 3  # nothing known: the coarsest
    b.measured((20_000, 0), 4.0)
    b.presented(5.0)
    # 80k from 20k: 4 ms * 4 + 5 ms = 21 ms fits; a million: 200 ms does not
    assert b.estimate((80_000, 0)) == pytest.approx(21.0)
    assert b.pick(cands) == 2
    b.measured((80_000, 0), 40.0)  # measured slower than guessed: the measurement wins
    assert b.pick(cands) == 3
    b.measured((1_000_000, 4), 20.0)  # a small full frame that fits with MSAA
    assert b.estimate((1_000_000, 0)) == pytest.approx(25.0)  # no cheaper than with MSAA
    assert b.pick(cands) == 0


@pytest.mark.gpu
def test_renderer_frame_budget_draws_proxies_once_the_full_frame_is_over_it(tmp_path):
    """Renderer(frame_budget_ms=...): the first render is the full scene; once that took
    longer than the budget, repeated renders draw a proxy; without a budget, never."""
    import trimesh

    from viewer.rendering.renderer import Renderer

    path = tmp_path / "sphere.ply"
    trimesh.creation.icosphere(subdivisions=6).export(path)
    with Renderer(backend="egl", frame_budget_ms=1e-6) as r:
        first = r.render(path, size=(W, H), samples=0)
        assert r.level == "full"
        second = r.render(path, size=(W, H), samples=0)
        assert r.level.startswith("proxy ")
        fm, pm = first.any(axis=2), second.any(axis=2)
        assert _within(fm, pm, 1)
    with Renderer(backend="egl") as r:
        r.render(path, size=(W, H), samples=0)
        again = r.render(path, size=(W, H), samples=0)
        assert r.level == "full" and (again == first).all()


def test_the_title_says_the_level_and_what_is_loading():
    from viewer.surfaces import state as st

    s = st.State.of(sc.Scene(meshes=(sc.MeshSpec(path=Path("m.ply")),)))
    t = st.describe(s, 1, 12.34, level="proxy 20k", loading="proxies")
    assert t.endswith(" | proxy 20k | loading proxies | 12.3 ms")
    assert " | full | " in st.describe(s, 1, 5.0, level="full")


def test_render_frame_budget_ms_is_a_scene_key(tmp_path):
    from viewer.errors import SceneError

    assert sc.Render().frame_budget_ms == 33.0
    (tmp_path / "m.ply").write_text("")
    path = tmp_path / "s.toml"
    path.write_text('[mesh]\npath = "m.ply"\n[render]\nframe_budget_ms = 0\n')
    assert sc.load(path).render.frame_budget_ms == 0.0
    path.write_text('[mesh]\npath = "m.ply"\n[render]\nframe_budget_ms = -1\n')
    with pytest.raises(SceneError, match="render.frame_budget_ms"):
        sc.load(path)


def test_budget_tries_a_finer_level_again_when_the_machine_gets_faster():
    b = Budget(33.0)
    cands = [(80_000, 0), (20_000, 0)]
    b.measured((80_000, 0), 50.0)  # did not fit (a loaded machine)
    b.measured((20_000, 0), 10.0)
    picks = [b.pick(cands) for _ in range(lod.PROBE_FRAMES + 1)]
    assert picks == [1] * lod.PROBE_FRAMES + [0]  # one probe, PROBE_FRAMES on
    b.measured((80_000, 0), 25.0)  # it fits now
    assert b.pick(cands) == 0
    b.measured((80_000, 0), 200.0)  # far over: never probed again
    b.measured((80_000, 0), 200.0)
    assert all(b.pick(cands) == 1 for _ in range(3 * lod.PROBE_FRAMES))


def test_the_window_head_start_loads_what_the_loader_would(tmp_path):
    """`viewer show` reads the first scene while the window opens (HeadStart): the same
    geometry and coarse level as the loader's own load, stamps taken before the read, and a
    file that cannot be read fails there as it would in the loader (raised by take())."""
    import trimesh

    from viewer.errors import ViewerError
    from viewer.geometry.loading import load_scene_geometry
    from viewer.scene.overrides import as_scene
    from viewer.surfaces.window import HeadStart, _stamp

    p = tmp_path / "s.ply"
    trimesh.creation.icosphere(subdivisions=6).export(p)  # 81,920 cells: a coarse level
    scene = as_scene(p)
    stamps, loaded, levels, coarse = HeadStart(scene).take()
    assert stamps == _stamp([p])
    want = load_scene_geometry(scene)
    assert np.array_equal(loaded.geometries[0].nodes, want.geometries[0].nodes)
    assert np.array_equal(loaded.geometries[0].cells, want.geometries[0].cells)
    first = next(lod.levels(want))
    assert coarse is not None and coarse.cells == first.cells
    assert coarse.loaded.geometries[0].has_node_normals  # prepared off the loop
    assert [lv.cells for lv in levels] == [lv.cells for lv in lod.levels(want)][1:]
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat nonsense\nend_header\n")
    with pytest.raises(ViewerError):
        HeadStart(as_scene(tmp_path / "bad.ply")).take()
