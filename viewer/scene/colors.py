"""Colours: the lecture's two colour systems (RGB and HSV), and CSS colour names, to linear RGB
floats in 0..1.

No gamma is applied anywhere: "#rrggbb" is each byte / 255, as the illumination model takes it.
"""

from __future__ import annotations

import math
import re
from typing import Any

from viewer.errors import SceneError

RGB = tuple[float, float, float]

_HEX = re.compile(r"^#([0-9a-fA-F]{6})$")
_NAME = re.compile(r"^[a-zA-Z]+$")
_HSV = re.compile(r"^hsv\(\s*([^,\s]+)\s*,\s*([^,\s]+)\s*,\s*([^,\s)]+)\s*\)$", re.IGNORECASE)


def hsv_to_rgb(h: float, s: float, v: float) -> RGB:
    """HSV (h in degrees, s and v in 0..1) to RGB, the hexcone model."""
    h = h % 360.0
    c = v * s
    hp = h / 60.0
    x = c * (1.0 - abs(hp % 2.0 - 1.0))
    sector = int(hp) % 6
    r, g, b = [(c, x, 0.0), (x, c, 0.0), (0.0, c, x), (0.0, x, c), (x, 0.0, c), (c, 0.0, x)][sector]
    m = v - c
    return (r + m, g + m, b + m)


def css_color(name: str, where: str) -> RGB:
    """A CSS3 colour name ("steelblue", any case) as its sRGB bytes / 255, as "#rrggbb" is
    read (no gamma: the model takes the bytes' values); unknown: one line naming `where`."""
    import webcolors  # the CSS table, read only when a name is given

    try:
        rgb = webcolors.name_to_rgb(name.lower())
    except ValueError:
        raise SceneError(f"{where}: {name!r} is not a CSS colour name") from None
    return (rgb.red / 255.0, rgb.green / 255.0, rgb.blue / 255.0)


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def parse_color(value: Any, where: str, *, allow_above_one: bool = False) -> RGB:
    """Parse `[r,g,b]`, `"#rrggbb"` or `"hsv(h,s,v)"`; `where` names the key for errors.

    Intensities (`allow_above_one`) may exceed 1 (they saturate per channel in the pixel);
    material colours must lie in 0..1. A bare number is a grey (useful for intensities).
    """
    if _finite(value):
        value = [value, value, value]
    if isinstance(value, (list, tuple)):
        if len(value) != 3 or not all(_finite(c) for c in value):
            raise SceneError(f"{where}: expected [r, g, b] of three numbers, got {value!r}")
        rgb = tuple(float(c) for c in value)
    elif isinstance(value, str):
        text = value.strip()
        m = _HEX.match(text)
        if m:
            h = m.group(1)
            rgb = tuple(int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4))
        elif _NAME.match(text):
            rgb = css_color(text, where)
        else:
            m = _HSV.match(text)
            if not m:
                raise SceneError(
                    f'{where}: colour {value!r} is not [r, g, b], "#rrggbb", "hsv(h, s, v)" '
                    "or a CSS colour name"
                )
            try:
                h, s, v = (float(g) for g in m.groups())
            except ValueError:
                raise SceneError(f"{where}: hsv() needs three numbers, got {value!r}") from None
            if not all(math.isfinite(t) for t in (h, s, v)):
                raise SceneError(f"{where}: hsv() values must be finite, got {value!r}")
            if not (0.0 <= s <= 1.0 and 0.0 <= v <= 1.0):
                raise SceneError(f"{where}: hsv() needs s and v in 0..1, got {value!r}")
            rgb = hsv_to_rgb(h, s, v)
    else:
        raise SceneError(f"{where}: expected a colour, got {type(value).__name__} {value!r}")
    lo_ok = all(c >= 0.0 for c in rgb)
    hi_ok = allow_above_one or all(c <= 1.0 for c in rgb)
    if not (lo_ok and hi_ok):
        rng = ">= 0" if allow_above_one else "in 0..1"
        raise SceneError(f"{where}: colour components must be {rng}, got {list(rgb)}")
    return rgb  # type: ignore[return-value]
