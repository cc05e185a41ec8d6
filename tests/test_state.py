"""The window's state and key commands (no display), and on the shared EGL context: the
frames they make against the numpy model, and the screenshot scene against the frame."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from viewer.checking import model
from viewer.rendering import camera as cam
from viewer.rendering.lights import default_lights
from viewer.rendering.plan import Terms
from viewer.scene.spec import Light, MeshSpec, Render, Scene
from viewer.surfaces import state as st

TWO_LIGHTS = (
    Light("directional", (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)),
    Light("point", (2.0, 1.0, 3.0), (0.5, 0.5, 0.5)),
)


def run(s: st.State, *names: str) -> st.State:
    for n in names:
        s = st.COMMANDS[n](s)
    return s


@pytest.fixture(scope="module")
def sphere(tmp_path_factory):
    import trimesh

    p = tmp_path_factory.mktemp("mesh") / "sphere.ply"
    trimesh.creation.icosphere(subdivisions=3).export(p)
    return Scene(
        meshes=(MeshSpec(path=p),), render=Render(width=160, height=120, samples=0, shading="phong")
    )


def test_commands_change_one_thing_each(sphere):
    s0 = st.State.of(sphere)
    assert run(s0, "shading flat").shading == "flat"
    assert run(s0, "shading cycle").shading == "flat"  # phong -> flat
    assert run(s0, "shading cycle", "shading cycle").shading == "gouraud"
    assert run(s0, "term specular").terms == Terms(specular=False)
    assert run(s0, "term specular", "term specular") == s0
    m = s0.materials[0]
    assert run(s0, "n x2").materials[0].n == 2 * m.n
    assert run(s0, "n x2", "n /2") == s0
    assert run(s0, "ks +0.1").materials[0].ks == 0.6
    assert run(s0, "ks +0.1", "ks -0.1") == s0  # exactly back: no drift in 0.1 steps
    assert run(s0, *["ks -0.1"] * 8).materials[0].ks == 0.0  # stops at zero
    assert run(s0, "wireframe").wireframe and run(s0, "cull back").cull_back
    assert run(s0, "node normals").node_normals and run(s0, "headlight").headlight


def test_light_cycle_all_then_each_alone(sphere):
    scene = dataclasses.replace(sphere, lights=TWO_LIGHTS)
    s = st.State.of(scene)
    view = cam.frame(scene.camera, np.zeros(3), 1.0, 4 / 3)
    seen = []
    for _ in range(3):
        seen.append(st.frame(s, scene, view).lights)
        s = st.cycle_light(s, 2)
    assert seen == [TWO_LIGHTS, TWO_LIGHTS[:1], TWO_LIGHTS[1:]]
    assert s.light == -1
    assert st.cycle_light(st.State.of(sphere), 1).light == -1  # one light: nothing to cycle


def test_headlight_travels_along_the_view(sphere):
    s = run(st.State.of(sphere), "headlight")
    view = cam.frame(sphere.camera, np.zeros(3), 1.0, 4 / 3)
    lights = st.frame(s, sphere, view).lights
    assert len(lights) == 3  # the default kit (key, fill) and the headlight
    np.testing.assert_allclose(lights[-1].vector, view.forward, atol=1e-15)


def test_default_light_follows_the_eye(sphere):
    a = cam.frame(sphere.camera, np.zeros(3), 1.0, 1.0)
    b = cam.frame(
        dataclasses.replace(sphere.camera, eye=(5.0, 0.0, 0.0), target=(0.0, 0.0, 0.0)),
        np.zeros(3),
        1.0,
        1.0,
    )
    la, lb = (st.frame(st.State.of(sphere), sphere, v).lights[0] for v in (a, b))
    assert la == default_lights(a)[0] and lb == default_lights(b)[0] and la != lb


def test_title_shows_the_state(sphere):
    s = run(st.State.of(sphere), "term specular", "n x2", "headlight", "shading gouraud")
    t = st.describe(s, 1, 12.34)
    assert t == "gouraud | terms AD-E | n 64 | ks 0.5 | lights all (1) +head | 12.3 ms"
    t = st.describe(run(s, "wireframe", "node normals"), 1, None, "orthographic")
    assert t.endswith("| wire | normals | ortho")


def test_ambient_only_is_ka_ca_ia_everywhere(renderer, sphere):
    """Keys 2 and 3 off: every covered pixel is the model's ambient term, nothing else."""
    s = run(st.State.of(sphere), "term diffuse", "term specular")
    loaded = renderer.load(sphere)
    view = cam.frame(sphere.camera, loaded.centre, loaded.radius, 160 / 120)
    img = renderer.render(sphere, frame=st.frame(s, sphere, view))
    m = sphere.meshes[0].material
    expect = model.to_pixels(
        model.illuminate(
            np.zeros(3), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), m, sphere.ambient, []
        )
    )
    covered = img.any(axis=2)
    assert covered.mean() > 0.2
    assert (img[covered] == expect).all()


def test_headlight_alone_lights_the_facing_point_fully(renderer, sphere):
    """Diffuse only, headlight only: the centre pixel faces the light, I = kd Cd."""
    scene = dataclasses.replace(sphere, lights=(Light("point", (9.0, 9.0, 9.0), (0.0, 0.0, 0.0)),))
    s = run(st.State.of(scene), "headlight", "term ambient", "term specular")
    loaded = renderer.load(scene)
    view = cam.frame(scene.camera, loaded.centre, loaded.radius, 160 / 120)
    img = renderer.render(scene, frame=st.frame(s, scene, view))
    n = -view.forward
    m = dataclasses.replace(scene.meshes[0].material, ka=0.0, ks=0.0)  # keys 1 and 3
    expect = model.to_pixels(
        model.illuminate(
            np.zeros(3), n, n, m, scene.ambient, [Light("directional", tuple(-n), (1, 1, 1))]
        )
    )
    assert np.abs(img[60, 80].astype(int) - expect).max() <= 2, (img[60, 80], expect)


def test_snapshot_scene_renders_the_frame(renderer, sphere):
    """What `S` writes beside the screenshot: terms baked into coefficients, the camera
    and lights explicit; it renders to the very pixels of the window's frame."""
    s = run(
        st.State.of(sphere),
        "term ambient",
        "term specular",
        "headlight",
        "n x2",
        "ks +0.1",
        "wireframe",
        "shading gouraud",
    )
    loaded = renderer.load(sphere)
    view = cam.frame(
        dataclasses.replace(sphere.camera, eye=(1.0, 2.0, 3.0)),
        loaded.centre,
        loaded.radius,
        160 / 120,
    )
    frame = st.frame(s, sphere, view)
    live = st.render_scene(s, sphere)
    a = renderer.render(live, frame=frame)
    snap = st.snapshot(s, sphere, view, (160, 120))
    from viewer.scene.spec import load_scene, to_toml

    path = sphere.meshes[0].path.with_name("snap.toml")
    path.write_text(to_toml(snap))
    b = renderer.render(load_scene(path))
    assert snap.render.wireframe and snap.meshes[0].material.ks == 0.0
    assert np.array_equal(a, b)
    c = renderer.render(live, frame=dataclasses.replace(frame, terms=Terms()))
    assert not np.array_equal(a, c)  # the terms did change the picture
