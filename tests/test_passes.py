"""Depth, normal and mask passes (rendering/passes.py, surfaces/maps.py, `viewer shot
--depth/--normal/--mask`) against independent numbers: numpy rays through the pixel centres
hit a known box (slab test: distance and face) and a sphere (distance, radial normal)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from viewer.rendering.passes import draw_passes

pytestmark = pytest.mark.gpu

W, H = 96, 72
EYE = np.array([2.2, 1.7, 3.1])
TARGET = np.array([0.05, -0.02, 0.0])
FOV = 30.0
CAMERA = dict(eye=tuple(EYE), target=tuple(TARGET), up=(0.0, 1.0, 0.0), fov=FOV)


def write_ply(path: Path, nodes: np.ndarray, cells: np.ndarray) -> Path:
    head = (
        f"ply\nformat ascii 1.0\nelement vertex {len(nodes)}\nproperty double x\n"
        f"property double y\nproperty double z\nelement face {len(cells)}\n"
        "property list uchar int vertex_indices\nend_header\n"
    )
    body = "".join(f"{float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in nodes)
    body += "".join(f"3 {a} {b} {c}\n" for a, b, c in cells)
    path.write_text(head + body)
    return path


def box_ply(path: Path) -> Path:
    """The cube [-0.5, 0.5]^3, 12 outward cells."""
    n = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    cells = []
    for a, b, c, d in quads:
        cells += [(a, b, c), (a, c, d)]
    cells = np.array(cells)
    # orient each cell outward (the centre is at the origin)
    for i, (a, b, c) in enumerate(cells):
        nrm = np.cross(n[b] - n[a], n[c] - n[a])
        if np.dot(nrm, n[a] + n[b] + n[c]) < 0:
            cells[i] = (a, c, b)
    return write_ply(path, n, cells)


def sphere_ply(path: Path) -> Path:
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=4, radius=0.6)
    return write_ply(path, np.asarray(s.vertices), np.asarray(s.faces))


def rays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit ray directions through the pixel centres (row 0 at the top), and the view basis
    (right, up, forward), all from the camera's definition, not from camera.py."""
    f = (TARGET - EYE) / np.linalg.norm(TARGET - EYE)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    t = np.tan(np.radians(FOV) / 2.0)
    x = (2.0 * (np.arange(W) + 0.5) / W - 1.0) * t * W / H
    y = (1.0 - 2.0 * (np.arange(H) + 0.5) / H) * t
    d = f + x[None, :, None] * r + y[:, None, None] * u
    return d / np.linalg.norm(d, axis=2, keepdims=True), np.stack([r, u, -f]), f


def box_truth() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slab test: (hit mask, distance along the view axis, face normal in world space)."""
    d, _, f = rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-0.5 - EYE) / d
        t2 = (0.5 - EYE) / d
    tmin = np.minimum(t1, t2)
    t_near = tmin.max(axis=2)
    t_far = np.maximum(t1, t2).min(axis=2)
    hit = t_far > t_near
    axis = tmin.argmax(axis=2)
    normal = np.zeros((H, W, 3))
    rows, cols = np.indices((H, W))
    normal[rows, cols, axis] = -np.sign(d[rows, cols, axis])
    depth = t_near * (d @ f)
    return hit, depth, normal


def near_edge_of(labels: np.ndarray) -> np.ndarray:
    """Pixels next to a change of label: the rasteriser's tie-breaking, not our numbers."""
    pad = np.pad(labels, 1, mode="edge")
    out = np.zeros(labels.shape, bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            out |= pad[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W] != labels
    return out


def near_edge(hit: np.ndarray) -> np.ndarray:
    return near_edge_of(hit)


@pytest.fixture
def box(tmp_path: Path) -> Path:
    return box_ply(tmp_path / "box.ply")


def passes_of(renderer, mesh: Path, shading: str, **kw):
    img = renderer.render(str(mesh), shading=shading, size=(W, H), samples=0, **CAMERA, **kw)
    loaded, frame, _ = renderer.last_frame
    return img, draw_passes(renderer, loaded, frame)


def test_box_depth_mask_and_cell_normals_match_the_slab_test(renderer, box):
    img, p = passes_of(renderer, box, "flat")
    hit, depth, normal = box_truth()
    inner = ~near_edge(hit)
    assert hit.sum() > 500
    assert np.array_equal(p.mask[inner], hit[inner])  # the projected silhouette
    assert np.array_equal(p.mask, img.sum(axis=2) > 0)  # what the colour image covers
    both = hit & inner
    assert np.max(np.abs(p.depth[both] - depth[both])) < 1e-5 * depth[both].max()
    assert np.all(np.isinf(p.depth[~p.mask]))
    _, basis, _ = rays()
    want = normal @ basis.T  # world -> view space (x right, y up, z towards the eye)
    face = np.where(hit, np.abs(normal).argmax(axis=2) * 2 + (normal.sum(axis=2) > 0), -1)
    one = both & ~near_edge_of(face)  # away from the edges between faces too
    assert len(np.unique(face[one])) == 3  # three faces seen
    err = np.abs(p.normal[one] - want[one]).max()
    assert err < 1e-5, err
    assert np.all(p.normal[~p.mask] == 0)
    assert p.normals == "cell"
    v = p.normal8()[one].astype(float) / 255.0 * 2.0 - 1.0
    assert np.abs(v - want[one]).max() <= 1.0 / 255.0 + 1e-9


def test_near_and_far_are_the_frames_and_depth16_is_linear_between(renderer, box):
    _, p = passes_of(renderer, box, "flat")
    view = renderer.last_frame[1].view
    assert (p.near, p.far) == (view.near, view.far)
    hit, depth, _ = box_truth()
    d16 = p.depth16()
    assert d16.dtype == np.uint16
    assert np.all(d16[~p.mask] == 65535)
    both = hit & ~near_edge(hit)
    back = p.near + d16[both] / 65535.0 * (p.far - p.near)
    assert np.abs(back - depth[both]).max() <= (p.far - p.near) / 65535.0
    assert set(np.unique(p.mask8())) == {0, 255}


def test_sphere_node_normals_are_radial_and_depth_is_the_ray_sphere_distance(renderer, tmp_path):
    mesh = sphere_ply(tmp_path / "sphere.ply")
    _, p = passes_of(renderer, mesh, "phong", normals="node")
    d, basis, f = rays()
    r = 0.6
    b = d @ EYE
    disc = b * b - (EYE @ EYE - r * r)
    hit = disc > 0
    t = -b - np.sqrt(np.where(hit, disc, 0.0))
    point = EYE + t[:, :, None] * d
    inner = ~near_edge(hit)
    # a little inside the silhouette: the facets' sagitta decides pixels near the rim
    core = hit & inner & (disc > 0.05 * r * r)
    assert np.array_equal(p.mask[core], hit[core])
    sag = r * (1 - np.cos(np.radians(4.0)))  # icosphere level 4: edges of ~3.6 degrees
    assert np.abs(p.depth[core] - (t * (d @ f))[core]).max() < 2 * sag
    want = (point / r) @ basis.T
    assert np.abs(p.normal[core] - want[core]).max() < 0.01
    assert p.normals == "node"
    _, flat = passes_of(renderer, mesh, "flat", normals="node")
    # flat: the cell normal, off the radial direction by up to half a facet's angle
    gap = np.abs(flat.normal[core] - want[core]).max()
    assert 0.005 < gap < 0.08
    assert np.allclose(np.linalg.norm(p.normal[p.mask], axis=1), 1.0, atol=1e-5)


def test_snapshot_has_the_passes_of_its_frame(box):
    import viewer

    snap = viewer.snapshot(str(box), shading="flat", size=(W, H), samples=0, **CAMERA)
    hit, depth, _ = box_truth()
    both = hit & ~near_edge(hit)
    assert np.abs(snap.depth[both] - depth[both]).max() < 1e-5 * depth.max()
    assert snap.mask.shape == (H, W) and snap.normal.shape == (H, W, 3)
    assert snap.scene.camera.near == pytest.approx(snap.passes.near)
    png = snap._repr_png_()
    assert png.startswith(b"\x89PNG")
    import io

    assert np.array_equal(np.asarray(Image.open(io.BytesIO(png))), snap.array)
    same = viewer.render(snap.scene)
    assert np.array_equal(same, snap.array)  # .scene re-renders to the same pixels


def run_shot(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", "shot", *args], capture_output=True, text=True, timeout=120
    )


def test_cli_writes_each_pass_to_its_own_path(tmp_path, box):
    cam = [
        "--eye=" + ",".join(repr(float(x)) for x in EYE),
        "--target=" + ",".join(repr(float(x)) for x in TARGET),
    ]
    common = [str(box), "--size", f"{W}x{H}", "--samples", "0", "--fov", str(FOV), *cam]
    out = {k: tmp_path / f"{k}.png" for k in ("colour", "depth", "normal", "mask")}
    r = run_shot(
        *common,
        "--shading",
        "flat",
        "-o",
        str(out["colour"]),
        "--depth",
        str(out["depth"]),
        "--normal",
        str(out["normal"]),
        "--mask",
        str(out["mask"]),
    )
    assert r.returncode == 0, r.stderr
    with Image.open(out["depth"]) as im:
        assert im.mode == "I;16"
        near, far = float(im.text["viewer:near"]), float(im.text["viewer:far"])
        d16 = np.asarray(im).astype(np.float64)
    hit, depth, normal = box_truth()
    both = hit & ~near_edge(hit)
    back = near + d16 / 65535.0 * (far - near)
    assert np.abs(back[both] - depth[both]).max() <= (far - near) / 65535.0 + 1e-9
    with Image.open(out["mask"]) as im:
        assert im.mode == "L"
        m = np.asarray(im)
    assert set(np.unique(m)) == {0, 255}
    assert np.array_equal((m == 255)[both], hit[both])
    with Image.open(out["normal"]) as im:
        assert im.mode == "RGB"
        n = np.asarray(im).astype(np.float64) / 255.0 * 2.0 - 1.0
    _, basis, _ = rays()
    assert np.abs(n[both] - (normal @ basis.T)[both]).max() <= 1.0 / 255.0 + 1e-9
    npy = tmp_path / "depth.npy"
    r = run_shot(*common, "-o", str(tmp_path / "again.png"), "--depth", str(npy))
    assert r.returncode == 0, r.stderr
    a = np.load(npy)
    assert a.dtype == np.float32 and a.shape == (H, W)
    assert np.abs(a[both] - depth[both]).max() < 1e-5 * depth.max()
    assert np.all(np.isinf(a[~(m == 255)]))


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--depth", "d.jpg"], "--depth: the output must be a .png or .npy file"),
        (["--normal", "n.npy"], "--normal: the output must be a .png file"),
        (["--mask", "nowhere/m.png"], "does not exist"),
        (["--normal", "n.png", "--shading", "all"], "--normal: give one shading method"),
    ],
)
def test_bad_pass_outputs_are_one_line_and_write_nothing(tmp_path, box, args, fragment):
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(box), "-o", "c.png", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.ply"]


def test_passes_and_turntables_take_one_input(tmp_path, box):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "viewer",
            "shot",
            str(box),
            str(box),
            "-o",
            "out/",
            "--mask",
            "m.png",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().endswith(
        "--mask: one input only (each pass or animation names one file)"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["box.ply"]


def test_passes_draw_from_the_renderers_own_uploads(renderer, box):
    """The passes take their buffers from the renderer's GpuMeshes: the colour draw's
    a_pos and cells buffers are the very objects the pass draws with, none uploaded
    again (the upload log names each buffer once), and Gouraud's pass adds a_normal."""
    renderer.render(str(box), shading="gouraud", size=(W, H), samples=0, **CAMERA)
    loaded, frame, _ = renderer.last_frame
    geo = loaded.geometries[0].with_node_normals()  # the box split at its creases: drawn
    assert geo is not loaded.geometries[0]
    g = renderer.gpu.meshes[id(geo)]
    before = dict(g.buffers)
    assert {"a_pos", "a_normal", "cells"} <= before.keys()
    uploads = dict(renderer.uploaded)
    p = draw_passes(renderer, loaded, frame)
    assert renderer.gpu.meshes[id(geo)] is g
    assert all(g.buffers[k] is b for k, b in before.items())  # the same GL objects
    assert renderer.uploaded == uploads  # nothing uploaded for the pass
    assert p.mask.sum() > 500 and p.normals == "node"
