"""Derive `viewer compare`'s thresholds from measured benign variants and regressions.

    .venv/bin/python benchmarks/compare_thresholds.py [--set SET[,SET...]] [--cache DIR]
        [--no-sweep] [--plot PNG]

Renders each scene (MSAA off) and its variants, prints each variant's statistics under the
default thresholds, then sweeps every threshold alone (the others at their defaults) and
prints the interval in which every variant is judged right, with the default's margins.

Benign (must pass): re-render, sub-ulp light direction change, triangle order permutation,
+-1 LSB noise, quarter-pixel camera jitter (which stands in for another driver's rasteriser).
Regressions (must fail): n +25%, light moved 5 degrees, one missing triangle that covers
dozens of pixels, kd -0.05, Gouraud instead of Phong.

Sets: derivation (the default; thresholds are swept on it), heldout, heldout2, heldout3
(other meshes, cameras, lights, sizes, MSAA, backgrounds; only judged; see each set's
comment for when it was made and looked at). --cache DIR keeps the rendered pairs so a
re-run of the rule takes seconds; --plot writes every pair's margin by variant (docs/compare.md's
docs/compare.png). Triangle order keeps the relative order of coincident cells (see
shuffle_cells).

tests/test_compare.py imports `variants` from here, so the suite checks the same cases.

This is a research script, not part of the installed package: it derived the defaults of
`viewer.checking.compare.Thresholds` and produced the tables and the margin plot of
docs/compare.md ("The protocol" there says how to repeat it and what each set is).
It reads meshes from tests/data/meshes only, so it runs from a clean clone.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
MESHES = ROOT / "tests" / "data" / "meshes"  # the repository's copies (see its README)
SCENES = ("knot", "knot-close", "bunny", "icosphere")
BENIGN = (
    "re-render",
    "sub-ulp light",
    "triangle order",
    "+-1 LSB noise",
    "1/4 px pan",
    "1/4 px shift",
)
REGRESSIONS = ("n +25%", "light 5 deg", "missing triangle", "kd -0.05", "Gouraud for Phong")
# Held out: never used to choose the thresholds, only to check them afterwards.
HOLDOUT = (
    "mesh:torus.STL",
    "mesh:teapot.stl",
    "mesh:capsule.obj",
    "mesh:cycloidal.ply",
    "mesh:chair_model.obj",
)
HOLDOUT_SETTINGS = (
    ("phong", 0, (640, 480)),
    ("gouraud", 0, (256, 192)),
    ("flat", 0, (640, 480)),
    ("phong", 4, (400, 300)),
)
# The derivation set: the thresholds are chosen on these (the first 20 settings were once
# held out; a later revision of the rule was made after seeing their misses, so they count
# as derivation now). Each case: (scene, shading, samples, size, setup).
DERIVATION = tuple(
    [(name, "phong", 0, size, None) for name in SCENES for size in ((800, 600), (320, 240))]
    + [
        (name, shading, samples, size, None)
        for name in HOLDOUT
        for shading, samples, size in HOLDOUT_SETTINGS
    ]
    + [
        ("icosphere", "phong", 4, (500, 375), {"background": (1, 1, 1), "lights": "point"}),
        (
            "knot",
            "gouraud",
            0,
            (360, 270),
            {"orbit": (60, 20), "lights": "two", "background": (0.2, 0.25, 0.3)},
        ),
        ("mesh:bunny.ply", "flat", 4, (300, 225), {"orbit": (-50, 10), "lights": "rim"}),
        (
            "mesh:teapot.stl",
            "phong",
            0,
            (700, 525),
            {"orbit": (150, 30), "lights": "two", "background": (0.9, 0.9, 0.85)},
        ),
    ]
)
# The held-out set: other meshes, cameras, lights, sizes, MSAA and backgrounds, judged only
# after the rule and its defaults were fixed (never swept, never looked at while tuning).
HELDOUT = (
    (
        "mesh:ADIS16480.STL",
        "phong",
        0,
        (300, 200),
        {"orbit": (40, 20), "lights": "point", "background": (0.3, 0.3, 0.3)},
    ),
    ("mesh:busted.STL", "gouraud", 4, (500, 400), {"background": (1, 1, 1)}),
    ("mesh:quadknot.obj", "flat", 0, (200, 150), {"lights": "two"}),
    ("mesh:counter.unitsmm.STL", "phong", 0, (800, 600), {"orbit": (-30, 30)}),
    ("prim:cylinder", "phong", 4, (400, 300), {"orbit": (0, 25), "background": (0.1, 0.2, 0.5)}),
    ("prim:uvsphere", "gouraud", 0, (640, 480), {"lights": "point"}),
    ("prim:annulus", "flat", 4, (300, 300), {"orbit": (20, 50), "lights": "rim"}),
    ("mesh:cubevc.glb", "phong", 0, (320, 240), {"orbit": (35, 30)}),
    (
        "mesh:wallhole.obj",
        "phong",
        4,
        (400, 300),
        {"orbit": (30, 20), "background": (0.5, 0.5, 0.5)},
    ),
    ("mesh:multibody.stl", "gouraud", 0, (320, 240), {"lights": "two", "background": (1, 1, 1)}),
    ("knot", "flat", 4, (600, 450), {"orbit": (90, 40), "lights": "two"}),
    ("mesh:20mm-xyz-cube.stl", "phong", 0, (256, 256), {"orbit": (30, 35), "lights": "point"}),
)

# A second held-out set, made after the first one had been looked at (and the rule revised
# once on what it showed): the honest test of the final rule.
HELDOUT2 = (
    ("mesh:soup.stl", "phong", 0, (400, 300), {"orbit": (25, 15)}),
    (
        "mesh:quadknot.obj",
        "phong",
        4,
        (640, 480),
        {"orbit": (-40, 10), "background": (0.15, 0.15, 0.15)},
    ),
    ("mesh:busted.STL", "flat", 0, (320, 240), {"orbit": (70, -20), "lights": "point"}),
    (
        "mesh:ADIS16480.STL",
        "gouraud",
        0,
        (480, 360),
        {"orbit": (-120, 30), "lights": "two", "background": (1, 1, 1)},
    ),
    (
        "mesh:capsule.obj",
        "phong",
        0,
        (220, 165),
        {"orbit": (0, 60), "lights": "point", "background": (0.5, 0.6, 0.5)},
    ),
    ("mesh:cycloidal.ply", "gouraud", 4, (560, 420), {"orbit": (45, 45), "background": (1, 1, 1)}),
    ("mesh:torus.STL", "flat", 4, (360, 360), {"orbit": (30, 70), "lights": "two"}),
    (
        "prim:cone",
        "gouraud",
        4,
        (300, 400),
        {"orbit": (10, 20), "lights": "rim", "background": (0.3, 0.2, 0.4)},
    ),
    ("prim:torus", "phong", 0, (500, 300), {"orbit": (0, 35), "lights": "two"}),
    ("mesh:counter.unitsmm.STL", "gouraud", 0, (640, 360), {"orbit": (160, 20), "lights": "point"}),
    ("knot", "phong", 4, (200, 150), {"orbit": (-70, -30), "background": (0.9, 0.9, 0.9)}),
    ("mesh:teapot.stl", "gouraud", 4, (800, 600), {"orbit": (-90, 10), "lights": "rim"}),
    ("prim:uvsphere", "flat", 0, (720, 540), {"lights": "two", "background": (0.2, 0.2, 0.2)}),
)

# A third held-out set, made after the one-way edge rule was derived on all of the above
# (which had all been looked at by then) and judged once: new primitives (an axis-aligned
# box seen square-on, a capsule, an icosahedron) and new views of the corpus meshes.
HELDOUT3 = (
    ("prim:box", "phong", 0, (400, 300), None),
    (
        "prim:box",
        "gouraud",
        4,
        (320, 240),
        {"orbit": (30, 20), "lights": "two", "background": (1, 1, 1)},
    ),
    ("prim:capsule", "phong", 0, (300, 400), {"orbit": (20, -10), "lights": "point"}),
    (
        "prim:icosahedron",
        "flat",
        0,
        (256, 256),
        {"orbit": (15, 25), "lights": "rim", "background": (0.4, 0.4, 0.45)},
    ),
    ("mesh:bunny.ply", "gouraud", 4, (480, 360), {"orbit": (100, 15), "background": (1, 1, 1)}),
    ("mesh:chair_model.obj", "phong", 0, (500, 500), {"orbit": (45, 25), "lights": "point"}),
    ("mesh:teapot.stl", "phong", 0, (400, 300), {"orbit": (30, 10), "lights": "rim"}),
    ("mesh:counter.unitsmm.STL", "phong", 4, (600, 400), {"orbit": (200, 40)}),
    ("mesh:soup.stl", "gouraud", 0, (320, 320), {"lights": "two"}),
    ("mesh:wallhole.obj", "flat", 0, (480, 360), {"orbit": (-40, 25), "lights": "point"}),
    (
        "mesh:quadknot.obj",
        "gouraud",
        0,
        (400, 400),
        {"lights": "rim", "background": (0.85, 0.85, 0.85)},
    ),
    ("mesh:cubevc.glb", "flat", 4, (240, 180), {"background": (0.1, 0.1, 0.1)}),
    ("knot", "gouraud", 0, (800, 600), {"orbit": (180, 0), "lights": "point"}),
    (
        "prim:torus",
        "flat",
        4,
        (640, 480),
        {"orbit": (60, 60), "lights": "rim", "background": (1, 1, 1)},
    ),
)


def _primitives() -> dict:
    import trimesh

    c = trimesh.creation
    return {
        "cylinder": lambda: c.cylinder(radius=0.5, height=1.5, sections=48),
        "uvsphere": lambda: c.uv_sphere(radius=1.0, count=[32, 32]),
        "annulus": lambda: c.annulus(r_min=0.4, r_max=1.0, height=0.5, sections=64),
        "cone": lambda: c.cone(radius=0.6, height=1.4, sections=40),
        "torus": lambda: c.torus(
            major_radius=1.0, minor_radius=0.35, major_sections=48, minor_sections=24
        ),
        "box": lambda: c.box(extents=(1.0, 1.4, 0.8)),
        "capsule": lambda: c.capsule(height=1.2, radius=0.4, count=[32, 32]),
        "icosahedron": lambda: c.icosahedron(),
    }


class _Primitives(dict):
    def __missing__(self, key):
        return _primitives()[key]


PRIMITIVES = _Primitives()
MIN_HOLE_PIXELS = 36  # the missing triangle must cover "dozens of pixels" ...
HOLE_LEVEL = 24  # ... each changed by more than this


def base_scene(name: str, size: tuple[int, int], folder: Path):
    """The scene with MSAA off and its camera and lights resolved (so variants can move them)."""
    from viewer.geometry.loading import load_scene_geometry
    from viewer.rendering.frame import resolve_frame, resolved_scene
    from viewer.scene import spec as sc
    from viewer.scene.overrides import apply_overrides

    if name in ("knot", "knot-close"):
        s = sc.load(None)

    elif name == "bunny":
        s = sc.scene_for_mesh(MESHES / "bunny.ply")
    elif name.startswith("mesh:"):  # any file of the shared meshes (held-out scenes)
        s = sc.scene_for_mesh(MESHES / name[5:])
    elif name == "icosphere":
        import trimesh

        path = folder / "icosphere.ply"
        trimesh.creation.icosphere(subdivisions=3).export(path)
        s = sc.scene_for_mesh(path)
    elif name.startswith("prim:"):  # a trimesh primitive (held-out scenes)
        path = folder / f"{name[5:]}.ply"
        PRIMITIVES[name[5:]]().export(path)
        s = sc.scene_for_mesh(path)
    else:
        raise ValueError(name)
    # The scenes the thresholds were chosen on: the lecture's node normals, linear output.
    s = apply_overrides(s, size=size, samples=0, normals="node", output="linear")
    loaded = load_scene_geometry(s)
    s = resolved_scene(s, resolve_frame(s, loaded))
    if name == "knot-close":  # the same eye, a narrower view: cells cover dozens of pixels
        s = dataclasses.replace(s, camera=dataclasses.replace(s.camera, fov=10.0))
    return s, loaded


def _with_mesh(scene, path: Path):
    return dataclasses.replace(scene, meshes=(dataclasses.replace(scene.meshes[0], path=path),))


def _material(scene, **kw):
    m = dataclasses.replace(scene.meshes[0].material, **kw)
    return dataclasses.replace(scene, meshes=(dataclasses.replace(scene.meshes[0], material=m),))


def _rotate(v, axis, deg: float) -> tuple[float, float, float]:
    """Rodrigues rotation of v about the unit axis."""
    v, k = np.asarray(v, float), np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    r = v * c + np.cross(k, v) * s + k * np.dot(k, v) * (1 - c)
    return tuple(float(x) for x in r)


def _camera_basis(scene):
    eye, target = np.asarray(scene.camera.eye), np.asarray(scene.camera.target)
    f = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(f, scene.camera.up)
    right /= np.linalg.norm(right)
    return eye, target, f, right, np.cross(right, f)


def _jitter(scene, px: tuple[float, float], pan: bool):
    """Move the image by px = (right, down) pixels: pan (turn the camera: every depth moves
    alike, like another rasteriser's sample position) or shift (move eye and target: parallax)."""
    eye, target, _, right, up = _camera_basis(scene)
    pixel = (
        2
        * np.linalg.norm(target - eye)
        * math.tan(math.radians(scene.camera.fov) / 2)
        / scene.render.height
    )
    off = (-right * px[0] + up * px[1]) * pixel  # moving the camera left moves the image right
    new_eye = eye if pan else eye + off
    cam = dataclasses.replace(
        scene.camera, eye=tuple(map(float, new_eye)), target=tuple(map(float, target + off))
    )
    return dataclasses.replace(scene, camera=cam)


def _lights(scene, fn):
    return dataclasses.replace(scene, lights=tuple(fn(light) for light in scene.lights))


def _move_lights(scene, deg: float):
    """Rotate every light `deg` about the view's up axis (through the target for points)."""
    _, target, _, _, up = _camera_basis(scene)

    def move(light):
        if light.type == "directional":
            return dataclasses.replace(light, vector=_rotate(light.vector, up, deg))
        rel = np.asarray(light.vector) - target
        return dataclasses.replace(
            light, vector=tuple(float(x) for x in target + np.asarray(_rotate(rel, up, deg)))
        )

    return _lights(scene, move)


def _sub_ulp(scene):
    def nudge(light):
        return dataclasses.replace(
            light, vector=tuple(float(np.nextafter(x, np.inf)) for x in light.vector)
        )

    return _lights(scene, nudge)


def _mesh_arrays(scene):
    """Nodes, cells and per-node colours (or None) of the scene's mesh file, as stored (its
    polygon faces triangulated as the renderer reads them: folded fans ear-clipped)."""
    import trimesh

    from viewer.geometry.polygons import refan

    m = trimesh.load(scene.meshes[0].path, process=False, force="mesh")
    colors = None
    if m.visual.kind == "vertex":
        colors = np.asarray(m.visual.vertex_colors)[:, :3]
    nodes = np.asarray(m.vertices)
    return nodes, refan(nodes, np.asarray(m.faces))[0], colors


def _write_mesh(path: Path, nodes: np.ndarray, cells: np.ndarray, colors=None) -> Path:
    from viewer.checking.reference import write_ply

    return write_ply(path, nodes, cells, colors)


def shuffle_cells(cells: np.ndarray, seed: int) -> np.ndarray:
    """A random cell order that keeps the relative order of cells on the same three nodes.

    Coincident cells (bunny.ply's opposite-wound duplicates) are an ambiguity of the mesh:
    which one is drawn (or kept by the repair) follows the file order, so reordering them is
    a different picture, not a benign variant.
    """
    n = len(cells)
    new_pos = np.empty(n, np.int64)
    new_pos[np.random.default_rng(seed).permutation(n)] = np.arange(n)
    _, group = np.unique(np.sort(cells, axis=1), axis=0, return_inverse=True)
    group = group.reshape(-1)
    members = np.lexsort((np.arange(n), group))  # each group's cells in file order
    slots = np.lexsort((new_pos, group))  # each group's new positions, ascending
    pos = np.empty(n, np.int64)
    pos[members] = new_pos[slots]
    out = np.empty_like(cells)
    out[pos] = cells
    return out


def _hole_candidates(scene, nodes, cells, k: int = 64) -> np.ndarray:
    """Front-facing cells with the largest projected pixel area (occlusion checked later)."""
    from viewer.rendering.camera import frame

    r = scene.render
    view = frame(scene.camera, np.zeros(3), 1.0, r.width / r.height)
    mvp = view.projection_matrix() @ view.view_matrix()
    p = np.c_[nodes, np.ones(len(nodes))] @ mvp.T
    ndc = p[:, :2] / np.where(p[:, 3] > 0, p[:, 3], 1.0)[:, None]
    ok = (p[:, 3] > 0) & (np.abs(ndc) < 1).all(axis=1)  # in front of the eye, in the image
    xy = ndc * 0.5 * np.array([r.width, r.height])
    a, b, c = xy[cells[:, 0]], xy[cells[:, 1]], xy[cells[:, 2]]
    area = 0.5 * (
        (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    )
    area = np.where(ok[cells].all(axis=1), area, 0.0)  # > 0: counter-clockwise, front-facing
    return np.argsort(-area)[:k]


def _orbit(scene, az: float, el: float):
    """Turn the eye about the target: `az` degrees about the up axis, then `el` upwards."""
    eye, target, _, right, up = _camera_basis(scene)
    rel = np.asarray(_rotate(eye - target, up, az))
    right = np.asarray(_rotate(right, up, az))
    rel = np.asarray(_rotate(rel, right, -el))
    up = np.asarray(_rotate(up, right, -el))
    cam = dataclasses.replace(
        scene.camera, eye=tuple(float(x) for x in target + rel), up=tuple(float(x) for x in up)
    )
    return dataclasses.replace(scene, camera=cam)


def _light_setup(scene, kind: str):
    """Other lights than the default one: a point light near the eye, or two coloured ones."""
    from viewer.scene.spec import Light

    eye, target, f, right, up = _camera_basis(scene)
    dist = np.linalg.norm(eye - target)
    if kind == "point":
        pos = eye + (0.6 * right + 0.5 * up) * dist
        lights = (Light("point", tuple(float(x) for x in pos), (1.0, 1.0, 1.0)),)
    elif kind == "two":
        d1 = f - 0.8 * right - 0.3 * up
        d2 = f + 0.9 * right + 0.6 * up
        lights = (
            Light("directional", tuple(float(x) for x in d1 / np.linalg.norm(d1)), (0.8, 0.7, 0.6)),
            Light("directional", tuple(float(x) for x in d2 / np.linalg.norm(d2)), (0.3, 0.4, 0.6)),
        )
    elif kind == "rim":  # from behind and above: lit rims on a dark body
        d = 0.8 * f - 0.9 * up + 0.4 * right
        lights = (
            Light("directional", tuple(float(x) for x in d / np.linalg.norm(d)), (1.0, 1.0, 1.0)),
        )
    else:
        raise ValueError(kind)
    return dataclasses.replace(scene, lights=lights)


def setup_scene(scene, setup: dict | None):
    """Apply a case's camera orbit, light setup and background to the resolved scene."""
    setup = setup or {}
    if "orbit" in setup:
        scene = _orbit(scene, *setup["orbit"])
    if "lights" in setup:
        scene = _light_setup(scene, setup["lights"])
    if "background" in setup:
        scene = dataclasses.replace(
            scene,
            render=dataclasses.replace(
                scene.render, background=tuple(float(x) for x in setup["background"])
            ),
        )
    return scene


def variants(
    renderer,
    name: str,
    size: tuple[int, int],
    folder: Path,
    seed: int = 1,
    shading: str = "phong",
    samples: int = 0,
    setup: dict | None = None,
):
    """Yield (variant name, "benign" | "regression", expected image, actual image)."""
    scene, _ = base_scene(name, size, folder)
    scene = setup_scene(scene, setup)
    scene = dataclasses.replace(
        scene, render=dataclasses.replace(scene.render, shading=shading, samples=samples)
    )
    base = renderer.render(scene)
    yield "re-render", "benign", base, renderer.render(scene)
    yield "sub-ulp light", "benign", base, renderer.render(_sub_ulp(scene))
    nodes, cells, colors = _mesh_arrays(scene)
    shuffled = _write_mesh(
        folder / f"{name}-shuffled.ply", nodes, shuffle_cells(cells, seed), colors
    )
    # Against the same cells re-written in file order: a rewrite keeps only nodes, cells and
    # node colours, so a file's side files (capsule.obj's MTL colour) must not count here.
    ordered = _write_mesh(folder / f"{name}-ordered.ply", nodes, cells, colors)
    yield (
        "triangle order",
        "benign",
        renderer.render(_with_mesh(scene, ordered)),
        renderer.render(_with_mesh(scene, shuffled)),
    )
    noise = np.random.default_rng(seed).integers(-1, 2, base.shape)
    yield "+-1 LSB noise", "benign", base, np.clip(base + noise, 0, 255).astype(np.uint8)
    yield "1/4 px pan", "benign", base, renderer.render(_jitter(scene, (0.25, 0.25), pan=True))
    yield "1/4 px shift", "benign", base, renderer.render(_jitter(scene, (-0.25, 0.0), pan=False))
    n = scene.meshes[0].material.n
    yield "n +25%", "regression", base, renderer.render(_material(scene, n=n * 1.25))
    yield "light 5 deg", "regression", base, renderer.render(_move_lights(scene, 5.0))
    for i in _hole_candidates(scene, nodes, cells):  # the first that covers dozens of pixels
        holed = _write_mesh(folder / f"{name}-hole.ply", nodes, np.delete(cells, i, axis=0), colors)
        img = renderer.render(_with_mesh(scene, holed))
        changed = np.abs(img.astype(int) - base).max(axis=2) > HOLE_LEVEL
        if int(changed.sum()) >= MIN_HOLE_PIXELS:
            yield "missing triangle", "regression", base, img
            break
    # else: no cell covers dozens of pixels at this size; removing one is no visible regression
    kd = scene.meshes[0].material.kd
    yield "kd -0.05", "regression", base, renderer.render(_material(scene, kd=kd - 0.05))
    other = {"phong": "gouraud", "gouraud": "phong", "flat": "gouraud"}[shading]
    swapped = "Gouraud for Phong" if shading == "phong" else f"{other} for {shading}"
    yield swapped, "regression", base, renderer.render(scene, shading=other)


def visible(expected: np.ndarray, actual: np.ndarray, level: int = 4) -> tuple[int, int]:
    """Ground truth without any tolerance: (pixels changed by > level, largest such area)."""
    from viewer.checking.masks import label

    m = np.abs(expected.astype(int) - actual).max(axis=2) > level
    _, sizes = label(m)
    return int(m.sum()), int(sizes.max()) if sizes.size else 0


# Thresholds that change the per-pixel maps are swept by re-comparing; the counting ones
# (share, area, blob size) by re-judging the measured numbers.
MAP_SWEEPS = {
    "interior_level": [2, 3, 4, 6, 8, 10, 12],
    "area_level": [1, 3, 4, 5, 6],
    "edge_level": [16, 24, 32, 48, 96, 128, 192, 255],
    "blob_level": [8, 12, 16, 24, 32, 48, 64],
    "line_pixels": [0, 4, 6, 12, 16, 32],
}
COUNT_SWEEPS = {
    "outlier_share": [0.0002, 0.0005, 0.001, 0.0015, 0.003, 0.005, 0.01, 0.02],
    "area_pixels": [8, 12, 16, 20, 24, 28, 36, 40, 48, 64, 96],
    "blob_pixels": [2, 4, 8, 12, 24, 32, 40, 48],
    "oneway_pixels": [8, 12, 16, 24, 48, 64, 96, 128],
    "oneway_share": [0.0, 0.02, 0.05, 0.15, 0.2, 0.25, 0.3, 0.4],
}


def judged(res, t) -> bool:
    """The rule's verdict on measured numbers under other counting thresholds."""
    many = max(res.edge_brighter, res.edge_darker)
    few = min(res.edge_brighter, res.edge_darker)
    return not (
        res.largest_blob >= t.blob_pixels
        or res.interior_share > t.outlier_share
        or res.largest_area >= t.area_pixels
        or (many >= max(t.oneway_pixels, 1) and few <= t.oneway_share * many)
    )


def case_label(case) -> str:
    """'mesh shading xSAMPLES WxH o,lKIND,b' (orbit, lights, background when set)."""
    name, shading, samples, size, setup = case
    extra = ""
    if setup:
        extra = " " + ",".join(k[0] + (str(v) if k == "lights" else "") for k, v in setup.items())
    return f"{name.split(':')[-1]} {shading[:3]} x{samples} {size[0]}x{size[1]}{extra}"


def collect(renderer, cases, folder: Path, cache: Path | None = None):
    """[(case label, variant, kind, expected, actual)] for every case, rendered once (or read
    from `cache`, one .npz per case keyed by the case's repr)."""
    import hashlib

    out = []
    for case in cases:
        name, shading, samples, size, setup = case
        f = None
        if cache is not None:
            cache.mkdir(parents=True, exist_ok=True)
            f = cache / (hashlib.sha1(repr(case).encode()).hexdigest()[:16] + ".npz")
        if f is not None and f.exists():
            z = np.load(f, allow_pickle=False)
            rows = [
                (str(v), str(k), z[f"e{n}"], z[f"a{n}"])
                for n, (v, k) in enumerate(zip(z["names"], z["kinds"], strict=True))
            ]
        else:
            rows = list(
                variants(
                    renderer, name, size, folder, shading=shading, samples=samples, setup=setup
                )
            )
            if f is not None:
                arrays = {}
                for n, (_, _, e, a) in enumerate(rows):
                    arrays[f"e{n}"], arrays[f"a{n}"] = e, a
                np.savez_compressed(
                    f, names=[r[0] for r in rows], kinds=[r[1] for r in rows], **arrays
                )
        out += [(case_label(case), v, k, e, a) for v, k, e, a in rows]
    return out


SET_NAMES = ("derivation", "heldout", "heldout2", "heldout3")


def margin(res, t) -> float:
    """The pair's largest statistic over its limit (the rule fails at >= 1)."""
    many, few = max(res.edge_brighter, res.edge_darker), min(res.edge_brighter, res.edge_darker)
    oneway = many / t.oneway_pixels if many and few <= t.oneway_share * many else 0.0
    return max(
        res.interior_share / t.outlier_share,
        res.largest_area / t.area_pixels,
        res.largest_blob / t.blob_pixels,
        oneway,
    )


def tables(rows, t) -> str:
    """docs/compare.md's tables: wrong counts per set, and each variant's numbers per set."""
    sets = list(dict.fromkeys(r[0] for r in rows))
    names = list(BENIGN) + [
        "n +25%",
        "light 5 deg",
        "missing triangle",
        "kd -0.05",
        "other shading",
    ]
    out = ["| set | pairs | wrong | wrong, visible regressions only |", "|---|---|---|---|"]
    for set_name in sets:
        mine = [r for r in rows if r[0] == set_name]
        wrong = [r for r in mine if r[3].passed != (r[2] == "benign")]
        counted = [r for r in mine if r[2] == "benign" or r[4]]
        out.append(
            f"| {set_name} | {len(mine)} | {len(wrong)} | "
            f"{sum(r in wrong for r in counted)} of {len(counted)} |"
        )
    out += ["", "| variant | " + " | ".join(sets) + " |", "|---" * (len(sets) + 1) + "|"]
    for name in names:
        cells = []
        for set_name in sets:
            mine = [
                r
                for r in rows
                if r[0] == set_name and ("other shading" if " for " in r[1] else r[1]) == name
            ]
            if not mine:
                cells.append("-")
            elif mine[0][2] == "benign":
                res = [r[3] for r in mine]
                ways = [
                    min(x.edge_brighter, x.edge_darker) / max(x.edge_brighter, x.edge_darker)
                    for x in res
                    if max(x.edge_brighter, x.edge_darker) >= t.oneway_pixels
                ]
                cells.append(
                    f"{sum(x.passed for x in res)}/{len(res)} pass; max area "
                    f"{max(x.largest_area for x in res)}, share "
                    f"{max(100 * x.interior_share for x in res):.2f} %, blob "
                    f"{max(x.largest_blob for x in res)}, one-way "
                    + (f"min {100 * min(ways):.0f} % other way" if ways else "none")
                )
            else:
                seen = [r[3] for r in mine if r[4]]
                hidden = len(mine) - len(seen)
                low = min((margin(x, t) for x in seen), default=float("nan"))
                cells.append(
                    f"{sum(not x.passed for x in seen)}/{len(seen)} fail"
                    + (f" (+{hidden} invisible)" if hidden else "")
                    + f"; min {low:.1f}x limit"
                )
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def plot(rows, t, path: Path) -> Path:
    """One dot per pair: its margin (log scale) by variant, benign vs regression, per set;
    the regressions nobody can see (no 36 px area changed by > 4 levels) hollow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(BENIGN) + [
        "n +25%",
        "light 5 deg",
        "missing triangle",
        "kd -0.05",
        "other shading",
    ]
    sets = list(dict.fromkeys(r[0] for r in rows))
    colours = dict(zip(SET_NAMES, ("tab:gray", "tab:blue", "tab:orange", "tab:green"), strict=True))
    floor = 0.01
    fig, ax = plt.subplots(figsize=(11, 4.8))
    rng = np.random.default_rng(0)
    for k, set_name in enumerate(sets):
        for set_, variant, kind, res, seen in rows:
            if set_ != set_name:
                continue
            v = "other shading" if " for " in variant else variant
            x = names.index(v) + (k - (len(sets) - 1) / 2) * 0.18 + rng.uniform(-0.04, 0.04)
            y = max(margin(res, t), floor)
            c = colours.get(set_name, "k")
            ax.scatter(
                [x],
                [y],
                s=14,
                marker="o" if kind == "benign" else "^",
                facecolors=c if (kind == "benign" or seen) else "none",
                edgecolors=c,
                linewidths=0.8,
            )
    for set_name in sets:
        ax.scatter([], [], s=14, color=colours.get(set_name, "k"), label=set_name)
    ax.axhline(1.0, color="red", lw=1)
    ax.axvline(len(BENIGN) - 0.5, color="k", lw=0.5)
    ax.set_yscale("log")
    ax.set_ylim(floor * 0.7, None)
    ax.set_xticks(range(len(names)), names, rotation=25, ha="right", fontsize=8)
    ax.set_ylabel("largest statistic / its limit (fails at >= 1)")
    ax.set_title(
        "viewer compare: benign variants (circles) must stay below the red line, "
        "regressions (triangles) above;\nhollow: a regression nobody can see; "
        f"{floor} = nothing measured",
        fontsize=9,
    )
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    from viewer.checking.compare import Thresholds, compare
    from viewer.rendering.renderer import Renderer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--set",
        default="derivation",
        help="which cases: " + ", ".join(SET_NAMES) + ", or several joined by "
        "commas (sweeps only on the derivation set alone)",
    )
    ap.add_argument("--plot", type=Path, help="write each pair's margin by variant as a PNG")
    ap.add_argument("--holdout", action="store_true", help="the same as --set heldout")
    ap.add_argument("--cache", type=Path, help="keep rendered pairs here (.npz per case)")
    ap.add_argument("--no-sweep", action="store_true", help="verdicts and margins only")
    args = ap.parse_args(argv)
    chosen = ["heldout"] if args.holdout else args.set.split(",")
    unknown = [c for c in chosen if c not in SET_NAMES]
    if unknown:
        ap.error(f"unknown set {unknown[0]!r}: choose from {', '.join(SET_NAMES)}")
    heldout = chosen != ["derivation"]
    sets = {
        "derivation": DERIVATION,
        "heldout": HELDOUT,
        "heldout2": HELDOUT2,
        "heldout3": HELDOUT3,
    }
    cases, of_set = [], []
    with tempfile.TemporaryDirectory() as tmp, Renderer(backend="egl") as r:
        for name in chosen:
            got = collect(r, sets[name], Path(tmp), args.cache)
            cases += got
            of_set += [name] * len(got)
    t = Thresholds()
    print(f"defaults: {t}\n")
    print(
        f"{'scene':<24} {'variant':<18} {'verdict':<8} {'vis>4':>6} {'visA':>6} {'max':>4} "
        f"{'env':>4} {'edge':>6} {'fail':>6} {'share%':>7} {'maxI':>4} {'area':>6} {'blob':>5}"
        f" {'dir':>7} {'edge+/-':>10}"
    )
    wrong = 0
    results, seen_by = [], []
    for scene, vname, kind, e, a in cases:
        res = compare(e, a, t)
        results.append((scene, vname, kind, res))
        ok = res.passed == (kind == "benign")
        wrong += not ok
        vis, vis_area = visible(e, a)
        seen_by.append(vis_area >= MIN_HOLE_PIXELS)
        print(
            f"{scene:<24} {vname:<18} "
            f"{('pass' if res.passed else 'FAIL') + ('' if ok else '!!'):<8}"
            f" {vis:>6} {vis_area:>6} {res.max_diff:>4} {res.max_shifted_diff:>4} "
            f"{res.edge_pixels:>6} {res.interior_failing:>6} {100 * res.interior_share:>7.3f} "
            f"{res.max_interior_diff:>4} {res.largest_area:>6} {res.largest_blob:>5} "
            f"{res.direction!s:>7} {f'{res.edge_brighter}/{res.edge_darker}':>10}"
        )
    print(
        f"\n{wrong} wrong of {len(cases)}.  vis>4 / visA: pixels changed by more than 4 levels "
        "and their largest 4-connected area, with no tolerance; env: largest difference\n"
        "outside the +-1 px envelope; edge: edge-zone pixels; fail/share/maxI: interior "
        "pixels over interior_level after the best direction dir; area: their largest\n"
        "cluster; blob: largest opened blob over blob_level; edge+/-: edge pixels over area_level\n"
        "above / below the range, off axis-aligned thin lines\n"
    )
    rows = [
        (st, v, k, res, sb) for st, (_, v, k, res), sb in zip(of_set, results, seen_by, strict=True)
    ]
    print(tables(rows, t) + "\n")
    if args.plot:
        print(f"plot: {plot(rows, t, args.plot)}\n")
    if heldout or args.no_sweep:
        seen = [
            (s, v, k, res)
            for (s, v, k, res), sb in zip(results, seen_by, strict=True)
            if k == "benign" or sb
        ]
        bad = [x for x in seen if x[3].passed != (x[2] == "benign")]
        print(
            f"counting only regressions a person sees (a connected area of at least "
            f"{MIN_HOLE_PIXELS} px changed by more than 4 levels): {len(bad)} wrong of "
            f"{len(seen)}"
        )
        for s, v, k, _ in bad:
            print(f"  {s:<24} {v:<18} {k}")
        return 1 if wrong else 0
    print(
        "each threshold alone (others at defaults): value:cases judged wrong (the default's "
        "count is the minimum to beat)"
    )
    for key, values in {**MAP_SWEEPS, **COUNT_SWEEPS}.items():
        marks = []
        for v in sorted(set(values) | {getattr(t, key)}):
            tv = dataclasses.replace(t, **{key: v})
            if key in MAP_SWEEPS:
                bad = sum(compare(e, a, tv).passed != (k == "benign") for _, _, k, e, a in cases)
            else:
                bad = sum(judged(res, tv) != (k == "benign") for _, _, k, res in results)
            marks.append(f"{v}:{bad}")
        print(f"  {key:<15} default {getattr(t, key):<7} [{' '.join(marks)}]", flush=True)
    ben = [x[3] for x in results if x[2] == "benign"]
    reg = [x for x in results if x[2] == "regression"]
    print("\nmargins of the defaults")
    for label_, stat, limit, _strict in (
        ("interior share %", lambda r: 100 * r.interior_share, 100 * t.outlier_share, False),
        ("interior cluster px", lambda r: r.largest_area, t.area_pixels, True),
        ("blob px", lambda r: r.largest_blob, t.blob_pixels, True),
    ):
        worst = max(ben, key=stat)
        caught = [stat(x[3]) for x in reg if stat(x[3]) >= limit]
        print(
            f"  {label_:<20} benign max {stat(worst):8.3f}  limit {limit:8.3f}"
            f"  regressions caught by it: min {min(caught) if caught else float('nan'):8.3f}"
        )
    print("  each regression: how far over its nearest limit (1.0 = at the limit)")
    for s, v, _k, rr in reg:
        print(f"    {s:<18} {v:<18} {margin(rr, t):7.1f}x")
    return 1 if wrong else 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
