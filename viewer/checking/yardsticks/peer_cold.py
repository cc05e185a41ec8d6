"""Peers, cold: another viewer from a mesh file to a PNG, in its plainest offscreen use, MSAA off
where it has a switch. Printed by `viewer bench` when installed (none is a dependency; run
them from another environment with --peers-python, pyrender needs numpy<2).
usage: python peer_cold.py f3d|pyvista|pyrender MESH OUT.png WIDTH HEIGHT
"""

import os
import sys

name, path, out, w, h = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), int(sys.argv[5])
if name == "f3d":
    import f3d

    engine = f3d.Engine.create(True)  # offscreen
    for key, value in (("render.effect.antialiasing.enable", False), ("scene.up_direction", "+Y")):
        try:
            engine.options[key] = value
        except (KeyError, AttributeError, TypeError):
            pass
    engine.window.size = (w, h)
    engine.scene.add(path)
    engine.window.render_to_image().save(out)
elif name == "pyvista":
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=(w, h))
    plotter.add_mesh(pv.read(path), smooth_shading=True, color=(0.8, 0.3, 0.2))
    plotter.disable_anti_aliasing()
    plotter.screenshot(out)
elif name == "pyrender":
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    import numpy as np
    import pyrender
    import trimesh
    from PIL import Image

    tm = trimesh.load(path, force="mesh", process=False)
    scene = pyrender.Scene()
    scene.add(pyrender.Mesh.from_trimesh(tm, smooth=True))
    centre, radius = tm.bounds.mean(axis=0), float(np.linalg.norm(np.ptp(tm.bounds, axis=0)) / 2)
    pose = np.eye(4)
    pose[:3, 3] = centre + (0.0, 0.0, 1.05 * radius / np.sin(np.radians(15)))
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(30)), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
    color, _ = pyrender.OffscreenRenderer(w, h).render(scene)
    Image.fromarray(color).save(out, compress_level=1)
else:
    sys.exit(f"unknown peer {name!r}")
