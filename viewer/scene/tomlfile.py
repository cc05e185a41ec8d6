"""A scene or figure file's TOML document read within the limits: a regular file, its size,
UTF-8, and a nesting depth the parser's recursion survives; each failure one line naming
the file. Apart from spec.py, which turns the document into a `Scene`."""

from __future__ import annotations

import sys
from pathlib import Path

from viewer.errors import SceneError, ViewerError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

MAX_NESTING = 64  # arrays and inline tables inside each other: a scene needs 3


def _nesting(text: str) -> int:
    """The deepest [ / { nesting outside strings and comments (the parser recurses on it)."""
    depth = best = 0
    quote = None
    i, n = 0, len(text)
    while i < n:
        ch = text[i]
        if quote:
            if ch == "\\" and quote == '"':
                i += 1
            elif text.startswith(quote, i):
                i += len(quote) - 1
                quote = None
        elif ch == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif ch in "\"'":
            quote = ch * 3 if text.startswith(ch * 3, i) else ch
            i += len(quote) - 1
        elif ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth = max(0, depth - 1)
        i += 1
    return best


def read_toml(p: Path) -> dict:
    """A scene file's TOML document, read within the limits (regular file, size, nesting);
    each failure one line naming the file. Scene files and figure files (scene/panels.py)
    are read by this one function."""
    from viewer.files import describe, read_regular

    name = describe(p)
    if not p.exists() and not p.is_symlink():
        raise SceneError(f"{name}: no such scene file")
    try:
        raw = read_regular(p, "scene")  # a FIFO or /dev/zero is one line, never a hang
    except ViewerError as e:
        raise SceneError(str(e)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise SceneError(f"{name}: not a UTF-8 text (TOML) file") from None
    return loads_toml(text, name)


def loads_toml(text: str, name: str) -> dict:
    """A TOML text parsed within the nesting limit; SceneError `name: invalid TOML: ...`
    otherwise. Scene files and the scenes PNGs carry (checking/liveviews.py) share it."""
    depth = _nesting(text) if text.count("[") + text.count("{") > MAX_NESTING else 0
    if depth > MAX_NESTING:
        raise SceneError(f"{name}: invalid TOML: nested {depth} deep (at most {MAX_NESTING})")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"{name}: invalid TOML: {e}") from None
    return data
