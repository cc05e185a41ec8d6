"""Zip archives (3MF, a zipped COLLADA) and the XML inside them, read within budgets.

Only the members the format needs are read (3MF: `_rels/.rels` and the `.model` parts; a
zipped `.dae`: its one COLLADA document), each within a size budget and all of them within a
total, checked against the zip's own headers before inflating and held again while inflating
(headers can lie), as the PNG limit is. What trimesh gets is a new archive in memory holding
only those members, their XML checked by `xmlsafe.safe_xml`; a 3MF's build is bounded too
(trimesh's scene building is quadratic in the instances of one object: 4,000 take 1.2 s,
100,000 minutes).
"""

from __future__ import annotations

import io
import re
import struct
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path

from viewer.errors import MeshError
from viewer.files import LIMITS, MiB, describe
from viewer.geometry.xmlsafe import safe_parser, safe_xml

MEMBER_BYTES = LIMITS["side file"]  # one member, inflated: 256 MiB, as a side file
TOTAL_BYTES = 512 * MiB  # every member read, inflated, together
MAX_MEMBERS = 10_000  # entries in the central directory (300,000: 1.2 s, 250 MB to list)
MAX_INSTANCES = 2000  # 3MF build items, each counted once per nested component it reaches
_CHUNK = 4 * MiB


def _check_directory(path: Path, where: str) -> None:
    """The central directory's entry count from the end record, before zipfile lists it
    (a million empty entries are a few tens of MB on disk and GBs as ZipInfo objects)."""
    try:
        with open(path, "rb") as f:
            # CPython's private helpers, absent from typeshed; AttributeError is caught below
            end = zipfile._EndRecData(f)  # type: ignore[attr-defined]  # the end record zipfile reads
        entries = end[zipfile._ECD_ENTRIES_TOTAL] if end else 0  # type: ignore[attr-defined]
        directory = end[zipfile._ECD_SIZE] if end else 0  # type: ignore[attr-defined]
    except (AttributeError, IndexError, TypeError, OSError, struct.error):
        return  # another zipfile than CPython's: its own reading decides
    if entries > MAX_MEMBERS or directory > MAX_MEMBERS * 1024:
        raise MeshError(
            f"{where}: a zip archive of {entries} entries, more than the {MAX_MEMBERS} "
            "limit; refused before listing them"
        )


def read_members(path: Path, wanted: Callable[[str], bool], what: str) -> dict[str, bytes]:
    """{member name: bytes} of the members `wanted` accepts, within the budgets above."""
    where = describe(path)
    _check_directory(path, where)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zlib.error, ValueError, EOFError) as e:
        raise MeshError(f"{where}: not a readable zip archive ({e}); a {what} is one") from None
    with zf:
        infos = [i for i in zf.infolist() if not i.is_dir() and wanted(i.filename)]
        total = sum(i.file_size for i in infos)
        for i in infos:  # the headers' word first: nothing is inflated past a budget
            if i.file_size > MEMBER_BYTES:
                raise _too_large(where, i.filename, i.file_size, MEMBER_BYTES, "per member")
        if total > TOTAL_BYTES:
            raise _too_large(where, "its members", total, TOTAL_BYTES, "in total")
        out: dict[str, bytes] = {}
        for i in infos:
            out[i.filename] = _inflate(zf, i, where)
    return out


def _inflate(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str) -> bytes:
    """One member's bytes, refused the moment they pass its declared size or the budget."""
    limit = min(info.file_size, MEMBER_BYTES)
    chunks, got = [], 0
    try:
        with zf.open(info) as f:
            while chunk := f.read(min(_CHUNK, limit + 1 - got)):
                got += len(chunk)
                if got > limit:
                    raise MeshError(
                        f"{where}: member {describe(info.filename)} inflates beyond the "
                        f"{info.file_size} bytes its header declares; a damaged or hostile "
                        "archive (re-export it)"
                    )
                chunks.append(chunk)
                if got == limit:
                    break
    except (zipfile.BadZipFile, zlib.error, EOFError, RuntimeError, NotImplementedError) as e:
        raise MeshError(
            f"{where}: member {describe(info.filename)} cannot be read ({e}); re-export it"
        ) from None
    return b"".join(chunks)


def _too_large(where: str, member: str, size: int, limit: int, kind: str) -> MeshError:
    return MeshError(
        f"{where}: {describe(member)} would inflate to {size / MiB:.0f} MiB, more than the "
        f"{limit / MiB:.0f} MiB limit {kind}; refused before inflating"
    )


def _is_3mf_part(name: str) -> bool:
    low = name.lower()
    return low == "_rels/.rels" or low.endswith(".model")


# Elements of a 3MF model part, as bytes patterns (the text is UTF-8 after safe_xml).
_OBJECT = re.compile(rb"<(?:[\w.-]+:)?object\b[^>]*?\bid\s*=\s*[\"']([^\"']*)[\"']")
_COMPONENT = re.compile(rb"<(?:[\w.-]+:)?component\b[^>]*?\bobjectid\s*=\s*[\"']([^\"']*)[\"']")
_ITEM = re.compile(rb"<(?:[\w.-]+:)?item\b[^>]*?\bobjectid\s*=\s*[\"']([^\"']*)[\"']")


def count_instances(model: bytes) -> int:
    """How many meshes a 3MF model part's build places: each build item once per path
    through nested components (a cycle counts as unbounded), in one linear scan."""
    children: dict[bytes, list[bytes]] = {}
    current: bytes | None = None
    for m in re.finditer(_OBJECT.pattern + b"|" + _COMPONENT.pattern, model):
        if m.group(1) is not None:
            current = m.group(1)
            children.setdefault(current, [])
        elif current is not None:
            children[current].append(m.group(2))
    memo: dict[bytes, int] = {}

    def paths(obj: bytes, depth: int) -> int:
        if obj in memo:
            return memo[obj]
        if depth > min(len(children), 100):  # a cycle, or nesting no exporter writes
            return MAX_INSTANCES + 1
        kids = children.get(obj) or []
        n = 1 if not kids else 0
        for k in kids:
            n += paths(k, depth + 1)
            if n > MAX_INSTANCES:
                break
        memo[obj] = min(n, MAX_INSTANCES + 1)
        return memo[obj]

    total = 0
    for m in _ITEM.finditer(model):
        total += paths(m.group(1), 0)
        if total > MAX_INSTANCES:
            break
    return total


def checked_3mf_parts(path: Path) -> dict[str, bytes]:
    """{member name: UTF-8 XML} of a 3MF's relationships and model parts, within the
    budgets, each without a DTD, the build bounded: what any reader of a 3MF's XML (trimesh
    here, a colour reader beside it) should parse, never the archive itself."""
    where = describe(path)
    members = read_members(path, _is_3mf_part, "3MF")
    if not any(n.lower().endswith(".model") for n in members):
        raise MeshError(f"{where}: no 3D model part (.model) in the archive; not a 3MF file")
    instances = 0
    for name in members:
        members[name] = data = safe_xml(members[name], f"{where}: {describe(name)}")
        if name.lower().endswith(".model"):
            instances += count_instances(data)
            if instances > MAX_INSTANCES:
                raise MeshError(
                    f"{where}: its build places more than {MAX_INSTANCES} meshes (build "
                    "items times nested components); refused, as reading them would "
                    "take minutes (split the plate or merge the copies)"
                )
    return members


def prepared_3mf(path: Path) -> tuple[io.BytesIO, bytes | None]:
    """The 3MF as a new archive of only its relationships and model parts, each checked,
    and the checked model part colors3mf.py reads colours from (None without colours): the
    archive unzipped and checked once."""
    from viewer.geometry.colors3mf import colour_part

    members = checked_3mf_parts(path)
    colours = colour_part(members)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as out:
        for name in list(members):
            out.writestr(name, members.pop(name))  # each copy let go once written
    buf.seek(0)
    return buf, colours


def prepared_dae(path: Path) -> io.BytesIO:
    """The COLLADA document (from a zipped `.dae` too), its XML checked."""
    where = describe(path)
    if zipfile.is_zipfile(path):  # pycollada opens any zip (a prefix allowed) and reads
        # its first .dae member: read it here, within the budgets, instead
        _check_directory(path, where)
        try:
            with zipfile.ZipFile(path) as zf:
                names = [n for n in zf.namelist() if n.upper().endswith(".DAE")]
        except (zipfile.BadZipFile, ValueError, EOFError) as e:
            raise MeshError(f"{where}: not a readable zip archive ({e})") from None
        names = [n for n in names if "MACOSX" not in n] or names  # pycollada's choice
        if not names:
            raise MeshError(f"{where}: a zip archive with no .dae document inside")
        member = names[0]
        data = read_members(path, lambda n: n == member, "zipped COLLADA")[member]
        where = f"{where}: {describe(member)}"
    else:
        data = path.read_bytes()
    data = safe_xml(data, where)
    if zipfile.is_zipfile(io.BytesIO(data)):  # a zip inside the checked text: never opened
        raise MeshError(f"{where}: XML that holds a zip archive; not a COLLADA document")
    _guard_pycollada()
    return io.BytesIO(data)


def _guard_pycollada() -> None:
    """pycollada parses with its own `XMLParser(huge_tree=True)`: have it use one that
    resolves no entity and fetches nothing, behind the DOCTYPE refusal (set each time, so it
    holds whichever module imported pycollada first)."""
    import collada

    def tree(file):  # noqa: ANN001, ANN202 (pycollada's own signature)
        from lxml import etree

        return etree.parse(file, parser=safe_parser())

    for module in (collada, getattr(collada, "xmlutil", None)):
        if module is not None and hasattr(module, "createElementTree"):
            module.createElementTree = tree


def prepare(path: Path) -> tuple[io.BytesIO, bytes | None] | None:
    """What trimesh should read instead of the file (3MF, COLLADA), with a 3MF's checked
    colour part (prepared_3mf; None for COLLADA); None: the file."""
    ext = path.suffix.lower()
    if ext == ".3mf":
        return prepared_3mf(path)
    if ext == ".dae":
        return prepared_dae(path), None
    return None
