"""Skinned COLLADA (`<instance_controller>`) drawn in its bind shape: trimesh's COLLADA reader
draws only `<instance_geometry>`, so a skinned character came out as "no cells". Each
`<instance_controller url="#c">` becomes a `<node>` holding the controller's
`<bind_shape_matrix>` (a `<skin>`'s; a `<morph>`'s base has none) and an
`<instance_geometry>` of its source mesh with the same `<bind_material>`, in the place (and
under the transforms) of the instance; the joints are not applied (the bind pose, COLLADA 1.4.1
"Skinning": v = sum w * JointMatrix * InvBindMatrix * BindShapeMatrix * v, which at the bind
pose is BindShapeMatrix * v).

Only files that have an instance_controller are rewritten, and only ones without a DOCTYPE or
entity declarations (those are left to the reader's own checks): the standard library's parser
then expands nothing.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET

from viewer.geometry.xmlsafe import DECLARATION_BYTES


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _ns(tag: str) -> str:
    return tag[1 : tag.index("}")] if tag.startswith("{") else ""


def _source_geometry(controllers: dict, url: str) -> tuple[str | None, str | None]:
    """(the geometry id a controller draws, its bind_shape_matrix text), following a skin of
    a morph to the morph's base mesh."""
    matrix = None
    for _ in range(8):  # a chain longer than skin -> morph -> mesh is malformed
        ctrl = controllers.get(url.lstrip("#"))
        if ctrl is None:
            return url.lstrip("#"), matrix
        for child in ctrl:
            kind = _local(child.tag)
            if kind in ("skin", "morph"):
                if kind == "skin" and matrix is None:
                    for m in child:
                        if _local(m.tag) == "bind_shape_matrix":
                            matrix = (m.text or "").strip() or None
                url = child.get("source", "")
                break
        else:
            return None, None
    return None, None


def bind_shape(data: bytes) -> bytes | None:
    """The COLLADA document (archives.prepared_dae's: checked, without a DTD) with every
    instance_controller as its bind-shape geometry, or None where there is none (or the
    document is not one this may parse; trimesh then reads it)."""
    if b"instance_controller" not in data or DECLARATION_BYTES.search(data):
        return None
    try:
        root = ET.fromstring(data)
    except ET.ParseError:
        return None  # trimesh says what is wrong with it
    ns = _ns(root.tag)
    q = (lambda name: f"{{{ns}}}{name}") if ns else (lambda name: name)
    controllers = {c.get("id"): c for c in root.iter(q("controller")) if c.get("id")}
    changed = False
    for parent in list(root.iter()):
        for k, inst in enumerate(list(parent)):
            if inst.tag != q("instance_controller"):
                continue
            geom, matrix = _source_geometry(controllers, inst.get("url", ""))
            if geom is None:
                continue
            node = ET.Element(q("node"))
            if matrix is not None:
                ET.SubElement(node, q("matrix")).text = matrix
            ig = ET.SubElement(node, q("instance_geometry"), {"url": "#" + geom})
            ig.extend(b for b in inst if b.tag == q("bind_material"))
            parent.remove(inst)
            parent.insert(k, node)
            changed = True
    if not changed:
        return None
    out = io.BytesIO()
    # The namespace gets a prefix (ns0:); pycollada reads names by namespace, not prefix.
    ET.ElementTree(root).write(out, encoding="utf-8", xml_declaration=True)
    return out.getvalue()
