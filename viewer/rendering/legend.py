"""The `Legend` a frame maps a scalar field through (scene/colormaps.py's table, the range,
log scale, bands, title, NaN colour): one definition of value -> colour for the shaders'
uniforms (shaders/field.glsl), the numpy model the tests compare with, and the scalar bar
(`legend_of`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import SceneError
from viewer.scene.colormaps import TABLE_SIZE, colormap_table

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry
    from viewer.scene.spec import MeshSpec


@dataclass(frozen=True, eq=False)
class Legend:
    """What a frame maps one field through, for the scalar bar: the table (bands' entries
    where `bands`), the range, log scale, the field's name and the NaN colour."""

    table: np.ndarray  # (K, 3) float32
    lo: float
    hi: float
    log: bool
    bands: int  # 0: continuous
    title: str
    nan_color: tuple[float, float, float]
    cmap: str = ""  # the map's name (the GPU table's key)

    def t_of(self, values: np.ndarray) -> np.ndarray:
        """The map's coordinate 0..1 of each value (clipped to the range; NaN stays NaN):
        the shader's and the numpy model's one definition."""
        v = np.asarray(values, np.float64)
        x, y, z = self.mapping
        with np.errstate(all="ignore"):
            if self.log:
                v = np.where(v > 0, np.log(np.where(v > 0, v, 1.0)), np.where(v <= 0, -np.inf, v))
            return np.clip((v - x) * y + z, 0.0, 1.0)

    @property
    def mapping(self) -> tuple[float, float, float]:
        """(x, y, z) with t = clamp((s - x) * y + z, 0, 1), s the value (its log with a
        log scale): the shader's u_field_map. A range of zero width maps to t = 0.5."""
        lo, hi = (math.log(self.lo), math.log(self.hi)) if self.log else (self.lo, self.hi)
        span = hi - lo
        if not span > 0 or not math.isfinite(1.0 / span):
            return (lo, 0.0, 0.5)
        return (lo, 1.0 / span, 0.0)

    def colors(self, values: np.ndarray) -> np.ndarray:
        """The mapped colour of each value, as the GPU computes it: linear interpolation
        between table entries (or the band's entry), the NaN colour for NaN."""
        t = self.t_of(values)
        nan = np.isnan(t)
        t = np.where(nan, 0.0, t)
        table = self.table.astype(np.float64)
        k = len(table)
        if self.bands:
            idx = np.minimum((t * k).astype(np.int64), k - 1)
            out = table[idx]
        else:
            x = t * (k - 1)
            i0 = np.minimum(np.floor(x).astype(np.int64), k - 1)
            i1 = np.minimum(i0 + 1, k - 1)
            w = (x - i0)[..., None]
            out = table[i0] * (1 - w) + table[i1] * w
        return np.where(nan[..., None], np.asarray(self.nan_color, np.float64), out)


def data_range(values: np.ndarray, log: bool, name: str) -> tuple[float, float]:
    """The default range: the finite values' min and max (the positive ones with `log`);
    (0, 1) where there is none. SceneError where log scale has no positive value."""
    v = np.asarray(values, np.float64)
    v = v[np.isfinite(v)]
    if log:
        v = v[v > 0]
        if not len(v):
            raise SceneError(f"{name}: log scale needs positive values; the field has none")
    if not len(v):
        return (0.0, 1.0)
    return float(v.min()), float(v.max())


def make_legend(
    values: np.ndarray,
    *,
    cmap: str,
    clim: tuple[float, float] | None,
    log: bool,
    bands: int,
    title: str,
    nan_color: tuple[float, float, float],
) -> Legend:
    """The Legend of a field: `clim` or the data's finite range; refused (one line) where a
    log scale has a non-positive limit."""
    lo, hi = clim if clim is not None else data_range(values, log, title)
    if log and (lo <= 0 or hi <= 0):
        raise SceneError(f"{title}: log scale needs positive limits, got clim {lo:g}, {hi:g}")
    table = colormap_table(cmap, bands if bands else TABLE_SIZE)
    return Legend(table, float(lo), float(hi), bool(log), int(bands), title, nan_color, cmap)


def mesh_legend(spec: MeshSpec, geo: Geometry) -> Legend | None:
    """The Legend mesh `spec` is drawn with (None: no field); errors name the mesh."""
    if geo.field_values is None or spec.scalars is None:
        return None
    try:
        return make_legend(
            geo.field_values if geo.field_range_of is None else geo.field_range_of,
            cmap=spec.cmap,
            clim=spec.clim,
            log=spec.log,
            bands=spec.bands,
            title=spec.scalars,
            nan_color=spec.nan_color,
        )
    except SceneError as e:
        raise SceneError(f"{spec.path}: {e}") from None


def field_values(legend: Legend) -> dict[str, object]:
    """The uniforms of shaders/field.glsl for `legend` (the table bound at unit 2)."""
    return {
        "u_cmap": 2,
        "u_field_map": legend.mapping,
        "u_nan_color": tuple(float(c) for c in legend.nan_color),
    }


def legend_of(loaded: Loaded) -> Legend | None:
    """The Legend of what a frame of `loaded` draws (its first mesh with a field), or None:
    what the scalar bar shows."""
    for spec, geo in zip(loaded.scene.meshes, loaded.geometries, strict=True):
        legend = mesh_legend(spec, geo)
        if legend is not None:
            return legend
    return None
