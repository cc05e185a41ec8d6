"""A glTF binary (.glb) written from arrays, for the COLOR_0 alpha tests: each quad one mesh
and node, its own COLOR_0 (RGBA, float or normalised unsigned byte or short), one material
with the alphaMode asked. Written by hand (not by trimesh's exporter), so the file holds
exactly the values the test composites."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

KINDS = {"float": (5126, np.float32, False), "u8": (5121, np.uint8, True)}
KINDS["u16"] = (5123, np.uint16, True)


def quad_nodes(x0, x1, y0, y1, z0, z1) -> np.ndarray:
    """The four corners (x0,y0) (x1,y0) (x1,y1) (x0,y1); z linear in y (z0 at y0)."""
    return np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z1], [x0, y1, z1]], np.float32)


def write_glb(path: Path, quads, mode: str = "BLEND", kind: str = "float") -> Path:
    """`quads`: [(rect (x0, x1, y0, y1, z0, z1), rgba (4, 4) per corner)]."""
    ctype, dtype, normalized = KINDS[kind]
    blob = bytearray()
    views, accessors, meshes = [], [], []

    def add(a: np.ndarray, target: int, **acc) -> int:
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": a.nbytes,
                      "target": target})  # fmt: skip
        blob.extend(a.tobytes())
        accessors.append({"bufferView": len(views) - 1, "count": len(a), **acc})
        return len(accessors) - 1

    for rect, rgba in quads:
        v = quad_nodes(*rect)
        pos = add(v, 34962, componentType=5126, type="VEC3", min=v.min(0).tolist(),
                  max=v.max(0).tolist())  # fmt: skip
        c = np.asarray(rgba, np.float64)
        if normalized:
            c = np.round(c * np.iinfo(dtype).max)
        col = add(c.astype(dtype), 34962, componentType=ctype, type="VEC4",
                  normalized=normalized)  # fmt: skip
        idx = add(np.array([0, 1, 2, 0, 2, 3], np.uint16), 34963, componentType=5123,
                  type="SCALAR")  # fmt: skip
        prim = {"attributes": {"POSITION": pos, "COLOR_0": col}, "indices": idx, "material": 0}
        meshes.append({"primitives": [prim]})
    while len(blob) % 4:
        blob.append(0)
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(meshes)))}],
        "nodes": [{"mesh": i} for i in range(len(meshes))],
        "meshes": meshes,
        "materials": [{"alphaMode": mode, "pbrMetallicRoughness": {
            "baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0}}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": views,
        "accessors": accessors,
    }  # fmt: skip
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    out = struct.pack("<III", 0x46546C67, 2, 12 + 8 + len(js) + 8 + len(blob))
    out += struct.pack("<II", len(js), 0x4E4F534A) + js
    out += struct.pack("<II", len(blob), 0x004E4942) + bytes(blob)
    path.write_bytes(out)
    return path
