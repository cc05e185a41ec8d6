"""Colour maps for scalar fields: the table a field is looked up in (rendering/legend.py
holds the `Legend` a frame maps a field through). A colour model, like colors.py: layer 1,
so the flags and the scene file check a map's name before anything loads.

The tables come from matplotlib's colour-map registry (colorcet's maps too where colorcet is
installed: importing it registers them), never from hand-typed lists. A table is the map
sampled at `size` evenly spaced points of 0..1 (entry k at t = k / (size - 1)); its colours
are the model's colour values (Cd and Ca), used as they are by linear output and encoded
with the final pixel by sRGB output. Phong's per-fragment lookup interpolates linearly
between neighbouring entries of the TABLE_SIZE table (shaders/field.glsl); `bands` N draws
the N entries of an N-entry table, each over 1/N of the range.
"""

from __future__ import annotations

import importlib
from functools import lru_cache

import numpy as np

from viewer.errors import SceneError

TABLE_SIZE = 256  # entries of the continuous table (Phong interpolates between them)
MAX_BANDS = 256
DEFAULT_CMAP = "viridis"
DEFAULT_NAN_COLOR = (0.5, 0.5, 0.5)  # NaN values are drawn in mid grey


def _registry() -> object:
    """matplotlib's colour-map registry (colorcet's maps registered too, where installed)."""
    try:
        import matplotlib
    except ImportError:
        raise SceneError(
            "colour maps need matplotlib; install it with: pip install 'viewer[fields]'"
        ) from None
    try:  # colorcet registers its maps ("cet_fire", ...) with matplotlib on import
        importlib.import_module("colorcet")
    except ImportError:
        pass
    return matplotlib.colormaps


def check_cmap(name: str) -> str:
    """`name` if the registry has it; else SceneError, one line with a did-you-mean."""
    reg = _registry()
    names = list(reg)  # type: ignore[call-overload]
    if name in names:
        return name
    import difflib

    near = difflib.get_close_matches(name, names, n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(near)}?" if near else " (see matplotlib's colormaps)"
    raise SceneError(f"unknown colour map {name!r}{hint}")


@lru_cache(maxsize=64)
def _table(name: str, size: int) -> np.ndarray:
    cmap = _registry()[check_cmap(name)]  # type: ignore[index]
    t = np.linspace(0.0, 1.0, size)
    out = np.asarray(cmap(t), np.float64)[:, :3].astype(np.float32)
    out.setflags(write=False)
    return out


def colormap_table(name: str, size: int = TABLE_SIZE) -> np.ndarray:
    """The map `name` at `size` evenly spaced points of 0..1: (size, 3) float32 RGB, entry k
    at t = k / (size - 1) (read-only; made once per name and size)."""
    if not 1 <= size <= 4096:
        raise ValueError(f"table size must be 1..4096, got {size}")
    return _table(name, int(size))
