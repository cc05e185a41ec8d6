"""Output encoding (issue #14, section 6): `render.output = "linear"` writes the model's
value, round(255 * clamp(I)), as the lecture defines the pixel; `"srgb"` writes
round(255 * encode(clamp(I))) with encode the IEC 61966-2-1 transfer function; `"auto"` is
"srgb" exactly when some mesh of the scene is a .gltf/.glb file. Probed at known I (emission
only, or ka = 1 flat colours) against numpy; the background colour is not encoded.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES
from PIL import Image

from viewer.errors import SceneError
from viewer.scene.spec import (
    Camera,
    Material,
    MeshSpec,
    Render,
    Scene,
    Transform,
    load_scene,
)

# Values across both branches of the transfer function (its linear segment ends at
# 0.0031308) and the clamp (1.7).
VALUES = [0.0, 0.002, 0.0031308, 0.05, 0.2, 0.5, 0.9, 1.0, 1.7]
EMISSION_ONLY = dict(ka=0.0, kd=0.0, ks=0.0)


def encode(c):
    """IEC 61966-2-1: 12.92 c up to 0.0031308, else 1.055 c^(1/2.4) - 0.055."""
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def test_encode_is_the_standards_function():
    """The reference itself: the two branches meet at 0.0031308, and known table values."""
    assert encode(0.0031308) == pytest.approx(0.04045, abs=1e-5)
    assert encode(1.0) == pytest.approx(1.0)
    assert np.round(255 * encode([0.0, 0.2, 0.5, 1.7])).tolist() == [0, 124, 188, 255]


def quad(path: Path) -> Path:
    """A unit square in z = 0 facing +z (ASCII PLY)."""
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
        "end_header\n-0.5 -0.5 0\n0.5 -0.5 0\n0.5 0.5 0\n-0.5 0.5 0\n3 0 1 2\n3 0 2 3\n"
    )
    return path


def strip_scene(path: Path, emissions, shading: str, output: str, extra=(), bg=(0, 0, 0)):
    """One square per emission, side by side along x (centres at x = k), seen from +z."""
    n = len(emissions)
    specs = [
        MeshSpec(
            path,
            material=Material(**EMISSION_ONLY, emission=tuple(e)),
            transform=Transform(translate=(float(k), 0.0, 0.0), scale=(0.8, 0.8, 0.8)),
        )
        for k, e in enumerate(emissions)
    ]
    return Scene(
        meshes=(*specs, *extra),
        camera=Camera(
            eye=((n - 1) / 2, 0.0, 5.0),
            target=((n - 1) / 2, 0.0, 0.0),
            projection="orthographic",
            height=1.0,
        ),
        lights=(),
        render=Render(
            shading=shading,
            width=20 * n,
            height=20,
            samples=0,
            output=output,
            background=bg,
        ),
    )


def centres(img: np.ndarray, n: int) -> np.ndarray:
    return img[10, 20 * np.arange(n) + 10, :3].astype(int)


def emissions():
    """Each channel a different value of VALUES (so every value is seen in every channel)."""
    v = np.array(VALUES)
    k = np.arange(len(v))
    return np.stack([v[k], v[(k + 3) % len(v)], v[(k + 5) % len(v)]], 1)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_pixel_is_the_encoded_clamped_value(renderer, tmp_path, shading, output):
    E = emissions()
    img = renderer.render(strip_scene(quad(tmp_path / "q.ply"), E, shading, output))
    want = np.round(255 * (encode(E) if output == "srgb" else np.clip(E, 0, 1)))
    got = centres(img, len(E))
    assert np.abs(got - want).max() <= 1, (got.tolist(), want.tolist())


@pytest.mark.gpu
def test_ambient_flat_colours_are_encoded_too(renderer, tmp_path):
    """ka = 1, no lights: I = Ca * Ia, encoded."""
    Ca = (0.05, 0.2, 0.9)
    Ia = (1.0, 0.5, 0.8)
    s = strip_scene(quad(tmp_path / "q.ply"), [(0, 0, 0)], "flat", "srgb")
    s = s.replace(
        meshes=(
            MeshSpec(s.meshes[0].path, material=Material(ka=1.0, kd=0.0, ks=0.0, ambient_color=Ca)),
        ),
        ambient=Ia,
        camera=Camera(eye=(0, 0, 5), target=(0, 0, 0), projection="orthographic", height=1.0),
    )
    img = renderer.render(s)
    assert np.abs(img[10, 10].astype(int) - np.round(255 * encode(np.multiply(Ca, Ia)))).max() <= 1


def test_auto_is_srgb_exactly_when_a_mesh_is_gltf():
    def out(*names, output="auto"):
        meshes = tuple(MeshSpec(Path(n)) for n in names)
        return Scene(meshes=meshes, render=Render(output=output)).output

    assert out("a.ply") == "linear"
    assert out("a.stl", "b.obj", "c.off") == "linear"
    assert out("a.glb") == "srgb"
    assert out("a.GLTF") == "srgb"
    assert out("a.ply", "b.glb") == "srgb"  # one output per scene
    assert out("a.glb", output="linear") == "linear"
    assert out("a.ply", output="srgb") == "srgb"
    assert Render().output == "auto"


def test_render_output_is_a_scene_key(tmp_path):
    mesh = MESHES / "torus.STL"
    for value in ("linear", "srgb", "auto"):
        p = tmp_path / f"{value}.toml"
        p.write_text(f'[mesh]\npath = "{mesh}"\n[render]\noutput = "{value}"\n')
        assert load_scene(p).render.output == value
    p.write_text(f'[mesh]\npath = "{mesh}"\n[render]\noutput = "gamma"\n')
    with pytest.raises(SceneError, match=r"render\.output: expected one of auto, linear, srgb"):
        load_scene(p)


@pytest.mark.gpu
def test_auto_encodes_every_mesh_when_one_is_gltf(renderer, tmp_path):
    """A PLY beside a GLB: "auto" is srgb for the whole scene; alone, linear."""
    E = [(0.2, 0.5, 0.05)]
    path = quad(tmp_path / "q.ply")
    glb = MeshSpec(MESHES / "cubevc.glb", transform=Transform(translate=(0.0, 0.0, -50.0)))
    alone = centres(renderer.render(strip_scene(path, E, "flat", "auto")), 1)
    beside = centres(renderer.render(strip_scene(path, E, "flat", "auto", extra=(glb,))), 1)
    assert np.abs(alone - np.round(255 * np.array(E))).max() <= 1
    assert np.abs(beside - np.round(255 * encode(E))).max() <= 1


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_background_is_not_encoded(renderer, tmp_path, output):
    """render.background is the pixel as given, in either output (documented)."""
    bg = (0.2, 0.5, 0.05)
    img = renderer.render(strip_scene(quad(tmp_path / "q.ply"), [(1, 1, 1)], "flat", output, bg=bg))
    assert np.abs(img[0, 0].astype(int) - np.round(255 * np.array(bg))).max() <= 1


@pytest.mark.gpu
def test_lecture_objects_keep_their_pixels_with_every_default(renderer):
    """Non-glTF meshes: the default output ("auto") is linear: the same pixels as "linear",
    not those of "srgb"."""
    kw = dict(size=(64, 48), samples=0, normals="node")
    auto = renderer.render(MESHES / "torus.STL", **kw)
    linear = renderer.render(MESHES / "torus.STL", output="linear", **kw)
    srgb = renderer.render(MESHES / "torus.STL", output="srgb", **kw)
    assert np.array_equal(auto, linear)
    lit = linear.max(axis=2) > 0
    assert (srgb[lit].astype(int) >= linear[lit]).all() and (srgb[lit] > linear[lit]).any()
    # ... and every srgb pixel is the encoding of a value the linear pixel rounds from.
    lo = np.round(255 * encode((linear[lit] - 0.5) / 255.0))
    hi = np.round(255 * encode((linear[lit] + 0.5) / 255.0))
    assert ((srgb[lit] >= lo - 1) & (srgb[lit] <= hi + 1)).all()


@pytest.mark.gpu
def test_encoding_flag_of_shot(tmp_path):
    """`viewer shot --encoding linear|srgb` (the CLI's render.output)."""
    path = quad(tmp_path / "q.ply")
    scene = tmp_path / "s.toml"
    scene.write_text(
        f'[mesh]\npath = "{path}"\n[material]\nka = 0\nkd = 0\nks = 0\n'
        "emission = [0.2, 0.2, 0.2]\n[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\n"
        "[render]\nwidth = 20\nheight = 20\nsamples = 0\n"
    )
    got = {}
    for enc in ("linear", "srgb"):
        out = tmp_path / f"{enc}.png"
        r = subprocess.run(
            [sys.executable, "-m", "viewer", "shot", str(scene), "-o", str(out), "--encoding", enc],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        got[enc] = np.asarray(Image.open(out))[10, 10, :3].tolist()
    assert got == {"linear": [51, 51, 51], "srgb": [124, 124, 124]}
