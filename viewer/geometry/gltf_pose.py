"""glTF poses trimesh does not apply, applied before trimesh reads the file: morph targets at
their default weights and skins in their bind pose, so that what trimesh gets is a static
glTF that draws as the specification says the file looks.

- Morph targets (glTF 2.0, 3.7.2.2): POSITION and NORMAL of a primitive plus the sum of each
  target's deltas times its weight; the weights are the node's `weights`, else the mesh's.
- Skins (3.7.3): a skinned vertex is sum_k w_k * (world(joint_k) * inverseBindMatrix_k) * v
  over its JOINTS_n/WEIGHTS_n sets (linear blend skinning, on the CPU, once per load); normals
  by the inverse transpose of the same blended matrix. The skinned mesh node's own transform
  is ignored, as the specification requires: the posed mesh is placed at the scene's root.
- Draco (`KHR_draco_mesh_compression`): trimesh decodes it through DracoPy (the `draco` extra);
  without DracoPy trimesh leaves zeros, so a file that uses it is refused in one line here. A
  Draco primitive that needs posing is decoded here (DracoPy) and written back uncompressed.

The file is rewritten only where it needs it (new accessors in one more buffer, a `data:`
URI); every other byte, material and texture stays as trimesh would read it. Buffers are read
through the one side-file resolver (sidefiles.py).
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import MeshError
from viewer.files import describe

if TYPE_CHECKING:
    from viewer.geometry.gltfcheck import GltfJson
    from viewer.geometry.sidefiles import SideFiles

DRACO = "KHR_draco_mesh_compression"
_GLB_MAGIC = 0x46546C67
_JSON, _BIN = 0x4E4F534A, 0x004E4942
_TYPES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_COMPONENTS = {5120: "i1", 5121: "u1", 5122: "i2", 5123: "u2", 5125: "u4", 5126: "f4"}
# normalized integers -> [0, 1] or [-1, 1] (glTF 2.0, 3.11 "Animations", the same rule)
_NORMALIZE = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_BLOCK = 1 << 15  # vertices skinned at a time
# An accessor without a bufferView (zeros, or sparse) holds no bytes of its own: its size is
# bounded here, not by a buffer: 1 << 24 components (128 MiB as float64; 5.6M VEC3 nodes).
_MAX_BUFFERLESS = 1 << 24


def glb_binary(data: bytes) -> bytes | None:
    """A GLB's BIN chunk (None if it has none); its JSON is gltfcheck.gltf_json's."""
    if len(data) < 20 or struct.unpack_from("<I", data, 0)[0] != _GLB_MAGIC:
        raise ValueError("not a GLB (bad magic)")
    length, kind = struct.unpack_from("<II", data, 12)
    if kind != _JSON or 20 + length > len(data):
        raise ValueError("the GLB's first chunk is not its JSON")
    at = 20 + length
    binary = None
    if at + 8 <= len(data):
        blen, bkind = struct.unpack_from("<II", data, at)
        if bkind == _BIN:
            binary = data[at + 8 : at + 8 + blen]
    return binary


def _join_glb(tree: dict, binary: bytes | None) -> bytes:
    js = json.dumps(tree, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    chunks = struct.pack("<II", len(js), _JSON) + js
    if binary is not None:
        b = binary + b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<II", len(b), _BIN) + b
    return struct.pack("<III", _GLB_MAGIC, 2, 12 + len(chunks)) + chunks


def uses_draco(tree: dict) -> bool:
    """Whether any primitive is Draco-compressed (or the file says it needs Draco)."""
    if DRACO in (tree.get("extensionsRequired") or []):
        return True
    for m in tree.get("meshes") or []:
        for p in (m or {}).get("primitives") or []:
            if DRACO in ((p or {}).get("extensions") or {}):
                return True
    return False


def check_draco(tree: dict, path: Path) -> None:
    """Refuse, in one line, a Draco file that cannot be decoded here (no DracoPy, or a trimesh
    without the decoder): trimesh would draw zeros."""
    if not uses_draco(tree):
        return
    try:
        import DracoPy  # noqa: F401
        from trimesh.exchange.gltf import extensions

        if not hasattr(extensions, "draco_decode"):
            raise ImportError("trimesh")
    except ImportError as e:
        how = (
            "a trimesh that decodes Draco: pip install -U trimesh"
            if str(e) == "trimesh"
            else "DracoPy: pip install 'viewer[draco]'"
        )
        raise MeshError(
            f"{describe(path)}: its meshes are Draco-compressed (KHR_draco_mesh_compression); "
            f"decoding them needs {how}"
        ) from None


class _Buffers:
    """The file's buffers, read when first needed (GLB chunk, data: URI or side file)."""

    def __init__(self, tree: dict, binary: bytes | None, side: SideFiles) -> None:
        self.tree, self.binary, self.side = tree, binary, side
        self.cache: dict[int, bytes] = {}
        # accessor index -> its values as Draco decoded them (placeholders have no bytes)
        self.decoded: dict[int, np.ndarray] = {}

    def __getitem__(self, i: int) -> bytes:
        if i not in self.cache:
            b = self.tree["buffers"][i]
            uri = b.get("uri")
            if uri is None:
                if self.binary is None:
                    raise ValueError(f"buffer {i} has no data")
                self.cache[i] = self.binary
            elif uri.startswith("data:"):
                self.cache[i] = base64.b64decode(uri[uri.index(",") + 1 :])
            else:
                try:
                    self.cache[i] = self.side.get(uri)
                except KeyError:
                    raise MeshError(
                        f"{describe(self.side.mesh)}: needs side files that were not read: "
                        f"{self.side.summary()}; keep them in the mesh file's folder, or allow "
                        "theirs with --side-files DIR"
                    ) from None
        return self.cache[i]


def _view_bytes(tree: dict, bufs: _Buffers, view: int) -> tuple[bytes, int, int | None]:
    v = tree["bufferViews"][view]
    data = bufs[int(v["buffer"])]
    start, length = int(v.get("byteOffset", 0)), int(v["byteLength"])
    if start < 0 or length < 0 or start + length > len(data):
        raise ValueError(f"bufferView {view} lies outside its buffer")
    return data, start, v.get("byteStride")


def _strided(
    data: bytes, start: int, end: int, stride: int | None, count: int, dt: np.dtype, n: int
) -> np.ndarray:
    item = dt.itemsize * n
    step = int(stride) if stride else item
    if count == 0:
        return np.zeros((0, n), dt)
    if step < item or start + step * (count - 1) + item > end:
        raise ValueError("an accessor reads past its bufferView")
    if step == item:
        return np.frombuffer(data, dt, count * n, start).reshape(count, n)
    raw = np.frombuffer(data, np.uint8, step * (count - 1) + item, start)
    rows = np.lib.stride_tricks.as_strided(raw, (count, item), (step, 1))
    return np.ascontiguousarray(rows).view(dt).reshape(count, n)


def accessor(tree: dict, bufs: _Buffers, index: int) -> np.ndarray:
    """An accessor as float64 (count, components), normalized integers mapped to [0, 1] or
    [-1, 1], sparse substitutions applied; bounds checked against its bufferView."""
    a = tree["accessors"][index]
    ct, n, count = int(a["componentType"]), _TYPES[a["type"]], int(a["count"])
    if count < 0 or (count * n > _MAX_BUFFERLESS and "bufferView" not in a):
        raise ValueError(f"accessor {index} has {count} elements")
    dt = np.dtype(_COMPONENTS[ct]).newbyteorder("<")
    if index in bufs.decoded:
        out = bufs.decoded[index].astype(np.float64).reshape(len(bufs.decoded[index]), -1)
        if out.shape != (count, n):
            raise ValueError(f"accessor {index}: Draco decoded {out.shape}, not {(count, n)}")
    elif "bufferView" in a:
        data, start, stride = _view_bytes(tree, bufs, int(a["bufferView"]))
        view_end = start + int(tree["bufferViews"][int(a["bufferView"])]["byteLength"])
        out = _strided(data, start + int(a.get("byteOffset", 0)), view_end, stride, count, dt, n)
        out = out.astype(np.float64)
    else:
        out = np.zeros((count, n))
    sparse = a.get("sparse") if index not in bufs.decoded else None
    if sparse:
        k = int(sparse["count"])
        ix, vals = sparse["indices"], sparse["values"]
        idt = np.dtype(_COMPONENTS[int(ix["componentType"])]).newbyteorder("<")
        data, start, _ = _view_bytes(tree, bufs, int(ix["bufferView"]))
        s = start + int(ix.get("byteOffset", 0))
        where = _strided(data, s, len(data), None, k, idt, 1).reshape(-1).astype(np.int64)
        data, start, _ = _view_bytes(tree, bufs, int(vals["bufferView"]))
        s = start + int(vals.get("byteOffset", 0))
        got = _strided(data, s, len(data), None, k, dt, n).astype(np.float64)
        if k and (where.min() < 0 or where.max() >= count):
            raise ValueError(f"accessor {index}: sparse indices out of range")
        out[where] = got
    if a.get("normalized") and ct in _NORMALIZE:
        out = np.maximum(out / _NORMALIZE[ct], -1.0)
    return out


def _local(node: dict) -> np.ndarray:
    """A node's local matrix: `matrix` (column-major), else T * R * S."""
    if "matrix" in node:
        return np.array(node["matrix"], np.float64).reshape(4, 4).T
    m = np.eye(4)
    x, y, z, w = (float(c) for c in node.get("rotation", (0.0, 0.0, 0.0, 1.0)))
    q = np.array([x, y, z, w])
    nq = float(q @ q)
    if nq > 0:
        x, y, z, w = q / np.sqrt(nq)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, :3] = m[:3, :3] * np.asarray(node.get("scale", (1.0, 1.0, 1.0)), np.float64)
    m[:3, 3] = np.asarray(node.get("translation", (0.0, 0.0, 0.0)), np.float64)
    return m


def world_matrices(tree: dict) -> list[np.ndarray]:
    """Every node's world matrix (its parents' matrices times its own); a node in no tree is
    its own root. A cycle or a second parent is a malformed file."""
    nodes = tree.get("nodes") or []
    parent: dict[int, int] = {}
    for i, n in enumerate(nodes):
        for c in n.get("children") or []:
            c = int(c)
            if c in parent or c == i or not 0 <= c < len(nodes):
                raise ValueError(f"node {c} has two parents or is out of range")
            parent[c] = i
    out: list[np.ndarray | None] = [None] * len(nodes)
    for i in range(len(nodes)):
        chain: list[int] = []
        j: int | None = i
        while j is not None and out[j] is None:
            chain.append(j)
            if len(chain) > len(nodes):
                raise ValueError("the node hierarchy has a cycle")
            j = parent.get(j)
        m = np.eye(4) if j is None else out[j]
        for k in reversed(chain):
            m = m @ _local(nodes[k])
            out[k] = m
    return out  # type: ignore[return-value]


def _scene_nodes(tree: dict) -> list[int]:
    """Nodes of the default scene (what trimesh draws), depth first."""
    scenes = tree.get("scenes") or []
    if not scenes:
        return []
    roots = scenes[int(tree.get("scene", 0))].get("nodes") or []
    nodes, seen, stack = tree.get("nodes") or [], set(), [int(r) for r in roots][::-1]
    out = []
    while stack:
        i = stack.pop()
        if i in seen or not 0 <= i < len(nodes):
            continue
        seen.add(i)
        out.append(i)
        stack.extend(int(c) for c in reversed(nodes[i].get("children") or []))
    return out


def _morphed(
    tree: dict, bufs: _Buffers, prim: dict, weights: list
) -> tuple[np.ndarray, np.ndarray | None]:
    attrs = prim["attributes"]
    pos = accessor(tree, bufs, int(attrs["POSITION"]))
    nrm = accessor(tree, bufs, int(attrs["NORMAL"])) if "NORMAL" in attrs else None
    for t, w in zip(prim.get("targets") or [], weights, strict=False):
        w = float(w)
        if w == 0.0:
            continue
        if "POSITION" in t:
            pos = pos + w * accessor(tree, bufs, int(t["POSITION"]))
        if nrm is not None and "NORMAL" in t:
            nrm = nrm + w * accessor(tree, bufs, int(t["NORMAL"]))
    return pos, nrm


def _joint_sets(tree: dict, bufs: _Buffers, attrs: dict) -> list[tuple[np.ndarray, np.ndarray]]:
    sets, k = [], 0
    while f"JOINTS_{k}" in attrs and f"WEIGHTS_{k}" in attrs:
        j = accessor(tree, bufs, int(attrs[f"JOINTS_{k}"]))
        w = accessor(tree, bufs, int(attrs[f"WEIGHTS_{k}"]))
        sets.append((j.astype(np.int64), w))
        k += 1
    if not sets:
        raise ValueError("a skinned primitive without JOINTS_0 and WEIGHTS_0")
    return sets


def skin_matrices(tree: dict, bufs: _Buffers, skin: dict, world: list) -> np.ndarray:
    """(J, 4, 4): world(joint_j) @ inverseBindMatrix_j for each joint of the skin."""
    joints = [int(j) for j in skin["joints"]]
    if "inverseBindMatrices" in skin:
        ibm = accessor(tree, bufs, int(skin["inverseBindMatrices"]))
        if ibm.shape != (len(joints), 16):
            raise ValueError("inverseBindMatrices do not match the joints")
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)  # column-major
    else:
        ibm = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
    return np.stack([world[j] for j in joints]) @ ibm if joints else np.zeros((0, 4, 4))


def skinned(
    pos: np.ndarray, nrm: np.ndarray | None, sets: list, mats: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """Linear blend skinning: each vertex by sum_k w_k * mats[j_k] (weights as the file gives
    them; the specification has them sum to 1); normals by the blend's inverse transpose.
    In blocks of vertices, so the per-vertex matrices stay a few MiB."""
    for j, w in sets:
        if len(j) != len(pos) or len(w) != len(pos) or j.shape != w.shape:
            raise ValueError("JOINTS/WEIGHTS do not match POSITION")
        if j.size and (j.min() < 0 or j.max() >= len(mats)):
            raise ValueError("a joint index is out of range of the skin")
    out = np.empty_like(pos)
    normals = None if nrm is None else np.empty_like(nrm)
    for a in range(0, len(pos), _BLOCK):
        b = min(a + _BLOCK, len(pos))
        blend = np.zeros((b - a, 3, 4))
        for j, w in sets:
            for c in range(j.shape[1]):
                blend += w[a:b, c, None, None] * mats[j[a:b, c], :3, :]
        out[a:b] = np.einsum("nij,nj->ni", blend[:, :, :3], pos[a:b]) + blend[:, :, 3]
        if normals is not None:
            assert nrm is not None  # normals is made only from nrm
            lin = blend[:, :, :3]
            ok = np.abs(np.linalg.det(lin)) > 1e-300
            inv_t = np.zeros_like(lin)
            inv_t[ok] = np.linalg.inv(lin[ok]).transpose(0, 2, 1)
            n = np.einsum("nij,nj->ni", inv_t, nrm[a:b])
            length = np.linalg.norm(n, axis=1, keepdims=True)
            normals[a:b] = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    return out, normals


def _needs_pose(tree: dict) -> bool:
    nodes = tree.get("nodes") or []
    meshes = tree.get("meshes") or []
    for n in nodes:
        if "mesh" not in n:
            continue
        if "skin" in n:
            return True
        m = int(n["mesh"])
        if not 0 <= m < len(meshes):
            continue
        weights = n.get("weights", meshes[m].get("weights")) or []
        if any(float(w) != 0.0 for w in weights) and any(
            p.get("targets") for p in meshes[m].get("primitives") or []
        ):
            return True
    return False


def _decode_draco(tree: dict, bufs: _Buffers, prim: dict) -> None:
    """A Draco primitive's attributes and indices decoded (DracoPy; check_draco made sure it
    is there) into `bufs.decoded`, by the accessors that stand for them."""
    import DracoPy

    ext = prim["extensions"][DRACO]
    data, start, _ = _view_bytes(tree, bufs, int(ext["bufferView"]))
    length = int(tree["bufferViews"][int(ext["bufferView"])]["byteLength"])
    try:
        mesh = DracoPy.decode(bytes(data[start : start + length]))
    except Exception as e:  # noqa: BLE001 (DracoPy raises its own kinds for a bad blob)
        raise ValueError(f"Draco could not decode the primitive ({type(e).__name__})") from None
    ids = {int(i): name for name, i in (ext.get("attributes") or {}).items()}
    attrs = prim.get("attributes") or {}
    for attr in getattr(mesh, "attributes", None) or []:
        name = ids.get(int(attr["unique_id"]))
        if name in attrs:
            bufs.decoded[int(attrs[name])] = np.asarray(attr["data"])
    faces = getattr(mesh, "faces", None)
    if "indices" in prim and faces is not None:
        bufs.decoded[int(prim["indices"])] = np.asarray(faces).reshape(-1, 1)


class _Writer:
    """New accessors (float32, uint32 indices), in one new buffer (a data: URI) appended to
    the tree."""

    def __init__(self, tree: dict) -> None:
        self.tree, self.blob = tree, bytearray()
        self.buffer = len(tree.setdefault("buffers", []))

    def add(self, values: np.ndarray, indices: bool = False) -> int:
        """A float32 VEC2/3/4 accessor (or, `indices`, a uint32 SCALAR one)."""
        a = np.ascontiguousarray(values, "<u4" if indices else "<f4")
        a = a.reshape(-1) if indices else a.reshape(len(a), -1)
        view = len(self.tree.setdefault("bufferViews", []))
        self.tree["bufferViews"].append(
            {"buffer": self.buffer, "byteOffset": len(self.blob), "byteLength": a.nbytes}
        )
        self.blob += a.tobytes()
        acc = len(self.tree.setdefault("accessors", []))
        # a is 2-D where it is not indices (numpy's stubs type it from the 1-D branch)
        kind = "SCALAR" if indices else {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}[a.shape[1]]  # type: ignore[misc]
        entry = {
            "bufferView": view,
            "componentType": 5125 if indices else 5126,
            "count": len(a),
            "type": kind,
        }
        if len(a) and not indices:
            entry["min"], entry["max"] = a.min(0).tolist(), a.max(0).tolist()
        self.tree["accessors"].append(entry)
        return acc

    def close(self) -> None:
        uri = "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()
        self.tree["buffers"].append({"byteLength": len(self.blob), "uri": uri})


def pose(tree: dict, bufs: _Buffers, path: Path) -> bool:
    """Rewrite `tree` in place: every drawn node with morph weights or a skin gets a mesh of
    its own whose POSITION/NORMAL are posed; a skinned one moves to the scene's root without a
    transform. False where nothing needed it."""
    if not _needs_pose(tree) or not tree.get("scenes"):
        return False  # no scene: trimesh draws nothing of it either
    nodes, meshes = tree["nodes"], tree["meshes"]
    world = world_matrices(tree)
    writer = _Writer(tree)
    scene = tree["scenes"][int(tree.get("scene", 0))]
    changed = False
    for i in _scene_nodes(tree):
        node = nodes[i]
        if "mesh" not in node:
            continue
        mesh = meshes[int(node["mesh"])]
        weights = node.get("weights", mesh.get("weights")) or []
        skin = tree["skins"][int(node["skin"])] if "skin" in node else None
        if skin is None and not any(float(w) != 0.0 for w in weights):
            continue
        mats = skin_matrices(tree, bufs, skin, world) if skin is not None else None
        prims = []
        for p in mesh.get("primitives") or []:
            p = dict(p)
            attrs = dict(p.get("attributes") or {})
            if "POSITION" not in attrs:
                prims.append(p)
                continue
            draco = DRACO in (p.get("extensions") or {})
            if draco:  # decoded here, written back plain (posed where it needs it)
                _decode_draco(tree, bufs, p)
            pos, nrm = _morphed(tree, bufs, p, weights)
            if mats is not None:
                pos, nrm = skinned(pos, nrm, _joint_sets(tree, bufs, attrs), mats)
            # The skin is applied: its joints and weights are not needed any more.
            attrs = {k: v for k, v in attrs.items() if not k.startswith(("JOINTS_", "WEIGHTS_"))}
            if draco:
                for name, k in attrs.items():
                    if name not in ("POSITION", "NORMAL"):
                        attrs[name] = writer.add(accessor(tree, bufs, int(k)))
                if "indices" in p:
                    p["indices"] = writer.add(accessor(tree, bufs, int(p["indices"])), True)
                p["extensions"] = {k: v for k, v in p["extensions"].items() if k != DRACO}
            attrs["POSITION"] = writer.add(pos)
            if nrm is not None:
                attrs["NORMAL"] = writer.add(nrm)
            p["attributes"] = attrs
            p.pop("targets", None)
            prims.append(p)
        posed = {k: v for k, v in mesh.items() if k != "weights"}
        posed["primitives"] = prims
        meshes.append(posed)
        if skin is None:
            node["mesh"] = len(meshes) - 1
            node.pop("weights", None)
        else:  # the posed vertices are in world space: a root node, no transform
            root = {"mesh": len(meshes) - 1}
            if "name" in node:
                root["name"] = node["name"]
            for k in ("mesh", "skin", "weights", "name"):
                node.pop(k, None)
            nodes.append(root)
            scene.setdefault("nodes", []).append(len(nodes) - 1)
        changed = True
    if changed:
        writer.close()
    return changed


def prepare(path: Path, side: SideFiles, got: GltfJson | None) -> bytes | None:
    """The glTF/GLB file as trimesh should read it: None where it needs nothing (read the file
    itself), else its bytes with morph targets and skins posed (`got`: the file's JSON, from
    gltfcheck.gltf_json, left as it is). Refuses a Draco file that cannot be decoded here,
    and a malformed skin or morph, each in one line."""
    if got is None or not got.poses:
        return None  # the common file: nothing to pose, no second look at the tree
    doc = got.doc
    check_draco(doc, path)
    glb = path.suffix.lower() == ".glb"
    try:
        if not _needs_pose(doc):
            return None
        tree = copy.deepcopy(doc)  # posing rewrites it; the materials read the file's
        binary = glb_binary(path.read_bytes()) if glb else None
        if not pose(tree, _Buffers(tree, binary, side), path):
            return None
    except MeshError:
        raise
    except (
        KeyError,
        IndexError,
        ValueError,
        TypeError,
        AttributeError,
        np.linalg.LinAlgError,
    ) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MeshError(
            f"{describe(path)}: cannot pose its skins or morph targets ({msg}); re-export it"
        ) from None
    return _join_glb(tree, binary) if glb else json.dumps(tree).encode()
