"""A glTF's layout checked against the bytes it holds, before trimesh allocates anything.

trimesh sizes its arrays from the JSON: an accessor with a `count` of 5e7 and no bufferView
was 2 GB of zeros before any check. Here every bufferView must lie inside its buffer's real
bytes, every accessor inside its bufferView (with a stride of at least one element), and what
all of them describe together stays within `AMPLIFICATION` times the bytes the file and its
buffers hold; sparse accessors are refused (trimesh reads them as their zeros, not their
values). The base-colour textures trimesh would drop without a word (Pillow cannot open
them: not an image, a decompression bomb, KTX2) get one warning line each (texturecheck.py).
"""

from __future__ import annotations

import base64
import binascii
import json
import re
import struct
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

from viewer.errors import MeshError, warn
from viewer.files import MiB, describe
from viewer.geometry.texturecheck import problem

if TYPE_CHECKING:
    from viewer.geometry.sidefiles import SideFiles

COMPONENT_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
TYPE_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
# Accessors and bufferViews together may describe this many times the bytes held (views and
# the accessors inside them count twice in a plain file; compressed geometry decodes larger),
# plus a floor for small files.
AMPLIFICATION = 16
# Draco-compressed primitives decode from a few bytes per vertex into bufferless accessors
# that trimesh allocates from their `count` first: their files get more room.
DRACO_AMPLIFICATION = 64
FLOOR_BYTES = 16 * MiB
_DATA_URI = re.compile(r"^data:[^,]*?;base64,", re.IGNORECASE)


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


class GltfJson(NamedTuple):
    """A glTF's JSON as gltf_json read it, once per load (readers.py), for the layout check,
    the poses (gltf_pose.py) and the materials (gltfextras.py)."""

    doc: dict
    bin_len: int | None  # the GLB BIN chunk's length; None: no chunk (a .gltf)
    # The text names a skin, morph targets or Draco (POSE_WORDS); without them gltf_pose.py
    # has nothing to pose or refuse, and leaves the tree to trimesh's own messages.
    poses: bool


# JSON escapes aside (exporters write keys plainly); a byte scan, far cheaper than a walk.
POSE_WORDS = (b'"skin"', b'"targets"', b"KHR_draco_mesh_compression")


def gltf_json(path: Path) -> GltfJson | None:
    """The JSON of a .gltf or .glb; None when trimesh should say why."""
    try:
        with open(path, "rb") as f:
            if path.suffix.lower() == ".glb":
                head = f.read(20)
                if len(head) < 20 or head[:4] != b"glTF":
                    return None
                length, kind = struct.unpack("<II", head[12:20])
                if kind != 0x4E4F534A or length > path.stat().st_size - 20:
                    return None
                data = f.read(length)
                chunk = f.read(8)
                bin_len = struct.unpack("<I", chunk[:4])[0] if len(chunk) == 8 else None
                if bin_len is not None:
                    bin_len = min(bin_len, path.stat().st_size - f.tell())
            else:
                data, bin_len = f.read(), None
        doc = json.loads(data.decode("utf-8", errors="replace"))
    except (OSError, ValueError, UnicodeError, RecursionError):
        return None
    if not isinstance(doc, dict):
        return None
    return GltfJson(doc, bin_len, any(w in data for w in POSE_WORDS))


def _list(doc: dict, key: str) -> list:
    value = doc.get(key)
    return value if isinstance(value, list) else []


def _buffer_sizes(doc: dict, bin_len: int | None, side: SideFiles) -> list[int | None]:
    """The bytes each buffer really has: a data URI's decoded length, the GLB's BIN chunk,
    a side file's size; None where unknown (trimesh then says the buffer is missing)."""
    sizes: list[int | None] = []
    for k, b in enumerate(_list(doc, "buffers")):
        uri = b.get("uri") if isinstance(b, dict) else None
        if uri is None:
            sizes.append(bin_len if k == 0 else None)
        elif isinstance(uri, str) and _DATA_URI.match(uri):
            head = _DATA_URI.match(uri)
            assert head is not None  # it matched just above
            payload = len(uri) - head.end()
            sizes.append(payload * 3 // 4)
        elif isinstance(uri, str):
            found = side.find(uri)
            sizes.append(found.stat().st_size if found is not None else None)
        else:
            sizes.append(None)
    return sizes


def check_layout(path: Path, side: SideFiles, got: GltfJson | None) -> None:
    """MeshError (one line) for a layout the file's bytes cannot back (`got`: gltf_json's
    answer); then one warning per texture trimesh would drop silently. Side files looked up
    here leave no refusal behind: trimesh's own reads record those."""
    refused = dict(side.refused)
    try:
        _check(path, side, got)
    finally:
        side.refused.clear()
        side.refused.update(refused)


def _morph_accessors(doc: dict) -> set[int]:
    """The accessors that morph targets name (gltf_pose.py reads these, sparse ones too)."""
    out: set[int] = set()
    for mesh in _list(doc, "meshes"):
        prims = mesh.get("primitives") if isinstance(mesh, dict) else None
        for prim in prims if isinstance(prims, list) else ():
            targets = prim.get("targets") if isinstance(prim, dict) else None
            for t in targets if isinstance(targets, list) else ():
                if isinstance(t, dict):
                    out.update(v for v in t.values() if isinstance(v, int))
    return out


def _check(path: Path, side: SideFiles, got: GltfJson | None) -> None:
    if got is None:
        return
    doc, bin_len = got.doc, got.bin_len
    where = describe(path)
    sizes = _buffer_sizes(doc, bin_len, side)
    held = path.stat().st_size + sum(s for s in sizes if s is not None)
    used = doc.get("extensionsUsed")
    draco = isinstance(used, list) and "KHR_draco_mesh_compression" in used
    ratio = DRACO_AMPLIFICATION if draco else AMPLIFICATION
    budget = ratio * held + FLOOR_BYTES
    described = 0
    morphs = _morph_accessors(doc)
    views = _list(doc, "bufferViews")
    for k, v in enumerate(views):
        if not isinstance(v, dict):
            raise MeshError(f"{where}: bufferView {k} is not an object; a malformed glTF")
        buf, off, n = _int(v.get("buffer")), _int(v.get("byteOffset", 0)), _int(v.get("byteLength"))
        if buf is None or not 0 <= buf < len(sizes) or off is None or n is None or off < 0 or n < 0:
            raise MeshError(
                f"{where}: bufferView {k} names no valid buffer, offset and length; a "
                "malformed glTF (re-export it)"
            )
        size = sizes[buf]
        if size is not None and off + n > size:
            raise MeshError(
                f"{where}: bufferView {k} ends at byte {off + n} of buffer {buf}, which holds "
                f"{sizes[buf]} bytes; a truncated or damaged glTF (re-export it)"
            )
        described += n
    for k, a in enumerate(_list(doc, "accessors")):
        if not isinstance(a, dict):
            raise MeshError(f"{where}: accessor {k} is not an object; a malformed glTF")
        if "sparse" in a and k not in morphs:  # gltf_pose.py applies them in morph targets
            raise MeshError(
                f"{where}: accessor {k} is sparse; sparse accessors are applied in morph "
                "targets only (re-export without sparse storage)"
            )
        count = _int(a.get("count"))
        comp = COMPONENT_BYTES.get(_int(a.get("componentType")) or 0)
        kind = cast(str, a.get("type"))  # looked up only where the isinstance says str
        per = TYPE_COMPONENTS.get(kind) if isinstance(a.get("type"), str) else None
        if count is None or count < 0 or comp is None or per is None:
            raise MeshError(
                f"{where}: accessor {k} has no valid count, componentType and type; a "
                "malformed glTF (re-export it)"
            )
        elem = comp * per
        if "bufferView" not in a:
            if count * elem > budget:
                raise MeshError(
                    f"{where}: accessor {k} declares {count} elements ({count * elem / MiB:.0f}"
                    f" MiB) with no bufferView, more than {ratio} times the {held} "
                    "bytes the file and its buffers hold; a damaged or hostile glTF"
                )
        else:
            vi = _int(a.get("bufferView"))
            if vi is None or not 0 <= vi < len(views):
                raise MeshError(
                    f"{where}: accessor {k} names no valid bufferView; a malformed glTF"
                )
            view = views[vi]
            stride = view.get("byteStride", elem)
            start = _int(a.get("byteOffset", 0))
            if _int(stride) is None or stride < elem or start is None or start < 0:
                raise MeshError(
                    f"{where}: accessor {k} has a byteOffset or its bufferView a byteStride "
                    f"smaller than one element ({elem} bytes) or not a whole number; a "
                    "malformed glTF"
                )
            need = start + (count - 1) * stride + elem if count else 0
            if need > view["byteLength"]:
                raise MeshError(
                    f"{where}: accessor {k} needs {need} bytes ({count} elements) but its "
                    f"bufferView {vi} holds {view['byteLength']}; a truncated or damaged glTF"
                )
        described += count * elem
    if described > budget:
        raise MeshError(
            f"{where}: its accessors and bufferViews describe {described / MiB:.0f} MiB, more "
            f"than {ratio} times the {held} bytes the file and its buffers hold; a "
            "damaged or hostile glTF"
        )
    try:
        _warn_dropped_textures(path, doc, bin_len, side)
    except (TypeError, KeyError, IndexError, ValueError, OSError, struct.error):
        pass  # a malformed image entry: trimesh's reading of it decides


def _used_base_images(doc: dict) -> dict[int, str]:
    """{image index: the material that draws it}: base-colour textures of used materials."""
    used: set[int] = set()
    for m in _list(doc, "meshes"):
        for p in _list(m, "primitives") if isinstance(m, dict) else []:
            idx = _int(p.get("material")) if isinstance(p, dict) else None
            if idx is not None:
                used.add(idx)
    textures = _list(doc, "textures")
    out: dict[int, str] = {}
    for i, mat in enumerate(_list(doc, "materials")):
        if i not in used or not isinstance(mat, dict):
            continue
        pbr = mat.get("pbrMetallicRoughness")
        ref = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
        t = _int(ref.get("index")) if isinstance(ref, dict) else None
        if t is None or not 0 <= t < len(textures) or not isinstance(textures[t], dict):
            continue
        src = _int(textures[t].get("source"))
        if src is not None:
            out.setdefault(src, str(mat.get("name") or f"material {i}"))
    return out


def _image_bytes(doc: dict, img: dict, path: Path, bin_len: int | None, side: SideFiles):  # noqa: ANN202
    """The image's bytes as trimesh would get them; None where another line says why."""
    uri = img.get("uri")
    if isinstance(uri, str):
        m = _DATA_URI.match(uri)
        if m is None:
            try:
                return side.get(uri)
            except KeyError:
                return None  # "side files not read: ..." says it
        try:
            return base64.b64decode(uri[m.end() :], validate=False)
        except (binascii.Error, ValueError):
            return b""
    vi = _int(img.get("bufferView"))
    views = _list(doc, "bufferViews")
    if vi is None or not 0 <= vi < len(views):
        return None
    view = views[vi]
    buffers = _list(doc, "buffers")
    buf = buffers[view["buffer"]] if view["buffer"] < len(buffers) else {}
    off, n = view.get("byteOffset", 0), view["byteLength"]
    if isinstance(buf, dict) and buf.get("uri") is None and path.suffix.lower() == ".glb":
        with open(path, "rb") as f:  # the BIN chunk follows the JSON chunk
            head = f.read(20)
            f.seek(20 + struct.unpack("<I", head[12:16])[0] + 8 + off)
            return f.read(n)
    uri = buf.get("uri") if isinstance(buf, dict) else None
    if isinstance(uri, str) and (m := _DATA_URI.match(uri)):
        try:
            return base64.b64decode(uri[m.end() :])[off : off + n]
        except (binascii.Error, ValueError):
            return None
    if isinstance(uri, str):
        try:
            return side.get(uri)[off : off + n]
        except KeyError:
            return None
    return None


def _warn_dropped_textures(path: Path, doc: dict, bin_len: int | None, side: SideFiles) -> None:
    images = _list(doc, "images")
    where = describe(path)
    for i, material in sorted(_used_base_images(doc).items()):
        if not 0 <= i < len(images) or not isinstance(images[i], dict):
            continue
        img = images[i]
        uri = img.get("uri")
        name = (
            f"image {i} (a data URI)"
            if isinstance(uri, str) and uri[:5].lower() == "data:"
            else describe(uri)
            if isinstance(uri, str)
            else f"image {i}"
        )
        head = f"{where}: texture {name} of {describe(material)}"
        if img.get("mimeType") == "image/ktx2":
            warn(f"{head} is KTX2, which is not supported; drawn without it")
            continue
        data = _image_bytes(doc, img, path, bin_len, side)
        why = problem(data) if data is not None else None
        if why is not None:
            warn(head + why)
