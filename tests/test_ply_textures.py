"""MeshLab's PLY texture conventions (issue 24, section 5): `comment TextureFile <this>_A.png`
(`<this>`: the PLY's own stem), and several TextureFile lines with per-face `texcoord`
(6 floats) and `texnumber`. The grid of tests/test_textures.py is written here as ASCII and
binary PLYs with generated textures, and every covered pixel is checked against a numpy
sampling of the texture each face names at the pixel's UV.
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_textures import check, checker, grid, locate, near_texel_edge, pixel_centres, render
from test_textures import sample as sample_texture

from viewer.geometry.mesh import load_geometry
from viewer.geometry.plytextures import texture_files
from viewer.scene.spec import Material


def write_meshlab_ply(
    path: Path, names: list[str], texnumber: np.ndarray | None, binary: bool = False
) -> Path:
    """The grid with per-face texcoord (and texnumber, where given) and one `comment
    TextureFile` line per name, as MeshLab writes them."""
    nodes, cells, uv, _n = grid()
    head = ["ply", "format " + ("binary_little_endian" if binary else "ascii") + " 1.0"]
    head += [f"comment TextureFile {n}" for n in names]
    head += [f"element vertex {len(nodes)}"]
    head += [f"property float {k}" for k in "xyz"]
    head += [f"element face {len(cells)}", "property list uchar int vertex_indices",
             "property list uchar float texcoord"]  # fmt: skip
    if texnumber is not None:
        head.append("property int texnumber")
    head.append("end_header")
    tc = uv[cells].reshape(len(cells), 6)
    if not binary:
        body = [" ".join(f"{c:.9g}" for c in row) for row in nodes]
        for f, (a, b, c) in enumerate(cells):
            row = f"3 {a} {b} {c} 6 " + " ".join(f"{x:.9g}" for x in tc[f])
            body.append(row + (f" {int(texnumber[f])}" if texnumber is not None else ""))
        path.write_text("\n".join(head + body) + "\n")
        return path
    data = bytearray(("\n".join(head) + "\n").encode())
    data += nodes.astype("<f4").tobytes()
    for f, tri in enumerate(cells):
        data += struct.pack("<B3i", 3, *tri.tolist()) + struct.pack("<B6f", 6, *tc[f].tolist())
        if texnumber is not None:
            data += struct.pack("<i", int(texnumber[f]))
    path.write_bytes(bytes(data))
    return path


def expected(
    texes: list[np.ndarray],
    texnumber: np.ndarray,
    filt: str,
    none=(0.0, 0.0, 0.0),
    factor=(1, 1, 1),
):
    """Phong, ka = 1, no lights: each pixel is the texture its face names at its UV times the
    user's Ca `factor` (the user's key is a factor on the file's colour; docs/materials.md), faces
    naming none the scene's Ca; and where that is defined (off texel edges for nearest)."""
    nodes, cells, uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    puv = (uv[cells[cell]] * bary[..., None]).sum(axis=2)
    which = texnumber[cell]
    I = np.broadcast_to(np.asarray(none, float), cell.shape + (3,)).copy()
    ok = np.ones(cell.shape, bool)
    for k, tex in enumerate(texes):
        here = which == k
        I[here] = (sample_texture(tex, puv, filt)[..., :3] * np.asarray(factor, float))[here]
        if filt == "nearest":
            ok &= ~(here & near_texel_edge(tex, puv))
    return I, ok


def test_texture_files_in_their_order(tmp_path):
    path = write_meshlab_ply(tmp_path / "s.ply", ["<this>_A.png", "b c.png"], None)
    assert texture_files(path) == ["<this>_A.png", "b c.png"]


@pytest.mark.gpu
@pytest.mark.parametrize("binary", [False, True])
def test_this_is_the_ply_stem(renderer, tmp_path, caplog, binary):
    """`TextureFile <this>_A.png` in scan.ply reads scan_A.png (no side-file warning)."""
    tex = checker()
    Image.fromarray(tex, "RGBA").save(tmp_path / "scan_A.png")
    path = write_meshlab_ply(tmp_path / "scan.ply", ["<this>_A.png"], None, binary)
    with caplog.at_level(logging.WARNING):
        img = render(renderer, path, "phong", "nearest", normals="auto")
    assert not [r for r in caplog.records if "side files" in r.getMessage()]
    I, ok = expected([tex], np.zeros(len(grid()[1]), int), "nearest")
    check(img, I, ok)


@pytest.mark.gpu
@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("filt", ["nearest", "linear"])
def test_several_texture_files_with_texnumber(renderer, tmp_path, binary, filt):
    """Three TextureFile lines; each face samples the one its texnumber names; a face whose
    texnumber names none (-1, 7) is drawn in the scene's colour."""
    texes = [checker(seed=1), checker(8, 4, seed=2), checker(4, 4, seed=3)]
    names = ["<this>_A.png", "second.png", "third.png"]
    for name, tex in zip(["m_A.png", "second.png", "third.png"], texes, strict=True):
        Image.fromarray(tex, "RGBA").save(tmp_path / name)
    n = len(grid()[1])
    rng = np.random.default_rng(4)
    texnumber = rng.integers(0, 3, n)
    texnumber[[3, 11]] = [-1, 7]
    path = write_meshlab_ply(tmp_path / "m.ply", names, texnumber, binary)
    geo = load_geometry(path)
    assert sorted(p.material.texture_name for p in geo.parts if p.material) == sorted(names)
    mat = Material(ka=1.0, kd=0.0, ks=0.0, ambient_color=(0.2, 0.4, 0.6))
    img = render(renderer, path, "phong", filt, material=mat, normals="auto")
    I, ok = expected(texes, texnumber, filt, none=(0.2, 0.4, 0.6), factor=(0.2, 0.4, 0.6))
    check(img, I, ok)
    cell, _ = locate(*grid()[:2], pixel_centres())
    for k in range(3):  # every texture is seen
        assert ((texnumber[cell] == k) & ok).sum() > 50


def test_texnumber_without_several_files_is_trimeshs(tmp_path):
    """One TextureFile line: the one texture for every face, as before (texnumber 0)."""
    Image.fromarray(checker(), "RGBA").save(tmp_path / "t.png")
    n = len(grid()[1])
    geo = load_geometry(write_meshlab_ply(tmp_path / "t.ply", ["t.png"], np.zeros(n, int)))
    assert len(geo.draw_parts) == 1
    assert np.array_equal(geo.draw_parts[0].material.texture, checker())
