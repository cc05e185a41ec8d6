"""Whether any pixel can show the scene from a view: a one-line reason where none can."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from viewer.rendering.camera import View


def nothing_visible(
    view: View,
    spheres: list[tuple[np.ndarray, float]],
    pixels_high: int | None = None,
) -> str | None:
    """Why no pixel can show the scene, or None: every bounding sphere (centre, radius) lies
    wholly behind the eye, in front of near, beyond far or outside a side plane, or (with
    `pixels_high`, the image height) projects to less than a pixel. One line, for a warning
    ("nothing visible: ..."); None says only that something may be visible."""
    reasons = []
    for centre, radius in spheres:
        r = float(radius)
        c = np.asarray(centre, np.float64)
        x, y, z = view.view_matrix(c)[:3, 3]  # the centre in eye space (camera-relative)
        depth = -float(z)
        why = None
        if depth + r <= 0:
            why = f"the scene is behind the eye ({-depth:.3g} behind it, radius {r:.3g})"
        elif depth + r <= view.near:
            why = f"the scene ends {depth + r:.3g} from the eye, before near ({view.near:g})"
        elif depth - r >= view.far:
            why = f"the scene begins {depth - r:.3g} from the eye, beyond far ({view.far:g})"
        elif view.projection == "orthographic":
            hh, hw = view.height / 2.0, view.height * view.aspect / 2.0
            if abs(x) - hw >= r or abs(y) - hh >= r:
                why = "the scene is outside the view (orthographic sides)"
            elif pixels_high and 2.0 * r / view.height * pixels_high < 1.0:
                px = 2.0 * r / view.height * pixels_high
                why = f"the scene is {px:.3g} pixels across (height {view.height:g})"
        else:
            hv = math.radians(view.fov) / 2.0
            hh = math.atan(math.tan(hv) * view.aspect)
            zz = float(z)
            outside = (
                float(y) * math.cos(hv) + zz * math.sin(hv) >= r
                or -float(y) * math.cos(hv) + zz * math.sin(hv) >= r
                or float(x) * math.cos(hh) + zz * math.sin(hh) >= r
                or -float(x) * math.cos(hh) + zz * math.sin(hh) >= r
            )
            if outside:
                why = "the scene is outside the field of view"
            elif pixels_high and depth > r:
                px = math.tan(math.asin(r / depth)) / math.tan(hv) * pixels_high
                if px < 1.0:
                    why = f"the scene is {px:.3g} pixels across ({depth:.3g} from the eye)"
        if why is None:
            return None
        reasons.append(why)
    if not reasons:
        return None
    return "nothing visible: " + reasons[0] + ("" if len(reasons) == 1 else " (every mesh)")
