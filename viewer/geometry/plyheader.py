"""A PLY header, parsed in one place for fastread.py (plain binary PLY), plystrips.py
(triangle strips) and plytextures.py (MeshLab's TextureFile comments), each reading at most
`MAX_HEADER` bytes of it.

The parse is lenient the way plystrips needs it (unknown keywords and extra words skipped, a
missing `format` read as ASCII) and records what the strict fast path refuses (`regular`: a
line outside the plain grammar; `textured`; text after `end_header`), so both read one
grammar and neither its own copy of it.
"""

from __future__ import annotations

from dataclasses import dataclass

PLY_TYPES = {  # PLY's scalar type names -> numpy dtype codes
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
MAX_HEADER = 1 << 16  # `end_header` must lie within this many bytes


class PlyHeaderError(Exception):
    """A header that cannot be read; its message names the problem (not the file)."""


@dataclass(frozen=True)
class PlyProperty:
    name: str
    dtype: str  # numpy type code without byte order (a list's items)
    count_dtype: str | None = None  # a list property's count type; None: a scalar


@dataclass(frozen=True)
class PlyElement:
    name: str
    count: int
    properties: list[PlyProperty]  # filled in header order while the header is read


@dataclass(frozen=True)
class PlyHeader:
    """What a PLY header says, and where its body starts."""

    order: str | None  # "<" or ">" for binary, None for ASCII (or no format line)
    version: str | None  # the format line's version ("1.0")
    elements: list[PlyElement]
    body: int  # offset of the first byte after the header
    # Every line in the plain grammar: one format line of three words, `element NAME
    # DIGITS`, `property TYPE NAME`, `property list TYPE TYPE NAME`, comments, obj_info.
    regular: bool
    textured: bool  # a `comment TextureFile` line (MeshLab's textures)
    trailing: bool  # text after `end_header` on its line, or no newline ending it
    # The names of the `comment TextureFile NAME` lines in their order (UTF-8, spaces kept):
    # MeshLab's several textures (plytextures.py).
    texture_files: tuple[str, ...] = ()


def parse_header(data: bytes, encoding: str = "latin-1") -> PlyHeader:
    """The header at the start of `data` (`encoding`: how its lines are decoded, errors
    replaced). Raises PlyHeaderError where it is no PLY header or a line is malformed."""
    end = data.find(b"end_header", 0, MAX_HEADER)
    if not data.startswith(b"ply") or end < 0:
        raise PlyHeaderError("not a PLY file (no 'ply' ... 'end_header' header)")
    nl = data.find(b"\n", end)
    body = len(data) if nl < 0 else nl + 1
    trailing = nl < 0 or bool(data[end + 10 : nl].strip())
    order: str | None = None
    version: str | None = None
    formats = 0
    regular = True
    textured = False
    elements: list[PlyElement] = []
    names: list[str] = []
    text: list[str] = []
    for line in data[:end].split(b"\n"):  # single-byte `encoding`: the same lines as
        # decoding the header whole; a texture's name decoded as UTF-8 from its own bytes
        words_b = line.decode("utf-8", errors="replace").strip().split(None, 2)
        if len(words_b) == 3 and words_b[0] == "comment" and words_b[1].lower() == "texturefile":
            names.append(words_b[2].strip())
        text += line.decode(encoding, "replace").splitlines()
    for raw in text[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            if len(words) > 1 and words[0] == "comment" and "texturefile" in words[1].lower():
                textured = True
            continue
        key, n = words[0], len(words)
        try:
            if key == "format":
                if words[1] not in FORMATS:
                    raise PlyHeaderError(f"unknown PLY format {words[1]!r}")
                order = FORMATS[words[1]]
                version = words[2] if n > 2 else None
                formats += 1
                regular = regular and n == 3 and formats == 1
            elif key == "element":
                elements.append(PlyElement(words[1], int(words[2]), []))
                regular = regular and n == 3 and words[2].isdigit()
            elif key == "property":
                if words[1] == "list":
                    prop = PlyProperty(words[4], PLY_TYPES[words[3]], PLY_TYPES[words[2]])
                    regular = regular and n == 5
                else:
                    prop = PlyProperty(words[2], PLY_TYPES[words[1]])
                    regular = regular and n == 3
                elements[-1].properties.append(prop)
            else:
                regular = False
        except (IndexError, KeyError, ValueError):
            raise PlyHeaderError(f"malformed PLY header line {raw.strip()!r}") from None
    return PlyHeader(order, version, elements, body, regular, textured, trailing, tuple(names))
