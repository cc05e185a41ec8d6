"""The Python API with meshes in memory (#16): trimesh objects, (vertices, faces) arrays and
viewer.Mesh render exactly as the same mesh written to a file; they are refused with the
file path's messages; keywords are checked with the scene file's rules; the scene drawn is
returned on request and saved with its in-memory meshes beside it."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import viewer
from viewer.errors import ViewerError
from viewer.scene.spec import Render

SMALL = dict(size=(96, 72), samples=0)


def _icosphere():
    s = trimesh.creation.icosphere(subdivisions=2)
    return np.asarray(s.vertices), np.asarray(s.faces)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_memory_meshes_draw_as_the_same_file(renderer, tmp_path, shading):
    v, f = _icosphere()
    path = tmp_path / "s.ply"
    trimesh.Trimesh(v, f, process=False).export(path)
    want = renderer.render(path, shading=shading, **SMALL)
    assert (want.max(axis=2) > 0).mean() > 0.1
    for given in (
        (v, f),
        trimesh.Trimesh(v, f, process=False),
        viewer.Mesh(v, f),
        trimesh.Scene([trimesh.Trimesh(v, f, process=False)]),
    ):
        got = renderer.render(given, shading=shading, **SMALL)
        assert np.array_equal(got, want), type(given).__name__


@pytest.mark.gpu
def test_a_list_is_several_meshes(renderer, tmp_path):
    v, f = _icosphere()
    a, b = tmp_path / "a.ply", tmp_path / "b.ply"
    trimesh.Trimesh(v, f, process=False).export(a)
    trimesh.Trimesh(v + [2.5, 0, 0], f, process=False).export(b)
    scene = tmp_path / "two.toml"
    scene.write_text(f'[[mesh]]\npath = "{a}"\n[[mesh]]\npath = "{b}"\n')
    want = renderer.render(scene, **SMALL)
    got = renderer.render([(v, f), (v + [2.5, 0, 0], f)], **SMALL)
    assert np.array_equal(got, want)


@pytest.mark.gpu
def test_node_colours_normals_and_points_in_memory(renderer, tmp_path):
    v, f = _icosphere()
    colors = np.abs(v)  # 0..1 floats
    got = renderer.render(viewer.Mesh(v, f, colors=colors), **SMALL)
    path = tmp_path / "c.ply"
    trimesh.Trimesh(
        v, f, vertex_colors=np.rint(colors * 255).astype(np.uint8), process=False
    ).export(path)
    want = renderer.render(path, **SMALL)
    assert np.abs(got.astype(int) - want).max() <= 1  # file colours are bytes
    cloud = renderer.render(viewer.Mesh(v, None), point_size=4.0, **SMALL)
    assert 0.01 < (cloud.max(axis=2) > 0).mean() < 0.5  # discs, not a surface
    n = -v / np.linalg.norm(v, axis=1, keepdims=True)  # inward: "file" uses them as given
    inward = renderer.render(viewer.Mesh(v, f, normals=n), normals="file", **SMALL)
    outward = renderer.render(viewer.Mesh(v, f, normals=-n), normals="file", **SMALL)
    assert not np.array_equal(inward, outward)


@pytest.mark.gpu
def test_a_texture_in_memory_is_sampled(renderer):
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    tex = np.zeros((2, 2, 3), np.uint8)
    tex[0, :] = (255, 0, 0)  # top row red, bottom row blue
    tex[1, :] = (0, 0, 255)
    s = viewer.Scene(
        meshes=(
            viewer.MeshSpec(
                path="<quad>",
                data=viewer.Mesh(quad, faces, uv=uv, texture=tex),
                material=viewer.Material(ka=1.0, kd=0.0, ks=0.0),
            ),
        ),
        camera=viewer.Camera(eye=(0, 0, 4), target=(0, 0, 0), view="front"),
        lights=(),
        render=Render(width=96, height=72, samples=0, texture_filter="nearest", output="linear"),
    )
    img = renderer.render(s)
    top, bottom = img[20, 48], img[52, 48]
    assert tuple(top) == (255, 0, 0) and tuple(bottom) == (0, 0, 255)


@pytest.mark.gpu
def test_arrays_are_refused_with_one_line():
    v, f = _icosphere()
    cases = [
        ((np.zeros((3, 2)), [[0, 1, 2]]), "vertices must have shape (N, 3)"),
        ((v, f.astype(float) + 0.5), "faces must be integer node indices"),
        ((v, np.zeros((4,), int)), "faces must have shape (N, 3)"),
        ((np.array([["a", "b", "c"]]), [[0, 0, 0]]), "vertices must be numbers"),
        (42, "cannot draw a int"),
        ([], "empty list"),
    ]
    for given, problem in cases:
        with pytest.raises(ViewerError) as e:
            viewer.render(given, **SMALL)
        assert problem in str(e.value) and "\n" not in str(e.value), str(e.value)
    with pytest.raises(ViewerError, match="colors has 2 rows for 162 vertices"):
        viewer.Mesh(v, f, colors=np.zeros((2, 3)))


@pytest.mark.gpu
def test_arrays_are_repaired_and_refused_as_files_are(renderer, capfd):
    v, f = _icosphere()
    bad = np.vstack([f, [[0, 1, 10_000]]])
    renderer.render((v, bad), **SMALL)
    err = capfd.readouterr().err
    assert "<mesh>: dropped 1 of 321 cells (1 out-of-range)" in err, err
    with pytest.raises(ViewerError, match="<mesh>: the mesh has no cells"):
        renderer.render((v, np.zeros((0, 3), int)), **SMALL)


@pytest.mark.gpu
def test_keywords_are_checked_with_the_scene_files_rules(renderer):
    v, f = _icosphere()
    with pytest.raises(ViewerError) as e:
        renderer.render((v, f), colour="red", **SMALL)
    msg = str(e.value)
    assert "unknown keyword 'colour'" in msg and "color" in msg and "\n" not in msg
    with pytest.raises(ViewerError, match=r"render\(\): material.kd: must be >= 0"):
        renderer.render((v, f), kd=-1, **SMALL)
    with pytest.raises(ViewerError, match=r"lights\[0\].direction: must not be the zero vector"):
        renderer.render((v, f), lights=[{"direction": (0, 0, 0)}], **SMALL)
    green = renderer.render((v, f), color="#00ff00", ks=0.0, **SMALL)
    covered = green.max(axis=2) > 0
    assert (green[covered][:, [0, 2]] == 0).all() and green[covered][:, 1].max() > 100
    lit = renderer.render(
        (v, f),
        color=(1, 1, 1),
        ka=0.0,
        ks=0.0,
        lights=[viewer.Light("directional", (0.0, 0.0, -1.0))],
        **SMALL,
    )
    assert lit.max() > 150
    s = renderer.last_scene
    assert s.lights == (viewer.Light("directional", (0.0, 0.0, -1.0)),)
    assert (
        s.meshes[0].material.diffuse_color == (1.0, 1.0, 1.0) == s.meshes[0].material.ambient_color
    )


@pytest.mark.gpu
def test_the_scene_drawn_is_returned_and_saved_with_its_meshes(tmp_path):
    v, f = _icosphere()
    img, scene = viewer.render((v, f + 0), return_scene=True, color="hsv(200, 0.5, 0.9)", **SMALL)
    assert scene.camera.eye is not None and scene.camera.near is not None  # the fitted camera
    with pytest.raises(ViewerError, match="given in memory"):
        viewer.scene.spec.to_toml(scene)
    path = viewer.save_scene(scene, tmp_path / "saved.toml")
    assert (tmp_path / "saved-mesh-0.ply").exists()
    again = viewer.render(viewer.load_scene(path))
    assert np.array_equal(again, img)
