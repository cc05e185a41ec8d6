"""Scene TOML -> frozen dataclasses: every key of issue 2, its defaults, [[mesh]] with its own
material and transform, and one-line errors that name the file and the key."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES, ROOT

from viewer.errors import SceneError
from viewer.scene import spec as sc
from viewer.scene.spec import Camera, Light, Material, Render, Transform

DEFAULT_PLY = ROOT / "assets" / "default.ply"

# The issue's scene, verbatim but for the mesh path.
ISSUE_TOML = """
[mesh]
path = "bunny.ply"          # relative to the scene file
normals = "node"

[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov = 30.0
projection = "perspective"

[material]
ka = 0.1
kd = 0.7
ks = 0.5
n = 32.0
ambient_color = [0.8, 0.3, 0.2]
diffuse_color = "#cc4d33"
specular_color = "hsv(0, 0, 1)"
emission = [0.0, 0.0, 0.0]

[ambient]
intensity = [1.0, 1.0, 1.0]

[[light]]
type = "directional"
direction = [-1.0, -1.0, -1.0]
intensity = [1.0, 1.0, 1.0]

[[light]]
type = "point"
position = [2.0, 1.0, 3.0]
intensity = [0.5, 0.5, 0.5]

[render]
shading = "phong"
width = 800
height = 600
background = [0.0, 0.0, 0.0]
samples = 4
"""


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def load_text(tmp_path: Path, text: str) -> sc.Scene:
    return sc.load_scene(write(tmp_path, text))


# --------------------------------------------------------------------------- defaults


def test_issue_example_parses_to_its_values(tmp_path):
    s = load_text(tmp_path, ISSUE_TOML)
    (m,) = s.meshes
    assert m.path == tmp_path.resolve() / "bunny.ply"  # relative to the scene file
    assert m.normals == "node" and m.transform.is_identity
    mat = m.material
    assert (mat.ka, mat.kd, mat.ks, mat.n) == (0.1, 0.7, 0.5, 32.0)
    assert mat.ambient_color == (0.8, 0.3, 0.2)
    assert mat.diffuse_color == pytest.approx((0xCC / 255, 0x4D / 255, 0x33 / 255), abs=1e-15)
    assert mat.specular_color == (1.0, 1.0, 1.0)
    assert mat.emission == (0.0, 0.0, 0.0) and mat.file_colors is True
    assert s.ambient == (1.0, 1.0, 1.0)
    assert s.camera == Camera(
        eye=(0.0, 0.0, 4.0),
        target=(0.0, 0.0, 0.0),
        up=(0.0, 1.0, 0.0),
        fov=30.0,
        projection="perspective",
        up_from="given",  # the scene states its up
    )
    assert s.lights == (
        Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)),
        Light("point", (2.0, 1.0, 3.0), (0.5, 0.5, 0.5)),
    )
    assert s.render == Render(
        shading="phong", width=800, height=600, background=(0.0, 0.0, 0.0), samples=4
    )
    assert s.source == tmp_path / "scene.toml"


def test_empty_scene_gets_every_documented_default(tmp_path):
    s = load_text(tmp_path, "")
    (m,) = s.meshes
    assert Path(m.path).resolve() == DEFAULT_PLY.resolve()  # the built-in mesh
    mat = m.material
    # The numbers the issue lists, typed here independently of the dataclass defaults.
    assert (mat.ka, mat.kd, mat.ks, mat.n) == (0.1, 0.7, 0.5, 32.0)
    assert mat.ambient_color == (0.8, 0.3, 0.2)
    assert [round(c * 255) for c in mat.diffuse_color] == [0xCC, 0x4D, 0x33]
    assert mat.specular_color == (1.0, 1.0, 1.0) and mat.emission == (0.0, 0.0, 0.0)
    # #14: "auto" normals (the file's, else crease-split node normals) by default
    assert mat.file_colors is True and m.normals == "auto" and m.crease_angle == 60.0
    r = s.render
    assert (r.output, r.point_size, r.texture_filter) == ("auto", 3.0, "linear")
    c = s.camera
    assert (c.eye, c.target, c.near, c.far, c.height) == (None,) * 5  # fitted from the bounds
    assert (c.up, c.fov, c.projection) == ((0.0, 1.0, 0.0), 30.0, "perspective")
    assert s.ambient == (1.0, 1.0, 1.0)
    assert s.lights is None  # the default light over the eye's shoulder
    r = s.render
    assert (r.shading, r.width, r.height, r.background, r.samples) == (
        "phong",
        800,
        600,
        (0.0, 0.0, 0.0),
        4,
    )


@pytest.mark.parametrize(
    "text, key",
    [
        ('[mesh]\nnormals = "file"\n', "mesh.path"),
        ("[mesh]\n", "mesh.path"),
        ('[[mesh]]\npath = "a.ply"\n[[mesh]]\nnormals = "node"\n', "mesh[1].path"),
    ],
)
def test_mesh_table_without_path_is_refused(tmp_path, text, key):
    # docs/scene.md: `path` is required; a table without it never draws the built-in mesh
    with pytest.raises(SceneError) as e:
        load_text(tmp_path, text)
    msg = str(e.value)
    assert "\n" not in msg and f"scene.toml: {key}: missing" in msg
    assert "default.ply" not in msg


def test_builtin_default_scene_loads():
    s = sc.load(None)
    assert Path(s.meshes[0].path).resolve() == DEFAULT_PLY.resolve()
    assert s.render.width == 800 and len(s.lights) == 2


def test_bare_mesh_path_gets_defaults(tmp_path):
    s = sc.load(tmp_path / "x.stl")
    assert s.meshes[0].path == tmp_path / "x.stl" and s.source is None
    assert s.meshes[0].material == Material() and s.lights is None and s.render == Render()


# --------------------------------------------------------------------------- keys


def test_background_none_is_transparent(tmp_path):
    assert load_text(tmp_path, '[render]\nbackground = "none"\n').render.background is None
    s = load_text(tmp_path, '[render]\nbackground = "#336699"\n')
    assert s.render.background == pytest.approx((0x33 / 255, 0x66 / 255, 0x99 / 255))


def test_orthographic_height_and_near_far(tmp_path):
    s = load_text(
        tmp_path, '[camera]\nprojection = "orthographic"\nheight = 2.5\nnear = 0.5\nfar = 9\n'
    )
    assert (s.camera.projection, s.camera.height, s.camera.near, s.camera.far) == (
        "orthographic",
        2.5,
        0.5,
        9.0,
    )


def test_render_flags_and_file_colors(tmp_path):
    s = load_text(
        tmp_path,
        "[material]\nfile_colors = false\n[render]\nwireframe = true\n"
        "node_normals = true\ncull_back = true\nsamples = 0\n",
    )
    assert s.meshes[0].material.file_colors is False
    assert (s.render.wireframe, s.render.node_normals, s.render.cull_back, s.render.samples) == (
        True,
        True,
        True,
        0,
    )


def test_integers_are_allowed_for_floats_and_colours(tmp_path):
    s = load_text(
        tmp_path,
        "[material]\nka = 0\nn = 8\nambient_color = [1, 0, 0]\n"
        "[camera]\nfov = 45\neye = [0, 0, 5]\n",
    )
    m = s.meshes[0].material
    assert (m.ka, m.n, m.ambient_color) == (0.0, 8.0, (1.0, 0.0, 0.0))
    assert type(m.n) is float and s.camera.fov == 45.0 and s.camera.eye == (0.0, 0.0, 5.0)


def test_several_meshes_each_with_material_and_transform(tmp_path):
    s = load_text(
        tmp_path,
        """
[material]
kd = 0.3
ks = 0.0

[[mesh]]
path = "a.ply"

[[mesh]]
path = "/abs/b.obj"
normals = "file"
[mesh.material]
ks = 0.9
diffuse_color = "hsv(120, 1, 1)"
[mesh.transform]
translate = [1, 2, 3]
rotate = [0, 0, 90]
scale = 2

[[mesh]]
path = "c.stl"
[mesh.transform]
scale = [1, 2, 3]
""",
    )
    a, b, c = s.meshes
    assert a.path == tmp_path.resolve() / "a.ply" and b.path == Path("/abs/b.obj")
    assert (a.material.kd, a.material.ks) == (0.3, 0.0)  # top-level [material] is the base
    assert (b.material.kd, b.material.ks) == (0.3, 0.9)  # the mesh's own table overrides it
    assert b.material.diffuse_color == pytest.approx((0.0, 1.0, 0.0))
    assert b.normals == "file" and a.normals == "auto"
    assert b.transform == Transform((1.0, 2.0, 3.0), (0.0, 0.0, 90.0), (2.0, 2.0, 2.0))
    assert c.transform.scale == (1.0, 2.0, 3.0) and a.transform.is_identity


# --------------------------------------------------------------------------- transform


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


@pytest.mark.parametrize(
    "t, r, s",
    [
        ((1, 2, 3), (10, 20, 30), (2, 3, 4)),
        ((0, 0, 0), (90, 0, 0), (1, 1, 1)),
        ((-5, 0.5, 7), (-45, 135, 260), (1, -1, 0.25)),
    ],
)
def test_transform_is_T_Rz_Ry_Rx_S(t, r, s):
    T = np.eye(4)
    T[:3, 3] = t
    S = np.diag([*s, 1.0])
    ax, ay, az = np.radians(r)
    expected = T @ _rz(az) @ _ry(ay) @ _rx(ax) @ S
    got = Transform(tuple(map(float, t)), tuple(map(float, r)), tuple(map(float, s))).matrix()
    np.testing.assert_allclose(got, expected, atol=1e-14)


def test_transform_order_on_known_points():
    # Rotate x by 90 about x, then 90 about z: (0,1,0) -> (0,0,1) -> (0,0,1); (0,0,1) ->
    # (0,-1,0) -> (1,0,0). Scale first, translate last.
    m = Transform(translate=(10.0, 0.0, 0.0), rotate=(90.0, 0.0, 90.0), scale=(2.0, 2.0, 2.0))
    pts = np.array([[0, 1, 0, 1], [0, 0, 1, 1], [1, 0, 0, 1.0]])
    got = (m.matrix() @ pts.T).T[:, :3]
    np.testing.assert_allclose(got, [[10, 0, 2], [12, 0, 0], [10, 2, 0]], atol=1e-12)


def test_transform_reaches_the_world_space_nodes(tmp_path):
    from viewer.geometry.loading import load_scene_geometry

    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    s = load_text(
        tmp_path,
        '[mesh]\npath = "tri.obj"\n[mesh.transform]\n'
        "translate = [1, 2, 3]\nrotate = [0, 0, 90]\nscale = [2, 3, 4]\n",
    )
    geo = load_scene_geometry(s).geometries[0]
    # S then Rz(90) (x -> y, y -> -x) then T, by hand:
    expected = {(1.0, 2.0, 3.0), (1.0, 4.0, 3.0), (-2.0, 2.0, 3.0)}
    assert {tuple(np.round(n, 12) + 0.0) for n in geo.nodes} == expected


def test_file_colors_false_drops_the_files_colours(tmp_path):
    from viewer.geometry.loading import load_scene_geometry

    glb = MESHES / "cubevc.glb"  # per-node colours
    on = load_text(tmp_path, f'[mesh]\npath = "{glb}"\n')
    off = load_text(tmp_path, f'[mesh]\npath = "{glb}"\n[mesh.material]\nfile_colors = false\n')
    colors = load_scene_geometry(on).geometries[0].node_colors
    assert colors is not None and len(colors) == 54
    np.testing.assert_allclose(colors, np.tile([1.0, 0.0, 1.0], (54, 1)))  # the file's magenta
    assert load_scene_geometry(off).geometries[0].node_colors is None


# --------------------------------------------------------------------------- round trip


def test_to_toml_reads_back_to_an_equal_scene(tmp_path):
    s = load_text(
        tmp_path,
        ISSUE_TOML.replace("background = [0.0, 0.0, 0.0]", 'background = "none"\nwireframe = true'),
    )
    s = dataclasses.replace(
        s,
        meshes=(
            dataclasses.replace(
                s.meshes[0], transform=Transform((0.1, 0.2, 0.3), (1.0, 2.0, 3.0), (0.5, 0.5, 0.5))
            ),
        ),
    )
    text = sc.to_toml(s)
    back = sc.load_scene(write(tmp_path, text, "back.toml"))
    assert dataclasses.replace(back, source=None) == dataclasses.replace(s, source=None)
    assert back.render.background is None


# --------------------------------------------------------------------------- errors


def error_of(tmp_path: Path, text: str) -> str:
    p = write(tmp_path, text, "bad.toml")
    with pytest.raises(SceneError) as e:
        sc.load_scene(p)
    msg = str(e.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"{p}: "), msg  # names the file
    return msg


def test_toml_syntax_error_names_file_and_line(tmp_path):
    msg = error_of(tmp_path, "[render]\nwidth = 800\nheight = = 3\n")
    assert "invalid TOML" in msg and "line 3" in msg, msg
    msg = error_of(tmp_path, "[render]\nwidth = 1\nwidth = 2\n")  # duplicate key
    assert "line 3" in msg, msg


@pytest.mark.parametrize(
    "text, key",
    [
        ("colour = 1\n", "colour"),
        ("[mesh]\npath = 'a.ply'\nnormal = 'node'\n", "mesh.normal"),
        ("[[mesh]]\npath = 'a.ply'\n[mesh.material]\nkdd = 1\n", "mesh[0].material.kdd"),
        (
            "[[mesh]]\npath = 'a.ply'\n[mesh.transform]\nrotation = [0, 0, 0]\n",
            "mesh[0].transform.rotation",
        ),
        ("[camera]\nfovy = 30\n", "camera.fovy"),
        ("[material]\nshininess = 3\n", "material.shininess"),
        ("[ambient]\ncolor = [1, 1, 1]\n", "ambient.color"),
        ("[[light]]\ntype = 'directional'\ncolor = [1, 1, 1]\n", "light[0].color"),
        ("[render]\nmsaa = 4\n", "render.msaa"),
    ],
)
def test_unknown_keys_name_key_and_file(tmp_path, text, key):
    msg = error_of(tmp_path, text)
    assert f": {key}: unknown key" in msg, msg


@pytest.mark.parametrize(
    "text, key",
    [
        ("mesh = 3\n", "mesh"),
        ("camera = 3\n", "camera"),
        ("[mesh]\npath = 3\n", "mesh.path"),
        ("[mesh]\nnormals = 'face'\n", "mesh.normals"),
        ("[camera]\neye = [0, 0]\n", "camera.eye"),
        ("[camera]\ntarget = 'origin'\n", "camera.target"),
        ("[camera]\nup = [0, 'y', 0]\n", "camera.up"),
        ("[camera]\nfov = '30'\n", "camera.fov"),
        ("[camera]\nprojection = 'fisheye'\n", "camera.projection"),
        ("[camera]\nheight = true\n", "camera.height"),
        ("[material]\nka = '0.1'\n", "material.ka"),
        ("[material]\nn = [32]\n", "material.n"),
        ("[material]\ndiffuse_color = 'reddish'\n", "material.diffuse_color"),
        ("[material]\nemission = [0, 0]\n", "material.emission"),
        ("[material]\nfile_colors = 'no'\n", "material.file_colors"),
        ("[ambient]\nintensity = 'bright'\n", "ambient.intensity"),
        ("[[light]]\ntype = 'spot'\n", "light[0].type"),
        ("[[light]]\ndirection = 'down'\n", "light[0].direction"),
        ("[[light]]\ntype = 'point'\nposition = 3\n", "light[0].position"),
        ("[[light]]\nintensity = 'hsv(0,0,1'\n", "light[0].intensity"),
        ("[render]\nshading = 'smooth'\n", "render.shading"),
        ("[render]\nwidth = 800.0\n", "render.width"),
        ("[render]\nheight = '600'\n", "render.height"),
        ("[render]\nsamples = 4.0\n", "render.samples"),
        ("[render]\nbackground = 'transparent'\n", "render.background"),
        ("[render]\nwireframe = 1\n", "render.wireframe"),
        ("[mesh]\npath = 'a.ply'\n[mesh.transform]\nscale = 'big'\n", "mesh.transform.scale"),
    ],
)
def test_wrong_types_name_key_and_file(tmp_path, text, key):
    msg = error_of(tmp_path, text)
    assert f": {key}: " in msg, msg


@pytest.mark.parametrize(
    "text, key",
    [
        ("[material]\nka = -0.1\n", "material.ka"),
        ("[material]\nkd = -1\n", "material.kd"),
        ("[material]\nks = -0.5\n", "material.ks"),
        ("[material]\nn = -1\n", "material.n"),
        ("[material]\nambient_color = [1.5, 0, 0]\n", "material.ambient_color"),
        ("[material]\nemission = [-0.1, 0, 0]\n", "material.emission"),
        ("[ambient]\nintensity = [-1, 0, 0]\n", "ambient.intensity"),
        ("[[light]]\nintensity = [1, -1, 1]\n", "light[0].intensity"),
        ("[render]\nwidth = 0\n", "render.width"),
        ("[render]\nheight = 0\n", "render.height"),
        ("[render]\nwidth = -800\n", "render.width"),
        ("[render]\nwidth = 100000\n", "render.width"),
        ("[render]\nsamples = -1\n", "render.samples"),
        ("[camera]\nfov = 0\n", "camera.fov"),
        ("[camera]\nfov = 180\n", "camera.fov"),
        ("[camera]\nnear = 0\n", "camera.near"),
        ("[camera]\nnear = 2\nfar = 1\n", "camera.far"),
        ("[camera]\nheight = -1\n", "camera.height"),
        ("[camera]\nup = [0, 0, 0]\n", "camera.up"),
        ("[camera]\neye = [1, 2, 3]\ntarget = [1, 2, 3]\n", "camera.eye"),
        ("[camera]\neye = [nan, 0, 1]\n", "camera.eye"),
        ("[[light]]\ndirection = [0, 0, 0]\n", "light[0].direction"),
        ("[[light]]\ntype = 'point'\n", "light[0].position"),
        (
            "[[light]]\ntype = 'point'\nposition = [0, 0, 1]\ndirection = [0, 0, 1]\n",
            "light[0].direction",
        ),
        ("[mesh]\npath = 'a.ply'\n[mesh.transform]\nscale = 0\n", "mesh.transform.scale"),
        ("[mesh]\npath = 'a.ply'\n[mesh.transform]\nscale = [1, 0, 1]\n", "mesh.transform.scale"),
    ],
)
def test_out_of_range_values_name_key_and_file(tmp_path, text, key):
    msg = error_of(tmp_path, text)
    assert f": {key}: " in msg, msg


def test_unreadable_scene_files(tmp_path):
    with pytest.raises(SceneError, match=r"no such scene file$"):
        sc.load_scene(tmp_path / "nope.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(SceneError, match=r"bin\.toml: not a UTF-8"):
        sc.load_scene(tmp_path / "bin.toml")
    with pytest.raises(SceneError, match=r"is a directory"):
        sc.load_scene(tmp_path)


# --------------------------------------------------------------------------- MSAA (needs GL)


@pytest.mark.parametrize("samples", [8, 3, 16])
def test_msaa_count_the_context_lacks_is_refused(renderer, tmp_path, samples):
    assert renderer.ctx.max_samples == 4  # llvmpipe
    p = write(tmp_path, f"[render]\nsamples = {samples}\n")
    s = sc.load_scene(p)
    with pytest.raises(SceneError) as e:
        renderer.check_scene(s)
    msg = str(e.value)
    assert msg.startswith(f"{p}: render.samples: {samples} is not supported"), msg
    assert "up to 4" in msg


@pytest.mark.parametrize("samples", [0, 1, 2, 4])
def test_supported_msaa_counts_pass(renderer, tmp_path, samples):
    renderer.check_scene(load_text(tmp_path, f"[render]\nsamples = {samples}\n"))
