"""The file's own colours (issue #24, section 3): glTF COLOR_0 times the base colour and its
texture, glTF's default material, the precedence of the user's keys over the file's. Every
file is generated here; every expected pixel is a numpy evaluation of the model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_materials import glb_json, write_glb
from test_textures import (
    check,
    checker,
    expected_grid,
    grid,
    locate,
    pixel_centres,
    render,
)
from test_textures import write_glb as write_grid_glb

from viewer.geometry.mesh import load_geometry

# Hues for the grid's nodes: red, green, blue, yellow, cyan, magenta, white (cycled).
HUES = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 1, 1], [1, 0, 1], [1, 1, 1]], np.float64
)


def node_hues(n: int) -> np.ndarray:
    return HUES[np.arange(n) % len(HUES)] * 0.5 + 0.5 * HUES[(np.arange(n) * 3 + 1) % len(HUES)]


def add_color_0(j: dict, binary: bytes, colors: np.ndarray, kind: str) -> bytes:
    """COLOR_0 on every primitive of the GLB's JSON, stored as `kind`: "float" (VEC3),
    "ubyte" or "ushort" (VEC4, normalized); the new binary chunk."""
    binary += b"\0" * (-len(binary) % 4)
    if kind == "float":
        data, ctype, typ = colors.astype("<f4").tobytes(), 5126, "VEC3"
    else:
        top = 255 if kind == "ubyte" else 65535
        rgba = np.concatenate([colors, np.ones((len(colors), 1))], 1)
        dt = "<u1" if kind == "ubyte" else "<u2"
        data = np.round(rgba * top).astype(dt).tobytes()
        ctype, typ = (5121 if kind == "ubyte" else 5123), "VEC4"
    j["bufferViews"].append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(data)})
    acc = {"bufferView": len(j["bufferViews"]) - 1, "componentType": ctype, "count": len(colors)}
    acc["type"] = typ
    if kind != "float":
        acc["normalized"] = True
    j["accessors"].append(acc)
    for mesh in j["meshes"]:
        for prim in mesh["primitives"]:
            prim["attributes"]["COLOR_0"] = len(j["accessors"]) - 1
    binary += data
    j["buffers"][0]["byteLength"] = len(binary)
    return binary


def color_field(colors: np.ndarray, shading: str) -> np.ndarray:
    """The node colour C per pixel of the grid's view: interpolated (Gouraud, Phong), the mean
    of the cell's nodes (flat)."""
    nodes, cells, _uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    if shading == "flat":
        return colors[cells].mean(axis=1)[cell]
    return (colors[cells[cell]] * bary[..., None]).sum(axis=2)


def colored_grid_glb(tmp_path: Path, kind: str = "float", texture: bool = True) -> tuple:
    tex = checker()
    path = write_grid_glb(tmp_path / "grid.glb", tex)
    j, binary = glb_json(path)
    colors = node_hues(len(grid()[0]))
    if not texture:
        pbr = j["materials"][0]["pbrMetallicRoughness"]
        pbr.pop("baseColorTexture")
        for prim in j["meshes"][0]["primitives"]:
            prim["attributes"].pop("TEXCOORD_0")
    binary = add_color_0(j, binary, colors, kind)
    if kind != "float":  # what the file stores: the colours rounded to its integers
        top = 255 if kind == "ubyte" else 65535
        colors = np.round(colors * top) / top
    return write_glb(tmp_path / f"colored-{kind}.glb", j, binary), tex, colors


def test_color_0_beside_a_material_is_read(tmp_path):
    """COLOR_0 of a primitive with a material (trimesh sets it aside) is the nodes' colour."""
    for kind in ("float", "ubyte", "ushort"):
        path, _tex, colors = colored_grid_glb(tmp_path, kind)
        geo = load_geometry(path)
        assert geo.node_colors is not None and geo.textured
        # nodes may be reordered or split: every node colour is one of the file's
        got = np.asarray(geo.node_colors, np.float64)
        d = np.abs(got[:, None, :] - colors[None, :, :]).max(axis=2).min(axis=1)
        assert d.max() < 1e-6, (kind, d.max())
        assert len(np.unique(np.round(got, 6), axis=0)) >= 3  # at least 3 hues


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_color_0_times_the_texture(renderer, tmp_path, shading):
    """baseColorFactor * decode(T(uv)) * COLOR_0: with ka = 1 and no lights the pixel is
    that product (C interpolated as the method defines it), checked pixel by pixel."""
    path, tex, colors = colored_grid_glb(tmp_path)
    img = render(renderer, path, shading, "nearest", output="srgb")
    I, ok = expected_grid(tex, shading, "nearest", srgb=True)
    check(img, I * color_field(colors, shading), ok, output="srgb", min_share=0.4)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 30  # flat: one value per cell (40)


@pytest.mark.gpu
@pytest.mark.parametrize("kind", ["ubyte", "ushort"])
def test_color_0_normalized_integers(renderer, tmp_path, kind):
    path, tex, colors = colored_grid_glb(tmp_path, kind)
    img = render(renderer, path, "phong", "nearest", output="srgb")
    I, ok = expected_grid(tex, "phong", "nearest", srgb=True)
    check(img, I * color_field(colors, "phong"), ok, output="srgb")


@pytest.mark.gpu
def test_color_0_times_the_factor_without_a_texture(renderer, tmp_path):
    """A material without a texture: baseColorFactor * COLOR_0."""
    path, _tex, colors = colored_grid_glb(tmp_path, texture=False)
    j, binary = glb_json(path)
    j["materials"][0]["pbrMetallicRoughness"]["baseColorFactor"] = [0.5, 1.0, 0.25, 1.0]
    path = write_glb(tmp_path / "factor.glb", j, binary)
    img = render(renderer, path, "phong", "nearest", output="linear")
    want = np.broadcast_to(np.array([0.5, 1.0, 0.25]), img.shape)
    check(img, want * color_field(colors, "phong"), np.ones(img.shape[:2], bool))
