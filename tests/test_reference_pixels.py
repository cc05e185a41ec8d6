"""`viewer shot` against the independent reference renderer (viewer.reference), pixel by pixel.

Issue 2's criterion: over the pixels the reference covers, one pixel in from its silhouette,
the per-pixel largest channel difference has mean <= 0.25/255 (flat 0.6/255) and >= 99.5%
(flat 98%) of pixels within 2/255. Scenes are written as TOML with colours in hex and HSV;
the reference gets the expected floats computed here (bytes / 255, colorsys), the camera as
given (no framing), and the transforms as matrices built here, so nothing it is fed comes
from the code under test except the mesh file reader.
"""

from __future__ import annotations

import colorsys
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from viewer.checking import reference as ref
from viewer.rendering.camera import View
from viewer.scene.spec import Light, Material

pytestmark = pytest.mark.gpu  # every test here renders

W, H = 200, 150
BG = (0.1, 0.2, 0.3)
LIMITS = {"flat": (0.6, 0.98), "gouraud": (0.25, 0.995), "phong": (0.25, 0.995)}
METHODS = ("flat", "gouraud", "phong")


def hexc(text: str) -> tuple[float, float, float]:
    return tuple(int(text[i : i + 2], 16) / 255.0 for i in (1, 3, 5))  # type: ignore[return-value]


def hsvc(h: float, s: float, v: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(h / 360.0, s, v)


def toml_value(v) -> str:
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else str(v)


def rot(axis: int, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    m = np.eye(3)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def transformed(nodes, cells, translate=(0, 0, 0), rotate=(0, 0, 0), scale=(1, 1, 1)):
    """M = T Rz Ry Rx S applied to nodes; a mirror keeps the cells wound outwards."""
    m = rot(2, rotate[2]) @ rot(1, rotate[1]) @ rot(0, rotate[0]) @ np.diag(scale)
    out = nodes @ m.T + np.asarray(translate, float)
    return out, (cells[:, [0, 2, 1]] if np.linalg.det(m) < 0 else cells)


def painted_sphere():
    """Per-node colours in the file (they replace Ca and Cd; flat takes the cell's mean)."""
    n, c = ref.icosphere(3)
    return n, c, np.rint(np.abs(n) * 255).astype(np.uint8)


def bowl():
    n, c = ref.icosphere(3)
    return n, c[n[c].mean(axis=1)[:, 2] > 0.0]  # open hemisphere: inside and outside seen


MAT_HEX = {
    "ka": 0.15,
    "kd": 0.7,
    "ks": 0.6,
    "n": 24.0,
    "ambient_color": "#336699",
    "diffuse_color": "#cc4d33",
    "specular_color": "#ffffe0",
}
MAT_HSV = {
    "ka": 0.1,
    "kd": 0.8,
    "ks": 0.5,
    "n": 40.0,
    "ambient_color": "hsv(200, 0.5, 0.8)",
    "diffuse_color": "hsv(120, 0.7, 0.9)",
    "specular_color": "hsv(60, 0.2, 1)",
}
MAT_MIX = {
    "ka": 0.2,
    "kd": 0.6,
    "ks": 0.9,
    "n": 8.0,
    "ambient_color": [0.2, 0.1, 0.4],
    "diffuse_color": "hsv(300, 0.6, 0.7)",
    "emission": "#100800",
}


def material(t: dict) -> Material:
    def col(v):
        if isinstance(v, str) and v.startswith("#"):
            return hexc(v)
        if isinstance(v, str):
            h, s, val = (float(x) for x in v[4:-1].split(","))
            return hsvc(h, s, val)
        return tuple(float(x) for x in v)

    kw = {k: (col(v) if k.endswith("color") or k == "emission" else float(v)) for k, v in t.items()}
    return Material(**kw)


FAR = (1.0e6, -2.0e6, 3.0e5)

# name -> meshes [(mesh maker, suffix, material table, transform)], camera, lights
SCENES = {
    "sphere-hex-directional": {
        "meshes": [(lambda: ref.icosphere(4), ".ply", MAT_HEX, None)],
        "camera": {"eye": [2.5, 1.5, 3.0], "target": [0.0, 0.0, 0.0]},
        "lights": [{"type": "directional", "direction": [-1.0, -1.0, -1.0]}],
    },
    "sphere20k-hsv-point-rolled": {
        "meshes": [(lambda: ref.icosphere(5), ".ply", MAT_HSV, None)],
        "camera": {
            "eye": [-1.5, 2.0, 3.0],
            "target": [0.1, -0.1, 0.0],
            "up": [0.4, 1.0, 0.0],
            "fov": 35.0,
        },
        "lights": [
            {"type": "point", "position": [2.0, 1.0, 3.0]},
            {"type": "directional", "direction": [1.0, -0.5, -1.0], "intensity": [0.4, 0.4, 0.4]},
        ],
    },
    "torus-point-zup": {
        "meshes": [(lambda: ref.torus(), ".obj", MAT_HEX, None)],
        "camera": {"eye": [1.0, -3.0, 2.5], "target": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0]},
        "lights": [{"type": "point", "position": [2.0, -1.0, 3.0], "intensity": "#e0e0ff"}],
    },
    "torus-ortho-hsv": {
        "meshes": [(lambda: ref.torus(1.0, 0.4, 40, 20), ".obj", MAT_HSV, None)],
        "camera": {
            "eye": [0.5, -3.0, 2.0],
            "target": [0.0, 0.0, 0.0],
            "up": [0.0, 0.0, 1.0],
            "projection": "orthographic",
            "height": 2.6,
        },
        "lights": [
            {"type": "directional", "direction": [-1.0, 1.0, -1.0]},
            {"type": "point", "position": [0.0, -1.5, 1.0], "intensity": [0.5, 0.3, 0.3]},
        ],
    },
    "sphere-ortho-point": {
        "meshes": [(lambda: ref.icosphere(3), ".ply", MAT_MIX, None)],
        "camera": {
            "eye": [0.0, 0.0, 5.0],
            "target": [0.0, 0.0, 0.0],
            "projection": "orthographic",
            "height": 2.4,
        },
        "lights": [{"type": "point", "position": [1.2, 1.0, 1.5]}],
    },
    "bowl-two-sided": {
        "meshes": [(bowl, ".ply", MAT_HEX, None)],
        "camera": {"eye": [0.5, -2.0, 3.0], "target": [0.0, 0.0, 0.3], "up": [0.0, 0.0, 1.0]},
        "lights": [
            {"type": "directional", "direction": [-1.0, 0.5, -1.0]},
            {"type": "point", "position": [0.2, 0.3, 0.9], "intensity": [0.5, 0.5, 0.5]},
        ],
    },
    "two-meshes-transformed": {
        "meshes": [
            (
                lambda: ref.icosphere(4),
                ".ply",
                MAT_MIX,
                {"translate": [1.5, 0.0, 0.0], "scale": [1.0, 0.6, 1.2]},
            ),
            (
                lambda: ref.torus(),
                ".obj",
                MAT_HSV,
                {"rotate": [60.0, 20.0, 10.0], "scale": [-1.0, 1.0, 1.0]},
            ),
        ],
        "camera": {"eye": [1.0, 2.0, 6.0], "target": [0.7, 0.0, 0.0]},
        "lights": [
            {"type": "point", "position": [3.0, 3.0, 3.0], "intensity": [1.5, 1.2, 1.0]},
            {"type": "directional", "direction": [0.0, 0.0, -1.0], "intensity": 0.3},
        ],
    },
    "sphere-node-colours": {
        "meshes": [(painted_sphere, ".ply", dict(MAT_HEX, n=12.0), None)],
        "camera": {"eye": [2.0, 2.0, 2.5], "target": [0.0, 0.0, 0.0]},
        "lights": [
            {"type": "directional", "direction": [-1.0, -1.0, -1.0]},
            {"type": "point", "position": [-2.0, 0.5, 2.0], "intensity": [0.4, 0.4, 0.4]},
        ],
    },
    "sphere-far-from-origin": {  # camera-relative rendering: float32 never sees 1e6
        "meshes": [(lambda: ref.icosphere(4, centre=FAR), ".ply", MAT_MIX, None)],
        "camera": {"eye": [FAR[0] + 2.0, FAR[1] + 1.5, FAR[2] + 3.0], "target": list(FAR)},
        "lights": [{"type": "point", "position": [FAR[0] + 2.0, FAR[1] + 2.0, FAR[2] + 1.0]}],
    },
    "sphere-saturating-light": {  # node values above 1: Gouraud must clamp after blending
        "meshes": [(lambda: ref.icosphere(2), ".ply", dict(MAT_HEX, ks=1.0, n=6.0), None)],
        "camera": {"eye": [0.3, 0.2, 4.0], "target": [0.0, 0.0, 0.0]},
        "lights": [{"type": "directional", "direction": [-1.0, -1.0, -1.0], "intensity": 2.0}],
    },
}


def scene_toml(name: str, folder: Path) -> tuple[Path, list[ref.Surface]]:
    """Write the scene's meshes and TOML; return it with the reference's surfaces."""
    spec = SCENES[name]
    lines, surfaces = [], []
    for k, (make, suffix, mat, tf) in enumerate(spec["meshes"]):
        nodes, cells, *colors = make()
        path = folder / f"{name}-{k}{suffix}"
        if suffix == ".obj":
            ref.write_obj(path, nodes, cells)
        else:
            ref.write_ply(path, nodes, cells, *colors)
        # The lecture's node normals, stated (the default "auto" may split at creases).
        lines += ["[[mesh]]", f"path = {toml_value(path.name)}", 'normals = "node"']
        lines += ["[mesh.material]"]
        lines += [f"{key} = {toml_value(v)}" for key, v in mat.items()]
        if tf:
            lines.append("[mesh.transform]")
            lines += [f"{key} = {toml_value(v)}" for key, v in tf.items()]
            nodes, cells = transformed(nodes, cells, **tf)
        surfaces.append(
            ref.Surface(nodes, cells, material(mat), colors[0] / 255.0 if colors else None)
        )
    lines.append("[camera]")
    lines += [f"{key} = {toml_value(v)}" for key, v in spec["camera"].items()]
    for light in spec["lights"]:
        lines.append("[[light]]")
        lines += [f"{key} = {toml_value(v)}" for key, v in light.items()]
    lines += [
        "[render]",
        f"width = {W}",
        f"height = {H}",
        "samples = 0",
        f"background = {toml_value(list(BG))}",
        'output = "linear"',
    ]
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path, surfaces


def view_of(camera: dict) -> View:
    """The camera exactly as the scene gives it (near/far wide: nothing is clipped)."""
    return View(
        eye=np.array(camera["eye"], float),
        target=np.array(camera["target"], float),
        up=np.array(camera.get("up", [0.0, 1.0, 0.0]), float),
        fov=float(camera.get("fov", 30.0)),
        projection=camera.get("projection", "perspective"),
        near=1e-3,
        far=1e3,
        height=float(camera.get("height", 0.0)),
        aspect=W / H,
    )


def lights_of(spec: dict) -> list[Light]:
    out = []
    for t in spec["lights"]:
        i = t.get("intensity", [1.0, 1.0, 1.0])
        i = hexc(i) if isinstance(i, str) else (float(i),) * 3 if not isinstance(i, list) else i
        vec = t.get("direction", t.get("position"))
        out.append(Light(t["type"], tuple(vec), tuple(i)))
    return out


def shot(scene: Path, out: Path, *extra: str) -> np.ndarray:
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "viewer",
            "shot",
            str(scene),
            "-o",
            str(out),
            "--shading",
            "all",
            "--size",
            f"{3 * W}x{H + 28}",  # the whole figure's: 3 panels of W x H over their labels
            *extra,
        ],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[1] == 3 * W
    return img


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """name -> {method: (viewer shot's pixels, reference)}, each scene shot once (all methods)."""
    folder = tmp_path_factory.mktemp("reference-scenes")
    cache: dict[str, dict] = {}

    def get(name: str) -> dict:
        if name not in cache:
            path, surfaces = scene_toml(name, folder)
            img = shot(path, folder / f"{name}.png")
            spec = SCENES[name]
            view, lights = view_of(spec["camera"]), lights_of(spec)
            cache[name] = {
                m: (
                    img[:H, i * W : (i + 1) * W],
                    ref.render(view, surfaces, W, H, m, lights, background=BG),
                )
                for i, m in enumerate(METHODS)
            }
        return cache[name]

    return get


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", list(SCENES))
def test_shot_matches_reference(rendered, name, method):
    img, R = rendered(name)[method]
    s = ref.error_stats(img, R)
    mean_max, share_min = LIMITS[method]
    assert s["pixels"] > 0.1 * W * H, s  # the scene really covers the image
    assert s["mean"] <= mean_max and s["within2"] >= share_min, (name, method, s)


@pytest.mark.parametrize("name", list(SCENES))
def test_silhouette_and_background(rendered, name):
    """Where the reference sees nothing (one pixel out from the silhouette): the background."""
    img, R = rendered(name)["phong"]
    outside = ref.erode(~R.mask)
    assert outside.sum() > 0.1 * W * H
    bg = np.rint(np.asarray(BG) * 255).astype(np.uint8)
    assert (img[outside] == bg).all(axis=1).mean() == 1.0


def test_gouraud_clamps_after_blending(rendered):
    """Node values above 1 are blended unclamped: clamping them first is visibly different."""
    img, R = rendered("sphere-saturating-light")["gouraud"]
    inside = ref.erode(R.mask)
    assert ref.error_stats(img, R)["within2"] >= 0.995
    e = np.abs(img.astype(int) - _gouraud_clamped_first().astype(int)).max(axis=2)[inside]
    assert (e > 2).mean() > 0.02, (e > 2).mean()


def _gouraud_clamped_first() -> np.ndarray:
    """Pixels of the 'sphere-saturating-light' scene with node values clamped before blending."""
    from viewer.checking import reference as r
    from viewer.checking.model import illuminate

    spec = SCENES["sphere-saturating-light"]
    nodes, cells = spec["meshes"][0][0]()
    mat = material(spec["meshes"][0][2])
    view, lights = view_of(spec["camera"]), lights_of(spec)
    cell, _t, b1, b2 = r.cast(view, nodes, cells, W, H)
    hit = cell >= 0
    nn = r.reference_node_normals(nodes, cells)
    Vn = r._unit(view.eye - nodes)
    front = np.clip(illuminate(nodes, nn, Vn, mat, (1.0, 1.0, 1.0), lights), 0, 1)
    tri = cells[cell[hit]]
    bary = np.stack([1 - b1[hit] - b2[hit], b1[hit], b2[hit]], 1)[:, :, None]
    I = np.broadcast_to(np.asarray(BG), (W * H, 3)).copy()
    I[hit] = (front[tri] * bary).sum(axis=1)  # a closed sphere from outside: front sides only
    return r.to_pixels(I.reshape(H, W, 3))


def test_backends_give_the_same_pixels(rendered, tmp_path):
    """EGL and OSMesa (each in its own process) render the same scene to the same pixels."""
    path, _ = scene_toml("torus-point-zup", tmp_path)
    a = shot(path, tmp_path / "egl.png", "--backend", "egl")
    b = shot(path, tmp_path / "osmesa.png", "--backend", "osmesa")
    _img, R = rendered("torus-point-zup")["phong"]
    assert R.mask.mean() > 0.1
    assert np.array_equal(a, b), int(np.abs(a.astype(int) - b.astype(int)).max())


def test_srgb_output_matches_the_reference_encoding(rendered, tmp_path):
    """render.output = "srgb": the reference encodes its float I with the sRGB function
    (viewer.checking.model.encode, float64) and the shot, rendered again with srgb, agrees
    with it as the linear shot agrees with the linear reference."""
    name = next(iter(SCENES))
    path, surfaces = scene_toml(name, tmp_path)
    path.write_text(path.read_text().replace('output = "linear"', 'output = "srgb"'))
    img = shot(path, tmp_path / "srgb.png")
    spec = SCENES[name]
    view, lights = view_of(spec["camera"]), lights_of(spec)
    for i, m in enumerate(METHODS):
        R = ref.render(view, surfaces, W, H, m, lights, background=BG, output="srgb")
        lin = rendered(name)[m][1]
        assert np.array_equal(R.I, lin.I)  # the encoding is the last step, nothing else
        s = ref.error_stats(img[:H, i * W : (i + 1) * W], R)
        mean_max, share_min = LIMITS[m]
        # sRGB's slope is up to 12.92 near 0: twice the linear limits
        assert s["mean"] <= 2 * mean_max and s["within2"] >= share_min - 0.02, (m, s)
