"""A [[mesh]] table's scalar-field keys (docs/fields.md), checked with the scene file's
rules and messages: spec.py's `_mesh` and the flags and keywords (fieldflags.py) share it.
Its own module so that spec.py stays within the line limit and imports nothing back.
"""

from __future__ import annotations

from typing import Any


def field_keys(c: Any, t: dict, key: str) -> dict[str, Any]:
    """A [[mesh]] table's field keys (scalars, cmap, clim, log, bands, nan_color)."""
    kw: dict[str, Any] = {}
    for k in ("scalars", "cmap"):
        if k in t:
            v = t[k]
            if not isinstance(v, str) or not v:
                raise c.err(f"{key}.{k}", f"expected a name string, got {v!r}")
            kw[k] = v
    if "clim" in t:
        v = t["clim"]
        if not isinstance(v, list) or len(v) != 2:
            raise c.err(f"{key}.clim", f"expected [lo, hi] of two numbers, got {v!r}")
        lo, hi = (c.number(x, f"{key}.clim") for x in v)
        if not lo < hi:
            raise c.err(f"{key}.clim", f"lo must be below hi, got {v!r}")
        kw["clim"] = (lo, hi)
    if "log" in t:
        kw["log"] = c.boolean(t["log"], f"{key}.log")
    if "bands" in t:
        kw["bands"] = c.integer(t["bands"], f"{key}.bands", 0, 256)
    if "nan_color" in t:
        kw["nan_color"] = c.color(t["nan_color"], f"{key}.nan_color")
    if kw.get("log") and "clim" in kw and kw["clim"][0] <= 0:
        raise c.err(f"{key}.clim", f"log scale needs positive limits, got {list(kw['clim'])}")
    return kw
