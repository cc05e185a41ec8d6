"""Transparency (rendering/peeling.py) against a numpy compositing of the same surfaces.

The scenes are written here: quads in planes tilted about x (an orthographic view along -z
sees each as a rectangle whose depth is linear in y), and spheres. numpy finds, at each pixel
centre, every surface the ray meets, sorts them by depth and composites them front to back
over the opaque surface or the background (premultiplied: C += (1 - A) a c, A += (1 - A) a),
on linear values, then encodes once. Pixels within a pixel of an edge, or where two
surfaces' depths are within 0.05 (an intersection line), are not compared.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest
from test_output import encode  # IEC 61966-2-1, checked against its table there
from test_textures import decode

from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

SIZE = 64  # pixels, square
HEIGHT = 4.0  # the orthographic view's height in world units: x, y in -2..2
PX = HEIGHT / SIZE


def unlit(color) -> Material:
    """I = Ca (ka 1, kd 0, ks 0, Ia 1): the pixel is the colour itself."""
    return Material(ka=1.0, kd=0.0, ks=0.0, ambient_color=color, diffuse_color=color)


def quad_mesh(x0, x1, y0, y1, z0, z1):
    import viewer

    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z1], [x0, y1, z1]], float)
    return viewer.Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))


# (x0, x1, y0, y1, z at y0, z at y1), colour, opacity: crossing, and interpenetrating (the
# third is tilted through the first at y = 0 and through the second at y = 5/6).
QUADS = [
    ((-1.5, 0.5, -1.5, 0.5, 0.0, 0.0), (1.0, 0.1, 0.1), 0.5),
    ((-0.5, 1.5, -1.0, 1.0, 0.5, 0.5), (0.1, 0.9, 0.2), 0.4),
    ((-1.0, 1.0, -1.5, 1.5, -0.9, 0.9), (0.2, 0.3, 1.0), 0.6),
    ((-1.8, 1.8, -0.3, 0.3, -0.3, -0.3), (0.9, 0.8, 0.2), 0.7),
]


def centres(size=SIZE):
    """World (x, y) of every pixel centre, row 0 at the top (`size`: of a finer grid, the
    2x2 samples of each pixel at twice the size)."""
    c = (np.arange(size) + 0.5) * (HEIGHT / size) - HEIGHT / 2
    return np.meshgrid(c, -c)


def quad_hits(q, size=SIZE, margin=PX):
    """(covered, depth z, within `margin` of an edge) per pixel for one quad."""
    x0, x1, y0, y1, z0, z1 = q
    x, y = centres(size)
    inside = (x > x0) & (x < x1) & (y > y0) & (y < y1)
    m = margin
    near = (np.minimum(np.abs(x - x0), np.abs(x - x1)) < m) & (y > y0 - m) & (y < y1 + m)
    near |= (np.minimum(np.abs(y - y0), np.abs(y - y1)) < m) & (x > x0 - m) & (x < x1 + m)
    z = z0 + (y - y0) / (y1 - y0) * (z1 - z0)
    return inside, z, near


def composite(layers, under, encoded=False):
    """Front-to-back compositing of [(covered, z, colour, alpha)] over `under` (H, W, 3),
    nearest first (largest z: the eye is at +z). `encoded`: blend sRGB-encoded colours
    instead (the wrong way, for contrast). Returns linear (or encoded) RGB and the mask of
    pixels where two surfaces' depths are too close to order."""
    h, w = under.shape[:2]
    zs = np.stack([np.where(c, z, -1e9) for c, z, _, _ in layers])  # -1e9: not met
    order = np.argsort(-zs, axis=0)
    s = np.sort(zs, axis=0)
    met = s > -1e8
    close = ((np.diff(s, axis=0) < 0.05) & met[1:] & met[:-1]).any(axis=0)
    C, A = np.zeros((h, w, 3)), np.zeros((h, w, 1))
    cols = [encode(c) if encoded else np.asarray(c, float) for _, _, c, _ in layers]
    for k in range(len(layers)):
        idx = order[k]
        for j, (cov, _z, _c, a) in enumerate(layers):
            m = (idx == j) & cov
            C[m] += (1 - A[m]) * a * cols[j]
            A[m] += (1 - A[m]) * a
    return C + (1 - A) * under, close


def scene_of(specs, output="linear", background=(0.05, 0.05, 0.1), samples=0, lights=(),
             shading="flat"):  # fmt: skip
    return Scene(
        meshes=tuple(specs),
        camera=Camera(
            eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), projection="orthographic", height=HEIGHT
        ),
        lights=tuple(lights),
        ambient=(1.0, 1.0, 1.0),
        render=Render(
            width=SIZE,
            height=SIZE,
            samples=samples,
            output=output,
            background=background,
            shading=shading,
        ),
    )


def quad_specs(order, material=unlit, quads=None):
    quads = QUADS if quads is None else quads
    return [
        MeshSpec(
            Path(f"<quad {i}>"),
            data=quad_mesh(*quads[i][0]),
            material=material(quads[i][1]),
            opacity=quads[i][2],
        )  # fmt: skip
        for i in order
    ]


def quads_expected(bg_pixel, output, size=SIZE, margin=PX, quads=None):
    bg = decode(bg_pixel) if output == "srgb" else np.asarray(bg_pixel, float)
    layers, near = [], np.zeros((size, size), bool)
    for q, color, a in QUADS if quads is None else quads:
        cov, z, edge = quad_hits(q, size, margin)
        layers.append((cov, z, color, a))
        near |= edge
    lin, close = composite(layers, np.broadcast_to(bg, (size, size, 3)))
    return lin, ~(near | close), layers


def to_pixel(lin, output):
    return np.round(255 * (encode(lin) if output == "srgb" else np.clip(lin, 0, 1)))


def assert_pixels(img, want, ok, tol=1.0, min_share=0.5):
    err = np.abs(img[..., :3].astype(float) - want).max(axis=2)
    bad = ok & (err > tol)
    assert ok.mean() > min_share, ok.mean()  # most pixels were compared
    assert not bad.any(), (
        f"{int(bad.sum())} of {int(ok.sum())} pixels off by up to {err[ok].max():.0f}, first "
        f"at {tuple(np.argwhere(bad)[0])}"
    )


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
@pytest.mark.parametrize("order", [(0, 1, 2, 3), (3, 2, 1, 0), (2, 0, 3, 1)])
def test_crossing_quads_match_numpy_in_any_draw_order(renderer, output, order):
    bg = (0.05, 0.05, 0.1)
    img = renderer.render(scene_of(quad_specs(order), output=output, background=bg))
    lin, ok, _ = quads_expected(bg, output)
    assert_pixels(img, to_pixel(lin, output), ok)
    assert renderer.peeled is not None and renderer.peeled.layers == 4  # at most 4 deep
    if output == "srgb":  # blending the encoded values is a different, wrong picture
        wrong, _ = composite(quads_expected(bg, output)[2], np.broadcast_to(bg, (64, 64, 3)),
                             encoded=True)  # fmt: skip
        wrong_px = np.round(255 * np.clip(wrong, 0, 1))
        assert np.abs(wrong_px - to_pixel(lin, output))[ok].max() > 10
        assert np.abs(img[..., :3] - wrong_px)[ok].max() > 10


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_lit_quads_match_numpy(renderer, shading):
    """ka Ca Ia + Ii (kd Cd max(N.L, 0) + ks Cs max(V.R, 0)^n) per quad (a directional
    light; orthographic, each
    plane's value is one colour, by each method: a plane's node normals are its normal),
    composited as the unlit ones, sRGB output."""
    d = np.array([0.3, -0.4, -1.0])
    Ii = np.array([0.8, 0.8, 0.8])
    L = -d / np.linalg.norm(d)

    def lit(color):
        return Material(ka=0.3, kd=0.6, ks=0.4, n=8.0, ambient_color=color, diffuse_color=color,
                        specular_color=(1.0, 1.0, 1.0))  # fmt: skip

    light = Light(type="directional", vector=tuple(d), intensity=tuple(Ii))
    s = scene_of(quad_specs(range(4), lit), output="srgb", lights=[light], shading=shading)
    img = renderer.render(s)
    layers, near = [], np.zeros((SIZE, SIZE), bool)
    for (x0, x1, y0, y1, z0, z1), color, a in QUADS:
        cov, z, edge = quad_hits((x0, x1, y0, y1, z0, z1))
        n = np.cross([x1 - x0, 0, 0], [0, y1 - y0, z1 - z0])
        n = n / np.linalg.norm(n)
        c = np.asarray(color)
        R = 2 * float(n @ L) * n - L  # the reflected light; V = +z (orthographic)
        I = 0.3 * c + Ii * (0.6 * c * max(float(n @ L), 0.0) + 0.4 * max(R[2], 0.0) ** 8)
        layers.append((cov, z, np.clip(I, 0, 1), a))
        near |= edge
    lin, close = composite(layers, np.broadcast_to(decode((0.05, 0.05, 0.1)), (64, 64, 3)))
    assert_pixels(img, to_pixel(lin, "srgb"), ~(near | close))


def sphere(radius, subdivisions=4):
    import trimesh

    import viewer

    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return viewer.Mesh(np.asarray(m.vertices), np.asarray(m.faces))


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_sphere_inside_a_transparent_sphere(renderer, output):
    """An opaque sphere (r 0.7) inside a transparent one (r 1.5, opacity 0.3): its front and
    back surfaces are two layers where the ray misses the inner sphere, one before it."""
    outer_c, inner_c, bg = (0.2, 0.5, 1.0), (1.0, 0.5, 0.1), (0.0, 0.0, 0.0)
    specs = [
        MeshSpec(Path("<outer>"), data=sphere(1.5), material=unlit(outer_c), opacity=0.3),
        MeshSpec(Path("<inner>"), data=sphere(0.7), material=unlit(inner_c)),
    ]
    for order in (specs, specs[::-1]):
        img = renderer.render(scene_of(order, output=output, background=bg))
        x, y = centres()
        r = np.hypot(x, y)
        a, c = 0.3, np.asarray(outer_c)
        bg_lin = decode(bg) if output == "srgb" else np.asarray(bg)
        two = a * c + (1 - a) * a * c + (1 - a) ** 2 * bg_lin  # front and back of the glass
        one = a * c + (1 - a) * np.asarray(inner_c)
        want = np.where((r < 0.7)[..., None], one, np.where((r < 1.5)[..., None], two, bg_lin))
        ok = (np.abs(r - 0.7) > 0.08) & (np.abs(r - 1.5) > 0.08)
        assert_pixels(img, to_pixel(want, output), ok)
        assert renderer.peeled is not None and renderer.peeled.layers == 2


@pytest.mark.gpu
def test_opacity_one_is_the_opaque_path(renderer):
    """opacity 1 is opaque: the same defines, the same pixels, no peeling pass."""
    base = quad_specs(range(4))
    opaque = [MeshSpec(s.path, data=s.data, material=s.material) for s in base]
    ones = [MeshSpec(s.path, data=s.data, material=s.material, opacity=1.0) for s in base]
    a = renderer.render(scene_of(opaque, output="srgb"))
    plans_a = list(renderer.plans)
    assert renderer.peeled is None
    b = renderer.render(scene_of(ones, output="srgb"))
    assert renderer.peeled is None
    assert renderer.plans == plans_a
    assert all(("OUTPUT_SRGB", "") in p.key.defines for p in plans_a)
    assert not any("TRANSPARENT" in dict(p.key.defines) for p in plans_a)
    assert np.array_equal(a, b)
    c = renderer.render(scene_of(quad_specs(range(4)), output="srgb"))
    assert not any(("OUTPUT_SRGB", "") in p.key.defines for p in renderer.plans)  # encoded after
    assert not np.array_equal(a, c)


@pytest.mark.gpu
def test_transparent_background_alpha_and_premultiplied_rgb(renderer):
    """background none: alpha = 1 - prod(1 - a_i) of the surfaces at the pixel, RGB the
    encoded straight colour times alpha: round(255 * encode(C / A) * A)."""
    img = renderer.render(scene_of(quad_specs(range(4)), output="srgb", background=None))
    assert img.shape == (SIZE, SIZE, 4)
    lin, ok, layers = quads_expected((0.0, 0.0, 0.0), "srgb")  # over black, alpha 0
    A = 1.0 - np.prod([np.where(cov, 1.0 - a, 1.0) for cov, _, _, a in layers], axis=0)
    assert np.abs(img[..., 3] - np.round(255 * A))[ok].max() <= 1
    straight = lin / np.maximum(A, 1e-9)[..., None]
    want = np.round(255 * encode(straight) * A[..., None])
    covered = ok & (A > 0)
    assert_pixels(img, want, covered, min_share=0.25)
    assert (img[~covered & ok] == 0).all()  # nothing there: transparent black


@pytest.mark.gpu
def test_layers_beyond_the_limit_are_left_out(renderer):
    """10 stacked quads, MAX_LAYERS = 8: the 8 nearest are composited, the rest left out."""
    from viewer.rendering.transparency import MAX_LAYERS

    n = MAX_LAYERS + 2
    cols = [(k / n, 1 - k / n, 0.5) for k in range(n)]
    specs = [
        MeshSpec(
            Path(f"<q{k}>"),
            data=quad_mesh(-1, 1, -1, 1, k * 0.1, k * 0.1),
            material=unlit(cols[k]),
            opacity=0.3,
        )  # fmt: skip
        for k in range(n)
    ]
    img = renderer.render(scene_of(specs[::-1], background=(0.0, 0.0, 0.0)))
    assert renderer.peeled is not None
    assert renderer.peeled.layers == MAX_LAYERS and renderer.peeled.full
    C, A = np.zeros(3), 0.0
    for k in range(n - 1, n - 1 - MAX_LAYERS, -1):  # nearest first: the largest z
        C, A = C + (1 - A) * 0.3 * np.asarray(cols[k]), A + (1 - A) * 0.3
    assert np.abs(img[32, 32].astype(float) - np.round(255 * C)).max() <= 1


@pytest.mark.gpu
@pytest.mark.parametrize("samples", [0, 4])
def test_pixels_no_transparent_surface_covers_are_the_opaque_paths(renderer, samples):
    """An opaque sphere, MSAA or not, with a transparent quad over a part of it: every pixel
    at least a pixel away from the quad is the picture of the sphere alone, exactly (its
    antialiased edges too); under the quad the sphere shows through, blended."""
    sph = MeshSpec(Path("<s>"), data=sphere(1.2, 3), material=unlit((1.0, 0.5, 0.1)))
    quad = MeshSpec(Path("<q>"), data=quad_mesh(-0.6, 1.8, -0.6, 0.4, 1.5, 1.5),
                    material=unlit((0.1, 0.4, 1.0)), opacity=0.5)  # fmt: skip
    alone = renderer.render(scene_of([sph], output="srgb", samples=samples))
    assert renderer.peeled is None
    both = renderer.render(scene_of([quad, sph], output="srgb", samples=samples))
    assert renderer.peeled is not None and renderer.peeled.layers == 1
    _, _, near = quad_hits((-0.6, 1.8, -0.6, 0.4, 1.5, 1.5))
    cov = quad_hits((-0.6, 1.8, -0.6, 0.4, 1.5, 1.5))[0]
    away = ~(cov | near)
    assert np.array_equal(both[away], alone[away])
    if samples:  # the sphere's edge is antialiased away from the quad: in-between values
        edge = away & (alone[..., 0] > 20) & (alone[..., 0] < 250)  # not 13 (background)
        assert edge.sum() > 20
    under = cov & ~near
    assert (both[under] != alone[under]).any(axis=1).all()


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_msaa_peels_the_layers_at_a_grid_of_samples(renderer, output):
    """With 4 samples the layers are peeled at 2x2 samples a pixel and their composites
    averaged on linear values: away from edges the pixels are those of samples 0; at the
    edges they are numpy's compositing averaged over the same 2x2 sample positions (a pixel
    at 0 samples takes one sample's: more than 20/255 off at the edges)."""
    from viewer.rendering.peeling import layer_scale

    assert [layer_scale(n) for n in (0, 1, 2, 4, 8, 16, 64)] == [1, 1, 1, 2, 3, 4, 4]
    bg = (0.05, 0.05, 0.1)
    d = 0.3 * PX  # the quads moved off the pixel grid, so that edges split pixels' samples
    quads = [((x0 + d, x1 + d, y0 + d, y1 + d, z0, z1), c, o)
             for (x0, x1, y0, y1, z0, z1), c, o in QUADS]  # fmt: skip
    a = renderer.render(scene_of(quad_specs(range(4), quads=quads), samples=0, output=output))
    b = renderer.render(scene_of(quad_specs(range(4), quads=quads), samples=4, output=output))
    lin, ok, _ = quads_expected(bg, output, quads=quads)
    assert np.abs(a.astype(int) - b.astype(int))[ok].max() <= 1
    # numpy at the 2x2 samples of each pixel (at x + 1/4, x + 3/4), averaged linear; no
    # sample centre lies within 0.05 pixel of an edge, so each sample's coverage is exact
    fine, fine_ok, fine_layers = quads_expected(bg, output, 2 * SIZE, 0.05 * PX, quads)
    size = SIZE
    mean = fine.reshape(size, 2, size, 2, 3).mean(axis=(1, 3))
    edge_ok = fine_ok.reshape(size, 2, size, 2).all(axis=(1, 3)) | ok
    blocks = [cov.reshape(size, 2, size, 2) for cov, _, _, _ in fine_layers]
    crossed = np.any([b.any(axis=(1, 3)) & ~b.all(axis=(1, 3)) for b in blocks], axis=0)
    mixed = crossed & edge_ok  # pixels an edge crosses, off intersections
    assert mixed.sum() > 100
    assert_pixels(b, to_pixel(mean, output), edge_ok, min_share=0.5)
    assert np.abs(a.astype(int) - b.astype(int))[mixed].max() > 20  # not one sample's


@pytest.mark.gpu
def test_explain_names_the_peeling_pass(renderer):
    from viewer.rendering.explain import explain

    s = scene_of(quad_specs(range(4)))
    renderer.render(s)
    loaded = renderer.last_frame.loaded
    text = explain(renderer, loaded, loaded.scene, ["flat"])
    assert "transparency: depth peeling of 4 transparent draw(s), 4 layer(s) of at most 8 " in text
    assert "(then empty) at 1x1 sample(s) a pixel" in text
    assert "TRANSPARENT" in text
    s = scene_of([MeshSpec(x.path, data=x.data, material=x.material) for x in quad_specs([0])])
    renderer.render(s)
    loaded = renderer.last_frame.loaded
    text = explain(renderer, loaded, loaded.scene, ["flat"])
    assert "transparency: left out (no transparent surface" in text
    assert "TRANSPARENT" not in text
    zero = [MeshSpec(x.path, data=x.data, material=x.material, opacity=0.0)
            for x in quad_specs([0])]  # fmt: skip
    img = renderer.render(scene_of(zero, background=(0.2, 0.4, 0.6)))
    assert (img == np.round(255 * np.array([0.2, 0.4, 0.6]))).all()  # nothing drawn
    loaded = renderer.last_frame.loaded
    text = explain(renderer, loaded, loaded.scene, ["flat"])
    assert "transparency: every transparent part has opacity 0" in text


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        ("opacity = 1.5", "opacity: must be <= 1, got 1.5"),
        ("opacity = -0.1", "opacity: must be >= 0, got -0.1"),
        ('opacity = "half"', "opacity: expected a number, got str 'half'"),
    ],
)
def test_bad_opacity_in_a_scene_is_one_line(tmp_path, toml, message):
    from viewer.errors import SceneError
    from viewer.scene.spec import load_scene

    p = tmp_path / "s.toml"
    p.write_text(f'[[mesh]]\npath = "m.ply"\n{toml}\n')
    with pytest.raises(SceneError) as e:
        load_scene(p)
    assert str(e.value).count("\n") == 0 and message in str(e.value) and str(p) in str(e.value)


@pytest.mark.parametrize("value", [1.01, -1, float("nan"), "0.5", True])
def test_bad_opacity_keyword_is_one_line(value):
    from viewer.errors import SceneError
    from viewer.scene.overrides import keyword_overrides

    with pytest.raises(SceneError, match=r"^opacity: ") as e:
        keyword_overrides(Scene(meshes=(MeshSpec(Path("m.ply")),)), {"opacity": value})
    assert "\n" not in str(e.value)


def test_opacity_keyword_and_scene_round_trip(tmp_path):
    from viewer.scene.overrides import keyword_overrides
    from viewer.scene.spec import load_scene, to_toml

    s = keyword_overrides(Scene(meshes=(MeshSpec(tmp_path / "m.ply"),) * 2), {"opacity": 0.25})
    assert [m.opacity for m in s.meshes] == [0.25, 0.25]
    p = tmp_path / "s.toml"
    p.write_text(to_toml(s))
    assert [m.opacity for m in load_scene(p).meshes] == [0.25, 0.25]


@pytest.mark.gpu
def test_opacity_flag_out_of_range_exits_2_with_one_line(tmp_path):
    from cli_run import SMALL, viewer

    out = tmp_path / "o.png"
    r = viewer("shot", "-o", str(out), "--opacity", "2", *SMALL)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip() == "viewer shot: error: --opacity: must be in 0..1, got 2", r.stderr
    assert not out.exists()


def test_every_layer_order_of_the_numpy_model_is_the_same():
    """The reference itself: compositing is order-free in draw order (the sort decides)."""
    _, _, layers = quads_expected((0.1, 0.1, 0.1), "linear")
    bg = np.broadcast_to(np.array([0.1, 0.1, 0.1]), (SIZE, SIZE, 3))
    first, _ = composite(layers, bg)
    for perm in itertools.islice(itertools.permutations(layers), 1, 6):
        again, _ = composite(list(perm), bg)
        assert np.allclose(first, again)
    one = [(np.ones((SIZE, SIZE), bool), np.zeros((SIZE, SIZE)), (1.0, 0.0, 0.0), 0.25)]
    c, _ = composite(one, bg)
    assert np.allclose(c[0, 0], [0.25 + 0.75 * 0.1, 0.075, 0.075])


@pytest.mark.gpu
def test_new_glsl_compiles_as_glsl_es_300():
    """The peeling's GLSL (the TRANSPARENT output, ALPHA_TEXTURE, the full-screen passes)
    compiles as GLSL ES 3.00 in Mesa's GLES 3 context; a sampler1D does not (the check can
    fail). Flat's geometry stage is not ES and not new: its fragment side is not checked."""
    from test_glsl_es import _compile, _needs_gles

    from viewer.rendering.programs import expand

    _needs_gles()

    def es(name, defines):
        text = expand(name, defines).text
        return text.replace("#version 330 core", "#version 300 es\nprecision highp float;", 1)

    lit = (("HAS_AMBIENT", ""), ("HAS_DIFFUSE", ""), ("NUM_DIR_LIGHTS", "1"))
    lit += (("NUM_POINT_LIGHTS", "1"), ("OUTPUT_SRGB", ""))
    peel = (("TRANSPARENT", ""), ("HAS_TEXTURE", ""), ("ALPHA_TEXTURE", ""))
    items = [
        ["peel.vert", "vert", es("peel.vert", ())],
        ["peel.frag composite", "frag", es("peel.frag", (("PEEL_COMPOSITE", ""),))],
        ["peel.frag final", "frag", es("peel.frag", (("OUTPUT_SRGB", ""),))],
        ["gouraud.frag", "frag", es("gouraud.frag", lit[:3] + peel)],
        ["phong.frag", "frag", es("phong.frag", lit + peel)],
        ["phong.frag untextured", "frag", es("phong.frag", lit + peel[:1])],
        ["sampler1D", "frag", "#version 300 es\nuniform sampler1D s;\nvoid main() {}\n"],
    ]
    got = _compile(items)
    for name, _, _ in items[:-1]:
        assert got[name][0], f"{name}: {got[name][1]}"
    assert not got["sampler1D"][0]


@pytest.mark.gpu
def test_a_transparent_frame_drawn_in_pieces_equals_one_draw(renderer):
    """The window's path (Renderer.draw with cells=(lo, hi), a slow frame in pieces): a
    frame with transparency is peeled whole in its first piece, the later ones add
    nothing, so the pieces give the render()'s pixels."""
    from viewer.rendering.frame import resolve_frame

    s = scene_of(quad_specs(range(4)), output="srgb")
    whole = renderer.render(s)
    assert np.array_equal(renderer.render(s), whole)  # the same Scene again: no replay
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded)
    n = renderer.draw_units(loaded, frame)
    t = renderer.target(SIZE, SIZE, 0)
    with renderer.using():
        t.fbo.clear(1.0, 1.0, 1.0, 1.0)
    for lo, hi in ((0, 3), (3, 5), (5, n)):
        renderer.draw(loaded, frame, t.fbo, cells=(lo, hi))
    with renderer.using():
        assert np.array_equal(t.read(alpha=False), whole)


@pytest.mark.gpu
def test_wireframe_keeps_its_pixel_colour_in_a_transparent_srgb_scene(renderer):
    """The overlays are drawn with the opaque surfaces, as without transparency: their
    colour is the pixel value (WIRE_COLOR * 255, not encoded). A quad's own wire lies in
    front of its surface (the wire's depth bias), so the transparent quad leaves it as is."""
    from viewer.rendering.uniforms import WIRE_COLOR

    def shot(opacity):
        spec = MeshSpec(Path("<q>"), data=quad_mesh(-1, 1, -1, 1, 0, 0),
                        material=unlit((0.2, 0.6, 0.9)), opacity=opacity)  # fmt: skip
        s = scene_of([spec], output="srgb")
        s = s.replace(render=dataclasses.replace(s.render, wireframe=True))
        return renderer.render(s)

    wire = np.round(255 * np.asarray(WIRE_COLOR))
    opaque, glass = shot(1.0), shot(0.5)
    assert renderer.peeled is not None
    on_wire = (opaque == wire).all(axis=2)
    assert on_wire.sum() > 2 * SIZE  # the quad's edges and its diagonal
    assert (glass[on_wire] == wire).all()
    inside = np.zeros((SIZE, SIZE), bool)
    inside[20:44, 20:44] = True
    inside &= ~on_wire
    assert (glass[inside] != opaque[inside]).any(axis=1).all()  # the quad is see-through


@pytest.mark.gpu
def test_gltf_blend_without_a_texture_blends_its_factor_alpha(renderer, tmp_path):
    """A glTF quad (written here) with alphaMode BLEND and baseColorFactor (0.8, 0.2, 0.1,
    0.25), no texture, over an opaque one with OPAQUE: the factor's alpha blends it (Ca =
    Cd = the factor's rgb, unlit), and its opacity key multiplies it; the OPAQUE one stays
    opaque, the glTF's sRGB output encodes the linear blend."""
    import trimesh
    from trimesh.visual.material import PBRMaterial

    def glb(name, z, rgba, mode):
        v = np.array([[-1, -1, z], [1, -1, z], [1, 1, z], [-1, 1, z]], float)
        m = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)
        mat = PBRMaterial(baseColorFactor=rgba, alphaMode=mode, metallicFactor=0.0)
        m.visual = trimesh.visual.TextureVisuals(material=mat)
        p = tmp_path / name
        p.write_bytes(trimesh.Scene(m).export(file_type="glb"))
        return p

    front = glb("front.glb", 0.5, [0.8, 0.2, 0.1, 0.25], "BLEND")
    back = glb("back.glb", 0.0, [0.1, 0.3, 0.9, 0.25], "OPAQUE")
    mat = Material(ka=1.0, kd=0.0, ks=0.0, given=frozenset({"ka", "kd", "ks"}))
    for opacity in (1.0, 0.5):
        specs = [MeshSpec(front, material=mat, opacity=opacity), MeshSpec(back, material=mat)]
        s = scene_of(specs, output="srgb", background=(0.0, 0.0, 0.0))
        img = renderer.render(s).astype(float)
        a = 0.25 * opacity
        want = a * np.array([0.8, 0.2, 0.1]) + (1 - a) * np.array([0.1, 0.3, 0.9])
        assert np.abs(img[32, 32] - np.round(255 * encode(want))).max() <= 1, img[32, 32]
        assert renderer.peeled is not None and renderer.peeled.layers == 1


@pytest.mark.gpu
def test_the_notebook_view_draws_opacity_as_viewer_render(renderer):
    """The notebook's View (viewer.widget's frames) takes `opacity=` as render() does: its
    first frame is render()'s of the same scene and keyword, not the opaque one."""
    import viewer
    from viewer.surfaces.notebook import View

    specs = [
        MeshSpec(Path("<outer>"), data=sphere(1.5, 2), material=unlit((0.2, 0.5, 1.0))),
        MeshSpec(Path("<inner>"), data=sphere(0.7, 2), material=unlit((1.0, 0.5, 0.1))),
    ]
    s = scene_of(specs, output="srgb", background=(0.0, 0.0, 0.0))
    view = View(s, renderer=renderer, opacity=0.3)
    assert view.scene.meshes[0].opacity == 0.3
    assert np.array_equal(view.last, viewer.render(s, opacity=0.3))
    assert not np.array_equal(view.last, viewer.render(s))


@pytest.mark.gpu
def test_float_targets_beyond_the_memory_are_one_line(renderer, monkeypatch):
    """The float targets (60 bytes a pixel) are checked against the available memory as the
    8-bit target is (19 bytes a pixel at 0 samples): one line naming the size, nothing
    drawn; a smaller scene draws afterwards."""
    from viewer.errors import SceneError
    from viewer.geometry import readers
    from viewer.rendering.peeling import FLOAT_BYTES_PER_PIXEL

    assert FLOAT_BYTES_PER_PIXEL == 60
    monkeypatch.setattr(readers, "available_memory", lambda: 100 * 100 * 30)
    s = scene_of(quad_specs(range(4)))
    big = s.replace(render=dataclasses.replace(s.render, width=100, height=100))
    with pytest.raises(SceneError) as e:
        renderer.render(big)
    msg = str(e.value)
    assert msg.startswith("render: transparency at 100x100 needs about ") and "\n" not in msg
    assert msg.endswith("GiB available; use a smaller size or fewer samples")
    img = renderer.render(s)  # 64x64: 246 KB of float targets, within the 300 KB
    lin, ok, _ = quads_expected((0.05, 0.05, 0.1), "linear")
    assert_pixels(img, to_pixel(lin, "linear"), ok)


@pytest.mark.gpu
def test_a_transparent_shot_carries_its_opacity_and_renders_again_the_same(renderer, tmp_path):
    """`viewer shot --opacity`: the PNG's embedded scene says the opacity, and rendering it
    again gives the PNG's pixels exactly."""
    import trimesh
    from cli_run import viewer as run
    from PIL import Image

    from viewer.scene.spec import load_scene

    mesh = tmp_path / "sphere.ply"
    trimesh.creation.icosphere(subdivisions=2).export(mesh)
    out = tmp_path / "glass.png"
    r = run("shot", str(mesh), "-o", str(out), "--opacity", "0.4", "--size", "96x72")
    assert r.returncode == 0, r.stderr
    im = Image.open(out)
    toml = tmp_path / "again.toml"
    toml.write_text(im.text["viewer:scene"])
    s = load_scene(toml)
    assert [m.opacity for m in s.meshes] == [0.4]
    assert np.array_equal(renderer.render(s), np.asarray(im)[..., :3])
    assert renderer.peeled is not None


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_transparent_quads_coloured_by_a_field_peel_every_layer(renderer, shading):
    """A field's colour map (texture unit 2) and the peeling's depth textures on their own
    units: the quads coloured by a constant field, each an exact entry of viridis, peel
    all four layers and composite as numpy says."""
    import matplotlib

    import viewer

    entries = [0, 85, 170, 255]  # t = k / 255 hits entry k of the 256-entry table exactly
    viridis = np.asarray(matplotlib.colormaps["viridis"].colors, np.float64)
    quads = [(q, tuple(viridis[k]), a) for (q, _, a), k in zip(QUADS, entries, strict=True)]
    specs = []
    for (q, _, a), k in zip(quads, entries, strict=True):
        m = quad_mesh(*q)
        mesh = viewer.Mesh(m.vertices, m.faces, fields={"s": np.full(4, k / 255)})
        specs.append(MeshSpec(Path(f"<q{k}>"), data=mesh, material=unlit((1.0, 1.0, 1.0)),
                              opacity=a, scalars="s", clim=(0.0, 1.0)))  # fmt: skip
    bg = (0.05, 0.05, 0.1)
    img = renderer.render(scene_of(specs[::-1], background=bg, shading=shading))
    lin, ok, _ = quads_expected(bg, "linear", quads=quads)
    assert_pixels(img, to_pixel(lin, "linear"), ok, tol=1.5)
    assert renderer.peeled is not None and renderer.peeled.layers == 4


@pytest.mark.gpu
def test_figures_are_drawn_over_a_peeled_frame(renderer):
    """A title over a transparent scene: drawn once the layers are composited (at the top),
    the rest of the frame the peeled one's own pixels."""
    s = scene_of(quad_specs((0, 1, 2, 3)))
    s = dataclasses.replace(s, render=dataclasses.replace(s.render, width=160, height=120))
    plain = renderer.render(s).astype(int)
    titled = renderer.render(
        dataclasses.replace(s, render=dataclasses.replace(s.render, title="Quads"))
    ).astype(int)
    assert renderer.peeled is not None and renderer.peeled.layers == 4
    changed = np.abs(titled - plain).max(axis=2) > 0
    rows = np.flatnonzero(changed.any(axis=1))
    assert len(rows) and rows.max() < 40  # the title's rows, at the top, and nothing else
