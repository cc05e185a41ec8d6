"""The up axis a mesh file states about itself: COLLADA's `<asset><up_axis>` (Y_UP, the
default, Z_UP or X_UP). Other formats fix theirs in their specification (rendering/camera.py,
FORMAT_UP). Read with a plain search of the file's head, not an XML parser: the root `<asset>`
is the COLLADA element's first child, and this runs for every frame of an orbit (cached on the
file's identity), so it must neither parse a whole hostile document nor expand its entities.
"""

from __future__ import annotations

import functools
import os
import re

from viewer.files import stamp

# COLLADA 1.4/1.5 <asset>: "X_UP: up is +X; Y_UP: +Y (the default); Z_UP: +Z".
_AXES = {b"X_UP": (1.0, 0.0, 0.0), b"Y_UP": (0.0, 1.0, 0.0), b"Z_UP": (0.0, 0.0, 1.0)}
_HEAD = 1 << 16  # the root <asset> comes first; its up_axis is well inside 64 KiB
_OPEN = re.compile(rb"<(?:[A-Za-z_][\w.-]*:)?asset[\s>]")
_CLOSE = re.compile(rb"</(?:[A-Za-z_][\w.-]*:)?asset\s*>")
_UP = re.compile(rb"<(?:[A-Za-z_][\w.-]*:)?up_axis\s*>\s*([XYZ]_UP)\s*<", re.S)


def file_up(path: str | os.PathLike) -> tuple[float, float, float] | None:
    """The up axis `path` states (a COLLADA file's root `<asset><up_axis>`), or None where it
    states none (another format, no up_axis, an unreadable file)."""
    p = os.fspath(path)
    if os.path.splitext(p)[1].lower() != ".dae":
        return None
    st = stamp(p)
    if not st.exists:
        return None
    return _collada_up(p, st.mtime_ns, st.size)


@functools.lru_cache(maxsize=256)
def _collada_up(path: str, mtime_ns: int, size: int) -> tuple[float, float, float] | None:
    try:
        with open(path, "rb") as f:
            head = f.read(_HEAD)
    except OSError:
        return None
    # The first <asset> is the root's (a node's own comes after it); one pass each way, so a
    # head of many unclosed <asset tags costs no more than one.
    start = _OPEN.search(head)
    if start is None:
        return None
    end = _CLOSE.search(head, start.end())
    up = _UP.search(head, start.end(), end.start() if end else len(head))
    return _AXES.get(up.group(1)) if up else None
