"""`viewer.widget(scene, static=True)`: the exported page (surfaces/webpage.py) as a notebook
output that needs no kernel. One mime bundle: `text/html` holds the PNG of the scene's shot
as an <img> and a script that puts the page, in an iframe, in its place; `image/png` holds
the same PNG. A saved notebook opened without a kernel (nbviewer, JupyterLab trusting it)
runs the script and orbits; a renderer that strips scripts keeps the <img>, one that shows
no HTML the `image/png`."""

from __future__ import annotations

import base64
import uuid
from typing import Any

import numpy as np


class StaticView:
    """A kernel-free view: the page's HTML and its PNG fallback (`_repr_mimebundle_`)."""

    def __init__(self, page: str, png: bytes, size: tuple[int, int]) -> None:
        self.page = page  # the exported page, as `viewer export` writes it
        self.png = png  # the scene's `viewer shot`, as PNG bytes
        self.size = size

    def html(self) -> str:
        """The `text/html` output: the PNG, replaced by the page where scripts run."""
        w, h = self.size
        uid = uuid.uuid4().hex
        png = base64.b64encode(self.png).decode("ascii")
        page = base64.b64encode(self.page.encode("utf-8")).decode("ascii")
        return (
            f"<div id='viewer-{uid}' class='viewer-static'>"
            f"<img alt='viewer' width='{w}' height='{h}' src='data:image/png;base64,{png}'>"
            "</div><script>(function () {"
            f"const box = document.getElementById('viewer-{uid}');"
            f"const bytes = Uint8Array.from(atob('{page}'), (c) => c.charCodeAt(0));"
            "const frame = document.createElement('iframe');"
            "frame.srcdoc = new TextDecoder().decode(bytes);"
            # the page: its canvas, then the camera snippet and help below it
            f"frame.style.cssText = 'border:0;width:{w + 20}px;height:{h + 420}px';"
            "box.replaceChildren(frame);"
            "})();</script>"
        )

    def _repr_mimebundle_(self, include: Any = None, exclude: Any = None) -> dict[str, Any]:
        return {"text/html": self.html(), "image/png": base64.b64encode(self.png).decode()}

    def __repr__(self) -> str:
        w, h = self.size
        return f"<viewer static view {w}x{h}: {len(self.page):,} bytes of page>"


def static_view(scene: Any = None, *, backend: str = "auto", **overrides: Any) -> StaticView:
    """The exported page of `scene` (`viewer.export`'s inputs and keywords) with the PNG of
    `viewer.render` of the same scene as its fallback."""
    from viewer.rendering.renderer import Renderer
    from viewer.surfaces.notebook import png_of
    from viewer.surfaces.webpage import scene_page

    s, page = scene_page(scene, **overrides)
    with Renderer(backend=backend) as r:
        image: np.ndarray = r.render(s)
    return StaticView(page, png_of(image), (s.render.width, s.render.height))
