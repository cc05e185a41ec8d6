"""The up axis of a scene's camera made concrete: as given, the format's or the file's own
(COLLADA's up_axis), or guessed from the bounding box (`up = "auto"`). No GL, no framing.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from viewer.scene.spec import Camera


def guess_up(lo: np.ndarray, hi: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """`up = "auto"`: the bounding box's thinnest axis (+) where it is under half the next
    thinnest (a plate or a tray lies flat), else `fallback` (the format's up)."""
    ext = np.asarray(hi, np.float64) - np.asarray(lo, np.float64)
    order = np.argsort(ext, kind="stable")
    if ext[order[0]] < 0.5 * ext[order[1]]:
        out = np.zeros(3)
        out[order[0]] = 1.0
        return out
    return np.asarray(fallback, np.float64)


# The up axis a format's specification fixes (glTF 2.0: +Y up; 3MF: +Z up) or its files'
# convention (STL: +Z, as slicers and most CAD exports write it; `--up y` for the rest);
# COLLADA states its own (<asset><up_axis>, geometry/upaxis.py; Y_UP where it states none);
# others: +Y.
FORMAT_UP = {
    ".gltf": (0.0, 1.0, 0.0),
    ".glb": (0.0, 1.0, 0.0),
    ".3mf": (0.0, 0.0, 1.0),
    ".stl": (0.0, 0.0, 1.0),
}


def _format_up(path: str | Path) -> tuple[float, float, float]:
    """The up axis of one mesh file: the one it states (COLLADA), else its format's, else +Y."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".dae":
        from viewer.geometry.upaxis import file_up

        return file_up(path) or (0.0, 1.0, 0.0)
    return FORMAT_UP.get(ext, (0.0, 1.0, 0.0))


def world_up(camera: Camera, paths: Iterable[str | Path], bounds: tuple | None = None) -> Camera:
    """The camera with its up axis made concrete (`up_from` "given"): as given; else the
    format's or the file's own (COLLADA's up_axis), where every mesh has the same, else +Y;
    with up_from "shape" (up = "auto") guessed from the bounding box (guess_up), the format's
    up where no guess holds."""
    if camera.up_from == "given":
        return camera
    # os.path.splitext: Path(p).suffix is 7 us a mesh, per frame on an orbit
    ups = {_format_up(p) for p in paths}
    up = np.array(ups.pop() if len(ups) == 1 else (0.0, 1.0, 0.0))
    if camera.up_from == "shape" and bounds is not None:
        up = guess_up(bounds[0], bounds[1], up)
    return dataclasses.replace(
        camera, up=(float(up[0]), float(up[1]), float(up[2])), up_from="given"
    )
