"""`viewer shot ... -o DIR --resume`: what an output was made from, kept in its PNG.

A newer output is not enough to skip an item: a run at another `--size` (or shading, eye,
encoding, ...) over the same inputs must draw it again. Each batch PNG records, in the text
chunk `viewer:made-from` beside its scene, the flags that shape its pixels and its input files
(path, size, modification time); `--resume` skips an item only where that record equals the
one this run would write.
"""

from __future__ import annotations

import argparse
import json
import os
import struct
from typing import Any

from viewer.files import stamp

KEY = "viewer:made-from"
# Flags that say where things go or how the run goes, not what the pixels are. Every other
# flag counts, so a flag added later re-renders rather than skips.
NOT_PIXELS = frozenset(
    {
        "input",
        "output",
        "argv",
        "debug",
        "explain",
        "json",
        "resume",
        "workers",
        "dask",
        "progress",
        "timeout",
        "reference",
        "diff",
        "made_from",
        "func",
    }
)
MAX_HEAD = 64 << 20  # bytes of chunks read before IDAT (our text chunks come first)


def made_from(options: argparse.Namespace, stamps: tuple[str, ...]) -> str:
    """The record of one item: the pixel-shaping flags and the files, as canonical JSON."""
    flags = {k: v for k, v in sorted(vars(options).items()) if k not in NOT_PIXELS}
    files = []
    for s in stamps:
        st = stamp(s)
        if st.exists:
            files.append([os.path.abspath(s), st.size, st.mtime_ns])
        else:
            files.append([os.path.abspath(s), None, None])
    doc = {"flags": flags, "files": files}
    return json.dumps(doc, sort_keys=True, default=_plain, separators=(",", ":"))


def _plain(v: Any) -> Any:
    """Values argparse gives (tuples, Paths) as JSON."""
    return list(v) if isinstance(v, (tuple, set, frozenset)) else str(v)


def recorded(png: str) -> str | None:
    """The `viewer:made-from` text of a PNG, or None (no such chunk, not a PNG, unreadable):
    then the item is drawn again."""
    try:
        with open(png, "rb") as f:
            if f.read(8) != b"\x89PNG\r\n\x1a\n":
                return None
            read = 8
            while read < MAX_HEAD:
                head = f.read(8)
                if len(head) < 8:
                    return None
                length, kind = struct.unpack(">I4s", head)
                if kind in (b"IDAT", b"IEND") or read + length > MAX_HEAD:
                    return None
                data = f.read(length)
                f.read(4)  # the CRC
                read += 12 + length
                if kind == b"iTXt" and data.startswith(KEY.encode("latin-1") + b"\0"):
                    # keyword \0, compression flag and method, language \0, keyword \0, text
                    rest = data[len(KEY) + 3 :]
                    _, _, rest = rest.partition(b"\0")
                    _, _, text = rest.partition(b"\0")
                    return text.decode("utf-8")
    except (OSError, UnicodeDecodeError, struct.error):
        return None
    return None


def up_to_date(output: str, options: argparse.Namespace, stamps: tuple[str, ...]) -> bool:
    """--resume: `output` was made from these files with these flags."""
    return recorded(output) == made_from(options, stamps)
