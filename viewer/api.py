"""The library's front door: what the CLI does, in one call from Python."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from viewer.rendering.renderer import Renderer
from viewer.scene.spec import Scene

__all__ = ["Renderer", "render"]


def render(
    scene: Scene | str | Path | None = None, *, backend: str = "auto", **overrides: Any
) -> np.ndarray:
    """Scene, scene file or mesh file -> (H, W, 3) uint8 pixels, row 0 at the top.

    Creates and releases a context per call; keep a `Renderer` for many frames.
    """
    with Renderer(backend=backend) as r:
        return r.render(scene, **overrides)
