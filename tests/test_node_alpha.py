"""glTF COLOR_0's alpha with alphaMode BLEND (geometry/nodealpha.py, NODE_ALPHA), against a
numpy compositing written here: two crossing quads in a glTF this file writes (each corner
its own RGBA: colour affine in x, alpha affine in y, so the interpolation over either of a
quad's two triangles is the affine function itself), unlit (I = the node colour), linear
output, no MSAA. numpy evaluates each surface's colour and alpha at every pixel centre (flat:
the mean of its triangle's three corners), sorts the two by depth and composites them front
to back over the background on linear values. Pixels within a pixel of an edge, of a quad's
diagonal, or of the line where the quads cross are not compared.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gltf_node_alpha import write_glb
from test_transparency import assert_pixels

from viewer.scene.spec import Camera, Material, MeshSpec, Render, Scene

SIZE = 64
HEIGHT = 4.0  # orthographic view height: x, y in -2..2
PX = HEIGHT / SIZE
BG = np.array([0.05, 0.05, 0.1])
UNLIT = Material(ka=1.0, kd=0.0, ks=0.0, given=frozenset({"ka", "kd", "ks"}))
# (x0, x1, y0, y1, z at y0, z at y1); colour at x0 and x1, alpha at y0 and y1. They cross
# where A's z is 0.3: y = 0.375.
QUADS = [
    ((-1.5, 0.8, -1.5, 1.0, -0.6, 0.6), ((0.9, 0.1, 0.1), (0.1, 0.8, 0.2)), (0.2, 0.9)),
    ((-0.8, 1.5, -1.2, 1.5, 0.3, 0.3), ((0.1, 0.2, 0.9), (0.9, 0.8, 0.1)), (0.7, 0.3)),
]


def corners(q):
    """The (4, 4) RGBA of a quad's corners (x0,y0) (x1,y0) (x1,y1) (x0,y1)."""
    _, (c0, c1), (a0, a1) = q
    return [[*c0, a0], [*c1, a0], [*c1, a1], [*c0, a1]]


def glb(tmp_path: Path, mode="BLEND", kind="float", quads=QUADS) -> Path:
    return write_glb(tmp_path / f"quads-{mode}-{kind}.glb",
                     [(q[0], corners(q)) for q in quads], mode, kind)  # fmt: skip


def scene(path: Path, shading: str, opacity: float = 1.0) -> Scene:
    return Scene(
        meshes=(MeshSpec(path, material=UNLIT, opacity=opacity),),
        camera=Camera(
            eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), projection="orthographic", height=HEIGHT
        ),  # fmt: skip
        ambient=(1.0, 1.0, 1.0),
        render=Render(
            width=SIZE,
            height=SIZE,
            samples=0,
            output="linear",
            background=tuple(BG),
            shading=shading,
        ),  # fmt: skip
    )


def surfaces(shading: str, quads=QUADS):
    """Per quad: (covered, z, rgb (H, W, 3), alpha (H, W), unsure) at the pixel centres."""
    c = (np.arange(SIZE) + 0.5) * PX - HEIGHT / 2
    x, y = np.meshgrid(c, -c)
    out = []
    for rect, _, _ in quads:
        x0, x1, y0, y1, z0, z1 = rect
        t, s = (x - x0) / (x1 - x0), (y - y0) / (y1 - y0)
        inside = (t > 0) & (t < 1) & (s > 0) & (s < 1)
        rgba = np.asarray(corners(quads[len(out)]), float)
        if shading == "flat":  # the cell's mean: cells (0, 1, 2) below the diagonal s = t
            lower = rgba[[0, 1, 2]].mean(axis=0)
            upper = rgba[[0, 2, 3]].mean(axis=0)
            v = np.where((s < t)[..., None], lower, upper)
        else:  # bilinear here is affine: colour in t, alpha in s
            v = np.empty((SIZE, SIZE, 4))
            v[..., :3] = (1 - t)[..., None] * rgba[0, :3] + t[..., None] * rgba[1, :3]
            v[..., 3] = (1 - s) * rgba[0, 3] + s * rgba[3, 3]
        m = PX / min(x1 - x0, y1 - y0)
        unsure = inside & (np.minimum.reduce([t, 1 - t, s, 1 - s]) < 1.5 * m)
        unsure |= inside & (np.abs(s - t) < 2 * m) if shading == "flat" else False
        z = z0 + s * (z1 - z0)
        out.append((inside, z, v[..., :3], v[..., 3], unsure))
    return out


def composite(layers, under):
    """Front to back, premultiplied, nearest first (the eye at +z); and the pixels where
    the two depths are too close to order."""
    C, A = np.zeros_like(under), np.zeros(under.shape[:2] + (1,))
    zs = [np.where(cov, z, -1e9) for cov, z, *_ in layers]
    order = np.argsort(-np.stack(zs), axis=0)
    for k in range(len(layers)):
        for j, (cov, _z, rgb, a, _u) in enumerate(layers):
            m = (order[k] == j) & cov
            C[m] += (1 - A[m]) * a[m][:, None] * rgb[m]
            A[m] += (1 - A[m]) * a[m][:, None]
    close = (np.abs(zs[0] - zs[1]) < 0.05) & (zs[0] > -1e8) & (zs[1] > -1e8)
    return C + (1 - A) * under, close


def check(img, want_lin, ok):
    """test_transparency's pixel check: within 1 of 255 x the linear model, over a quarter
    of the image at least."""
    assert_pixels(img, np.round(255 * np.clip(want_lin, 0, 1)), ok, tol=1.0, min_share=0.25)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_blend_multiplies_color_0_alpha_interpolated_as_the_colour(renderer, tmp_path, shading):
    layers = surfaces(shading)
    want, close = composite(layers, np.broadcast_to(BG, (SIZE, SIZE, 3)).copy())
    unsure = close | layers[0][4] | layers[1][4]
    img = renderer.render(scene(glb(tmp_path), shading))
    check(img, want, ~unsure)
    assert renderer.peeled is not None and renderer.peeled.layers == 2
    # The constant alphas' picture differs: the node alpha is what made it.
    flat_a = [(q[0], q[1], (0.5, 0.5)) for q in QUADS]
    other, _ = composite(surfaces(shading, flat_a), np.broadcast_to(BG, (SIZE, SIZE, 3)).copy())
    assert (np.abs(255 * other - 255 * want).max(axis=2)[~unsure] > 10).any()


@pytest.mark.gpu
@pytest.mark.parametrize("kind", ["u8", "u16"])
def test_normalized_color_0_alpha_is_read(renderer, tmp_path, kind):
    """Normalised unsigned byte and short COLOR_0: the same picture, within the byte's
    quantisation of the alphas (0.2 -> 51/255, 0.9 -> 230/255: under 1/255 of a pixel)."""
    layers = surfaces("gouraud")
    want, close = composite(layers, np.broadcast_to(BG, (SIZE, SIZE, 3)).copy())
    img = renderer.render(scene(glb(tmp_path, kind=kind), "gouraud"))
    check(img, want, ~(close | layers[0][4] | layers[1][4]))


@pytest.mark.gpu
def test_opacity_multiplies_the_node_alpha(renderer, tmp_path):
    halved = [(q[0], q[1], tuple(0.5 * a for a in q[2])) for q in QUADS]
    layers = surfaces("phong", halved)
    want, close = composite(layers, np.broadcast_to(BG, (SIZE, SIZE, 3)).copy())
    img = renderer.render(scene(glb(tmp_path), "phong", opacity=0.5))
    check(img, want, ~(close | layers[0][4] | layers[1][4]))


@pytest.mark.gpu
def test_opaque_ignores_color_0_alpha(renderer, tmp_path):
    """alphaMode OPAQUE: COLOR_0's alpha is not read (glTF: "the alpha value is ignored"):
    the nearer quad's colour, no peeling, the same programs and buffers as an RGB COLOR_0."""
    layers = surfaces("gouraud")
    (c0, z0, rgb0, _, u0), (c1, z1, rgb1, _, u1) = layers
    front0 = c0 & (~c1 | (z0 > z1))
    want = np.where(front0[..., None], rgb0, np.where(c1[..., None], rgb1, BG))
    close = c0 & c1 & (np.abs(z0 - z1) < 0.05)
    img = renderer.render(scene(glb(tmp_path, mode="OPAQUE"), "gouraud"))
    check(img, want, ~(close | u0 | u1))
    assert renderer.peeled is None
    last = renderer.last_frame
    items = renderer.items(last.loaded, last.frame)
    assert last.loaded.geometries[0].node_colors.shape[1] == 3
    rgb_only = [(q[0], q[1], (1.0, 1.0)) for q in QUADS]  # BLEND, every alpha 1
    renderer.render(scene(glb(tmp_path, quads=rgb_only), "gouraud"))
    last = renderer.last_frame
    blend_items = renderer.items(last.loaded, last.frame)
    assert [i.plan.key for i in items] == [i.plan.key for i in blend_items]
    assert [i.plan.attributes for i in items] == [i.plan.attributes for i in blend_items]
    assert all("NODE_ALPHA" not in dict(i.plan.key.defines) for i in items)
    assert all("a_alpha" not in i.plan.attributes for i in items)


@pytest.mark.gpu
def test_the_define_and_buffer_only_with_node_alpha(renderer, tmp_path):
    renderer.render(scene(glb(tmp_path), "phong"))
    last = renderer.last_frame
    (item, *_) = renderer.items(last.loaded, last.frame)
    assert ("NODE_ALPHA", "") in item.plan.key.defines
    assert item.plan.attributes[-1] == "a_alpha"
    from viewer.rendering.explain import explain

    text = explain(renderer, last.loaded, last.loaded.scene, ["phong"])
    assert "NODE_ALPHA" in text and "a_alpha" in text


def test_ply_rgba_node_colours_stay_rgb(tmp_path):
    """A PLY's alpha property is not read (a PLY has no alphaMode): its colours stay RGB."""
    from viewer.geometry.loading import load_scene_geometry

    p = tmp_path / "rgba.ply"
    head = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            "property uchar alpha\nelement face 1\nproperty list uchar int vertex_indices\n"
            "end_header\n")  # fmt: skip
    p.write_text(head + "0 0 0 255 0 0 10\n1 0 0 0 255 0 20\n0 1 0 0 0 255 30\n3 0 1 2\n")
    geo = load_scene_geometry(Scene(meshes=(MeshSpec(p),))).geometries[0]
    assert geo.node_colors is not None and geo.node_colors.shape == (3, 3)
    assert np.allclose(geo.node_colors, np.eye(3))


def test_the_browser_page_refuses_node_alpha_by_name(tmp_path):
    """viewer export: NODE_ALPHA is not among the page's defines: one line, exit 2."""
    out = tmp_path / "page.html"
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "export", str(glb(tmp_path)), "-o", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "NODE_ALPHA" in line and "Traceback" not in line, line
    assert not out.exists()


def test_repair_crease_splits_and_lod_proxies_carry_the_alpha_column(tmp_path):
    """The fourth column goes where the colours go: through repair (the glb's two quads,
    8 nodes), a crease split (a 90-degree fold: the shared edge's nodes doubled) and a
    level-of-detail proxy (clustered: averages of the nodes' RGBA)."""
    from viewer.geometry.loading import load_scene_geometry
    from viewer.geometry.mesh import Geometry, _split_creases
    from viewer.rendering import lod

    geo = load_scene_geometry(Scene(meshes=(MeshSpec(glb(tmp_path)),))).geometries[0]
    assert geo.node_colors.shape == (8, 4)
    want = {tuple(np.round(c, 6)) for q in QUADS for c in np.asarray(corners(q), np.float32)}
    assert {tuple(np.round(c, 6)) for c in geo.node_colors} == want
    fold_nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    rgba = np.array([[1, 0, 0, 0.1], [0, 1, 0, 0.2], [0, 0, 1, 0.3], [1, 1, 0, 0.4]], np.float32)
    fold = Geometry(
        fold_nodes, np.array([[0, 1, 2], [0, 3, 1]], np.uint32), node_colors=rgba,
        groups=np.arange(4),
    )  # fmt: skip
    split = _split_creases(fold, 30.0)
    assert len(split.nodes) == 6 and split.node_colors.shape == (6, 4)
    for i, p in enumerate(split.nodes):  # each copy keeps its source's RGBA
        (src,) = np.flatnonzero((fold_nodes == p).all(axis=1))
        assert np.array_equal(split.node_colors[i], rgba[src])
    small = lod.proxy(geo, 1)
    assert small.node_colors is not None and small.node_colors.shape[1] == 4
    a = small.node_colors[:, 3]
    assert (a >= 0.2 - 1e-6).all() and (a <= 0.9 + 1e-6).all()


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_mask_holds_color_0_alpha_to_the_cutoff(renderer, tmp_path, shading):
    """alphaMode MASK (alphaCutoff 0.5, the default): a point is drawn, opaque, where its
    alpha (baseColorFactor's 1 x COLOR_0's, interpolated; flat: the cell's mean) is at least
    the cutoff, and not at all below it."""
    layers = surfaces(shading)
    want = np.broadcast_to(BG, (SIZE, SIZE, 3)).copy()
    best = np.full((SIZE, SIZE), -1e9)
    unsure = np.zeros((SIZE, SIZE), bool)
    cut_somewhere = np.zeros((SIZE, SIZE), bool)
    for (cov, z, rgb, a, u), (rect, _, (a0, a1)) in zip(layers, QUADS, strict=True):
        drawn = cov & (a >= 0.5)
        front = drawn & (z > best)
        want[front], best[front] = rgb[front], z[front]
        slope = abs(a1 - a0) * PX / (rect[3] - rect[2])  # alpha's change over a pixel
        unsure |= u | (cov & (np.abs(a - 0.5) < 2 * slope))
        cut_somewhere |= cov & ~drawn
    c0, c1 = layers[0][0], layers[1][0]
    unsure |= c0 & c1 & (np.abs(layers[0][1] - layers[1][1]) < 0.05)
    img = renderer.render(scene(glb(tmp_path, mode="MASK"), shading))
    check(img, want, ~unsure)
    assert (cut_somewhere & ~unsure).sum() > 100  # the cutoff decided many compared pixels
    assert renderer.peeled is None  # MASK is opaque: no peeling
    last = renderer.last_frame
    (item, *_) = renderer.items(last.loaded, last.frame)
    assert {("NODE_ALPHA", ""), ("ALPHA_MASK", "")} <= set(item.plan.key.defines)
