"""Per-part materials (issue #14, section 1): each glTF primitive, OBJ `usemtl` group and
scene-graph instance is drawn with its own file material, mapped to the lecture's terms as
viewer/geometry/materials.py and docs/materials.md say. Pixels are read back at each part's
projected centre under an orthographic camera and compared with a numpy evaluation of the
model (never with an image the viewer made); real files: CesiumMilkTruck.glb, simple_pole.glb.
"""

from __future__ import annotations

import json
import logging
import struct
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES

from viewer.geometry.mesh import load_geometry
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

TRUCK = MESHES / "CesiumMilkTruck.glb"
POLE = MESHES / "simple_pole.glb"
# ka = 1, kd = ks = 0 and no lights: the pixel is Ie + Ca * Ia exactly (the simplest probe).
AMBIENT_ONLY = Material(ka=1.0, kd=0.0, ks=0.0)


# --------------------------------------------------------------------------- the model


def encode(c):
    """The sRGB transfer function (IEC 61966-2-1), linear 0..1 -> encoded 0..1."""
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def pixel(I, output: str) -> np.ndarray:
    """The pixel the viewer must write for the model's value I."""
    c = np.clip(np.asarray(I, np.float64), 0.0, 1.0)
    return np.round(255.0 * (encode(c) if output == "srgb" else c))


def lecture(N, L, V, Ie, ka, Ca, Ia, kd, Cd, ks, Cs, n, Ii):
    """I = Ie + ka Ca Ia + Ii (kd Cd max(N.L, 0) + ks Cs max(V.R, 0)^n), one light."""
    N, L, V = (np.asarray(x, float) / np.linalg.norm(x) for x in (N, L, V))
    ndl = float(N @ L)
    I = np.asarray(Ie, float) + ka * np.asarray(Ca) * np.asarray(Ia)
    if ndl > 0:
        R = 2 * ndl * N - L
        I = I + np.asarray(Ii) * (kd * np.asarray(Cd) * ndl)
        I = I + np.asarray(Ii) * ks * np.asarray(Cs) * max(float(V @ R), 0.0) ** n
    return I


# --------------------------------------------------------------------------- scenes


def ortho(width: int, height: int, view_height: float) -> Camera:
    return Camera(
        eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), projection="orthographic", height=view_height
    )


def probe(img: np.ndarray, x: float, y: float, view_height: float) -> np.ndarray:
    """The pixel whose area holds world (x, y) under `ortho` (row 0 at the top)."""
    h, w = img.shape[:2]
    view_width = view_height * w / h
    col = int(np.floor((x / view_width + 0.5) * w))
    row = int(np.floor((0.5 - y / view_height) * h))
    return img[row, col, :3].astype(int)


def scene(
    specs,
    shading: str = "flat",
    size=(120, 40),
    view_height: float = 2.0,
    lights=(),
    output: str = "linear",
    ambient=(1.0, 1.0, 1.0),
) -> Scene:
    return Scene(
        meshes=tuple(specs),
        camera=ortho(*size, view_height),
        ambient=ambient,
        lights=tuple(lights),
        render=Render(
            shading=shading,
            width=size[0],
            height=size[1],
            samples=0,
            output=output,
            texture_filter="nearest",
        ),
    )


# --------------------------------------------------------------------------- generated files

# (x centre, baseColorFactor (k/255: trimesh keeps it as 8 bits), emissive, metallic, rough)
BOXES = [
    (-1.8, (51, 102, 204, 255), None, 0.0, 1.0),
    (-0.6, (204, 51, 25, 255), None, 1.0, 0.5),
    (0.6, (25, 178, 76, 255), (0.2, 0.0, 0.1), 0.0, 0.7),
]
INSTANCE = (1.8, 0.25, 0.5)  # box 0 used again by a second node: translate x, y, scale


def boxes_glb(path: Path) -> Path:
    """Three boxes of side 0.8 (front faces at z = 0.4), each its own material, and a second
    node that instances box 0 at INSTANCE (translated and scaled)."""
    import trimesh
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    sc = trimesh.Scene()
    for k, (x, color, emissive, metallic, rough) in enumerate(BOXES):
        b = trimesh.creation.box((0.8, 0.8, 0.8))
        m = PBRMaterial(
            name=f"m{k}",
            baseColorFactor=color,
            emissiveFactor=emissive,
            metallicFactor=metallic,
            roughnessFactor=rough,
        )
        b.visual = TextureVisuals(uv=np.zeros((len(b.vertices), 2)), material=m)
        T = np.eye(4)
        T[0, 3] = x
        sc.add_geometry(b, geom_name=f"box{k}", node_name=f"node{k}", transform=T)
    x, y, s = INSTANCE
    T = np.diag([s, s, s, 1.0])
    T[:2, 3] = x, y
    sc.graph.update(frame_to="again", frame_from=sc.graph.base_frame, matrix=T, geometry="box0")
    path.write_bytes(sc.export(file_type="glb"))
    return path


def glb_json(path: Path) -> tuple[dict, bytes]:
    data = path.read_bytes()
    n = struct.unpack_from("<I", data, 12)[0]
    j = json.loads(data[20 : 20 + n])
    rest = data[20 + n :]
    m = struct.unpack_from("<I", rest, 0)[0]
    return j, rest[8 : 8 + m]


def write_glb(path: Path, j: dict, binary: bytes) -> Path:
    js = json.dumps(j).encode()
    js += b" " * (-len(js) % 4)
    binary += b"\0" * (-len(binary) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    body += struct.pack("<II", len(binary), 0x004E4942) + binary
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
    return path


def test_generated_glb_has_the_instance_and_materials(tmp_path):
    """The fixture is what the tests below assume: 4 nodes, 3 meshes, 3 materials."""
    j, _ = glb_json(boxes_glb(tmp_path / "boxes.glb"))
    meshes = [n["mesh"] for n in j["nodes"] if "mesh" in n]
    assert len(meshes) == 4 and len(set(meshes)) == 3 and len(j["materials"]) == 3


def test_gltf_material_mapping_in_the_lectures_terms(tmp_path):
    """Cd = Ca = baseColorFactor, Ie = emissiveFactor, Cs = mix(1, base, metallic),
    ks = (1 - roughness)^2, n = 2 / roughness^4 - 2 clamped to 1..1024 (docs/materials.md)."""
    geo = load_geometry(boxes_glb(tmp_path / "boxes.glb"))
    assert len(geo.parts) == 4  # every primitive of every node: the instance too
    by_name = {p.material.name: p.material for p in geo.parts}
    assert sorted(by_name) == ["m0", "m1", "m2"]
    for k, (_x, color, emissive, metallic, rough) in enumerate(BOXES):
        fm = by_name[f"m{k}"]
        base = np.array(color[:3]) / 255
        assert np.allclose(fm.diffuse, base, atol=1e-12)
        assert fm.ambient is None  # Ca follows Cd
        assert np.allclose(fm.specular, (1 - metallic) + metallic * base, atol=1e-12)
        assert fm.ks == pytest.approx((1 - rough) ** 2)
        assert fm.n == pytest.approx(min(max(2 / rough**4 - 2, 1.0), 1024.0))
        assert (fm.emission is None) == (emissive is None)
        if emissive is not None:
            assert np.allclose(fm.emission, emissive)
    # The scene graph's transforms and instancing kept: the instance's nodes are box 0's,
    # scaled and moved (x, y, s = INSTANCE).
    x, y, s = INSTANCE
    counts = sorted(p.count for p in geo.parts)
    assert counts == [12, 12, 12, 12]
    lo, hi = geo.bounds
    assert np.allclose(lo, [-2.2, -0.4, -0.4]) and np.allclose(hi, [x + 0.4 * s, y + 0.4 * s, 0.4])


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_glb_parts_have_their_own_colours(renderer, tmp_path, output, shading):
    """ka = 1, kd = ks = 0, no lights: each box's pixel is Ie + Cd * Ia (its own factor),
    the instance's is box 0's, in linear and in sRGB output."""
    path = boxes_glb(tmp_path / "boxes.glb")
    Ia = (0.9, 1.0, 0.6)
    img = renderer.render(
        scene([MeshSpec(path, material=AMBIENT_ONLY)], shading, (240, 80), 2.0, (), output, Ia)
    )
    for x, color, emissive, _m, _r in BOXES:
        I = np.array(color[:3]) / 255 * Ia + (emissive or 0.0)
        assert np.abs(probe(img, x, 0.0, 2.0) - pixel(I, output)).max() <= 1, x
    x, y, _s = INSTANCE
    I0 = np.array(BOXES[0][1][:3]) / 255 * Ia
    assert np.abs(probe(img, x, y, 2.0) - pixel(I0, output)).max() <= 1
    assert probe(img, x, -0.25, 2.0).max() == 0  # below the scaled instance: background


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_glb_specular_from_metallic_roughness(renderer, tmp_path, shading):
    """Under a light: Cd from baseColorFactor with the scene's ka, kd (kd not scaled by
    metallic); Cs, ks, n from metallic and roughness."""
    path = boxes_glb(tmp_path / "boxes.glb")
    mat = Material(ka=0.2, kd=0.6)  # ks, n: the file's (roughness); the user gave neither
    d = np.array([-0.15, -0.1, -1.0])  # travel direction: L = -d, near V for a highlight
    Ii = (0.9, 0.9, 0.9)
    img = renderer.render(
        scene(
            [MeshSpec(path, material=mat)],
            shading,
            (240, 80),
            2.0,
            [Light("directional", tuple(d), Ii)],
        )
    )
    for x, color, emissive, metallic, rough in BOXES:
        base = np.array(color[:3]) / 255
        ks = (1 - rough) ** 2
        n = min(max(2 / rough**4 - 2, 1.0), 1024.0)
        Cs = (1 - metallic) + metallic * base
        I = lecture(
            (0, 0, 1),
            -d,
            (0, 0, 1),
            emissive or 0.0,
            0.2,
            base,
            (1, 1, 1),
            0.6,
            base,
            ks,
            Cs,
            n,
            Ii,
        )
        assert np.abs(probe(img, x, 0.0, 2.0) - pixel(I, "linear")).max() <= 1, (x, I)


@pytest.mark.gpu
def test_file_colors_false_gives_the_scenes_material_everywhere(renderer, tmp_path):
    path = boxes_glb(tmp_path / "boxes.glb")
    mat = Material(ka=1.0, kd=0.0, ks=0.0, ambient_color=(0.3, 0.5, 0.7), file_colors=False)
    img = renderer.render(scene([MeshSpec(path, material=mat)], "flat", (240, 80)))
    want = pixel((0.3, 0.5, 0.7), "linear")
    for x, *_ in BOXES:  # the emissive box too: its Ie is the file's
        assert np.abs(probe(img, x, 0.0, 2.0) - want).max() <= 1, x


@pytest.mark.gpu
def test_gltf_base_color_factor_is_not_quantised(renderer, tmp_path):
    """A dark linear factor (0.002, in sRGB's linear segment) keeps its value: sRGB output
    pixel round(255 * 12.92 * 0.002) = 7, not the encoding of the nearest 8-bit step."""
    j, binary = glb_json(boxes_glb(tmp_path / "boxes.glb"))
    for m in j["materials"]:
        m["pbrMetallicRoughness"]["baseColorFactor"] = [0.002, 0.05, 0.3, 1.0]
        m.pop("emissiveFactor", None)
    path = write_glb(tmp_path / "dark.glb", j, binary)
    img = renderer.render(
        scene([MeshSpec(path, material=AMBIENT_ONLY)], "flat", (240, 80), output="srgb")
    )
    assert np.abs(probe(img, BOXES[0][0], 0.0, 2.0) - pixel((0.002, 0.05, 0.3), "srgb")).max() <= 1


@pytest.mark.gpu
def test_gltf_mask_on_an_untextured_part_keeps_or_drops_it_whole(renderer, tmp_path):
    """alphaMode MASK without a texture: a part whose factor alpha is below the cutoff is not
    drawn at all; at or above it, the whole part is drawn (opaque)."""
    j, binary = glb_json(boxes_glb(tmp_path / "boxes.glb"))
    alphas = [0.2, 0.5, 0.9]  # below, at, above the 0.5 cutoff
    for m, a in zip(j["materials"], alphas, strict=False):
        m["pbrMetallicRoughness"]["baseColorFactor"][3] = a
        m["alphaMode"], m["alphaCutoff"] = "MASK", 0.5
    path = write_glb(tmp_path / "mask.glb", j, binary)
    img = renderer.render(scene([MeshSpec(path, material=AMBIENT_ONLY)], "flat", (240, 80)))
    for (x, *_), a in zip(BOXES, alphas, strict=True):
        drawn = probe(img, x, 0.0, 2.0).max() > 0
        assert drawn == (a >= 0.5), (x, a)


MTL = """\
newmtl warm
Ka 0.6 0.1 0.1
Kd 0.8 0.2 0.1
Ks 0.5 0.5 0.5
Ns 16
Ke 0.1 0.0 0.2

newmtl cool
Ka 0.1 0.2 0.7
Kd 0.1 0.3 0.9
Ks 0.2 0.4 0.6
Ns 5
Ke 0.0 0.05 0.0
"""
# name, quad x range: two quads in z = 0 facing +z
GROUPS = [("warm", (-1.4, -0.2), 0.6), ("cool", (0.2, 1.4), 0.6)]
MTL_VALUES = {
    "warm": dict(
        Ka=(0.6, 0.1, 0.1), Kd=(0.8, 0.2, 0.1), Ks=(0.5,) * 3, Ns=16.0, Ke=(0.1, 0.0, 0.2)
    ),
    "cool": dict(
        Ka=(0.1, 0.2, 0.7), Kd=(0.1, 0.3, 0.9), Ks=(0.2, 0.4, 0.6), Ns=5.0, Ke=(0.0, 0.05, 0.0)
    ),
}


def two_group_obj(folder: Path) -> Path:
    (folder / "two.mtl").write_text(MTL)
    lines = ["mtllib two.mtl"]
    for k, (name, (x0, x1), _) in enumerate(GROUPS):
        lines += [f"v {x0} -0.6 0", f"v {x1} -0.6 0", f"v {x1} 0.6 0", f"v {x0} 0.6 0"]
        lines += [f"usemtl {name}", f"f {4 * k + 1} {4 * k + 2} {4 * k + 3} {4 * k + 4}"]
    path = folder / "two.obj"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_obj_usemtl_groups_are_parts_with_the_mtl_values(tmp_path):
    geo = load_geometry(two_group_obj(tmp_path))
    got = {p.material.name: p.material for p in geo.parts}
    assert sorted(got) == ["cool", "warm"]
    for name, v in MTL_VALUES.items():
        fm = got[name]
        assert np.allclose(fm.ambient, v["Ka"]) and np.allclose(fm.diffuse, v["Kd"])
        assert np.allclose(fm.specular, v["Ks"]) and fm.n == v["Ns"]
        assert np.allclose(fm.emission, v["Ke"])
        assert fm.ks is None  # ks stays the scene's coefficient


@pytest.mark.gpu
@pytest.mark.parametrize("output", ["linear", "srgb"])
def test_obj_groups_ambient_probe(renderer, tmp_path, output):
    """ka = 1, kd = ks = 0, no lights: Ke + Ka * Ia per group."""
    Ia = (0.5, 1.0, 0.8)
    img = renderer.render(
        scene(
            [MeshSpec(two_group_obj(tmp_path), material=AMBIENT_ONLY)],
            "flat",
            (150, 50),
            2.0,
            (),
            output,
            Ia,
        )
    )
    for name, (x0, x1), _ in GROUPS:
        v = MTL_VALUES[name]
        I = np.array(v["Ke"]) + np.array(v["Ka"]) * Ia
        assert np.abs(probe(img, (x0 + x1) / 2, 0.0, 2.0) - pixel(I, output)).max() <= 1, name


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_obj_groups_lit(renderer, tmp_path, shading):
    """The whole model per group: Ke + ka Ka Ia + Ii (kd Kd N.L + ks Ks max(V.R, 0)^Ns),
    with ka, kd, ks the scene's (n is the file's Ns: the user did not give it)."""
    mat = Material(ka=0.3, kd=0.6, ks=0.7)
    d = np.array([0.2, -0.3, -1.0])
    Ii = (1.0, 0.9, 0.8)
    img = renderer.render(
        scene(
            [MeshSpec(two_group_obj(tmp_path), material=mat)],
            shading,
            (150, 50),
            2.0,
            [Light("directional", tuple(d), Ii)],
        )
    )
    for name, (x0, x1), _ in GROUPS:
        v = MTL_VALUES[name]
        I = lecture(
            (0, 0, 1),
            -d,
            (0, 0, 1),
            v["Ke"],
            0.3,
            v["Ka"],
            (1, 1, 1),
            0.6,
            v["Kd"],
            0.7,
            v["Ks"],
            v["Ns"],
            Ii,
        )
        assert np.abs(probe(img, (x0 + x1) / 2, 0.0, 2.0) - pixel(I, "linear")).max() <= 1, name


# --------------------------------------------------------------------------- real files


def _quat(q) -> np.ndarray:
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _local(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], float).reshape(4, 4).T  # column-major
    m = np.eye(4)
    m[:3, :3] = _quat(node.get("rotation", (0, 0, 0, 1))) @ np.diag(node.get("scale", (1, 1, 1)))
    m[:3, 3] = node.get("translation", (0, 0, 0))
    return m


def _accessor(j: dict, binary: bytes, k: int) -> np.ndarray:
    a = j["accessors"][k]
    view = j["bufferViews"][a["bufferView"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a["type"]]
    dtype = {5126: "<f4", 5125: "<u4", 5123: "<u2", 5121: "u1"}[a["componentType"]]
    item = np.dtype(dtype).itemsize * width
    stride = view.get("byteStride", item)
    start = view.get("byteOffset", 0) + a.get("byteOffset", 0)
    raw = np.frombuffer(binary, np.uint8, a["count"] * stride - (stride - item), start)
    rows = np.lib.stride_tricks.as_strided(raw, (a["count"], item), (stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(a["count"], width).astype(np.float64)


def gltf_instances(path: Path) -> list[dict]:
    """Each (node, primitive) of a GLB's default scene, read by hand from its JSON and binary
    chunk: world positions and unit normals, UVs, its material's JSON."""
    j, binary = glb_json(path)
    out = []

    def walk(k: int, parent: np.ndarray) -> None:
        node = j["nodes"][k]
        m = parent @ _local(node)
        if "mesh" in node:
            for prim in j["meshes"][node["mesh"]]["primitives"]:
                at = prim["attributes"]
                pos = _accessor(j, binary, at["POSITION"]) @ m[:3, :3].T + m[:3, 3]
                nrm = _accessor(j, binary, at["NORMAL"]) @ np.linalg.inv(m[:3, :3])
                nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
                uv = _accessor(j, binary, at["TEXCOORD_0"]) if "TEXCOORD_0" in at else None
                cells = _accessor(j, binary, prim["indices"]).astype(np.int64).reshape(-1, 3)
                material = j["materials"][prim["material"]] if "material" in prim else {}
                out.append(dict(pos=pos, normal=nrm, uv=uv, cells=cells, material=material))
        for c in node.get("children", ()):
            walk(c, m)

    for k in j["scenes"][j.get("scene", 0)]["nodes"]:
        walk(k, np.eye(4))
    return out


def glb_texture(path: Path, material: dict) -> np.ndarray | None:
    """The material's baseColorTexture as (H, W, 4) uint8, row 0 at the top (PIL decodes)."""
    import io

    from PIL import Image

    ref = material.get("pbrMetallicRoughness", {}).get("baseColorTexture")
    if ref is None:
        return None
    j, binary = glb_json(path)
    view = j["bufferViews"][j["images"][j["textures"][ref["index"]]["source"]]["bufferView"]]
    start = view.get("byteOffset", 0)
    data = binary[start : start + view["byteLength"]]
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGBA"))


def test_truck_keeps_its_parts_and_materials():
    geo = load_geometry(TRUCK)
    inst = gltf_instances(TRUCK)
    assert len(inst) == 5  # 3 primitives of the body, the wheels' mesh at two nodes
    assert len(geo.parts) == 5
    assert len({id(p.material) for p in geo.parts}) == 4  # truck, glass, window_trim, wheels
    names = sorted(p.material.name for p in geo.parts)
    assert names == sorted(i["material"]["name"] for i in inst)
    textured = [p for p in geo.parts if p.material.has_texture]
    assert len(textured) == 3  # the body and both wheels
    # Untextured parts: their baseColorFactor, as the file's JSON writes it (not trimesh's bytes)
    for p in geo.parts:
        if not p.material.has_texture:
            want = next(i for i in inst if i["material"]["name"] == p.material.name)
            f = want["material"]["pbrMetallicRoughness"]["baseColorFactor"][:3]
            assert np.allclose(p.material.diffuse, f, rtol=0, atol=1e-12), p.material.name


def assert_file_normals(path: Path, normals: str, caplog) -> None:
    """Every node carries the file's normal (node transforms applied: n' = M^-T n, unit),
    matched by (position, normal) against a hand-read of the GLB, and not the computed ones."""
    with caplog.at_level(logging.WARNING, logger="viewer"):
        geo = load_geometry(path, normals=normals)
    assert not [r for r in caplog.records if "no normals" in r.getMessage()]
    inst = gltf_instances(path)
    pos = np.concatenate([i["pos"] for i in inst])
    nrm = np.concatenate([i["normal"] for i in inst])
    assert len(geo.nodes) == len(pos)  # nothing merged away
    assert geo.with_node_normals() is geo  # the file's normals: nothing split
    got = geo.normals()
    assert geo._node_normals is got

    def key(p, n):
        return np.round(np.hstack([p, n]) * 1e4).astype(np.int64)

    want = {tuple(r) for r in key(pos, nrm)}
    have = [tuple(r) for r in key(geo.nodes, got)]
    missing = sum(r not in want for r in have)
    assert missing <= len(have) // 1000, missing  # rounding at a boundary: a few at most
    node = load_geometry(path, normals="node").normals()
    assert np.abs(node - got).max() > 0.1


@pytest.mark.parametrize("normals", ["auto", "file"])
def test_truck_uses_the_files_normals(normals, caplog):
    """normals = "auto" and "file" on CesiumMilkTruck.glb (rotated, instanced wheels)."""
    assert_file_normals(TRUCK, normals, caplog)


def test_file_normals_under_a_non_uniform_scale_and_a_mirror(tmp_path, caplog):
    """A box's own normals (not its node normals) at a node scaled (2, 0.5, 1) and
    at one mirrored in x: n' = M^-T n, normalised."""
    import trimesh

    box = trimesh.creation.box((1.0, 1.0, 1.0))
    rng = np.random.default_rng(0)
    normals = box.vertices + rng.normal(0, 0.3, box.vertices.shape)  # not the node normals
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    mesh = trimesh.Trimesh(box.vertices, box.faces, vertex_normals=normals, process=False)
    sc = trimesh.Scene()
    sc.add_geometry(mesh, geom_name="s", node_name="a", transform=np.diag([2.0, 0.5, 1.0, 1.0]))
    T = np.diag([-1.0, 1.0, 1.0, 1.0])
    T[0, 3] = 5.0
    sc.graph.update(frame_to="b", frame_from=sc.graph.base_frame, matrix=T, geometry="s")
    path = tmp_path / "scaled.glb"
    path.write_bytes(sc.export(file_type="glb", include_normals=True))
    assert len(gltf_instances(path)) == 2
    assert_file_normals(path, "file", caplog)


@pytest.mark.gpu
def test_truck_is_not_one_colour(renderer):
    """Side view, ambient only: body, glass, trim and wheels keep their own colours."""
    img = renderer.render(
        Scene(
            meshes=(MeshSpec(TRUCK, material=AMBIENT_ONLY),),
            camera=Camera(eye=(0, 1, 10), target=(0, 1, 0), projection="orthographic", height=4.0),
            lights=(),
            render=Render(shading="flat", width=200, height=120, samples=0, output="linear"),
        )
    )
    covered = img.max(axis=2) > 0
    assert covered.mean() > 0.2
    colours = np.unique(img[covered].astype(np.int64) @ [1 << 16, 1 << 8, 1])
    assert len(colours) > 20  # textured body and wheels, not the default red
    red = np.array([204, 77, 51])
    assert (np.abs(img[covered].astype(int) - red).max(axis=1) <= 2).mean() < 0.01


def _warnings(caplog, path: Path) -> list[str]:
    with caplog.at_level(logging.WARNING, logger="viewer"):
        load_geometry(path)
    return [r.getMessage() for r in caplog.records]


def test_no_texture_warning_without_textures(caplog):
    assert not [m for m in _warnings(caplog, POLE) if "texture" in m]


def test_truck_warns_of_no_base_colour_textures(caplog):
    lines = [m for m in _warnings(caplog, TRUCK) if "texture" in m]
    assert not [m for m in lines if "base colour" in m.split("(")[0] or "baseColor" in m]
    assert len(lines) <= 1


@pytest.mark.gpu
def test_mtl_without_ka_takes_ca_from_kd(renderer, tmp_path):
    """An MTL with Kd alone: Ca follows Cd (as in glTF), so ka = 1 shows Kd * Ia."""
    path = two_group_obj(tmp_path)
    text = "\n".join(ln for ln in MTL.splitlines() if not ln.startswith(("Ka", "Ke")))
    (tmp_path / "two.mtl").write_text(text + "\n")
    img = renderer.render(
        scene([MeshSpec(path, material=AMBIENT_ONLY)], "flat", (150, 50), 2.0, (), "linear")
    )
    for name, (x0, x1), _ in GROUPS:
        want = pixel(MTL_VALUES[name]["Kd"], "linear")
        assert np.abs(probe(img, (x0 + x1) / 2, 0.0, 2.0) - want).max() <= 1, name


def test_maps_not_drawn_are_named_in_one_warning(tmp_path, caplog):
    """A glTF normal map is not drawn: one warning line says so (and no other texture
    warning); a material with only a base colour texture gets none."""
    import trimesh
    from PIL import Image
    from trimesh.visual import TextureVisuals
    from trimesh.visual.material import PBRMaterial

    image = Image.new("RGB", (4, 4), (128, 128, 255))
    for name, kw, want in (
        ("normal.glb", dict(normalTexture=image), ["normal"]),
        ("base.glb", dict(baseColorTexture=image), []),
    ):
        b = trimesh.creation.box((1, 1, 1))
        b.visual = TextureVisuals(uv=np.zeros((len(b.vertices), 2)), material=PBRMaterial(**kw))
        path = tmp_path / name
        path.write_bytes(trimesh.Scene(b).export(file_type="glb"))
        caplog.clear()
        lines = [m for m in _warnings(caplog, path) if "texture" in m]
        assert len(lines) == len(want), lines
        for w, line in zip(want, lines, strict=True):
            assert f"{w} textures are not drawn" in line and "\n" not in line
