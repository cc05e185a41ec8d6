"""The default light kit: a key and a fill light fixed to the eye (used where a scene
names no lights of its own)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from viewer.scene.spec import Light

if TYPE_CHECKING:
    from viewer.rendering.camera import View


# The default light kit (docs/scene.md, "The default lights"): white directional lights
# fixed to the eye, as (direction of travel in eye coordinates: x right, y up, z towards the
# viewer; intensity). The key is the one default light of earlier versions, over the eye's
# right shoulder; the fill comes from the other side and below at a third of it (VTK's
# LightKit's key-to-fill ratio), so the faces the key leaves at grazing angles are lit.
# The two are 118 degrees apart (L_key . L_fill = -sqrt(2)/3): no normal faces both by more
# than |L_key + L_fill/3| = 0.893, so sum(Ii max(N.Li, 0)) <= 1 for every normal N.
KEY_LIGHT = ((-1.0, -1.0, -1.0), 1.0)
FILL_LIGHT = ((2.0, 1.0, -1.0), 1.0 / 3.0)


def default_lights(view: View) -> tuple[Light, ...]:
    """The default light kit, turned with the eye: the key light over the eye's shoulder (it
    travels along (-1,-1,-1) in eye coordinates: from the upper right, behind the viewer,
    towards the scene) and the fill light from the lower left (travelling (2,1,-1)) at a
    third of its intensity; both white and directional."""
    f = view.forward
    r = np.cross(f, view.up)
    out = []
    for (x, y, z), i in (KEY_LIGHT, FILL_LIGHT):
        d = x * r + y * view.up - z * f  # eye z points towards the viewer: -forward
        d = d / np.linalg.norm(d)
        out.append(Light("directional", (float(d[0]), float(d[1]), float(d[2])), (i, i, i)))
    return tuple(out)
