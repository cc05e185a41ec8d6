"""The one PLY header parse (viewer/geometry/plyheader.py), on headers written here."""

from __future__ import annotations

import pytest

from viewer.geometry.plyheader import PlyHeaderError, parse_header

PLAIN = (
    b"ply\nformat binary_little_endian 1.0\ncomment made here\nelement vertex 3\n"
    b"property float x\nproperty double y\nproperty float z\nelement face 1\n"
    b"property list uchar int vertex_indices\nend_header\n"
)


def test_a_plain_binary_header_is_read_as_written():
    h = parse_header(PLAIN + b"\x00" * 8)
    assert (h.order, h.version, h.body) == ("<", "1.0", len(PLAIN))
    assert [(e.name, e.count) for e in h.elements] == [("vertex", 3), ("face", 1)]
    vertex, face = h.elements
    assert [(p.name, p.dtype, p.count_dtype) for p in vertex.properties] == [
        ("x", "f4", None),
        ("y", "f8", None),
        ("z", "f4", None),
    ]
    assert [(p.name, p.dtype, p.count_dtype) for p in face.properties] == [
        ("vertex_indices", "i4", "u1")
    ]
    assert h.regular and not h.textured and not h.trailing


@pytest.mark.parametrize(
    ("line", "regular"),
    [
        (b"element extra 2 more", False),  # extra words: lenient parse, not the plain grammar
        (b"element extra +2", False),
        (b"frobnicate 1", False),  # an unknown keyword is skipped
        (b"obj_info anything", True),
    ],
)
def test_lines_outside_the_plain_grammar_are_marked(line, regular):
    head = PLAIN.replace(b"end_header", line + b"\nend_header")
    assert parse_header(head).regular is regular


def test_texture_comments_trailing_text_and_ascii_are_marked():
    textured = PLAIN.replace(b"comment made here", b"comment TextureFile a.png")
    assert parse_header(textured).textured
    assert parse_header(PLAIN.replace(b"end_header\n", b"end_header junk\n")).trailing
    assert parse_header(PLAIN.replace(b"end_header\n", b"end_header")).trailing
    ascii_ = parse_header(PLAIN.replace(b"binary_little_endian", b"ascii"))
    assert ascii_.order is None and ascii_.version == "1.0"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"plx\nend_header\n", "not a PLY file"),
        (b"ply\nformat weird 1.0\nend_header\n", "unknown PLY format 'weird'"),
        (b"ply\nproperty float x\nend_header\n", "malformed PLY header line 'property float x'"),
        (b"ply\nelement vertex many\nend_header\n", "malformed PLY header line"),
        (b"ply\nelement v 1\nproperty flot x\nend_header\n", "malformed PLY header line"),
    ],
)
def test_malformed_headers_name_the_problem(data, message):
    with pytest.raises(PlyHeaderError, match=message):
        parse_header(data)


def test_texture_file_names_in_their_order():
    head = b"ply\ncomment TextureFile a b.png\ncomment texturefile c.png\nend_header\n"
    after = parse_header(head + b"comment TextureFile late.png\n")
    assert after.texture_files == ("a b.png", "c.png") and after.textured
    assert parse_header(PLAIN).texture_files == ()


def test_texture_file_names_are_utf8_whatever_the_header_encoding():
    """A name's own bytes as UTF-8 (\xc3\x85 is "\u00c5"; as Latin-1, \x85 would end a line),
    also where the header is read as ASCII (plystrips.py)."""
    head = PLAIN.replace(b"comment made here", "comment TextureFile \u00c5 x.png".encode())
    for encoding in ("latin-1", "ascii"):
        h = parse_header(head, encoding)
        assert h.texture_files == ("\u00c5 x.png",)
