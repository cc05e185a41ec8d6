"""Camera helpers as the peers' users write them (pyvista's azimuth/elevation/roll/zoom, f3d's
--camera-azimuth-angle ...): turns and a zoom relative to the fitted view, checked the same way
for the scene file's [camera] keys, the flags and the keywords (rendering/orbit.py applies
them)."""

from __future__ import annotations

import argparse
import math
import numbers
from typing import Any

from viewer.errors import SceneError

# The helpers and their neutral values (a camera with these is the fitted view).
HELPERS = {"azimuth": 0.0, "elevation": 0.0, "roll": 0.0, "zoom": 1.0}
# A turn beyond this many degrees is a typo, not a view (and keeps sin/cos exact enough).
MAX_TURN = 1e6
# zoom's range: beyond, the fitted distance or height leaves float32's range.
ZOOM_RANGE = (1e-6, 1e6)


def helper_value(name: str, value: Any) -> float:
    """The helper `name`'s value as a float, or a SceneError naming it (one line): a finite
    number of degrees for the turns, a factor in ZOOM_RANGE (> 0) for zoom."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        what = "a factor" if name == "zoom" else "a number of degrees"
        raise SceneError(f"{name}: expected {what}, got {type(value).__name__} {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise SceneError(f"{name}: must be finite, got {value!r}")
    if name == "zoom":
        if not v > 0:
            raise SceneError(
                f"zoom: must be > 0 (a factor: 2 shows the scene twice as large), got {value!r}"
            )
        if not ZOOM_RANGE[0] <= v <= ZOOM_RANGE[1]:
            raise SceneError(
                f"zoom: must be in {ZOOM_RANGE[0]:g} .. {ZOOM_RANGE[1]:g}, got {value!r}"
            )
    elif abs(v) > MAX_TURN:
        raise SceneError(f"{name}: must be within +-{MAX_TURN:g} degrees, got {value!r}")
    return v


def placed_with_helpers(cam: Any, where: str = "") -> None:
    """A given eye with a helper set is refused (one line): the helpers turn and zoom the
    fitted view, and a placed eye is not fitted (give the eye where it should be)."""
    if cam.eye is None:
        return
    for k, neutral in HELPERS.items():
        if getattr(cam, k) != neutral:
            raise SceneError(
                f"{where}{k}: turns and zooms the fitted view, but the eye is given; place the "
                "eye instead, or leave it out"
            )


def add_orbit_flags(p: argparse.ArgumentParser) -> None:
    """`--azimuth`, `--elevation`, `--roll`, `--zoom`, the same for `viewer shot` and `show`."""
    p.add_argument(
        "--azimuth",
        type=float,
        metavar="DEG",
        help="turn the fitted view this many degrees about the up axis (towards the right; "
        "after --view)",
    )
    p.add_argument(
        "--elevation",
        type=float,
        metavar="DEG",
        help="raise the fitted view this many degrees towards the up axis (after --azimuth)",
    )
    p.add_argument(
        "--roll",
        type=float,
        metavar="DEG",
        help="turn the camera this many degrees about the view axis (counterclockwise: the "
        "picture turns clockwise)",
    )
    p.add_argument(
        "--zoom",
        type=float,
        metavar="FACTOR",
        help="divide the fitted distance (orthographic: height) by this factor (> 0)",
    )


def orbit_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """apply_overrides' keywords from the flags `add_orbit_flags` added."""
    return {k: getattr(args, k, None) for k in HELPERS}
