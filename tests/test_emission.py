"""Emission as the file gives it (issue 24, section 2) and KHR_texture_transform (section 5).

glTF's Ie is emissiveFactor (times KHR_materials_emissive_strength) times emissiveTexture,
sRGB-decoded; OBJ's is Ke times map_Ke. The files are written here (numpy + json + PNGs via
pillow: a GLB of the grid of tests/test_textures.py) and every pixel is checked against a
numpy sampling of the same UVs: flat samples the emissive map at the cell centre's UV,
Gouraud adds Ie * E(uv) at the fragment's UV to its interpolated parts, Phong evaluates it
per pixel. Texture transforms are computed from the specification's definition on glTF's own
UVs (origin top left) and turned into the grid's v-up UVs here, independently of the code.
"""

from __future__ import annotations

import io
import json
import logging
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from test_materials import write_glb as write_glb_json
from test_textures import (
    check,
    checker,
    expected_grid,
    grid,
    locate,
    near_texel_edge,
    pixel_centres,
    render,
    sample,
    write_obj,
)

from viewer.geometry.mesh import load_geometry
from viewer.rendering.plan import mesh_plan
from viewer.scene.spec import Light, Material

# --------------------------------------------------------------------------- files


def png(tex: np.ndarray) -> bytes:
    out = io.BytesIO()
    Image.fromarray(tex, "RGBA").save(out, format="PNG")
    return out.getvalue()


def write_grid_glb(
    path: Path,
    material: dict,
    images: dict[str, np.ndarray],
    texcoords: int = 1,
) -> Path:
    """The grid as a GLB written by hand: POSITION, NORMAL, TEXCOORD_0 (glTF's v down: the
    grid's v-up UVs as 1 - v), one PNG per entry of `images`, which `material` names as
    {"index": name} in its textureInfos. `texcoords` = 2 adds TEXCOORD_1 (the same UVs)."""
    nodes, cells, uv, nrm = grid()
    guv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1)
    blob = bytearray()
    views: list[dict] = []
    accessors: list[dict] = []

    def view(data: bytes) -> int:
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        return len(views) - 1

    def accessor(a: np.ndarray, kind: str, ctype: int = 5126) -> int:
        acc = {"bufferView": view(a.tobytes()), "componentType": ctype, "count": len(a),
               "type": kind}  # fmt: skip
        if kind == "VEC3" and ctype == 5126:
            acc["min"], acc["max"] = a.min(0).tolist(), a.max(0).tolist()
        accessors.append(acc)
        return len(accessors) - 1

    attrs = {
        "POSITION": accessor(nodes.astype("f4"), "VEC3"),
        "NORMAL": accessor(nrm.astype("f4"), "VEC3"),
        "TEXCOORD_0": accessor(guv.astype("f4"), "VEC2"),
    }
    if texcoords > 1:
        attrs["TEXCOORD_1"] = accessor(guv.astype("f4"), "VEC2")
    indices = accessor(cells.astype("u4").reshape(-1), "SCALAR", 5125)
    names = list(images)
    j = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attrs, "indices": indices, "material": 0}]}],
        "images": [{"bufferView": view(png(images[n])), "mimeType": "image/png"} for n in names],
        "textures": [{"source": k} for k in range(len(names))],
        "accessors": accessors,
        "bufferViews": views,
    }

    def resolve(x):
        if isinstance(x, dict):
            return {k: (names.index(v) if k == "index" else resolve(v)) for k, v in x.items()}
        return x

    j["materials"] = [resolve(material)]
    used = {e for m in j["materials"] for e in (m.get("extensions") or {})}
    for info in _texture_infos(j["materials"][0]):
        used |= set(info.get("extensions") or {})
    if used:
        j["extensionsUsed"] = sorted(used)
    j["buffers"] = [{"byteLength": len(blob) + (-len(blob) % 4)}]
    return write_glb_json(path, j, bytes(blob))


def _texture_infos(m: dict) -> list[dict]:
    pbr = m.get("pbrMetallicRoughness", {})
    return [x for x in (pbr.get("baseColorTexture"), m.get("emissiveTexture")) if x]


def pbr(base: bool = True, factor=(1.0, 1.0, 1.0, 1.0)) -> dict:
    out = {"baseColorFactor": list(factor), "metallicFactor": 0.0, "roughnessFactor": 1.0}
    if base:
        out["baseColorTexture"] = {"index": "base"}
    return out


# --------------------------------------------------------------------------- the model


def pixel_uv(shading: str) -> np.ndarray:
    """The UV each pixel samples at (flat: its cell centre's), (H, W, 2), v up."""
    nodes, cells, uv, _n = grid()
    cell, bary = locate(nodes, cells, pixel_centres())
    if shading == "flat":
        return uv[cells].mean(axis=1)[cell]
    return (uv[cells[cell]] * bary[..., None]).sum(axis=2)


def emitted(glow: np.ndarray, shading: str, filt: str, Ie, srgb: bool, uv=None):
    """(Ie * E(uv), the pixels where nearest filtering is defined) per pixel."""
    uv = pixel_uv(shading) if uv is None else uv
    E = sample(glow, uv, filt, srgb)[..., :3]
    ok = ~near_texel_edge(glow, uv) if filt == "nearest" else np.ones(uv.shape[:2], bool)
    return np.asarray(Ie, np.float64) * E, ok


def gltf_transform(ext: dict) -> np.ndarray:
    """KHR_texture_transform's matrix as its specification writes it: T * R * S."""
    ox, oy = ext.get("offset", (0.0, 0.0))
    sx, sy = ext.get("scale", (1.0, 1.0))
    r = ext.get("rotation", 0.0)
    T = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], float)
    R = np.array([[math.cos(r), math.sin(r), 0], [-math.sin(r), math.cos(r), 0], [0, 0, 1]])
    S = np.array([[sx, 0, 0], [0, sy, 0], [0, 0, 1]], float)
    return T @ R @ S


def transformed(uv: np.ndarray, ext: dict) -> np.ndarray:
    """The grid's v-up UVs -> glTF's (1 - v) -> the transform -> v up again."""
    g = np.stack([uv[..., 0], 1.0 - uv[..., 1], np.ones(uv.shape[:-1])], -1)
    t = g @ gltf_transform(ext).T
    return np.stack([t[..., 0], 1.0 - t[..., 1]], -1)


# --------------------------------------------------------------------------- glTF


SHADINGS = ["flat", "gouraud", "phong"]


def test_emissive_map_is_read_with_its_factor_and_strength(tmp_path):
    """The FileMaterial: the emissive PNG as decoded, sRGB; Ie = factor * strength."""
    glow = checker(8, 4, seed=5)
    mat = {
        "pbrMetallicRoughness": pbr(),
        "emissiveFactor": [0.25, 0.5, 0.125],
        "emissiveTexture": {"index": "glow"},
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 3.0}},
    }
    path = write_grid_glb(tmp_path / "g.glb", mat, {"base": checker(), "glow": glow})
    (part,) = load_geometry(path).parts
    fm = part.material
    assert np.array_equal(fm.emissive_texture, glow) and fm.emissive_srgb
    assert np.allclose(fm.emission, (0.75, 1.5, 0.375))
    assert fm.texture_transform is None and fm.emissive_transform is None


@pytest.mark.gpu
@pytest.mark.parametrize("filt", ["nearest", "linear"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_glb_emissive_map_alone(renderer, tmp_path, shading, filt):
    """emissiveFactor [1, 1, 1] with an emissive map on a black base colour: the pixel is
    the map (decoded, encoded again), not a white silhouette."""
    glow = checker(8, 4, seed=5)
    mat = {
        "pbrMetallicRoughness": pbr(base=False, factor=(0, 0, 0, 1)),
        "emissiveFactor": [1.0, 1.0, 1.0],
        "emissiveTexture": {"index": "glow"},
    }
    path = write_grid_glb(tmp_path / "g.glb", mat, {"glow": glow})
    img = render(renderer, path, shading, filt, output="srgb")
    I, ok = emitted(glow, shading, filt, (1.0, 1.0, 1.0), srgb=True)
    _, inside = expected_grid(glow, shading, "linear")  # flat: off cell edges
    check(img, I, ok & inside, output="srgb", min_share=0.4)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 16  # no silhouette: the texels
    if filt == "nearest" and shading != "flat":  # the texel itself, within 1
        raw = sample(glow, pixel_uv(shading), "nearest")[..., :3] * 255
        assert np.abs(img - raw)[ok].max() <= 1


@pytest.mark.gpu
@pytest.mark.parametrize("shading", SHADINGS)
def test_glb_base_texture_lit_plus_emissive_map(renderer, tmp_path, shading):
    """Base colour texture under a light, plus Ie * E(uv) (strength 2 on the factor): the
    model with both maps, in linear output."""
    tex, glow = checker(), checker(8, 4, seed=5)
    mat = {
        "pbrMetallicRoughness": pbr(),
        "emissiveFactor": [0.1, 0.2, 0.05],
        "emissiveTexture": {"index": "glow"},
        "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}},
    }
    path = write_grid_glb(tmp_path / "g.glb", mat, {"base": tex, "glow": glow})
    m = Material(ka=0.3, kd=0.6, ks=0.0)  # glTF roughness 1: ks = 0
    light = ((0.3, -0.2, -1.0), (0.9, 0.9, 0.9))
    img = render(renderer, path, shading, "linear", material=m,
                 lights=[Light("directional", *light)])  # fmt: skip
    I, ok = expected_grid(tex, shading, "linear", srgb=True, mat=m, light=light)
    E, _ = emitted(glow, shading, "linear", (0.2, 0.4, 0.1), srgb=True)
    check(img, I + E, ok, min_share=0.4 if shading == "flat" else 0.7)


@pytest.mark.gpu
def test_no_emissive_map_is_the_factor_alone(renderer, tmp_path):
    """Without an emissive map Ie is the factor, constant (the earlier behaviour)."""
    tex = checker()
    mat = {"pbrMetallicRoughness": pbr(), "emissiveFactor": [0.1, 0.0, 0.2]}
    path = write_grid_glb(tmp_path / "g.glb", mat, {"base": tex})
    img = render(renderer, path, "phong", "nearest", output="srgb")
    I, ok = expected_grid(tex, "phong", "nearest", srgb=True)
    check(img, I + [0.1, 0.0, 0.2], ok, output="srgb")


def test_plan_leaves_the_emissive_code_out_without_a_map():
    """HAS_EMISSIVE_TEXTURE only where a map and a non-zero Ie are both there; `a_uv` comes
    with it even without a diffuse texture."""

    def defines(**kw):
        p = mesh_plan("phong", Material(emission=kw.pop("Ie", (1.0, 1.0, 1.0))), (), (1, 1, 1),
                      has_node_colors=False, orthographic=True, **kw)  # fmt: skip
        return dict(p.key.defines), p.attributes, p.left_out

    d, attrs, _ = defines(has_emissive_texture=True)
    assert "HAS_EMISSIVE_TEXTURE" in d and "HAS_EMISSION" in d and "a_uv" in attrs
    assert "HAS_TEXTURE" not in d
    d, attrs, _ = defines()
    assert "HAS_EMISSIVE_TEXTURE" not in d and "a_uv" not in attrs
    d, attrs, left = defines(has_emissive_texture=True, Ie=(0.0, 0.0, 0.0))
    assert "HAS_EMISSIVE_TEXTURE" not in d and "a_uv" not in attrs
    assert any(x.startswith("emissive texture:") for x in left)
    d, _, _ = defines(has_emissive_texture=True, transforms=(True, True))
    assert "EMISSIVE_TRANSFORM" in d and "TEXTURE_TRANSFORM" not in d  # no diffuse map


# --------------------------------------------------------------------------- OBJ map_Ke


@pytest.mark.gpu
@pytest.mark.parametrize("shading", SHADINGS)
def test_obj_map_ke_times_ke(renderer, tmp_path, shading):
    """OBJ: Ie = Ke * map_Ke, the map's values as stored (OBJ defines no encoding)."""
    tex, glow = checker(), checker(8, 4, seed=5)
    Image.fromarray(glow, "RGBA").save(tmp_path / "glow.png")
    path = write_obj(tmp_path, tex, mtl_extra="Ke 0.5 0.25 1\nmap_Ke glow.png\n")
    img = render(renderer, path, shading, "nearest")
    I, ok = expected_grid(tex, shading, "nearest")
    E, ok_e = emitted(glow, shading, "nearest", (0.5, 0.25, 1.0), srgb=False)
    check(img, I + E, ok & ok_e, min_share=0.3 if shading == "flat" else 0.6)


def test_obj_map_ke_without_ke_is_the_map(tmp_path):
    glow = checker(8, 4, seed=5)
    Image.fromarray(glow, "RGBA").save(tmp_path / "glow.png")
    path = write_obj(tmp_path, checker(), mtl_extra="map_Ke glow.png\n")
    (part,) = load_geometry(path).parts
    assert np.array_equal(part.material.emissive_texture, glow)
    assert part.material.emission == (1.0, 1.0, 1.0) and not part.material.emissive_srgb


# --------------------------------------------------------------------------- transforms

TRANSFORM_A = {"offset": [0.3, -0.15], "rotation": 0.4, "scale": [1.5, 0.75]}
TRANSFORM_B = {"offset": [-0.2, 0.45], "rotation": -1.1, "scale": [0.8, 1.3]}


def test_transform_matrix_is_the_specifications():
    """The specification's example: offset (0, 1), rotation pi/2, scale (0.5, 0.5) maps
    glTF UV (1, 0) to (0, 0.5) (T R S applied to (u, v, 1))."""
    m = gltf_transform({"offset": [0, 1], "rotation": math.pi / 2, "scale": [0.5, 0.5]})
    assert np.allclose(m @ [1.0, 0.0, 1.0], [0.0, 0.5, 1.0])
    from viewer.geometry.gltfextras import transform_matrix

    for ext in (TRANSFORM_A, TRANSFORM_B, {}):
        assert np.allclose(transform_matrix(ext), gltf_transform(ext))


@pytest.mark.gpu
@pytest.mark.parametrize("shading", SHADINGS)
def test_texture_transform_on_base_and_emissive(renderer, tmp_path, shading):
    """KHR_texture_transform on the base colour texture and another on the emissive map:
    each map sampled at its own transformed UV (nearest: texel for texel)."""
    tex, glow = checker(), checker(8, 4, seed=5)
    ext_a = {"KHR_texture_transform": TRANSFORM_A}
    ext_b = {"KHR_texture_transform": {**TRANSFORM_B, "texCoord": 0}}
    mat = {
        "pbrMetallicRoughness": {
            **pbr(),
            "baseColorTexture": {"index": "base", "extensions": ext_a},
        },
        "emissiveFactor": [0.3, 0.3, 0.3],
        "emissiveTexture": {"index": "glow", "extensions": ext_b},
    }
    path = write_grid_glb(tmp_path / "g.glb", mat, {"base": tex, "glow": glow})
    img = render(renderer, path, shading, "nearest", output="srgb")
    uv = pixel_uv(shading)
    ua, ub = transformed(uv, TRANSFORM_A), transformed(uv, TRANSFORM_B)
    T = sample(tex, ua, "nearest", srgb=True)[..., :3]
    E, ok_e = emitted(glow, shading, "nearest", (0.3,) * 3, srgb=True, uv=ub)
    _, inside = expected_grid(tex, shading, "linear")
    ok = inside & ok_e & ~near_texel_edge(tex, ua)
    check(img, T + E, ok, output="srgb", min_share=0.25 if shading == "flat" else 0.5)
    plain_glb = write_grid_glb(tmp_path / "p.glb", {"pbrMetallicRoughness": pbr()}, {"base": tex})
    plain = render(renderer, plain_glb, shading, "nearest", output="srgb")
    assert (np.abs(img - plain).max(axis=2) > 8).mean() > 0.5  # it moved the texels


def test_texture_at_texcoord_1_is_left_out(tmp_path, caplog):
    """Only TEXCOORD_0 is read: a map at texCoord 1 (its own or the transform's) is not
    drawn, with one warning naming it."""
    ext = {"KHR_texture_transform": {"scale": [2.0, 2.0], "texCoord": 1}}
    mat = {
        "pbrMetallicRoughness": pbr(),
        "emissiveFactor": [1.0, 1.0, 1.0],
        "emissiveTexture": {"index": "glow", "extensions": ext},
    }
    images = {"base": checker(), "glow": checker(8, 4, seed=5)}
    with caplog.at_level(logging.WARNING):
        geo = load_geometry(write_grid_glb(tmp_path / "g.glb", mat, images, texcoords=2))
    fm = geo.parts[0].material
    assert fm.emissive_texture is None and fm.texture is not None
    assert any("emissiveTexture reads TEXCOORD_1" in r.getMessage() for r in caplog.records)


def test_unnamed_material_keeps_its_transform(tmp_path):
    """trimesh keeps no material index or name here: the material is matched to its JSON by
    what it has (textures, factors), and its transform is the one on v-up UVs."""
    ext = {"KHR_texture_transform": TRANSFORM_A}
    mat = {
        "pbrMetallicRoughness": {**pbr(), "baseColorTexture": {"index": "base", "extensions": ext}}
    }
    path = write_grid_glb(tmp_path / "g.glb", mat, {"base": checker()})
    fm = load_geometry(path).parts[0].material
    M = np.array(fm.texture_transform).reshape(2, 3)
    uv = np.array([[0.1, 0.2], [0.7, 0.4], [-0.3, 1.2]])
    assert np.allclose(uv @ M[:, :2].T + M[:, 2], transformed(uv, TRANSFORM_A))
    j = json.loads(path.read_bytes()[20 : 20 + struct.unpack_from("<I", path.read_bytes(), 12)[0]])
    assert "name" not in j["materials"][0]


def test_json_material_by_name_or_by_content():
    """The JSON material of a trimesh material: by its unique name, else by what it has;
    materials alike in that but not in their transforms match none."""
    from types import SimpleNamespace

    from viewer.geometry.gltfextras import has_extras, json_material

    ext = {"extensions": {"KHR_texture_transform": TRANSFORM_A}}
    a = {"name": "a", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0, **ext}}}
    b = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}, "emissiveFactor": [1, 0, 0]}
    c = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 1, **ext}}}
    mats = [a, b, c]
    tex = object()
    as_trimesh = SimpleNamespace  # what json_material reads of trimesh's PBRMaterial
    assert json_material(as_trimesh(name="a"), mats) is a
    plain = as_trimesh(name=None, baseColorTexture=tex, emissiveFactor=None)
    assert json_material(plain, mats) is c  # b has another emissiveFactor
    red = as_trimesh(name=None, baseColorTexture=tex, emissiveFactor=np.array([1.0, 0, 0]))
    assert json_material(red, mats) is b
    d = {"pbrMetallicRoughness": {"baseColorTexture": {"index": 2}}}  # like c, untransformed
    assert json_material(plain, [*mats, d]) is None and has_extras(mats)
    assert not has_extras([b, d])


def test_malformed_extras_are_ignored():
    """Wrong types and absurd values in the extensions: no transform, strength 1, no error."""
    from viewer.geometry.gltfextras import emissive_strength, texture_info

    bad = [
        {"emissiveTexture": {"index": 0, "extensions": []}, "extensions": 5},
        {"emissiveTexture": {"index": 0, "texCoord": True, "extensions": {
            "KHR_texture_transform": {"offset": "x", "scale": [1e300, 1], "rotation": None}}}},
        {"emissiveTexture": 3, "extensions": {"KHR_materials_emissive_strength": {
            "emissiveStrength": float("nan")}}},
        {"pbrMetallicRoughness": 7},
    ]  # fmt: skip
    for m in bad:
        assert texture_info(m, "emissiveTexture") == (None, 0)
        assert texture_info(m, "baseColorTexture") == (None, 0)
        assert emissive_strength(m) == 1.0
