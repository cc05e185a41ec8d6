"""Hostile values in a scene: each is refused in one line naming the key (exit 2 from
`viewer shot`), or renders what the numbers mean (finite pixels, lit as the numpy model and
the reference renderer say). Never a silent empty, unlit or NaN picture. The rules are in
docs/stiff.md ("Hostile values").
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from viewer.checking import model
from viewer.checking import reference as ref
from viewer.errors import MeshError, SceneError
from viewer.geometry.mesh import load_geometry
from viewer.rendering import camera as cam
from viewer.rendering import uniforms
from viewer.rendering.frame import Frame, resolve_frame
from viewer.rendering.framing import FRAME_MARGIN
from viewer.rendering.lights import default_lights
from viewer.rendering.matrices import look_at
from viewer.rendering.plan import check_drawable, features, nothing_to_draw
from viewer.rendering.visible import nothing_visible
from viewer.scene.spec import Camera, Light, Material, parse_scene

W, H = 96, 72
METHODS = ("flat", "gouraud", "phong")
# test_reference_pixels' acceptance limits: mean level difference, share within 2 levels
LIMITS = {"flat": (0.6, 0.98), "gouraud": (0.25, 0.995), "phong": (0.25, 0.995)}


# --------------------------------------------------------------------------- helpers


@pytest.fixture(scope="module")
def sphere(tmp_path_factory) -> Path:
    nodes, cells = ref.icosphere(3)
    return ref.write_obj(tmp_path_factory.mktemp("hostile") / "sphere.obj", nodes, cells)


def toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def scene_dict(mesh: Path, *, camera=None, lights=None, material=None, transform=None) -> dict:
    m: dict = {"path": str(mesh)}
    if material:
        m["material"] = material
    if transform:
        m["transform"] = transform
    d: dict = {
        "mesh": m,
        "render": {"width": W, "height": H, "samples": 0, "debug_nonfinite": True},
    }
    # The framing from before issue 14 unless a camera is given: these tests were measured
    # with it (the default view now turns and raises the eye and fits the bounding box).
    d["camera"] = {"view": "front", "fit": "sphere", **(camera or {})}
    if lights:
        d["light"] = lights
    return d


def write_toml(path: Path, d: dict) -> Path:
    out = []
    mesh = d["mesh"]
    out += ["[mesh]", f"path = {toml_value(mesh['path'])}"]
    for sub in ("material", "transform"):
        if sub in mesh:
            out.append(f"[mesh.{sub}]")
            out += [f"{k} = {toml_value(v)}" for k, v in mesh[sub].items()]
    for table in ("camera", "render"):
        if table in d:
            out.append(f"[{table}]")
            out += [f"{k} = {toml_value(v)}" for k, v in d[table].items()]
    for light in d.get("light", []):
        out.append("[[light]]")
        out += [f"{k} = {toml_value(v)}" for k, v in light.items()]
    path.write_text("\n".join(out) + "\n")
    return path


def parsed(d: dict):
    return parse_scene(d, "hostile.toml", Path("/"))


def shot(tmp_path: Path, d: dict, name: str = "scene") -> subprocess.CompletedProcess:
    toml = write_toml(tmp_path / f"{name}.toml", d)
    out = tmp_path / f"{name}.png"
    return subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(toml), "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )


def assert_refused(r: subprocess.CompletedProcess, key: str, *words: str, warnings=False):
    """Exit 2, no traceback, one error line naming the key (and `words`); `warnings`: other
    components' warning lines may come first."""
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    if warnings:
        lines = [line for line in lines if not line.startswith("viewer: warning:")]
    assert len(lines) == 1, r.stderr
    assert key in lines[0], lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def magenta(img: np.ndarray) -> int:
    return int(((img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 255)).sum())


def covered(img: np.ndarray) -> np.ndarray:
    return img[..., :3].max(axis=2) > 0


def render(renderer, d: dict, method: str = "phong") -> np.ndarray:
    img = renderer.render(parsed(d), shading=method)
    assert magenta(img) == 0, f"{method}: {magenta(img)} non-finite pixels"
    return img


def reference_of(renderer, d: dict, method: str) -> ref.ReferenceImage:
    sc = parsed(d)
    view = resolve_frame(sc, renderer.load(sc)).view
    lights = sc.lights if sc.lights is not None else default_lights(view)
    return ref.render(view, ref.surfaces_for_scene(sc), W, H, method, lights)


def assert_matches_reference(
    img: np.ndarray, R: ref.ReferenceImage, method: str, limits: str | None = None
) -> None:
    s = ref.error_stats(img, R)
    mean_max, share_min = LIMITS[limits or method]
    assert s["pixels"] > 0.3 * W * H, s
    assert s["mean"] <= mean_max and s["within2"] >= share_min, (method, s)


# --------------------------------------------------------------------------- near, far, height


def test_only_far_in_front_of_the_framed_scene_is_refused_with_the_numbers(sphere):
    sc = parsed(scene_dict(sphere, camera={"far": 2.0}))
    d = FRAME_MARGIN / math.sin(math.radians(15.0))  # framed distance (r = 1, fov 30)
    with pytest.raises(SceneError, match="camera.far") as e:
        cam.frame(sc.camera, np.zeros(3), 1.0, W / H)
    msg = str(e.value)
    assert f"{d - 1.0:.6g}" in msg and f"{0.99 * (d - 1.0):.6g}" in msg, msg
    assert "\n" not in msg
    # Just behind the scene's near side, it draws (part of) the sphere: not refused.
    v = cam.frame(Camera(far=d - 0.5), np.zeros(3), 1.0, W / H)
    assert v.far == d - 0.5 and 0 < v.near < v.far


def test_only_near_beyond_the_framed_scene_is_refused_with_the_numbers():
    d = FRAME_MARGIN / math.sin(math.radians(15.0))
    with pytest.raises(SceneError, match="camera.near") as e:
        cam.frame(Camera(near=10.0), np.zeros(3), 1.0, W / H)
    assert f"{d + 1.0:.6g}" in str(e.value) and f"{1.01 * (d + 1.0):.6g}" in str(e.value)
    v = cam.frame(Camera(near=d), np.zeros(3), 1.0, W / H)  # cuts the sphere: drawn
    assert v.near == d < v.far


@pytest.mark.parametrize(
    "camera, key, words",
    [
        ({"far": 2.0}, "camera.far", ("in front of the scene", "fitted near")),
        ({"near": 10.0}, "camera.near", ("beyond the scene", "fitted far")),
        ({"near": 5e-324}, "camera.near", ("1e-30 .. 1e+30", "5e-324")),
        ({"near": 1e-300, "far": 1e300}, "camera.near", ("1e-30 .. 1e+30",)),
        ({"far": 1e300}, "camera.far", ("1e-30 .. 1e+30",)),
        ({"near": 1e-30, "far": 1e30}, "camera.near", ("depth buffer", "2^24")),
        ({"near": 1e-9}, "camera.near", ("depth buffer",)),
        ({"projection": "orthographic", "height": 1e-300}, "camera.height", ("1e-30",)),
        ({"projection": "orthographic", "height": 1e-20}, "camera.height", ("2^-16",)),
        ({"projection": "orthographic", "height": 1e31}, "camera.height", ("1e+30",)),
    ],
)
@pytest.mark.gpu
def test_cli_refuses_what_float32_depth_cannot_draw(tmp_path, sphere, camera, key, words):
    r = shot(tmp_path, scene_dict(sphere, camera=camera))
    assert_refused(r, key, *words)
    assert not (tmp_path / "scene.png").exists()


def test_depth_rule_sits_where_the_picture_empties(renderer, sphere):
    """A sphere 5..7 from the eye: whole with its far side at 2^23 near; at 2^24 near (the
    rule's limit, kept for test_stiff's z-fighting control at 1e7) a few silhouette pixels
    round to the cleared depth (3 of 1624 on llvmpipe); beyond 2^25 near nothing is drawn."""
    eye = {"eye": [0.0, 0.0, 6.0], "target": [0.0, 0.0, 0.0]}
    full = covered(render(renderer, scene_dict(sphere, camera=eye)))
    for k, share in ((2**23, 1.0), (2**24, 0.99)):
        near = {"near": 7.0 / k, "far": 100.0}
        c = covered(render(renderer, scene_dict(sphere, camera={**eye, **near})))
        assert not (c & ~full).any() and c.sum() >= share * full.sum(), (k, c.sum(), full.sum())
    with pytest.raises(SceneError, match="camera.near: .* too small for the depth buffer"):
        renderer.render(parsed(scene_dict(sphere, camera={**eye, "near": 7.0 / 2**24 / 1.01})))
    # What the rule prevents: Camera values built in Python skip the parser; the View made
    # by hand shows the empty picture the refusal stands for.
    sc = parsed(scene_dict(sphere, camera=eye))
    loaded = renderer.load(sc)
    f = resolve_frame(sc, loaded)
    view = cam.View(**{**f.view.__dict__, "near": 5.0 / 2**25 / 1.2, "far": 100.0})
    renderer.draw(loaded, Frame(view, f.lights, "phong"), renderer.target(W, H, 0).fbo)
    assert not covered(renderer.target(W, H, 0).read(alpha=False)).any()


def test_huge_far_keeps_the_fitted_near(renderer, sphere):
    """far = 1e30 (inside the range) no longer pushes the fitted near (1e-4 far) past the
    scene: the sphere is drawn as with the fitted far."""
    img = render(renderer, scene_dict(sphere, camera={"far": 1e30}))
    assert (covered(img) == covered(render(renderer, scene_dict(sphere)))).all()


def test_small_orthographic_height_within_the_rule_renders_finite(renderer, sphere):
    """2^-15 of the radius: a window onto the sphere's front pole, every pixel covered."""
    camera = {"projection": "orthographic", "height": 2.0**-15}
    for m in METHODS:
        img = render(renderer, scene_dict(sphere, camera=camera), m)
        assert covered(img).all()


# --------------------------------------------------------------------------- far from the origin


@pytest.mark.gpu
@pytest.mark.parametrize("translate", [[1e20, 0.0, 0.0], [0.0, 0.0, 1e20]])
def test_unit_sphere_at_1e20_is_refused_naming_the_rounding(tmp_path, sphere, translate):
    """At 1e20 doubles are 16384 apart: the unit sphere's nodes round onto a plane (or a
    point) in the transform. Refused in one line, before the merge (whose 'dropped 32 cells'
    warning used to come first): its shape is lost."""
    assert np.spacing(1e20) == 16384.0
    r = shot(tmp_path, scene_dict(sphere, transform={"translate": translate}))
    line = assert_refused(r, "mesh.transform", "1.64e+04", "shape is lost")
    assert "1e+20" in line


@pytest.mark.parametrize("axis", [0, 2])
def test_large_sphere_at_1e20_renders_like_at_the_origin(renderer, sphere, axis):
    """A sphere of radius 2^36 at 1e20: its nodes survive float64 (16384 is 2^-22 of its
    radius), so camera-relative rendering draws it like the one at the origin."""
    s = 2.0**36
    off = [0.0, 0.0, 0.0]
    off[axis] = 1e20
    light = [{"type": "point", "position": [3 * s + off[0], 4 * s + off[1], 6 * s + off[2]]}]
    at_origin = scene_dict(sphere, transform={"scale": s}, lights=[{**light[0]}])
    at_origin["light"][0]["position"] = [3 * s, 4 * s, 6 * s]
    far = scene_dict(sphere, transform={"scale": s, "translate": off}, lights=light)
    for m in METHODS:
        a, b = render(renderer, at_origin, m), render(renderer, far, m)
        assert covered(b).mean() > 0.3
        diff = np.abs(a.astype(int) - b.astype(int)).max(axis=2)
        assert (diff <= 2).mean() >= 0.995, (m, (diff <= 2).mean(), diff.max())


def test_framed_eye_is_target_plus_an_exact_offset():
    """Near 1e20 a framed eye rounds to a multiple of 16384; the view keeps eye - target in
    float64, so the camera-relative view matrix is the one of the exact offset."""
    centre, radius = np.array([0.0, 0.0, 1e20]), 2.0**36
    view = cam.frame(Camera(), centre, radius, 4 / 3)
    dist = FRAME_MARGIN * radius / math.sin(math.radians(15.0))
    assert view.offset is not None and view.offset[2] == dist
    assert view.eye[2] - view.target[2] != dist  # the eye itself was rounded
    np.testing.assert_array_equal(view.eye_relative(centre), [0.0, 0.0, dist])
    expected = look_at(np.array([0.0, 0.0, dist]), np.zeros(3), view.up)
    np.testing.assert_array_equal(view.view_matrix(centre), expected)
    np.testing.assert_array_equal(view.forward, [0.0, 0.0, -1.0])
    # A view whose eye was replaced (the window's orbit) drops the stale offset.
    import dataclasses

    moved = dataclasses.replace(view, eye=view.eye + [0.0, 0.0, 2.0**40])
    np.testing.assert_array_equal(moved.eye_relative(centre), moved.eye - centre)


def test_position_rule():
    cam.frame(Camera(), np.array([1e7, -1e7, 1e7]), 1.0, 1.0)  # test_stiff's sphere at 1e7
    cam.frame(Camera(), np.array([2.0**31, 0, 0]), 1.0, 1.0)  # 2^-21 of the radius apart
    with pytest.raises(SceneError, match="float64 coordinates are"):
        cam.frame(Camera(), np.array([2.0**33, 0, 0]), 1.0, 1.0)


# --------------------------------------------------------------------------- nothing to draw


@pytest.fixture
def collinear(tmp_path) -> Path:
    nodes = [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 1e-16, 0]]
    return ref.write_obj(
        tmp_path / "line.obj", np.array(nodes, float), np.array([[0, 1, 2], [1, 2, 3]])
    )


def test_mesh_of_zero_area_cells_is_refused_in_one_line(collinear, sphere):
    geo = load_geometry(collinear)
    with pytest.raises(MeshError, match="all 2 cells have zero area") as e:
        check_drawable([geo])
    assert "\n" not in str(e.value) and "line.obj" in str(e.value)
    assert nothing_to_draw(load_geometry(sphere)) is None


@pytest.mark.gpu
def test_cli_refuses_a_mesh_of_zero_area_cells(tmp_path, collinear):
    assert_refused(shot(tmp_path, scene_dict(collinear)), "zero area")


def test_zero_area_mesh_is_refused_by_the_api_and_really_draws_nothing(renderer, collinear):
    from viewer.errors import MeshError
    from viewer.rendering.frame import resolve_frame

    s = parsed(scene_dict(collinear))
    with pytest.raises(MeshError) as e:
        renderer.render(s)
    assert "zero area" in str(e.value) and "\n" not in str(e.value)
    loaded = renderer.load(s)  # the draw path itself, below the refusal: no pixel
    target = renderer.target(s.render.width, s.render.height, 0)
    renderer.draw(loaded, resolve_frame(s, loaded), target.fbo)
    assert not covered(target.read(alpha=False)).any()


# --------------------------------------------------------------------------- lights


@pytest.mark.parametrize("scale", [1e-200, 1e200, 1e-300, 1e300])
def test_directional_light_of_any_length_keeps_its_direction(renderer, sphere, scale):
    """[1e-200]*3 underflowed |v| to 0 and [1e200]*3 overflowed it: the light vanished."""
    unit = scene_dict(sphere, lights=[{"direction": [-1.0, -1.0, -1.0]}])
    scaled = scene_dict(sphere, lights=[{"direction": [-scale, -scale, -scale]}])
    for m in METHODS:
        a = render(renderer, unit, m)
        assert (render(renderer, scaled, m) == a).all()
        assert a.max() > 150  # lit (ambient alone stays below 0.1 * 255)


def test_point_light_at_1e300_is_the_direction_it_lies_in(renderer, sphere):
    """A point light at (1e300, 1e300, 1e300) lights the unit sphere from that direction,
    as a directional light travelling the opposite way does (and as the model says)."""
    point = scene_dict(sphere, lights=[{"type": "point", "position": [1e300, 1e300, 1e300]}])
    directional = scene_dict(sphere, lights=[{"direction": [-1.0, -1.0, -1.0]}])
    for m in METHODS:
        a, b = render(renderer, point, m), render(renderer, directional, m)
        d = np.abs(a.astype(int) - b.astype(int)).max(axis=2)
        assert d.max() <= 1 and (d == 0).mean() > 0.99, (m, d.max())
        assert_matches_reference(a, reference_of(renderer, point, m), m)
    # What goes up: the position relative to the origin, moved in along its direction.
    rel = uniforms.point_positions(np.array([[1e300, 1e300, 1e300]]), np.zeros(3))
    np.testing.assert_allclose(rel, [[2.0**62 / math.sqrt(3)] * 3], rtol=1e-15)
    assert (
        np.isfinite(np.float32(rel)).all()
        and np.float32(rel).astype(np.float64)[0] @ (np.float32(rel).astype(np.float64)[0])
        < np.finfo(np.float32).max
    )


def _dir_uniform(vector) -> np.ndarray:
    light = Light("directional", tuple(vector), (1.0, 1.0, 1.0))
    view = cam.frame(Camera(), np.zeros(3), 1.0, 1.0)
    values = uniforms.uniform_values(
        features((("SHADING_PHONG", ""), ("HAS_DIFFUSE", ""), ("NUM_DIR_LIGHTS", "1"))),
        Material(),
        Frame(view, (light,), "phong"),
        (1.0, 1.0, 1.0),
        np.zeros(3),
        2.0,
    )
    return np.frombuffer(values["u_dir_L"], np.float32)


component = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-3, max_value=1.0),
    st.floats(min_value=-1.0, max_value=-1e-3),
)
vectors = st.tuples(component, component, component).filter(lambda v: any(v))


@settings(max_examples=300, deadline=None)
@given(v=vectors, k=st.integers(-300, 300))
def test_direction_scaled_by_10_to_the_k_uploads_as_the_unit_vector(v, k):
    """Any finite non-zero direction scaled by 10**k (|k| <= 300) uploads the same float32
    unit vector (to float32 rounding of its float64 normalisation)."""
    base = _dir_uniform(v)
    got = _dir_uniform([c * 10.0**k for c in v])
    assert np.isfinite(got).all()
    assert np.abs(got - base).max() <= 2 * np.finfo(np.float32).eps, (base, got)
    assert abs(float(np.linalg.norm(got.astype(np.float64))) - 1.0) < 1e-6


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(v=vectors.filter(lambda v: v[2] < 0), k=st.integers(-300, 300))
def test_direction_scaled_by_10_to_the_k_gives_the_same_pixels(renderer, sphere, v, k):
    unit = render(renderer, scene_dict(sphere, lights=[{"direction": list(v)}]), "phong")
    scaled = scene_dict(sphere, lights=[{"direction": [c * 10.0**k for c in v]}])
    img = render(renderer, scaled, "phong")
    d = np.abs(img.astype(int) - unit.astype(int)).max(axis=2)
    assert d.max() <= 1 and (d == 0).mean() >= 0.999, d.max()


# --------------------------------------------------------------------------- huge products


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "what", ["intensity", "ks", "ka"], ids=["intensity-1e300", "ks-1e39", "ka-1e300"]
)
def test_huge_products_saturate_as_the_model_says(renderer, sphere, method, what):
    """Ii = 1e300 or ks = 1e39 made the premultiplied uniforms inf in float32 and inf * 0 NaN
    (a third of the sphere black). Clamped to 1e30 before upload, lit pixels saturate to
    white and the rest is what the model (limited alike) says."""
    lights = [{"direction": [-0.3, -0.4, -1.0]}]
    material = {}
    if what == "intensity":
        lights[0]["intensity"] = 1e300
    elif what == "ks":
        material = {"ks": 1e39}
    else:
        material = {"ka": 1e300}
    d = scene_dict(sphere, lights=lights, material=material)
    img = render(renderer, d, method)
    R = reference_of(renderer, d, method)
    assert np.isfinite(R.I).all()
    # Gouraud with ks = 1e39: a node worth 5e5 makes a pixel 1e-3 of a cell from the far
    # edge white; the rasteriser's 1/256-pixel vertex snapping moves such pixels (6 of
    # 3384 on llvmpipe), as it moves flat's edge pixels: flat's limits.
    assert_matches_reference(img, R, method, "flat" if what == "ks" else None)
    white = (img == 255).all(axis=2)
    if what == "ka":
        assert white[ref.erode(R.mask)].all()  # ka*Ca*Ia is huge everywhere
    else:
        assert white.mean() > 0.1 and (covered(img) & ~white).any()
    if what == "intensity":  # lit (N.L > 0): white; the rest: ambient only
        assert (white == (R.pixels == 255).all(axis=2))[ref.erode(R.mask)].mean() > 0.99


def test_limited_uniforms_are_finite_float32():
    light = Light("directional", (0.0, 0.0, -1.0), (1e300, 1e300, 1e300))
    view = cam.frame(Camera(), np.zeros(3), 1.0, 1.0)
    defines = (
        ("SHADING_PHONG", ""),
        ("HAS_EMISSION", ""),
        ("HAS_AMBIENT", ""),
        ("HAS_DIFFUSE", ""),
        ("HAS_SPECULAR", ""),
        ("NUM_DIR_LIGHTS", "1"),
    )
    m = Material(ka=1e308, ks=1e39, emission=(1e300, 0.0, 0.0))
    values = uniforms.uniform_values(
        features(defines), m, Frame(view, (light,), "phong"), (1e300,) * 3, np.zeros(3), 2.0
    )
    for name in ("u_dir_diffuse", "u_dir_specular"):
        v = np.frombuffer(values[name], np.float32)
        assert np.isfinite(v).all() and v.max() == np.float32(uniforms.PRODUCT_LIMIT)
    assert np.isfinite(np.float32(values["u_base"])).all()
    assert np.isfinite(np.float32(values["u_ka_Ia"])).all()
    assert uniforms.PRODUCT_LIMIT == model.PRODUCT_LIMIT


@pytest.mark.gpu
def test_cli_huge_intensity_is_white_not_black(tmp_path, sphere):
    d = scene_dict(sphere, lights=[{"direction": [-0.3, -0.4, -1.0], "intensity": 1e300}])
    r = shot(tmp_path, d)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    img = np.asarray(Image.open(tmp_path / "scene.png").convert("RGB"))
    assert magenta(img) == 0
    assert (img == 255).all(axis=2).sum() > 0.6 * covered(img).sum()


# --------------------------------------------------------------------------- nothing visible


def _views(sphere_radius: float = 1.0) -> dict:
    return {
        "behind the eye": Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 10.0)),
        "beyond far": Camera(eye=(0.0, 0.0, 5.0), far=3.0),
        "before near": Camera(eye=(0.0, 0.0, 5.0), near=8.0),
        "outside the field of view": Camera(eye=(0.0, 0.0, 5.0), target=(5.0, 0.0, 4.0)),
        "orthographic sides": Camera(
            eye=(9.0, 0.0, 5.0), target=(9.0, 0.0, 0.0), projection="orthographic", height=2.0
        ),
        "pixels across": Camera(projection="orthographic", height=1e9),
    }


@pytest.mark.parametrize("case", list(_views()))
def test_nothing_visible_says_why_and_is_right(renderer, sphere, case):
    """The bounding-sphere test against the frustum: a reason exactly where the renderer
    covers no pixel; None for the framed view."""
    camera = _views()[case]
    sc = parsed(scene_dict(sphere))
    sc = sc.replace(camera=camera)
    loaded = renderer.load(sc)
    frame = resolve_frame(sc, loaded)
    spheres = [g.bounding_sphere() for g in loaded.geometries]
    why = nothing_visible(frame.view, spheres, H)
    assert why is not None and why.startswith("nothing visible: ") and "\n" not in why, why
    img = renderer.render(sc, frame=frame)
    assert not covered(img).any(), case
    framed = resolve_frame(parsed(scene_dict(sphere)), loaded)
    assert nothing_visible(framed.view, spheres, H) is None


@pytest.mark.gpu
def test_cli_warns_when_nothing_is_visible(tmp_path, sphere):
    d = scene_dict(sphere, camera={"eye": [0.0, 0.0, 5.0], "target": [0.0, 0.0, 10.0]})
    r = shot(tmp_path, d)
    assert r.returncode == 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "nothing visible: " in lines[0], r.stderr


def test_framed_eye_with_both_planes_outside_the_scene_is_refused():
    d = FRAME_MARGIN / math.sin(math.radians(15.0))
    with pytest.raises(SceneError, match="camera.far: 2 is in front of the scene"):
        cam.frame(Camera(near=1.0, far=2.0), np.zeros(3), 1.0, W / H)
    with pytest.raises(SceneError, match="camera.near: 10 is beyond the scene"):
        cam.frame(Camera(near=10.0, far=20.0), np.zeros(3), 1.0, W / H)
    v = cam.frame(Camera(near=1.0, far=d), np.zeros(3), 1.0, W / H)  # half the sphere
    assert (v.near, v.far) == (1.0, d)
