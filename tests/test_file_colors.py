"""The file's own colours (issue #24, section 3): glTF COLOR_0 times the base colour and its
texture, glTF's default material, the precedence of the user's keys over the file's. Every
file is generated here; every expected pixel is a numpy evaluation of the model.
"""

from __future__ import annotations

import dataclasses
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


# --------------------------------------------------------------------------- PLY colours

PLY_NAMES = {
    "red": ("red", "green", "blue", "alpha"),
    "diffuse": ("diffuse_red", "diffuse_green", "diffuse_blue", "diffuse_alpha"),
    "r": ("r", "g", "b", "a"),
}
PLY_TYPES = {"uchar": ("u1", 255), "ushort": ("u2", 65535), "float": ("f4", 1.0)}
# A square of two cells (four nodes), the colours' values as stored and as 0..1.
SQUARE = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float64)
SQUARE_CELLS = np.array([[0, 1, 2], [0, 2, 3]])


def stored_colors(n: int, ptype: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) values as the file stores them (distinct, random) and the same in 0..1."""
    code, top = PLY_TYPES[ptype]
    rng = np.random.default_rng(seed)
    if code == "f4":
        raw = rng.random((n, 3)).astype(np.float32)
        return raw, raw.astype(np.float64)
    raw = rng.integers(0, top + 1, (n, 3)).astype(code)
    return raw, raw.astype(np.float64) / top


def write_color_ply(path: Path, nodes, cells, names, ptype, where, colors, alpha=True,
                    binary=False, normals=None) -> Path:  # fmt: skip
    """A PLY with the colour properties `names` of `ptype` on its vertices or faces."""
    code = PLY_TYPES[ptype][0]
    cols = list(names[:3]) + ([names[3]] if alpha else [])
    head = ["ply", f"format {'binary_little_endian' if binary else 'ascii'} 1.0"]
    head += [f"element vertex {len(nodes)}"]
    head += [f"property float {k}" for k in "xyz"]
    if normals is not None:
        head += [f"property float {k}" for k in ("nx", "ny", "nz")]
    if where == "vertex":
        head += [f"property {ptype} {k}" for k in cols]
    if cells is not None:
        head += [f"element face {len(cells)}", "property list uchar int vertex_indices"]
        if where == "face":
            head += [f"property {ptype} {k}" for k in cols]
    head.append("end_header")
    top = PLY_TYPES[ptype][1]
    full = np.concatenate([colors, np.full((len(colors), 1), top, colors.dtype)], 1)
    full = full if alpha else full[:, :3]
    vdt = [(k, "<f4") for k in "xyz"] + (
        [(k, "<f4") for k in ("nx", "ny", "nz")] if normals is not None else []
    )
    vdt += [(k, "<" + code) for k in cols] if where == "vertex" else []
    vert = np.zeros(len(nodes), vdt)
    for k, axis in enumerate("xyz"):
        vert[axis] = nodes[:, k]
    if normals is not None:
        for k, axis in enumerate(("nx", "ny", "nz")):
            vert[axis] = normals[:, k]
    if where == "vertex":
        for k, name in enumerate(cols):
            vert[name] = full[:, k]
    face = None
    if cells is not None:
        fdt = [("n", "u1"), ("i", "<i4", 3)] + (
            [(k, "<" + code) for k in cols] if where == "face" else []
        )
        face = np.zeros(len(cells), fdt)
        face["n"], face["i"] = 3, cells
        if where == "face":
            for k, name in enumerate(cols):
                face[name] = full[:, k]
    text = "\n".join(head) + "\n"
    if binary:
        data = text.encode() + vert.tobytes() + (face.tobytes() if face is not None else b"")
        path.write_bytes(data)
        return path

    def row(rec) -> str:
        out = []
        for name in rec.dtype.names:
            v = rec[name]
            out += [str(x) for x in np.ravel(v)] if np.ndim(v) else [repr(v.item())]
        return " ".join(out)

    lines = [row(r) for r in vert] + ([row(r) for r in face] if face is not None else [])
    path.write_text(text + "\n".join(lines) + "\n")
    return path


def read_both(path: Path, monkeypatch) -> list:
    """The RawMesh of the fast reader (None where it hands over) and of the trimesh path."""
    from viewer.geometry import fastread, readers

    fast = fastread.read_fast(path)
    with monkeypatch.context() as m:
        m.setattr(fastread, "read_fast", lambda p: None)
        slow = readers.read_mesh(path)
    return [r for r in (fast, slow) if r is not None]


@pytest.mark.parametrize("binary", [False, True])
@pytest.mark.parametrize("where", ["vertex", "face"])
@pytest.mark.parametrize("ptype", sorted(PLY_TYPES))
@pytest.mark.parametrize("name", sorted(PLY_NAMES))
def test_ply_colour_names_and_types(tmp_path, monkeypatch, name, ptype, where, binary):
    """Each name, type, element and encoding: both readers give the stored values scaled
    (integers by their type's maximum, floats as they are), at full precision."""
    n = len(SQUARE) if where == "vertex" else len(SQUARE_CELLS)
    raw, want = stored_colors(n, ptype, seed=len(name) + 3 * len(ptype))
    path = write_color_ply(tmp_path / "c.ply", SQUARE, SQUARE_CELLS, PLY_NAMES[name], ptype,
                           where, raw, alpha=(name != "r"), binary=binary)  # fmt: skip
    got = read_both(path, monkeypatch)
    assert len(got) == (2 if binary else 1)  # the fast reader reads every binary one
    for mesh in got:
        colors = mesh.node_colors if where == "vertex" else mesh.cell_colors
        other = mesh.cell_colors if where == "vertex" else mesh.node_colors
        assert colors is not None and other is None
        assert np.abs(colors - want).max() < 1e-6
        assert mesh.part_colored == (True,)


def test_ply_float_colours_in_0_255(tmp_path, monkeypatch):
    """Float colours written as 0..255 (some exporters): scaled by 255."""
    raw = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [51, 102, 204]], np.float32)
    path = write_color_ply(tmp_path / "c.ply", SQUARE, SQUARE_CELLS, PLY_NAMES["diffuse"],
                           "float", "vertex", raw, alpha=False, binary=True)  # fmt: skip
    for mesh in read_both(path, monkeypatch):
        assert np.abs(mesh.node_colors - raw / 255.0).max() < 1e-6


@pytest.mark.gpu
@pytest.mark.parametrize("name", sorted(PLY_NAMES))
def test_ply_face_colours_drawn(renderer, tmp_path, name):
    """A square of two cells with ushort face colours, ka = 1 and no lights: each cell's
    pixels are its colour (round(255 * value / 65535))."""
    from viewer.scene.spec import Camera, Material, MeshSpec, Render, Scene

    raw = np.array([[65535, 13107, 0], [0, 32768, 52428]], np.uint16)
    path = write_color_ply(tmp_path / "c.ply", SQUARE, SQUARE_CELLS, PLY_NAMES[name],
                           "ushort", "face", raw, binary=(name == "red"))  # fmt: skip
    scene = Scene(
        meshes=(MeshSpec(path, material=Material(ka=1.0, kd=0.0, ks=0.0)),),
        camera=Camera(eye=(0, 0, 5.0), target=(0, 0, 0), projection="orthographic", height=2.0),
        lights=(),
        render=Render(shading="flat", width=64, height=64, samples=0, output="linear"),
    )
    img = renderer.render(scene).astype(int)
    want = np.round(255 * raw.astype(np.float64) / 65535).astype(int)
    # cell 0 is below the diagonal (x > y), cell 1 above it: probe away from the diagonal
    assert (img[60, 40:60] == want[0]).all() and (img[3, 4:24] == want[1]).all()


# --------------------------------------------------------------------------- lit points


@pytest.mark.gpu
@pytest.mark.parametrize("name", ["diffuse", "red"])
def test_coloured_cloud_with_normals_is_lit_in_its_colours(renderer, tmp_path, name):
    """A 20 x 20 cloud with nx/ny/nz = +z and 400 distinct uchar colours, one directional
    light with N.L = 0.6, kd = 1, ka = ks = 0: each point's centre pixel is
    round(255 * 0.6 * C), and the picture holds hundreds of distinct colours."""
    from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

    k = np.arange(20)
    gx, gy = np.meshgrid(k, k)
    nodes = np.stack([gx.ravel() - 9.5, gy.ravel() - 9.5, np.zeros(400)], 1)
    normals = np.tile([0.0, 0.0, 1.0], (400, 1))
    rng = np.random.default_rng(24)
    raw = rng.permutation(np.stack(np.meshgrid(np.arange(8), np.arange(8), np.arange(8)), -1)
                          .reshape(-1, 3))[:400].astype(np.uint8) * 32 + 16  # fmt: skip
    path = write_color_ply(tmp_path / "cloud.ply", nodes, None, PLY_NAMES[name], "uchar",
                           "vertex", raw, normals=normals, binary=True)  # fmt: skip
    scene = Scene(
        meshes=(MeshSpec(path, material=Material(ka=0.0, kd=1.0, ks=0.0)),),
        camera=Camera(eye=(0, 0, 50.0), target=(0, 0, 0), projection="orthographic", height=20.0),
        lights=(Light(type="directional", vector=(0.0, -0.8, -0.6), intensity=(1.0, 1.0, 1.0)),),
        render=Render(width=200, height=200, samples=0, output="linear", point_size=5.0),
    )
    img = renderer.render(scene).astype(int)
    col = np.round((nodes[:, 0] + 10) * 10 - 0.5).astype(int)  # 10 pixels per unit
    row = np.round((10 - nodes[:, 1]) * 10 - 0.5).astype(int)
    want = np.round(255 * 0.6 * raw / 255.0).astype(int)
    assert np.abs(img[row, col] - want).max() <= 1
    assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 300


# --------------------------------------------------------------------------- precedence


def quad_glb(path: Path, material: dict | None = None) -> Path:
    """A square (-1..1, z = 0, facing +z) as a GLB written by hand: one primitive, with
    `material` as its only material, or none (glTF's default material then)."""
    pos = SQUARE.astype("<f4").tobytes()
    idx = SQUARE_CELLS.astype("<u2").tobytes() + b"\0\0"
    j = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(pos) + len(idx)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
            {"buffer": 0, "byteOffset": len(pos), "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1, -1, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
    }  # fmt: skip
    if material is not None:
        j["materials"] = [material]
        j["meshes"][0]["primitives"][0]["material"] = 0
    return write_glb(path, j, pos + idx)


D = (0.3, -0.4, -1.0)  # the light's direction of travel
II = (0.9, 0.9, 0.9)


def quad_scene_toml(folder: Path, mesh: Path, material: str = "") -> Path:
    """A scene file: the square seen from +z (orthographic), one directional light,
    ambient 1, linear output, with `material` as its [material] table's lines."""
    text = f"""
[mesh]
path = "{mesh.name}"

[material]
{material}

[ambient]
intensity = [1.0, 1.0, 1.0]

[[light]]
type = "directional"
direction = {list(D)}
intensity = {list(II)}

[camera]
eye = [0.0, 0.0, 5.0]
target = [0.0, 0.0, 0.0]
projection = "orthographic"
height = 2.0

[render]
shading = "flat"
output = "linear"
width = 32
height = 32
samples = 0
"""
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def lit_quad(ka, Ca, kd, Cd, ks, Cs, n, Ie=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The lecture's model on the square (N = +z, V = +z, Ia = 1), as the pixel."""
    L = -np.asarray(D) / np.linalg.norm(D)
    N = V = np.array([0.0, 0.0, 1.0])
    ndl = float(N @ L)
    R = 2 * ndl * N - L
    spec = max(float(R @ V), 0.0) ** n if ndl > 0 else 0.0
    I = np.asarray(Ie) + ka * np.asarray(Ca)
    I = I + np.asarray(II) * (kd * np.asarray(Cd) * max(ndl, 0) + ks * np.asarray(Cs) * spec)
    return np.round(255 * np.clip(I, 0, 1))


def shot(renderer, scene) -> np.ndarray:
    img = renderer.render(scene).astype(int)
    centre = img[8:24, 8:24].reshape(-1, 3)
    assert (centre == centre[0]).all()  # flat, one cell normal, one value
    return centre[0]


TERRACOTTA = (0.8, 77 / 255, 0.2)


def test_gltf_default_material_is_read(tmp_path):
    """A primitive without a material gets glTF's default material: white, metallic 1,
    roughness 1, mapped as any glTF material is (Cs = white, ks = 0, n = 1, Ie = 0)."""
    (part,) = load_geometry(quad_glb(tmp_path / "q.glb")).draw_parts
    fm = part.material
    assert fm is not None and fm.diffuse == (1.0, 1.0, 1.0) and fm.specular == (1.0, 1.0, 1.0)
    assert fm.ks == 0.0 and fm.n == 1.0 and fm.emission == (0.0, 0.0, 0.0)


@pytest.mark.gpu
def test_precedence_defaults_file_user(renderer, tmp_path):
    """built-in defaults < the file's materials (glTF's default material included) < what
    the user gave (scene keys, keywords, a Material made in Python), each pixel from the
    model with the coefficients the precedence picks."""
    from viewer.scene.overrides import keyword_overrides
    from viewer.scene.spec import Material, load_scene

    plain = quad_glb(tmp_path / "plain.glb")
    # 1. no material in the file: glTF's default (white, ks = 0), not the scene's terracotta
    s = load_scene(quad_scene_toml(tmp_path, plain))
    got = shot(renderer, s)
    white = (1.0, 1.0, 1.0)
    assert (got == lit_quad(0.1, white, 0.7, white, 0.0, white, 1.0)).all(), got
    # 2. the same file beside a PLY without colours: the PLY keeps the built-in terracotta
    ply = write_color_ply(tmp_path / "p.ply", SQUARE, SQUARE_CELLS, PLY_NAMES["red"], "uchar",
                          "vertex", np.zeros((4, 3), np.uint8))  # fmt: skip
    ply.write_text(ply.read_text().replace("property uchar red\n", "").replace(
        "property uchar green\n", "").replace("property uchar blue\n", "").replace(
        "property uchar alpha\n", "").replace(" 0 0 0 255\n", "\n"))  # fmt: skip
    s_ply = s.replace(meshes=(dataclasses.replace(s.meshes[0], path=ply),))
    want = lit_quad(0.1, (0.8, 0.3, 0.2), 0.7, TERRACOTTA, 0.5, white, 32.0)
    assert (shot(renderer, s_ply) == want).all()
    # 3. the file's material: its base colour, metallic 0 (Cs white), roughness 0.5
    mat = {"pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.6, 0.4, 1.0],
                                    "metallicFactor": 0.0, "roughnessFactor": 0.5}}  # fmt: skip
    own = quad_glb(tmp_path / "own.glb", mat)
    s = load_scene(quad_scene_toml(tmp_path, own))
    base = (0.2, 0.6, 0.4)
    ks, n = 0.25, 2 / 0.5**4 - 2
    assert (shot(renderer, s) == lit_quad(0.1, base, 0.7, base, ks, white, n)).all()
    # 4. scene keys win over it, key by key (even one set to its built-in value: ks = 0.5)
    s = load_scene(quad_scene_toml(tmp_path, own, "diffuse_color = [0.9, 0.1, 0.1]\nks = 0.5"))
    want = lit_quad(0.1, base, 0.7, (0.9, 0.1, 0.1), 0.5, white, n)
    assert (shot(renderer, s) == want).all()
    # 5. keywords (the Python API's color=) set Cd and Ca, over the file's
    s = keyword_overrides(load_scene(quad_scene_toml(tmp_path, own)), {"color": (0.1, 0.2, 0.9)})
    want = lit_quad(0.1, (0.1, 0.2, 0.9), 0.7, (0.1, 0.2, 0.9), ks, white, n)
    assert (shot(renderer, s) == want).all()
    # 6. a Material made in Python: its values that differ from the built-in ones
    s = s.replace(meshes=(dataclasses.replace(s.meshes[0], material=Material(n=4.0)),))
    assert (shot(renderer, s) == lit_quad(0.1, base, 0.7, base, ks, white, 4.0)).all()


def test_saved_scene_keeps_what_the_user_gave(tmp_path):
    """to_toml writes the keys the user gave (and only those): read back, the same keys
    win over the file, and the rest stay the file's."""
    from viewer.scene.spec import load_scene, to_toml

    own = quad_glb(tmp_path / "own.glb")
    s = load_scene(quad_scene_toml(tmp_path, own, "ks = 0.5\nambient_color = [0.1, 0.2, 0.3]"))
    assert s.meshes[0].material.given == {"ks", "ambient_color"}
    text = to_toml(s)
    block = text.split("[mesh.material]")[1].split("[")[0]
    assert sorted(line.split(" =")[0] for line in block.split("\n") if line) == [
        "ambient_color",
        "ks",
    ]
    again = tmp_path / "again.toml"
    again.write_text(text)
    assert load_scene(again).meshes == s.meshes


# --------------------------------------------------------------------------- 3MF colours

CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
MATX = "http://schemas.microsoft.com/3dmanufacturing/material/2015/02"
RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n<Relationships xmlns="http://schemas.openxmlformats'
    '.org/package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>'
)
TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n<Types xmlns="http://schemas.openxmlformats.org/'
    'package/2006/content-types"><Default Extension="rels" ContentType="application/vnd.'
    'openxmlformats-package.relationships+xml"/><Default Extension="model" ContentType='
    '"application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>'
)


def write_3mf(path: Path, resources: str, objects: list[tuple[str, np.ndarray, list[str]]]) -> Path:
    """A 3MF (a zip of XML written here): `resources` (colour groups, base materials) and
    objects (attributes, nodes, one attribute string per triangle of SQUARE_CELLS-like
    cells), each a build item."""
    import zipfile

    body = [f'<model unit="millimeter" xmlns="{CORE}" xmlns:m="{MATX}"><resources>', resources]
    for k, (attrs, nodes, tris) in enumerate(objects, start=100):
        body.append(f'<object id="{k}" type="model" {attrs}><mesh><vertices>')
        # the square stood up in x-z (3MF is Z up): seen from -y, x is right and z is up
        body += [f'<vertex x="{x}" y="{z}" z="{y}"/>' for x, y, z in nodes]
        body.append("</vertices><triangles>")
        body += [f'<triangle v1="{a}" v2="{b}" v3="{c}" {t}/>' for (a, b, c), t in
                 zip(SQUARE_CELLS, tris, strict=True)]  # fmt: skip
        body.append("</triangles></mesh></object>")
    body.append("</resources><build>")
    body += [f'<item objectid="{k}"/>' for k in range(100, 100 + len(objects))]
    body.append("</build></model>")
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("[Content_Types].xml", TYPES)
        z.writestr("_rels/.rels", RELS)
        z.writestr("3D/3dmodel.model", '<?xml version="1.0" encoding="UTF-8"?>\n' + "".join(body))
    return path


def render_3mf(renderer, path: Path, shading: str = "flat") -> np.ndarray:
    from viewer.scene.spec import Camera, Material, MeshSpec, Render, Scene

    scene = Scene(
        meshes=(MeshSpec(path, material=Material(ka=1.0, kd=0.0, ks=0.0)),),
        camera=Camera(
            eye=(0, -5.0, 0), target=(0, 0, 0), up=(0, 0, 1), projection="orthographic", height=2.0
        ),
        lights=(),
        render=Render(shading=shading, width=64, height=64, samples=0, output="linear"),
    )
    return renderer.render(scene).astype(int)


GROUP = (
    '<m:colorgroup id="1"><m:color color="#FF0000"/><m:color color="#00FF80"/>'
    '<m:color color="#2040C0FF"/></m:colorgroup>'
    '<basematerials id="2"><base name="grey" displaycolor="#808080"/>'
    '<base name="amber" displaycolor="#FFB000"/></basematerials>'
)
LOW, HIGH = (60, slice(40, 60)), (3, slice(4, 24))  # cell 0 (below the diagonal), cell 1


@pytest.mark.gpu
def test_3mf_colour_group_per_triangle(renderer, tmp_path):
    """pid + p1 per triangle from a colorgroup; each cell's pixels are its colour."""
    path = write_3mf(tmp_path / "g.3mf", GROUP,
                     [("", SQUARE, ['pid="1" p1="0"', 'pid="1" p1="2"'])])  # fmt: skip
    img = render_3mf(renderer, path)
    assert (img[LOW] == [255, 0, 0]).all() and (img[HIGH] == [32, 64, 192]).all()


@pytest.mark.gpu
def test_3mf_object_default_and_base_materials(renderer, tmp_path):
    """An object's pid/pindex is its triangles' default (here base materials); a triangle's
    p1 alone takes the object's pid. Two objects side by side, each a build item."""
    left, right = SQUARE * [0.5, 1, 1] - [0.5, 0, 0], SQUARE * [0.5, 1, 1] + [0.5, 0, 0]
    path = write_3mf(tmp_path / "b.3mf", GROUP, [
        ('pid="2" pindex="1"', left, ["", ""]),
        ('pid="2" pindex="0"', right, ['p1="1"', ""]),
    ])  # fmt: skip
    img = render_3mf(renderer, path)
    amber, grey = [255, 176, 0], [128, 128, 128]
    assert (img[60, 2:14] == amber).all() and (img[3, 2:14] == amber).all()
    assert (img[60, 50:62] == amber).all() and (img[3, 34:44] == grey).all()


@pytest.mark.gpu
def test_3mf_corner_colours_interpolated(renderer, tmp_path):
    """p1, p2, p3 per corner: Gouraud (ka = 1, no lights) interpolates the corners' colours:
    each pixel against the barycentric blend in numpy."""
    path = write_3mf(tmp_path / "c.3mf", GROUP,
                     [("", SQUARE, ['pid="1" p1="0" p2="1" p3="2"',
                                    'pid="1" p1="0" p2="2" p3="1"'])])  # fmt: skip
    img = render_3mf(renderer, path, "gouraud")
    group = np.array([[255, 0, 0], [0, 255, 128], [32, 64, 192]]) / 255.0
    corner = np.array([[group[0], group[1], group[2]], [group[0], group[2], group[1]]])
    px = (np.arange(64) + 0.5) / 32 - 1
    xy = np.stack(np.meshgrid(px, -px), 2)
    cell, bary = locate(SQUARE, SQUARE_CELLS, xy)
    want = np.round(255 * (corner[cell] * bary[..., None]).sum(axis=2))
    inner = np.abs(np.abs(xy[..., 0]) - 1) > 0.05  # off the square's border
    inner &= np.abs(xy[..., 0] - xy[..., 1]) > 0.05  # and off the diagonal
    assert np.abs(img - want)[inner].max() <= 2


def test_3mf_colours_read_and_textures_said(tmp_path, caplog):
    """The colours as read (per cell, exactly the stored bytes / 255); a texture group is
    one warning line."""
    import logging

    from viewer.geometry.readers import read_mesh

    tex = '<m:texture2dgroup id="3" texid="9"><m:tex2coord u="0" v="0"/></m:texture2dgroup>'
    path = write_3mf(tmp_path / "t.3mf", GROUP + tex,
                     [("", SQUARE, ['pid="1" p1="1"', 'pid="3" p1="0"'])])  # fmt: skip
    with caplog.at_level(logging.WARNING, logger="viewer"):
        raw = read_mesh(path)
    assert np.abs(raw.cell_colors - [[0, 1, 128 / 255], [1, 1, 1]]).max() < 1e-6
    said = [r.getMessage() for r in caplog.records if "texture" in r.getMessage()]
    assert len(said) == 1 and said[0].endswith(
        "t.3mf: 3MF texture groups are not drawn (display colours only)"
    ), said
