"""viewer: the classic rendering pipeline, exact and fast, headless or in a window.

import viewer
img = viewer.render("bunny.ply", shading="gouraud")      # (H, W, 3) uint8
with viewer.Renderer() as r:                             # one context, many frames
    a = r.render(viewer.load_scene("scene.toml"))
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = [
    "__version__",
    "Renderer",
    "render",
    "load_scene",
    "load",
    "save_scene",
    "compare",
    "ViewerError",
    "Mesh",
    "Scene",
    "MeshSpec",
    "Material",
    "Light",
    "Camera",
]

from viewer.errors import ViewerError
from viewer.scene.memory import Mesh
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Scene, load, load_scene

__all__ += ["turntable", "snapshot", "widget", "export"]  # lazy: notebooks, animations, pages


def __getattr__(name: str):
    # Heavy pieces import on first use: `import viewer` stays cheap and glfw-free.
    if name == "Renderer":
        from viewer.rendering.renderer import Renderer

        return Renderer
    if name in ("render", "save_scene"):
        from viewer import api

        return getattr(api, name)
    if name in ("turntable", "snapshot", "widget"):  # notebooks and animations
        from viewer import snapshots

        return getattr(snapshots, name)
    if name == "export":
        from viewer.exporting import export

        return export
    if name == "compare":
        from viewer.checking.compare import compare

        return compare
    raise AttributeError(name)
