"""3MF colours: `<basematerials>` display colours and the materials extension's
`<m:colorgroup>`, per triangle (pid, p1) or per corner (p1, p2, p3), with an object's
pid/pindex as its triangles' default (3MF core specification 1.3, section 4.1.4.1; materials
extension 1.2, chapter 2). trimesh reads no 3MF colour; this module reads them from the
model part and puts them on trimesh's parts as face or vertex colours, which the rest of the
reader takes as any format's.

Colours are taken as stored (#RRGGBB[AA], sRGB values, alpha read past), as PLY's and OBJ's
are: with linear output (the default for 3MF) the pixel of an unlit part is the colour
written. Texture groups (`<m:texture2dgroup>`) are not drawn (trimesh exposes no 3MF
texture): one warning line, and those triangles take their object's colour, or white.
Only objects of the root model part are coloured (its <mesh> matched to trimesh's part by
its triangles).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from viewer.errors import warn
from viewer.files import describe

_MODEL = "3d/3dmodel.model"
WHITE = (1.0, 1.0, 1.0)


def _hex(text: str | None) -> tuple[float, float, float] | None:
    """#RRGGBB or #RRGGBBAA -> 0..1 floats (the stored values), or None."""
    s = (text or "").strip().lstrip("#")
    if len(s) not in (6, 8):
        return None
    try:
        r, g, b = (int(s[k : k + 2], 16) for k in (0, 2, 4))
    except ValueError:
        return None
    return (r / 255.0, g / 255.0, b / 255.0)


def _local(tag: object) -> str:
    return str(tag).rsplit("}", 1)[-1] if isinstance(tag, str) else ""


_WORDS = (b"colorgroup", b"basematerials", b"texture2dgroup")


def colour_part(parts: dict[str, bytes]) -> bytes | None:
    """Of a 3MF's checked parts (archives.checked_3mf_parts), the model part colours are read
    from (the root model, else the first), where it holds a colour or texture group."""
    names = {n.lower(): n for n in parts}
    name = names.get(_MODEL) or next((names[n] for n in names if n.endswith(".model")), None)
    if name is None or not any(w in parts[name] for w in _WORDS):
        return None
    return parts[name]


def read_colors(
    model: bytes | None,
) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], bool]:
    """[(nodes (n, 3), triangles (m, 3), corner colours (m, 3, 3), NaN where none)] per
    object with a mesh and some colour, and whether the file has texture groups, of the
    `model` part (colour_part's, checked). Nothing (and no error) for a part it cannot
    read: the geometry reader has said what is wrong."""
    from lxml import etree

    from viewer.geometry.xmlsafe import parser_options

    if model is None:
        return [], False
    try:
        events = etree.iterparse(
            io.BytesIO(model), events=("end",), tag=_TAGS, **parser_options(huge_tree=False)
        )
        return _parse(events)
    except (ValueError, RuntimeError, etree.Error):
        return [], False


_TAGS = ("{*}basematerials", "{*}colorgroup", "{*}texture2dgroup", "{*}object")


def _parse(events: Any) -> tuple[list, bool]:
    groups: dict[str, list] = {}
    textured: set[str] = set()
    objects = []
    for _event, el in events:
        tag = _local(el.tag)
        if tag == "basematerials":
            groups[el.get("id", "")] = [
                _hex(b.get("displaycolor")) for b in el if _local(b.tag) == "base"
            ]
        elif tag == "colorgroup":
            groups[el.get("id", "")] = [
                _hex(c.get("color")) for c in el if _local(c.tag) == "color"
            ]
        elif tag == "texture2dgroup":
            textured.add(el.get("id", ""))
        elif tag == "object":
            mesh = next((c for c in el if _local(c.tag) == "mesh"), None)
            if mesh is not None:
                objects.append(_object_colors(el, mesh, groups))
        el.clear()
    return [o for o in objects if o is not None], bool(textured)


def _object_colors(
    obj: Any, mesh: Any, groups: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """One object's nodes, triangles and corner colours; None without any colour. Each
    distinct (pid, index) is resolved once: the loop over triangles only reads strings."""
    verts = next((c for c in mesh if _local(c.tag) == "vertices"), None)
    tris = next((c for c in mesh if _local(c.tag) == "triangles"), None)
    if verts is None or tris is None:
        return None
    try:
        nodes = np.array(
            [(v.get("x"), v.get("y"), v.get("z")) for v in verts.iterchildren("{*}vertex")]
        ).astype(np.float64)
        rows = [
            (t.get("v1"), t.get("v2"), t.get("v3"), t.get("pid"), t.get("p1"), t.get("p2"),
             t.get("p3"))
            for t in tris.iterchildren("{*}triangle")
        ]  # fmt: skip
        faces = np.array([r[:3] for r in rows]).astype(np.int64).reshape(-1, 3)
    except (TypeError, ValueError):
        return None
    nodes = nodes.reshape(-1, 3)
    obj_pid, obj_index = obj.get("pid"), obj.get("pindex")

    def color(pid: str | None, index: str | None) -> tuple[float, float, float] | None:
        group = groups.get(pid or "")
        try:
            k = int(index) if index is not None else -1
        except ValueError:
            return None
        return group[k] if group is not None and 0 <= k < len(group) else None

    default = color(obj_pid, obj_index)
    nan3 = (np.nan, np.nan, np.nan)
    resolved: dict[tuple, tuple] = {}

    def corners(pid: str | None, p1: str | None, p2: str | None, p3: str | None) -> tuple:
        key = (pid, p1, p2, p3)
        got = resolved.get(key)
        if got is None:
            if pid is None and p1 is None:  # the object's property
                got = (default or nan3,) * 3
            else:
                pid = pid or obj_pid
                p1 = p1 if p1 is not None else obj_index  # a pid alone: the object's pindex
                got = tuple(color(pid, p) or default or nan3 for p in (p1, p2 or p1, p3 or p1))
            resolved[key] = got
        return got

    colors = np.array([corners(*r[3:]) for r in rows], np.float64).reshape(-1, 3, 3)
    if np.isnan(colors).all():
        return None
    return nodes, faces, colors


def colored_parts(path: Path, parts: list, model: bytes | None) -> list:
    """trimesh's parts of a 3MF, with the colours of its `model` part (colour_part's) as face
    colours (one colour per triangle) or, where some triangle's corners differ, as the
    colours of nodes unmerged at every corner (the reader merges them again where colours
    agree)."""
    import trimesh

    objects, textured = read_colors(model)
    if textured:
        warn(f"{describe(path)}: 3MF texture groups are not drawn (display colours only)")
    if not objects:
        return parts
    found = []
    for mesh, _matrix in parts:
        f, v = np.asarray(mesh.faces), np.asarray(mesh.vertices)
        match = next(
            (c for n, tri, c in objects if np.array_equal(tri, f) and np.array_equal(n, v)),
            None,
        )
        found.append(match)
    if all(c is None for c in found):
        return parts
    corners = any(
        c is not None
        and not np.array_equal(c[:, 0], c[:, 1], equal_nan=True)
        or (c is not None and not np.array_equal(c[:, 0], c[:, 2], equal_nan=True))
        for c in found
    )
    out = []
    for (mesh, matrix), c in zip(parts, found, strict=True):
        if c is None:
            out.append((mesh, matrix))
            continue
        c = np.where(np.isnan(c), 1.0, c)  # triangles without a colour: white
        rgba = np.concatenate([np.round(c * 255), np.full(c.shape[:2] + (1,), 255)], 2)
        rgba = rgba.astype(np.uint8)
        if corners:
            f = np.asarray(mesh.faces)
            new = trimesh.Trimesh(
                np.asarray(mesh.vertices)[f].reshape(-1, 3),
                np.arange(3 * len(f)).reshape(-1, 3),
                vertex_colors=rgba.reshape(-1, 4),
                process=False,
            )
        else:
            new = trimesh.Trimesh(mesh.vertices, mesh.faces, face_colors=rgba[:, 0], process=False)
        out.append((new, matrix))
    return out
