"""The default light kit (issue 24, section 1): a key light over the eye's shoulder and a fill
light from the other side, white, directional, fixed to the eye (lights.default_lights).

Every number here is measured from rendered pixels and checked against values computed in
this file: the cube's faces are segmented by projecting its known corners with numpy, the
luminance is Rec. 709's weighting of the pixel values, the kit's directions are rebuilt from
the embedded camera's own eye, target and up.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib
from datapaths import EXAMPLES
from PIL import Image

from viewer.checking import reference as ref
from viewer.geometry.loading import load_scene_geometry
from viewer.rendering import camera as cam
from viewer.rendering.frame import resolve_frame
from viewer.rendering.framing import VIEWS
from viewer.scene import spec as sc

pytestmark = pytest.mark.gpu  # every test here renders

W, H = 240, 180
REC709 = np.array([0.2126, 0.7152, 0.0722])


def _cube(path: Path) -> Path:
    """The unit cube [-0.5, 0.5]^3, 12 cells wound outwards."""
    nodes = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    cells = []
    for a, b, c, d in quads:
        cells += [(a, b, c), (a, c, d)]
    cells = np.array(cells)
    tri = nodes[cells]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", n, tri.mean(axis=1)) > 0).all()  # outward
    return ref.write_ply(path, nodes, cells)


# The six faces: outward normal, and four corners in order around the face.
FACES = []
for axis in range(3):
    for sign in (1.0, -1.0):
        u, v = [k for k in range(3) if k != axis]
        corners = []
        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            p = np.zeros(3)
            p[axis], p[u], p[v] = 0.5 * sign, 0.5 * a, 0.5 * b
            corners.append(p)
        normal = np.zeros(3)
        normal[axis] = sign
        FACES.append((normal, np.array(corners)))


def _face_masks(view: cam.View, w: int, h: int, inset: float = 2.5) -> list:
    """(normal, mask) of each face that faces the eye: the pixels whose centres lie inside
    the face's projection, `inset` pixels in from its edges (numpy projection)."""
    m = view.projection_matrix() @ view.view_matrix()
    ys, xs = np.mgrid[0:h, 0:w] + 0.5
    out = []
    for normal, corners in FACES:
        if float(np.dot(view.eye - corners.mean(axis=0), normal)) <= 1e-9:
            continue  # turned away from the eye (or edge-on)
        c = np.c_[corners, np.ones(4)] @ m.T
        px = (c[:, 0] / c[:, 3] + 1.0) / 2.0 * w
        py = (1.0 - c[:, 1] / c[:, 3]) / 2.0 * h
        area = 0.5 * float(np.dot(px, np.roll(py, -1)) - np.dot(py, np.roll(px, -1)))
        sign = 1.0 if area > 0 else -1.0
        inside = np.ones((h, w), bool)
        for k in range(4):
            x0, y0, x1, y1 = px[k], py[k], px[(k + 1) % 4], py[(k + 1) % 4]
            length = math.hypot(x1 - x0, y1 - y0)
            dist = sign * ((x1 - x0) * (ys - y0) - (y1 - y0) * (xs - x0)) / length
            inside &= dist > inset
        if inside.sum() >= 20:
            out.append((normal, inside))
    return out


def _scene(path: Path, view: str = "auto", output: str = "linear", shading: str = "phong"):
    return sc.Scene(
        meshes=(sc.MeshSpec(path=path),),
        camera=sc.Camera(view=view),
        render=sc.Render(width=W, height=H, samples=0, output=output, shading=shading),
    )


def _luminance(pixels: np.ndarray) -> float:
    """Mean Rec. 709 luminance of 8-bit RGB pixels, in 0..1 of the pixel values."""
    return float(((pixels.astype(np.float64) / 255.0) @ REC709).mean())


def _shot(args: list[str], out: Path) -> tuple[np.ndarray, dict]:
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", *args, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    im = Image.open(out)
    return np.asarray(im.convert("RGB")), dict(im.text)


@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_cube_faces_in_the_default_view_are_within_045_of_each_other(tmp_path, output):
    """The three faces the default view shows (flat, Gouraud and Phong, no MSAA): the dimmest
    face's mean luminance is at least 0.45 of the brightest's (one light alone: 0.17)."""
    path = _cube(tmp_path / "cube.ply")
    s = _scene(path, output=output)
    view = resolve_frame(s, load_scene_geometry(s)).view
    masks = _face_masks(view, W, H)
    assert len(masks) == 3  # +x, +y and +z: turned 30 degrees and raised 20
    toml = tmp_path / "cube.toml"
    toml.write_text(sc.to_toml(s))
    img, _ = _shot(
        [str(toml), "--shading", "all", "--size", f"{3 * W}x{H + 28}"], tmp_path / "all.png"
    )
    for k, method in enumerate(sc.SHADINGS):
        panel = img[:H, k * W : (k + 1) * W]
        lum = [_luminance(panel[mask]) for _, mask in masks]
        assert min(lum) >= 0.45 * max(lum), (method, output, lum)
        assert min(lum) > 0.1, (method, output, lum)  # lit, not merely even


@pytest.mark.parametrize("view", ["auto", *VIEWS])
def test_no_face_seen_from_a_view_preset_is_ambient_only(renderer, tmp_path, view):
    """Every face of the cube that a --view preset shows gets diffuse light: its mean red is
    above the ambient term ka*Ca_r*Ia (20.4 of 255) by at least a tenth of kd*Cd_r."""
    path = _cube(tmp_path / "cube.ply")
    s = _scene(path, view=view, shading="flat")
    frame = resolve_frame(s, load_scene_geometry(s))
    img = renderer.render(s, frame=frame)
    m = sc.Material()
    ambient = 255.0 * m.ka * m.ambient_color[0]
    masks = _face_masks(frame.view, W, H)
    assert masks
    for normal, mask in masks:
        red = float(img[mask][:, 0].mean())
        assert red > ambient + 0.1 * 255.0 * m.kd * m.diffuse_color[0], (view, normal, red)


def test_the_embedded_scene_names_the_kit_and_renders_the_same_pixels(tmp_path):
    """The PNG's scene lists the kit as two ordinary [[light]] entries (their directions
    rebuilt here from its camera), and `viewer shot` of that scene gives the same pixels."""
    path = _cube(tmp_path / "cube.ply")
    args = ["--size", "160x120", "--samples", "0"]
    a, text = _shot([str(path), *args], tmp_path / "a.png")
    saved = tomllib.loads(text["viewer:scene"])
    lights = saved["light"]
    assert [x["type"] for x in lights] == ["directional", "directional"]
    c = saved["camera"]
    f = np.subtract(c["target"], c["eye"])
    f /= np.linalg.norm(f)
    up = np.asarray(c["up"], np.float64)
    up = up - f * np.dot(up, f)
    up /= np.linalg.norm(up)
    right = np.cross(f, up)
    key = -right - up + f
    fill = 2 * right + up + f
    np.testing.assert_allclose(lights[0]["direction"], key / np.linalg.norm(key), atol=1e-12)
    np.testing.assert_allclose(lights[1]["direction"], fill / np.linalg.norm(fill), atol=1e-12)
    assert lights[0]["intensity"] == [1.0, 1.0, 1.0]
    np.testing.assert_allclose(lights[1]["intensity"], [1 / 3] * 3, rtol=1e-15)
    toml = tmp_path / "embedded.toml"
    toml.write_text(text["viewer:scene"])
    b, _ = _shot([str(toml)], tmp_path / "b.png")
    assert a.shape == b.shape and np.array_equal(a, b)
    assert (a.max(axis=2) > 0).mean() > 0.1


def _relief(path: Path) -> Path:
    """A scan's front: a bumpy square sheet facing +z (z = a few smooth bumps, 0.15 high)."""
    n = 80
    t = np.linspace(-1.0, 1.0, n)
    x, y = np.meshgrid(t, t)
    z = 0.15 * np.cos(2.5 * x) * np.cos(2.0 * y) + 0.05 * np.sin(4.0 * x + y)
    nodes = np.stack([x, y, z], -1).reshape(-1, 3)
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).reshape(-1)
    cells = np.concatenate([np.stack([a, a + 1, a + n + 1], 1), np.stack([a, a + n + 1, a + n], 1)])
    return ref.write_ply(path, nodes, cells)


@pytest.mark.parametrize("mesh", ["relief", "bunny"])
def test_a_front_facing_scan_keeps_its_brightness_in_the_default_view(renderer, tmp_path, mesh):
    """A scan with its front towards +z: the default view's mean luminance over the object's
    pixels is at least 0.6 of what `--view front` gives (one light alone: about a fifth)."""
    path = _relief(tmp_path / "relief.ply") if mesh == "relief" else EXAMPLES / "bunny.ply"
    lum = {}
    for view in ("auto", "front"):
        img = renderer.render(_scene(path, view=view))
        covered = img.max(axis=2) > 0
        assert covered.mean() > 0.05
        lum[view] = _luminance(img[covered])
    assert lum["auto"] >= 0.6 * lum["front"], lum
