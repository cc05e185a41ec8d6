"""Poses and up axes (#24, sections 4 and 5): glTF skins in their bind pose and morph targets
at their default weights (against a numpy linear blend skinning written here), COLLADA's
up_axis and STL's +Z up, skinned COLLADA's bind-shape geometry, percent-encoded glTF URIs,
Draco. Every file is written by the test; the expected numbers are computed here."""

from __future__ import annotations

import base64
import json
import math
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from viewer.errors import MeshError
from viewer.geometry.readers import read_mesh
from viewer.rendering.upright import world_up
from viewer.scene import spec as sc

# --------------------------------------------------------------------------- a glTF writer


class Gltf:
    """A tiny glTF 2.0 writer: accessors from numpy arrays into one buffer."""

    TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}
    CT = {np.dtype("f4"): 5126, np.dtype("u1"): 5121, np.dtype("u2"): 5123, np.dtype("u4"): 5125}

    def __init__(self) -> None:
        self.blob = bytearray()
        self.tree: dict = {"asset": {"version": "2.0"}, "accessors": [], "bufferViews": []}

    def view(self, data: bytes) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.tree["bufferViews"].append(
            {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        )
        self.blob += data
        return len(self.tree["bufferViews"]) - 1

    def add(self, a: np.ndarray, **extra) -> int:
        a = np.ascontiguousarray(a)
        n = 1 if a.ndim == 1 else a.shape[1]
        acc = {
            "bufferView": self.view(a.tobytes()),
            "componentType": self.CT[a.dtype],
            "count": len(a),
            "type": self.TYPES[n],
            **extra,
        }
        if n == 3 and a.dtype == np.float32:
            acc["min"], acc["max"] = a.min(0).tolist(), a.max(0).tolist()
        self.tree["accessors"].append(acc)
        return len(self.tree["accessors"]) - 1

    def write(self, path: Path, bin_name: str | None = None) -> Path:
        """A .gltf with an external buffer `bin_name` (written beside it as named, or with its
        decoded name when the URI is percent-encoded), a .gltf with a data: URI, or a .glb."""
        tree = json.loads(json.dumps(self.tree))
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        tree["buffers"] = [{"byteLength": len(blob)}]
        if path.suffix == ".glb":
            js = json.dumps(tree).encode()
            js += b" " * (-len(js) % 4)
            body = struct.pack("<II", len(js), 0x4E4F534A) + js
            body += struct.pack("<II", len(blob), 0x004E4942) + blob
            path.write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body)
            return path
        if bin_name is None:
            tree["buffers"][0]["uri"] = "data:application/octet-stream;base64," + (
                base64.b64encode(blob).decode()
            )
        else:
            tree["buffers"][0]["uri"] = bin_name
        path.write_text(json.dumps(tree))
        return path


def _box(lo, hi) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """24 nodes (4 a face, outward normals), 12 cells, counter-clockwise from outside."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    nodes, normals, cells = [], [], []
    for axis in range(3):
        for side in (0, 1):
            n = np.zeros(3)
            n[axis] = 1.0 if side else -1.0
            u, v = (axis + 1) % 3, (axis + 2) % 3
            quad = []
            for a, b in ((0, 0), (1, 0), (1, 1), (0, 1)):
                p = np.where(np.arange(3) == axis, hi if side else lo, 0.0)
                p[u] = (lo, hi)[a][u]
                p[v] = (lo, hi)[b][v]
                quad.append(p)
            k = len(nodes)
            nodes += quad
            normals += [n] * 4
            tri = [(k, k + 1, k + 2), (k, k + 2, k + 3)]
            if not side:
                tri = [(a, c, b) for a, b, c in tri]
            cells += tri
    return np.array(nodes), np.array(normals), np.array(cells)


def _quat(axis, deg) -> list[float]:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = math.radians(deg) / 2
    return [*(a * math.sin(h)).tolist(), math.cos(h)]


def _rot(axis, deg) -> np.ndarray:
    """4x4 rotation by Rodrigues' formula (independent of the quaternion the file stores)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = math.radians(deg)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * k @ k
    return m


def _trans(t) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = t
    return m


# --------------------------------------------------------------------------- glTF skins


def _skinned_figure(tmp_path: Path, suffix: str = ".gltf") -> tuple[Path, dict]:
    """A tall box (a figure standing along +Y, 0..2) under a root rotated -90 degrees about X
    (an exporter's Z-up to Y-up turn), skinned to two joints: the hips (the root's child, at
    rest where it was bound) and the chest (at y = 1, bent 30 degrees about Z at rest). The
    mesh node has a transform of its own (turned and moved), which the spec says to ignore."""
    nodes, normals, cells = _box((-0.25, 0.0, -0.25), (0.25, 2.0, 0.25))
    w_chest = np.clip(nodes[:, 1] - 0.5, 0.0, 1.0)  # 0 below y = 0.5, 1 above 1.5
    weights = np.c_[1.0 - w_chest, w_chest, np.zeros((len(nodes), 2))]
    joints = np.tile(np.array([0, 1, 0, 0], np.uint16), (len(nodes), 1))
    root_m = _rot((1, 0, 0), -90)
    hips_bind, chest_local = np.eye(4), _trans((0, 1, 0)) @ _rot((0, 0, 1), 30)
    # Bound with the chest straight: its inverse bind matrix is the inverse of its world
    # matrix then (root * hips * translate(0, 1, 0)).
    ibm = np.stack(
        [
            np.linalg.inv(root_m @ hips_bind),
            np.linalg.inv(root_m @ hips_bind @ _trans((0, 1, 0))),
        ]
    )
    g = Gltf()
    attrs = {
        "POSITION": g.add(nodes.astype(np.float32)),
        "NORMAL": g.add(normals.astype(np.float32)),
        "JOINTS_0": g.add(joints),
        "WEIGHTS_0": g.add(weights.astype(np.float32)),
    }
    ind = g.add(cells.astype(np.uint32).reshape(-1))
    inv = g.add(ibm.transpose(0, 2, 1).reshape(2, 16).astype(np.float32))
    g.tree.update(
        meshes=[{"primitives": [{"attributes": attrs, "indices": ind}]}],
        skins=[{"joints": [2, 3], "inverseBindMatrices": inv}],
        nodes=[
            {"name": "root", "rotation": _quat((1, 0, 0), -90), "children": [1, 2]},
            {
                "name": "body",
                "mesh": 0,
                "skin": 0,
                "rotation": _quat((0, 1, 0), 70),
                "translation": [5.0, 0.0, 3.0],
            },
            {"name": "hips", "children": [3]},
            {"name": "chest", "translation": [0, 1, 0], "rotation": _quat((0, 0, 1), 30)},
        ],
        scenes=[{"nodes": [0]}],
        scene=0,
    )
    path = g.write(tmp_path / f"figure{suffix}")
    # The numpy model: joint world matrices at rest, times the inverse bind matrices.
    mats = np.stack([root_m @ hips_bind, root_m @ hips_bind @ chest_local]) @ ibm
    blend = weights[:, 0, None, None] * mats[0] + weights[:, 1, None, None] * mats[1]
    want = np.einsum("nij,nj->ni", blend, np.c_[nodes, np.ones(len(nodes))])[:, :3]
    want_n = np.einsum("nij,nj->ni", np.linalg.inv(blend[:, :3, :3]).transpose(0, 2, 1), normals)
    want_n /= np.linalg.norm(want_n, axis=1, keepdims=True)
    return path, {"nodes": want, "normals": want_n, "cells": cells, "rest": nodes}


@pytest.mark.parametrize("suffix", [".gltf", ".glb"])
def test_skinned_gltf_is_drawn_in_its_bind_pose(tmp_path, suffix):
    path, want = _skinned_figure(tmp_path, suffix)
    raw = read_mesh(path)
    assert raw.nodes.shape == want["nodes"].shape
    np.testing.assert_allclose(raw.nodes, want["nodes"], atol=1e-5)
    np.testing.assert_array_equal(raw.cells, want["cells"])
    n = raw.file_normals / np.linalg.norm(raw.file_normals, axis=1, keepdims=True)
    np.testing.assert_allclose(n, want["normals"], atol=1e-5)
    # It stands: the hips' part is where it was modelled (+Y up), not turned by the root or
    # by the mesh node's own transform; the chest bends at y = 1.
    low = want["rest"][:, 1] <= 0.5
    np.testing.assert_allclose(raw.nodes[low], want["rest"][low], atol=1e-5)
    ext = raw.nodes.max(0) - raw.nodes.min(0)
    assert ext[1] > 1.8 and ext[2] < 1.0  # tall along +Y; not lying along Z


def test_skin_weights_need_joints(tmp_path):
    path, _ = _skinned_figure(tmp_path)
    tree = json.loads(path.read_text())
    del tree["meshes"][0]["primitives"][0]["attributes"]["JOINTS_0"]
    path.write_text(json.dumps(tree))
    with pytest.raises(MeshError, match="figure.gltf: cannot pose its skins.*JOINTS_0"):
        read_mesh(path)


@pytest.mark.gpu
def test_skinned_figure_renders_standing(tmp_path):
    import viewer

    path, want = _skinned_figure(tmp_path)
    img = np.asarray(viewer.render(path, size=(160, 160), samples=0, background=(0, 0, 0)))
    rows, cols = np.nonzero(img[..., :3].max(axis=2) > 0)
    tall, wide = np.ptp(rows) + 1, np.ptp(cols) + 1
    assert tall > 1.8 * wide, (tall, wide)  # standing in the default (+Y up) view


# --------------------------------------------------------------------------- morph targets


def _morph_file(tmp_path: Path) -> tuple[Path, dict]:
    nodes, normals, cells = _box((0, 0, 0), (1, 1, 1))
    rng = np.random.default_rng(24)
    d_pos = [rng.normal(0, 0.2, nodes.shape), np.zeros(nodes.shape)]
    d_pos[1][nodes[:, 1] > 0.5] = (0.0, 0.7, 0.0)  # the second target raises the top
    d_nrm = [rng.normal(0, 0.1, nodes.shape), np.zeros(nodes.shape)]
    g = Gltf()
    attrs = {"POSITION": g.add(nodes.astype(np.float32)), "NORMAL": g.add(normals.astype("f4"))}
    targets = [
        {"POSITION": g.add(d_pos[0].astype("f4")), "NORMAL": g.add(d_nrm[0].astype("f4"))},
        {"POSITION": None},
    ]
    # The second target as a sparse accessor (only the raised nodes are stored).
    top = np.nonzero(nodes[:, 1] > 0.5)[0].astype(np.uint32)
    ix = g.view(top.tobytes())
    vals = g.view(d_pos[1][top].astype("f4").tobytes())
    g.tree["accessors"].append(
        {
            "componentType": 5126,
            "count": len(nodes),
            "type": "VEC3",
            "sparse": {
                "count": len(top),
                "indices": {"bufferView": ix, "componentType": 5125},
                "values": {"bufferView": vals},
            },
        }
    )
    targets[1]["POSITION"] = len(g.tree["accessors"]) - 1
    ind = g.add(cells.astype(np.uint32).reshape(-1))
    weights = [0.5, 0.25]
    g.tree.update(
        meshes=[
            {
                "primitives": [{"attributes": attrs, "indices": ind, "targets": targets}],
                "weights": weights,
            }
        ],
        nodes=[{"mesh": 0}, {"mesh": 0, "weights": [0.0, 1.0], "translation": [3, 0, 0]}],
        scenes=[{"nodes": [0, 1]}],
    )
    path = g.write(tmp_path / "morph.gltf", "morph.bin")
    (tmp_path / "morph.bin").write_bytes(bytes(g.blob))
    a = nodes + weights[0] * d_pos[0] + weights[1] * d_pos[1]
    b = nodes + d_pos[1] + (3, 0, 0)  # the node's own weights replace the mesh's
    na = normals + weights[0] * d_nrm[0]
    return path, {"nodes": np.r_[a, b], "normals": np.r_[na, normals]}


def test_morph_targets_at_their_default_weights(tmp_path):
    path, want = _morph_file(tmp_path)
    raw = read_mesh(path)
    # The two instances in either order (trimesh walks the scene graph its own way).
    order = [0, 1] if raw.nodes[:24, 0].mean() < 2.0 else [1, 0]
    idx = np.r_[[np.arange(24) + 24 * k for k in order]].reshape(-1)
    np.testing.assert_allclose(raw.nodes[idx], want["nodes"], atol=1e-5)
    unit = want["normals"] / np.linalg.norm(want["normals"], axis=1, keepdims=True)
    got = raw.file_normals / np.linalg.norm(raw.file_normals, axis=1, keepdims=True)
    np.testing.assert_allclose(got[idx], unit, atol=1e-5)


# --------------------------------------------------------------------------- URIs


def _box_gltf() -> tuple[Gltf, np.ndarray]:
    """A 1 x 2 x 3 box as one glTF primitive, one node, one scene; and its nodes."""
    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    g = Gltf()
    attrs = {"POSITION": g.add(nodes.astype(np.float32))}
    ind = g.add(cells.astype(np.uint32).reshape(-1))
    g.tree.update(
        meshes=[{"primitives": [{"attributes": attrs, "indices": ind}]}],
        nodes=[{"mesh": 0}],
        scenes=[{"nodes": [0]}],
    )
    return g, nodes


@pytest.mark.parametrize(
    "uri, on_disk", [("my%20data.bin", "my data.bin"), ("bufs%2Fg.bin", "bufs/g.bin")]
)
def test_percent_encoded_buffer_uri_is_decoded(tmp_path, uri, on_disk):
    g, nodes = _box_gltf()
    path = g.write(tmp_path / "enc.gltf", uri)
    (tmp_path / on_disk).parent.mkdir(exist_ok=True)
    (tmp_path / on_disk).write_bytes(bytes(g.blob))
    raw = read_mesh(path)
    np.testing.assert_allclose(raw.nodes, nodes)


@pytest.mark.parametrize(
    "uri, on_disk", [("textures%2Fgrass.png", "textures/grass.png"), ("my%20tex.png", "my tex.png")]
)
def test_percent_encoded_image_uri_is_the_texture(tmp_path, uri, on_disk):
    from PIL import Image

    texels = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 0]]], np.uint8)
    (tmp_path / on_disk).parent.mkdir(exist_ok=True)
    Image.fromarray(texels).save(tmp_path / on_disk)
    nodes = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
    g = Gltf()
    attrs = {"POSITION": g.add(nodes), "TEXCOORD_0": g.add(uv)}
    ind = g.add(np.array([0, 1, 2, 0, 2, 3], np.uint32))
    g.tree.update(
        meshes=[{"primitives": [{"attributes": attrs, "indices": ind, "material": 0}]}],
        materials=[{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        textures=[{"source": 0}],
        images=[{"uri": uri}],
        nodes=[{"mesh": 0}],
        scenes=[{"nodes": [0]}],
    )
    raw = read_mesh(g.write(tmp_path / "tex.gltf"))
    tex = raw.part_materials[0].texture
    assert tex is not None
    got = np.asarray(tex)[..., :3].reshape(-1, 3).round().astype(int)
    # The texels as written, whatever row order the material keeps them in.
    assert sorted(map(tuple, got.tolist())) == sorted(map(tuple, texels.reshape(-1, 3).tolist()))


@pytest.mark.parametrize("uri", ["..%2Fg.bin", "%2E%2E/g.bin", "%2Ftmp%2Fg.bin", "g%00.bin"])
def test_percent_encoded_escape_is_still_refused(tmp_path, uri):
    g, nodes = _box_gltf()
    inner = tmp_path / "in"
    inner.mkdir()
    path = g.write(inner / "esc.gltf", uri)
    (tmp_path / "g.bin").write_bytes(bytes(g.blob))  # outside the mesh's folder
    with pytest.raises(MeshError, match="needs side files that were not read") as e:
        read_mesh(path)
    assert "\n" not in str(e.value)


# --------------------------------------------------------------------------- Draco


def _draco_glb(tmp_path: Path, nodes: np.ndarray, cells: np.ndarray) -> Path:
    """A GLB whose one primitive is Draco-compressed (KHR_draco_mesh_compression), as
    exporters write it: placeholder accessors without a bufferView, the blob in a view."""
    import DracoPy

    blob = DracoPy.encode(nodes, cells, preserve_order=True, quantization_bits=16)
    g = Gltf()
    view = g.view(blob)
    lo, hi = nodes.min(0).tolist(), nodes.max(0).tolist()
    g.tree["accessors"] = [
        {"componentType": 5126, "count": len(nodes), "type": "VEC3", "min": lo, "max": hi},
        {"componentType": 5125, "count": cells.size, "type": "SCALAR"},
    ]
    ext = {"KHR_draco_mesh_compression": {"bufferView": view, "attributes": {"POSITION": 0}}}
    g.tree.update(
        extensionsUsed=["KHR_draco_mesh_compression"],
        extensionsRequired=["KHR_draco_mesh_compression"],
        meshes=[{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "extensions": ext}]}],
        nodes=[{"mesh": 0}],
        scenes=[{"nodes": [0]}],
    )
    return g.write(tmp_path / "draco.glb")


def _draco_box() -> tuple[np.ndarray, np.ndarray]:
    nodes, _, cells = _box((-1.0, 0.0, -0.5), (1.0, 3.0, 0.5))
    return nodes.astype(np.float32), cells.astype(np.uint32)


def test_draco_round_trip(tmp_path):
    pytest.importorskip("DracoPy", reason="the draco extra (pip install 'viewer[draco]')")
    nodes, cells = _draco_box()
    raw = read_mesh(_draco_glb(tmp_path, nodes, cells))
    step = float((nodes.max(0) - nodes.min(0)).max()) / (2**16 - 1)  # 16-bit quantization
    np.testing.assert_allclose(raw.nodes, nodes, atol=step)
    np.testing.assert_array_equal(raw.cells, cells)


def test_draco_without_dracopy_is_one_line(tmp_path, monkeypatch):
    pytest.importorskip("DracoPy", reason="writing the file needs it")
    nodes, cells = _draco_box()
    path = _draco_glb(tmp_path, nodes, cells)
    monkeypatch.setitem(sys.modules, "DracoPy", None)  # import DracoPy raises ImportError
    with pytest.raises(MeshError) as e:
        read_mesh(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(str(path))
    assert "Draco" in msg and "pip install 'viewer[draco]'" in msg


def test_draco_without_dracopy_exits_2_without_a_png(tmp_path):
    pytest.importorskip("DracoPy", reason="writing the file needs it")
    import subprocess

    path = _draco_glb(tmp_path, *_draco_box())
    out = tmp_path / "d.png"
    code = (
        "import sys; sys.modules['DracoPy'] = None; from viewer.cli import main; "
        f"sys.exit(main(['shot', {str(path)!r}, '-o', {str(out)!r}]))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr and "viewer[draco]" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and not out.exists()


# --------------------------------------------------------------------------- COLLADA

_DAE_GEOMETRY = """<geometry id="box-mesh"><mesh>
<source id="box-pos"><float_array id="box-pos-a" count="{n3}">{pos}</float_array>
<technique_common><accessor source="#box-pos-a" count="{n}" stride="3">
<param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
</accessor></technique_common></source>
<vertices id="box-v"><input semantic="POSITION" source="#box-pos"/></vertices>
<triangles count="{m}"><input semantic="VERTEX" source="#box-v" offset="0"/><p>{tri}</p>
</triangles></mesh></geometry>"""


def _dae(
    path: Path, nodes: np.ndarray, cells: np.ndarray, up: str | None, instance: str, extra=""
) -> Path:
    geometry = _DAE_GEOMETRY.format(
        n3=nodes.size,
        n=len(nodes),
        m=len(cells),
        pos=" ".join(f"{x:.9g}" for x in nodes.reshape(-1)),
        tri=" ".join(str(int(i)) for i in cells.reshape(-1)),
    )
    up_axis = f"<up_axis>{up}</up_axis>" if up else ""
    path.write_text(
        '<?xml version="1.0" encoding="utf-8"?>\n'
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">\n'
        f'<asset><unit name="meter" meter="1"/>{up_axis}</asset>\n'
        f"<library_geometries>{geometry}</library_geometries>\n{extra}"
        '<library_visual_scenes><visual_scene id="s">'
        f"{instance}</visual_scene></library_visual_scenes>"
        '<scene><instance_visual_scene url="#s"/></scene></COLLADA>\n'
    )
    return path


_PLAIN = '<node id="n"><instance_geometry url="#box-mesh"/></node>'


@pytest.mark.parametrize(
    "up, want", [("Z_UP", (0.0, 0.0, 1.0)), ("X_UP", (1.0, 0.0, 0.0)), ("Y_UP", (0.0, 1.0, 0.0))]
)
def test_collada_up_axis_is_the_default_up(tmp_path, up, want):
    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    path = _dae(tmp_path / "a.dae", nodes, cells, up, _PLAIN)
    assert world_up(sc.Camera(), [path]).up == want
    # A user's up wins; a file without an up_axis is Y up (COLLADA's default).
    given = sc.Camera(up=(0.0, 1.0, 0.0), up_from="given")
    assert world_up(given, [path]).up == (0.0, 1.0, 0.0)
    plain = _dae(tmp_path / "b.dae", nodes, cells, None, _PLAIN)
    assert world_up(sc.Camera(), [plain]).up == (0.0, 1.0, 0.0)
    # Rewritten with another axis: the file's new up (the cache keys on mtime and size).
    _dae(tmp_path / "a.dae", nodes, cells, "X_UP" if up != "X_UP" else "Z_UP", _PLAIN)
    assert world_up(sc.Camera(), [path]).up != want


def test_collada_nested_asset_is_not_the_root_up(tmp_path):
    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    inner = '<node id="n"><asset><up_axis>X_UP</up_axis></asset>'
    inner += '<instance_geometry url="#box-mesh"/></node>'
    path = _dae(tmp_path / "a.dae", nodes, cells, "Z_UP", inner)
    assert world_up(sc.Camera(), [path]).up == (0.0, 0.0, 1.0)


@pytest.mark.gpu
def test_z_up_collada_default_render_is_up_z(tmp_path):
    import viewer

    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    path = _dae(tmp_path / "z.dae", nodes, cells, "Z_UP", _PLAIN)
    kw = {"size": (120, 90), "samples": 0}
    default = np.asarray(viewer.render(path, **kw))
    np.testing.assert_array_equal(
        default, np.asarray(viewer.render(path, up=(0.0, 0.0, 1.0), **kw))
    )
    assert not np.array_equal(default, np.asarray(viewer.render(path, up=(0.0, 1.0, 0.0), **kw)))
    # The same through the command line: `viewer shot z.dae` and `viewer shot z.dae --up z`.
    import subprocess

    from PIL import Image

    pictures = []
    for extra in ([], ["--up", "z"], ["--up", "y"]):
        out = tmp_path / f"z{len(pictures)}.png"
        cmd = [sys.executable, "-m", "viewer", "shot", str(path), "-o", str(out)]
        cmd += ["--size", "120x90", "--samples", "0", *extra]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
        pictures.append(np.asarray(Image.open(out))[..., :3])
    np.testing.assert_array_equal(pictures[0], pictures[1])
    assert not np.array_equal(pictures[0], pictures[2])


def _controller(bsm: np.ndarray, skin: bool = True) -> str:
    """A controller (a skin with one joint, or a morph) whose source is the box mesh."""
    rows = " ".join(f"{x:.9g}" for x in bsm.reshape(-1))  # COLLADA matrices are row-major
    if not skin:
        return (
            '<library_controllers><controller id="c"><morph source="#box-mesh" method="NORMALIZED">'
            "</morph></controller></library_controllers>\n"
        )
    return (
        '<library_controllers><controller id="c"><skin source="#box-mesh">'
        f"<bind_shape_matrix>{rows}</bind_shape_matrix>"
        '<source id="j"><Name_array id="j-a" count="1">bone</Name_array></source>'
        "</skin></controller></library_controllers>\n"
    )


def _instance_controller(node_matrix: np.ndarray) -> str:
    rows = " ".join(f"{x:.9g}" for x in node_matrix.reshape(-1))
    return (
        '<node id="bone" sid="bone" type="JOINT"/>'
        f'<node id="body"><matrix>{rows}</matrix><instance_controller url="#c">'
        "<skeleton>#bone</skeleton></instance_controller></node>"
    )


def test_skinned_collada_is_its_bind_shape(tmp_path):
    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    bsm = _trans((0.5, -1.0, 2.0)) @ _rot((0, 0, 1), 90) @ np.diag([2.0, 1.0, 0.5, 1.0])
    place = _trans((10.0, 0.0, 0.0))
    path = _dae(
        tmp_path / "skin.dae", nodes, cells, None, _instance_controller(place), _controller(bsm)
    )
    raw = read_mesh(path)
    want = np.c_[nodes, np.ones(len(nodes))] @ (place @ bsm).T
    # trimesh gives each cell its own three nodes: compare the cells' corner positions.
    np.testing.assert_allclose(raw.nodes[raw.cells], want[cells][:, :, :3], atol=1e-6)


def test_morph_controller_draws_its_base_mesh(tmp_path):
    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    path = _dae(
        tmp_path / "m.dae",
        nodes,
        cells,
        None,
        _instance_controller(np.eye(4)),
        _controller(np.eye(4), skin=False),
    )
    raw = read_mesh(path)
    np.testing.assert_allclose(raw.nodes[raw.cells], nodes[cells], atol=1e-6)


@pytest.mark.gpu
@pytest.mark.parametrize("uri", ["..%2Foutside%2Fsecret.bin", "%2E%2E/outside/secret.bin"])
def test_percent_encoded_escape_opens_nothing_outside(tmp_path, uri):
    """The hostile suite's watch (an audit hook and strace in a child `viewer shot`): a glTF
    whose buffer URI decodes to `../outside/secret.bin` is refused, one line, no PNG, and
    nothing under outside/ is opened."""
    from test_hostile_files import _assert_nothing_outside, shot

    world = {"outside": tmp_path / "outside", "mesh": tmp_path / "mesh", "root": tmp_path}
    world["outside"].mkdir()
    world["mesh"].mkdir()
    g, nodes = _box_gltf()
    path = g.write(world["mesh"] / "esc.gltf", uri)
    (world["outside"] / "secret.bin").write_bytes(bytes(g.blob))
    rc, err, opened, out = shot(world, str(path))
    assert rc == 2 and len(err) == 1 and "needs side files" in err[0], err
    assert not out.exists()
    _assert_nothing_outside(world, opened)


@pytest.mark.gpu
def test_stl_default_is_z_up(tmp_path):
    """An STL is drawn Z-up by default (slicers' and CAD exports' convention); --up y for the
    rest."""
    import trimesh

    import viewer

    path = tmp_path / "part.stl"
    trimesh.creation.box((1.0, 2.0, 3.0)).export(path)
    kw = {"size": (120, 90), "samples": 0}
    default = np.asarray(viewer.render(path, **kw))
    np.testing.assert_array_equal(
        default, np.asarray(viewer.render(path, up=(0.0, 0.0, 1.0), **kw))
    )
    assert not np.array_equal(default, np.asarray(viewer.render(path, up=(0.0, 1.0, 0.0), **kw)))
    # Standing on its bed: the 3-unit z extent is the picture's height.
    rows, cols = np.nonzero(default.max(axis=2) > 0)
    assert np.ptp(rows) > 1.5 * np.ptp(cols)  # measured 85 by 47 px (Y up: 85 by 71)


def test_draco_with_a_trimesh_that_cannot_decode_it(tmp_path, monkeypatch):
    pytest.importorskip("DracoPy", reason="writing the file needs it")
    from trimesh.exchange.gltf import extensions

    path = _draco_glb(tmp_path, *_draco_box())
    monkeypatch.delattr(extensions, "draco_decode")  # an older trimesh: no Draco handler
    with pytest.raises(MeshError, match="Draco-compressed.*a trimesh that decodes Draco"):
        read_mesh(path)


def test_draco_compressed_skinned_figure_is_posed(tmp_path):
    """POSITION and NORMAL in a Draco blob, JOINTS_0/WEIGHTS_0 as plain accessors (the
    extension allows both): decoded, skinned, and drawn as the numpy model says."""
    DracoPy = pytest.importorskip("DracoPy", reason="the draco extra")
    path, want = _skinned_figure(tmp_path, ".gltf")
    tree = json.loads(path.read_text())
    prim = tree["meshes"][0]["primitives"][0]
    nodes, normals, cells = _box((-0.25, 0.0, -0.25), (0.25, 2.0, 0.25))  # the figure's
    blob = DracoPy.encode(
        nodes.astype(np.float32),
        cells.astype(np.uint32),
        preserve_order=True,
        quantization_bits=16,
        normals=normals.astype(np.float64),
        normal_quantization_bits=16,
    )
    ids = {a["attribute_type"]: a["unique_id"] for a in DracoPy.decode(blob).attributes}
    raw = base64.b64decode(tree["buffers"][0]["uri"].split(",", 1)[1])
    offset = len(raw) + (-len(raw) % 4)
    raw = raw + b"\0" * (offset - len(raw)) + blob
    tree["buffers"][0] = {
        "byteLength": len(raw),
        "uri": "data:application/octet-stream;base64," + base64.b64encode(raw).decode(),
    }
    tree["bufferViews"].append({"buffer": 0, "byteOffset": offset, "byteLength": len(blob)})
    for name in ("POSITION", "NORMAL"):
        tree["accessors"][prim["attributes"][name]].pop("bufferView")
    tree["accessors"][prim["indices"]].pop("bufferView")
    prim["extensions"] = {
        "KHR_draco_mesh_compression": {
            "bufferView": len(tree["bufferViews"]) - 1,
            "attributes": {
                "POSITION": ids[DracoPy.AttributeType.POSITION],
                "NORMAL": ids[DracoPy.AttributeType.NORMAL],
            },
        }
    }
    tree["extensionsUsed"] = tree["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    path.write_text(json.dumps(tree))
    got = read_mesh(path)
    np.testing.assert_allclose(got.nodes, want["nodes"], atol=1e-3)  # 16-bit quantized
    np.testing.assert_array_equal(got.cells, cells)
    n = got.file_normals / np.linalg.norm(got.file_normals, axis=1, keepdims=True)
    np.testing.assert_allclose(n, want["normals"], atol=1e-3)
