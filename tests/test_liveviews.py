"""A PNG's carried scene (checking/liveviews.py) is read as a scene file's text is: the
nesting limit and TOML errors give one line naming the PNG, never a RecursionError."""

from __future__ import annotations

import struct
import zlib

import pytest

from viewer.checking.liveviews import SCENE_KEY, png_scene
from viewer.errors import ViewerError


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def png_with_scene(path, text: str) -> None:
    """A 1x1 grey PNG written byte by byte here, carrying `text` in a tEXt chunk."""
    ihdr = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    pixels = zlib.compress(b"\x00\x80")
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"tEXt", SCENE_KEY.encode("latin-1") + b"\0" + text.encode("latin-1"))
        + _chunk(b"IDAT", pixels)
        + _chunk(b"IEND", b"")
    )


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("a = " + "[" * 5000 + "]" * 5000 + "\n", "nested 5000 deep (at most 64)"),
        ("[[mesh]\npath = 1\n", "invalid TOML"),
    ],
)
def test_a_carried_scene_too_deep_or_broken_is_one_line_naming_the_png(tmp_path, text, words):
    png = tmp_path / "a.png"
    png_with_scene(png, text)
    with pytest.raises(ViewerError) as e:
        png_scene(png, tmp_path)
    msg = str(e.value)
    assert "\n" not in msg and "a.png" in msg and "its scene" in msg and words in msg, msg
