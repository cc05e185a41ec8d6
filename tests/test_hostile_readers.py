"""Hostile readers, round two: COLLADA and 3MF documents with a DTD (billion laughs, XXE) are
refused unread whatever libxml2 the process holds, zip members are read within budgets from
their headers (and held while inflating), a 3MF's build is bounded, a glTF's accessors are
held to the bytes the file holds, and every texture dropped says so in one line. The
refusals run in a child process (the XML ones where a Renderer, an EGL context, exists
first, as in the report that found them), within the hostile suite's limits: 10 s and less
than 1 GiB of RSS growth each."""

from __future__ import annotations

import base64
import json
import struct
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import pytest
from datapaths import MESHES

from viewer.errors import MeshError

CHILD = r"""
import json, sys, time
import viewer

def rss_kib(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

r = viewer.Renderer()
r.render(None, size=(32, 24), samples=0)  # a GL context made first, libLLVM loaded
import lxml.etree  # bound after the context, as in the report
out = []
for p in sys.argv[1:]:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM to the current RSS
    except OSError:
        pass
    before = rss_kib("VmRSS:")
    t = time.perf_counter()
    try:
        img = viewer.render(p, size=(32, 24), samples=0)
        got = "rendered %d lit pixels" % int((img.max(axis=2) > 0).sum())
    except viewer.ViewerError as e:
        got = "refused: " + str(e)
    out.append({"file": p, "result": got, "s": time.perf_counter() - t,
                "growth_mib": (rss_kib("VmHWM:") - before) / 1024})
r.release()
print(json.dumps(out))
"""


def _children(*paths: Path) -> list[dict]:
    r = subprocess.run(
        [sys.executable, "-c", CHILD, *map(str, paths)],
        capture_output=True,
        text=True,
        timeout=120,  # a hang guard; each file's own time is checked below
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _within_limits(got: dict) -> None:
    assert got["s"] < 10 and got["growth_mib"] < 1024, got


def _dae() -> bytes:
    """A valid COLLADA box, as trimesh writes it (UTF-8, with an XML declaration)."""
    import trimesh

    doc = trimesh.creation.box().export(file_type="dae")
    return b'<?xml version="1.0" encoding="utf-8"?>\n' + doc.split(b"?>", 1)[-1].lstrip()


def _with_dtd(doc: bytes, dtd: str, ref: str) -> bytes:
    """`doc` with a DOCTYPE after its declaration and `ref` as the text of <author>."""
    head, sep, body = doc.partition(b"?>")
    assert sep, doc[:80]
    body = body.replace(
        b"<asset>", b"<asset><contributor><author>" + ref.encode() + b"</author></contributor>", 1
    )
    return head + sep + b"\n<!DOCTYPE COLLADA [" + dtd.encode() + b"]>" + body


def _laughs(levels: int = 9) -> str:
    """Nested internal entities: 10**levels copies of "lol" (9 levels: 3 GB expanded)."""
    dtd = '<!ENTITY lol0 "lol">'
    for k in range(1, levels + 1):
        dtd += f'<!ENTITY lol{k} "' + f"&lol{k - 1};" * 10 + '">'
    return dtd


@pytest.mark.gpu
@pytest.mark.slow
def test_collada_with_a_dtd_is_refused_unread_after_a_context_exists(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("0 0 0 1 1 1")
    bomb = tmp_path / "laughs.dae"
    bomb.write_bytes(_with_dtd(_dae(), _laughs(), "&lol9;"))
    assert len(bomb.read_bytes()) < 8192  # 5 KB that would expand to 3 GB
    xxe = tmp_path / "xxe.dae"
    xxe.write_bytes(_with_dtd(_dae(), f'<!ENTITY x SYSTEM "file://{secret}">', "&x;"))
    param = tmp_path / "param.dae"  # an external parameter entity: fetched by the DTD itself
    param.write_bytes(_with_dtd(_dae(), f'<!ENTITY % p SYSTEM "file://{secret}"> %p;', "a"))
    utf16 = tmp_path / "utf16.dae"  # the same bomb in UTF-16 with a BOM: the bytes hide it
    utf16.write_bytes(
        _with_dtd(_dae(), _laughs(), "&lol9;").decode().replace("utf-8", "UTF-16").encode("utf-16")
    )
    results = _children(bomb, xxe, param, utf16, MESHES / "blue_cube.dae")
    for got in results[:4]:
        assert got["result"].startswith("refused: "), got
        assert "DOCTYPE or ENTITY declaration" in got["result"], got
        assert Path(got["file"]).name in got["result"] and "\n" not in got["result"]
        _within_limits(got)
    assert "0 0 0 1 1 1" not in json.dumps(results)
    assert results[4]["result"].startswith("rendered"), results[4]  # a file without a DTD
    assert int(results[4]["result"].split()[1]) > 50, results[4]


@pytest.mark.parametrize(
    "encode",
    [
        lambda t: t.encode("utf-16-le"),  # no BOM: found by its "<\0?\0" signature
        lambda t: t.encode("utf-16-be"),
        lambda t: t.encode("utf-32"),
        lambda t: b"\xef\xbb\xbf" + t.encode(),  # a UTF-8 BOM
        lambda t: t.replace("utf-8", "cp500").encode("cp500"),  # EBCDIC, as declared
        # UTF-7, where "<!" may be written "+ADwAIQ-"
        lambda t: t.replace("utf-8", "UTF-7").encode("utf-7").replace(b"<!", b"+ADwAIQ-"),
        # a declaration padded past any fixed window before its encoding (then UTF-16 LE)
        lambda t: (
            b'<?xml version="1.0"'
            + b" " * 5000
            + b'encoding="UTF-16LE"?>'
            + t.split("?>", 1)[1].encode("utf-16-le")
        ),
    ],
    ids=["utf-16-le", "utf-16-be", "utf-32", "utf-8-bom", "ebcdic", "utf-7", "long-declaration"],
)
def test_a_dtd_is_found_in_every_encoding(encode):
    from viewer.geometry.xmlsafe import safe_xml

    doc = _with_dtd(_dae(), _laughs(2), "&lol2;").decode()
    data = encode(doc)
    assert b"<!DOCTYPE" not in data or data.startswith(b"\xef\xbb\xbf")
    with pytest.raises(MeshError, match="DOCTYPE or ENTITY declaration"):
        safe_xml(data, "m.dae")
    # Without the DTD the same encoding is handed on as UTF-8 that lxml reads as the original.
    from lxml import etree

    clean = encode(_dae().decode())
    got = safe_xml(clean, "m.dae")
    assert etree.fromstring(got).tag == etree.fromstring(_dae()).tag


def test_a_utf16_collada_without_a_dtd_still_loads(tmp_path):
    from viewer.geometry.readers import read_mesh

    p = tmp_path / "box16.dae"
    p.write_bytes(_dae().decode().replace("utf-8", "UTF-16").encode("utf-16"))
    m = read_mesh(p)
    assert m.nodes.shape[1] == 3 and len(m.cells) == 12


# --------------------------------------------------------------------------- 3MF archives

MODEL_NS = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
RELS = (
    '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats'
    '.org/package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>'
)


def _model(items: int = 1, dtd: str = "", shift: bool = True) -> str:
    """A tetrahedron and `items` build items of it, shifted along x (or all in one place)."""
    v = "".join(
        f'<vertex x="{x}" y="{y}" z="{z}"/>'
        for x, y, z in [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
    )
    t = "".join(
        f'<triangle v1="{a}" v2="{b}" v3="{c}"/>'
        for a, b, c in [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    )
    build = "".join(
        f'<item objectid="1" transform="1 0 0 0 1 0 0 0 1 {2 * i} 0 0"/>'
        if shift
        else '<item objectid="1"/>'
        for i in range(items)
    )
    return (
        '<?xml version="1.0" encoding="UTF-8"?>' + dtd + f'<model unit="millimeter" '
        f'xmlns="{MODEL_NS}"><resources><object id="1" type="model"><mesh><vertices>{v}'
        f"</vertices><triangles>{t}</triangles></mesh></object></resources><build>{build}"
        "</build></model>"
    )


def _3mf(path: Path, model: str, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("_rels/.rels", RELS)
        z.writestr("3D/3dmodel.model", model)
        for name, data in (extra or {}).items():
            z.writestr(name, data)
    return path


def _big_member(z: zipfile.ZipFile, name: str, size: int) -> None:
    """`size` zero bytes written in chunks (a GiB deflates to about 1 MB)."""
    info = zipfile.ZipInfo(name)
    info.compress_type = zipfile.ZIP_DEFLATED
    info._compresslevel = 1  # fast; 3.13 keeps this name as an alias of compress_level
    with z.open(info, "w", force_zip64=True) as f:
        chunk = bytes(64 << 20)
        for _ in range(size // len(chunk)):
            f.write(chunk)


def _lie_about_size(data: bytes, member: str, size: int) -> bytes:
    """The archive with `member`'s declared size (local and central headers) set to `size`."""
    b = bytearray(data)
    name = member.encode()
    for sig, off in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        at = 0
        while (at := b.find(sig, at)) >= 0:
            n = 30 if sig == b"PK\x03\x04" else 46
            nlen = struct.unpack_from("<H", b, at + (26 if n == 30 else 28))[0]
            if bytes(b[at + n : at + n + nlen]) == name:
                struct.pack_into("<I", b, at + off, size)
            at += 4
    return bytes(b)


def test_an_unused_huge_member_is_never_inflated(tmp_path):
    from viewer.geometry.readers import read_mesh

    p = _3mf(tmp_path / "bomb.3mf", _model())
    with zipfile.ZipFile(p, "a", zipfile.ZIP_DEFLATED) as z:
        _big_member(z, "Metadata/junk.bin", 1 << 30)
    assert p.stat().st_size < 8 << 20  # a few MB on disk, 1 GiB inflated
    m = _child_read(p)
    assert m == {"nodes": 4, "cells": 4}, m
    # A model part too large for its budget is refused from its header, before inflating.
    big = tmp_path / "bigmodel.3mf"
    with zipfile.ZipFile(big, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("_rels/.rels", RELS)
        _big_member(z, "3D/3dmodel.model", 1 << 30)
    got = _child_read(big)
    assert "refused before inflating" in got["error"] and "1024 MiB" in got["error"], got
    with pytest.raises(MeshError, match="more than the 256 MiB limit per member"):
        read_mesh(big)


def test_a_member_whose_header_lies_is_held_to_it(tmp_path):
    # The model part deflates to 64 MiB of padding but its headers say 2 KB.
    model = _model().replace("<build>", "<build>" + " " * (64 << 20))
    p = _3mf(tmp_path / "liar.3mf", model)
    p.write_bytes(_lie_about_size(p.read_bytes(), "3D/3dmodel.model", 2048))
    with zipfile.ZipFile(p) as z:
        assert z.getinfo("3D/3dmodel.model").file_size == 2048  # the lie is what zipfile sees
    got = _child_read(p)
    assert "error" in got and "3dmodel.model" in got["error"] and "\n" not in got["error"], got
    assert got["growth_mib"] < 64, got  # never inflated past the 2 KB it declared


def test_a_directory_of_many_entries_is_refused_before_listing(tmp_path):
    from viewer.geometry.archives import MAX_MEMBERS

    for name in ("many.3mf", "many.dae"):
        p = tmp_path / name
        with zipfile.ZipFile(p, "w") as z:
            z.writestr("3D/3dmodel.model" if name.endswith("3mf") else "a.dae", _model())
            for i in range(MAX_MEMBERS + 1):
                z.writestr(str(i), b"")
        got = _child_read(p)
        assert f"{MAX_MEMBERS + 2} entries, more than the {MAX_MEMBERS} limit" in got["error"]


def test_a_3mf_with_a_dtd_is_refused(tmp_path):
    from viewer.geometry.readers import read_mesh

    p = _3mf(tmp_path / "laughs.3mf", _model(dtd="<!DOCTYPE model [" + _laughs() + "]>"))
    with pytest.raises(MeshError, match="3dmodel.model: XML with a DOCTYPE or ENTITY"):
        read_mesh(p)
    rels = tmp_path / "rels.3mf"
    with zipfile.ZipFile(rels, "w") as z:
        z.writestr("_rels/.rels", RELS.replace("?>", '?><!DOCTYPE r SYSTEM "file:///etc/x">'))
        z.writestr("3D/3dmodel.model", _model())
    with pytest.raises(MeshError, match=r"\.rels: XML with a DOCTYPE"):
        read_mesh(rels)


def test_build_items_are_bounded(tmp_path):
    from viewer.geometry.archives import MAX_INSTANCES
    from viewer.geometry.readers import read_mesh

    many = _3mf(tmp_path / "many.3mf", _model(100_000, shift=False))
    assert many.stat().st_size < 32 << 10  # the report's was 17 KB
    got = _child_read(many)
    assert f"more than {MAX_INSTANCES} meshes" in got["error"], got
    assert got["s"] < 10, got
    # At the limit it reads, each item where its transform puts it.
    ok = read_mesh(_3mf(tmp_path / "ok.3mf", _model(MAX_INSTANCES)))
    assert len(ok.cells) == 4 * MAX_INSTANCES
    assert ok.nodes[:, 0].max() == pytest.approx(2 * (MAX_INSTANCES - 1) + 1)


def test_nested_components_count_every_path():
    from viewer.geometry.archives import count_instances

    # Object 3 holds 10 of object 2, which holds 10 of object 1: each item places 100 meshes.
    model = (
        b'<model><resources><object id="1"><mesh/></object><object id="2"><components>'
        + b'<component objectid="1"/>' * 10
        + b'</components></object><object id="3"><components>'
        + b'<component objectid="2"/>' * 10
        + b'</components></object></resources><build><item objectid="3"/>'
        b'<item objectid="1"/></build></model>'
    )
    assert count_instances(model) == 101
    cycle = b'<object id="1"><components><component objectid="1"/></components></object>'
    assert count_instances(cycle + b'<item objectid="1"/>') > 2000


def test_a_zipped_collada_is_read_within_the_budgets(tmp_path):
    from viewer.geometry.readers import read_mesh

    p = tmp_path / "zipped.dae"
    with zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("box.dae", _dae())
        _big_member(z, "junk.bin", 1 << 30)
    got = _child_read(p)
    assert got == {"nodes": 8, "cells": 12}, got  # trimesh.creation.box()
    bomb = tmp_path / "zbomb.dae"
    with zipfile.ZipFile(bomb, "w", zipfile.ZIP_DEFLATED) as z:
        _big_member(z, "a.dae", 1 << 30)
    with pytest.raises(MeshError, match="refused before inflating"):
        read_mesh(bomb)
    # zipfile (and so pycollada) finds an archive behind any prefix: the budgets hold there too
    prefixed = tmp_path / "prefixed.dae"
    prefixed.write_bytes(b"<COLLADA/>\n" * 100 + bomb.read_bytes())
    with pytest.raises(MeshError, match="a.dae would inflate to 1024 MiB"):
        read_mesh(prefixed)
    dtd = tmp_path / "zdtd.dae"
    with zipfile.ZipFile(dtd, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("a.dae", _with_dtd(_dae(), _laughs(), "&lol9;"))
    with pytest.raises(MeshError, match="a.dae: XML with a DOCTYPE"):
        read_mesh(dtd)


READ = r"""
import json, sys, time
from viewer.errors import ViewerError
from viewer.geometry.readers import read_mesh
import collada, lxml.etree, networkx, trimesh  # imported before the baseline

def kib(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

before = kib("VmRSS:")
t = time.perf_counter()
try:
    m = read_mesh(sys.argv[1])
    out = {"nodes": len(m.nodes), "cells": len(m.cells)}
except ViewerError as e:
    growth = (kib("VmHWM:") - before) / 1024
    out = {"error": str(e), "s": time.perf_counter() - t, "growth_mib": growth}
print(json.dumps(out))
"""


def _child_read(path: Path) -> dict:
    """read_mesh in a child process (its memory its own), within 10 s and 1 GiB."""
    r = subprocess.run(
        [sys.executable, "-c", READ, str(path)],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    if "error" in got:
        _within_limits(got)
    return got


# --------------------------------------------------------------------------- glTF


def _gltf_doc(textured: bool = False) -> dict:
    """A box as trimesh writes it, buffers embedded as data URIs (a textured one with UVs)."""
    import numpy as np
    import trimesh
    from PIL import Image

    box = trimesh.creation.box()
    if textured:
        uv = np.c_[box.vertices[:, 0] + 0.5, box.vertices[:, 1] + 0.5]
        img = Image.new("RGB", (4, 4), (0, 255, 0))
        box.visual = trimesh.visual.TextureVisuals(uv=uv, image=img)
    files = box.export(file_type="gltf", embed_buffers=True)
    return json.loads(files["model.gltf"])


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


def _position(doc: dict) -> int:
    return doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]


def _hostile_gltfs(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (file, a fragment of the refusal it must get)."""
    out = {}
    doc = _gltf_doc()
    doc["accessors"].append({"count": 50_000_000, "componentType": 5126, "type": "VEC3"})
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = len(doc["accessors"]) - 1
    out["bufferless"] = (_write(tmp_path / "bufferless.gltf", doc), "50000000 elements (572 MiB)")
    doc = _gltf_doc()
    doc["accessors"][_position(doc)]["count"] = 50_000_000
    out["count"] = (_write(tmp_path / "count.gltf", doc), "needs 600000000 bytes")
    doc = _gltf_doc()
    doc["accessors"][_position(doc)]["sparse"] = {"count": 1}
    out["sparse"] = (_write(tmp_path / "sparse.gltf", doc), "applied in morph targets only")
    doc = _gltf_doc()
    doc["bufferViews"][0]["byteLength"] = 10**9
    out["view"] = (_write(tmp_path / "view.gltf", doc), "ends at byte 1000000000 of buffer 0")
    doc = _gltf_doc()
    view = doc["accessors"][_position(doc)]["bufferView"]
    doc["bufferViews"][view]["byteStride"] = 1
    out["stride"] = (_write(tmp_path / "stride.gltf", doc), "smaller than one element (12 bytes)")
    doc = _gltf_doc()  # a 1 MiB buffer, 2000 views of all of it: trimesh copied each, 2 GiB
    blob = base64.b64encode(bytes(1 << 20)).decode()
    doc["buffers"].append(
        {"byteLength": 1 << 20, "uri": "data:application/octet-stream;base64," + blob}
    )
    big = len(doc["buffers"]) - 1
    doc["bufferViews"] += [{"buffer": big, "byteLength": 1 << 20}] * 2000
    out["views"] = (_write(tmp_path / "views.gltf", doc), "more than 16 times the")
    return out


def test_gltf_accessors_are_held_to_the_bytes_the_file_holds(tmp_path):
    from viewer.geometry.readers import read_mesh

    hostile = _hostile_gltfs(tmp_path)
    for name, (path, fragment) in hostile.items():
        got = _child_read(path)
        assert "error" in got, (name, got)
        assert fragment in got["error"] and path.name in got["error"], (name, got)
        assert "\n" not in got["error"] and got["growth_mib"] < 64, (name, got)
    # A Draco file gets 64 times: the same bufferless accessor is refused there too (5e7
    # elements are 572 MiB, the file a few KB), by the larger factor.
    doc = json.loads(hostile["bufferless"][0].read_text())
    doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    got = _child_read(_write(tmp_path / "draco.gltf", doc))
    assert "more than 64 times the" in got["error"], got
    plain = read_mesh(_write(tmp_path / "plain.gltf", _gltf_doc()))
    assert len(plain.nodes) == 8 and len(plain.cells) == 12  # trimesh.creation.box()


def _glb(textured: bool = False) -> tuple[dict, bytearray]:
    """A box as trimesh writes a GLB: (its JSON, its BIN chunk)."""
    import numpy as np
    import trimesh
    from PIL import Image

    box = trimesh.creation.box()
    if textured:
        uv = np.c_[box.vertices[:, 0] + 0.5, box.vertices[:, 1] + 0.5]
        box.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.new("RGB", (4, 4), "lime"))
    data = box.export(file_type="glb")
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + n])
    m = struct.unpack_from("<I", data, 20 + n)[0]
    return doc, bytearray(data[28 + n : 28 + n + m])


def _write_glb(path: Path, doc: dict, binary: bytes) -> Path:
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    binary = bytes(binary) + b"\0" * (-len(binary) % 4)
    body = (
        struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(binary), b"BIN\0")
    )
    body += binary
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return path


def test_a_glb_is_held_to_its_bin_chunk(tmp_path):
    from viewer.geometry.readers import read_mesh

    doc, binary = _glb()
    assert len(read_mesh(_write_glb(tmp_path / "ok.glb", doc, binary)).cells) == 12
    doc["accessors"][_position(doc)]["count"] = 50_000_000
    got = _child_read(_write_glb(tmp_path / "count.glb", doc, binary))
    assert "needs 600000000 bytes" in got["error"], got
    doc, binary = _glb()
    doc["bufferViews"][0]["byteLength"] = len(binary) + 4096  # past the BIN chunk's end
    got = _child_read(_write_glb(tmp_path / "view.glb", doc, binary))
    assert f"which holds {len(binary) + (-len(binary) % 4)} bytes" in got["error"], got


@pytest.mark.gpu
def test_a_glb_texture_that_is_not_an_image_says_so(tmp_path):
    doc, binary = _glb(textured=True)
    view = doc["bufferViews"][doc["images"][0]["bufferView"]]
    start = view.get("byteOffset", 0)
    binary[start : start + view["byteLength"]] = bytes(view["byteLength"])  # PNG -> zeros
    mesh = _write_glb(tmp_path / "tex.glb", doc, binary)
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(mesh), "-o", str(tmp_path / "o.png")],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == 0 and len(lines) == 1, r.stderr
    assert "tex.glb: texture image 0 of" in lines[0] and "is not an image" in lines[0], lines


def _png_header(w: int, h: int) -> bytes:
    """A PNG that declares w x h pixels: Pillow opens it from its header alone."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", ihdr)
        + chunk(b"IDAT", zlib.compress(b""))
        + chunk(b"IEND", b"")
    )


@pytest.mark.gpu
@pytest.mark.parametrize(
    "image,fragment",
    [
        (_png_header(60000, 60000), "of 3600000000 pixels is larger than 67108864 pixels"),
        (_png_header(13000, 13000), "13000 x 13000 pixels is larger than 67108864 pixels"),
        (b"this is not an image", "is not an image Pillow can read"),
        (b"", "is not an image Pillow can read"),
        (b"KTX2", "is KTX2, which is not supported"),
    ],
    ids=["60000px", "13000px", "not-an-image", "empty", "ktx2"],
)
def test_every_dropped_texture_says_so_in_one_line(tmp_path, image, fragment):
    doc = _gltf_doc(textured=True)
    assert doc["images"] and doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]
    doc["images"][0] = {"uri": "data:image/png;base64," + base64.b64encode(image).decode()}
    if image == b"KTX2":
        doc["images"][0]["mimeType"] = "image/ktx2"  # trimesh skips these at debug level
    mesh = _write(tmp_path / "tex.gltf", doc)
    lines = _shot_warnings(mesh, tmp_path / "o.png")
    assert len(lines) == 1 and fragment in lines[0] and "tex.gltf" in lines[0], lines
    assert "drawn without it" in lines[0]


def _shot_warnings(mesh: Path, out: Path) -> list[str]:
    """`viewer shot MESH -o OUT` in a child process: it writes OUT, exit 0; its stderr lines."""
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(mesh), "-o", str(out), "--size", "32x24"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 0 and out.exists(), r.stderr
    return [x for x in r.stderr.splitlines() if x.strip()]


OBJ_TEX = (
    "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl m\nf 1/1 2/2 3/3\n"
)
PLY_TEX = (
    "ply\nformat ascii 1.0\ncomment TextureFile tex.png\nelement vertex 3\nproperty float x\n"
    "property float y\nproperty float z\nproperty float s\nproperty float t\nelement face 1\n"
    "property list uchar int vertex_indices\nend_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"
)


def _textured_dae() -> str:
    """blue_cube.dae with its diffuse colour replaced by the texture tex.png."""
    s = (MESHES / "blue_cube.dae").read_text()
    s = s.replace(
        "<library_images/>",
        '<library_images><image id="tex"><init_from>tex.png</init_from></image></library_images>',
    )
    s = s.replace(
        "<profile_COMMON>",
        '<profile_COMMON><newparam sid="s-surface"><surface type="2D"><init_from>tex'
        '</init_from></surface></newparam><newparam sid="s-sampler"><sampler2D><source>'
        "s-surface</source></sampler2D></newparam>",
        1,
    )
    return s.replace(
        '<color sid="diffuse">0 0.05155162 0.3791305 1</color>',
        '<texture texture="s-sampler" texcoord="UVMap"/>',
    )


@pytest.mark.gpu
@pytest.mark.parametrize("kind", ["obj", "ply", "dae"])
@pytest.mark.parametrize(
    "image,fragment",
    [
        (_png_header(60000, 60000), "tex.png of 3600000000 pixels is larger than 67108864"),
        (b"this is not an image", "tex.png is not an image Pillow can read (cannot identify"),
    ],
    ids=["60000px", "not-an-image"],
)
def test_side_file_textures_that_cannot_be_opened_say_so(tmp_path, kind, image, fragment):
    (tmp_path / "tex.png").write_bytes(image)
    (tmp_path / "m.mtl").write_text("newmtl m\nKd 1 1 1\nmap_Kd tex.png\n")
    mesh = tmp_path / f"t.{kind}"
    mesh.write_text({"obj": OBJ_TEX, "ply": PLY_TEX, "dae": _textured_dae()}[kind])
    lines = _shot_warnings(mesh, tmp_path / "o.png")
    assert len(lines) == 1 and fragment in lines[0] and mesh.name in lines[0], lines
    assert "object at 0x" not in lines[0]


def test_a_readable_texture_draws_and_warns_nothing(tmp_path):
    from viewer.geometry.readers import read_mesh

    warned = []
    import logging

    class Keep(logging.Handler):
        def emit(self, record):
            warned.append(record.getMessage())

    log = logging.getLogger("viewer")
    log.addHandler(keep := Keep())
    try:
        m = read_mesh(_write(tmp_path / "tex.gltf", _gltf_doc(textured=True)))
    finally:
        log.removeHandler(keep)
    assert warned == []
    tex = m.part_materials[0].texture
    assert tex is not None and tex.shape == (4, 4, 4) and (tex[..., 1] == 255).all()
