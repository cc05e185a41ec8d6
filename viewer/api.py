"""The library's front door: what the CLI does, in one call from Python."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from viewer.rendering.renderer import Renderer
from viewer.scene.spec import Scene

__all__ = ["Renderer", "render", "save_scene"]  # and with_mesh_files, for snapshots


def render(
    scene: Any = None,
    *,
    backend: str = "auto",
    return_scene: bool = False,
    grid: tuple[int, int] | None = None,
    views: list[str] | None = None,
    labels: bool = False,
    **overrides: Any,
) -> np.ndarray | tuple[np.ndarray, Any]:
    """Scene, scene file, mesh file, or a mesh in memory (a trimesh object, (vertices, faces)
    arrays, a viewer.Mesh, or a list of these) -> (H, W, 3) uint8 pixels, row 0 at the top.
    Keywords as Renderer.render's (`size`, `shading`, `view`, `color`, `lights`, ...).
    `return_scene=True`: (pixels, the scene drawn with its fitted camera and lights explicit).

    Creates and releases a context per call; keep a `Renderer` for many frames.

    A figure (docs/figures.md): `grid=(cols, rows)` with a list of scenes (one panel each),
    or `views=["front", "top"]` of one scene; `size=` is then the whole figure's, `labels=`
    adds each panel's label below it, and `return_scene=True` gives the drawn `Figure`.
    """
    if labels and grid is None and views is None:
        from viewer.errors import SceneError

        raise SceneError("render(): labels: only with grid= or views= (a figure's panels)")
    if grid is not None or views is not None:
        from viewer.figure import api_figure, render_figure

        fig_img, drawn_figure = render_figure(
            api_figure(scene, grid, views, labels, overrides), backend=backend
        )
        return (fig_img, drawn_figure) if return_scene else fig_img
    with Renderer(backend=backend) as r:
        img = r.render(scene, **overrides)
        if not return_scene:
            return img
        drawn = r.last_scene
        assert drawn is not None  # render() just set it
        return img, drawn


def save_scene(scene: Scene, path: str | Path) -> Path:
    """Write `scene` as TOML at `path`; meshes given in memory are written beside it as PLY
    (`<stem>-mesh-<i>.ply`), so the file re-renders to the same pixels."""
    from viewer.files import describe
    from viewer.scene.spec import to_toml

    path = Path(path)
    text = to_toml(with_mesh_files(scene, path))
    try:
        path.write_text(text)
    except OSError as e:
        from viewer.errors import ViewerError

        raise ViewerError(f"{describe(path)}: cannot write the scene ({e.strerror})") from None
    return path


def with_mesh_files(scene: Scene, path: Path) -> Scene:
    """`scene` with each mesh given in memory written beside `path` as PLY
    (`<stem>-mesh-<i>.ply`, float64 nodes: the same pixels) and named by it, so that the
    scene has a TOML text (save_scene's file, Snapshot.save's PNG text chunk)."""
    import dataclasses

    from viewer.geometry.loading import load_scene_geometry

    meshes = []
    for i, spec in enumerate(scene.meshes):
        if spec.data is None:
            meshes.append(spec)
            continue
        one = dataclasses.replace(
            scene, meshes=(dataclasses.replace(spec, transform=type(spec.transform)()),)
        )
        geo = load_scene_geometry(one).geometries[0]
        ply = path.with_name(f"{path.stem}-mesh-{i}.ply")
        _write_ply(ply, geo)
        meshes.append(dataclasses.replace(spec, path=ply.resolve(), data=None))
    return dataclasses.replace(scene, meshes=tuple(meshes))


def _write_ply(path: Path, geo: Any) -> None:
    """A geometry as binary PLY in float64 (float32 would move the nodes: not the same pixels),
    with its 8-bit colours, the file's normals where it had them and the drawn scalar field
    (a vertex property of its name); points without faces."""
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    normals = geo.file_normals
    if normals is not None:
        fields += [("nx", "<f8"), ("ny", "<f8"), ("nz", "<f8")]
    if geo.node_colors is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    field = getattr(geo, "field_values", None)  # the drawn field, by the name it is drawn by
    if field is not None and geo.field_name:
        fields.append((geo.field_name, "<f8"))
    rows = np.zeros(len(geo.nodes), dtype=fields)
    if field is not None and geo.field_name:
        rows[geo.field_name] = field
    for k, name in enumerate("xyz"):
        rows[name] = geo.nodes[:, k]
        if normals is not None:
            rows["n" + name] = normals[:, k]
    if geo.node_colors is not None:
        c = np.clip(np.rint(np.asarray(geo.node_colors, np.float64) * 255), 0, 255)
        for k, name in enumerate(("red", "green", "blue")):
            rows[name] = c[:, k]
    kinds = {"<f8": "double", "u1": "uchar"}
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(rows)}"]
    head += [f"property {kinds[t]} {n}" for n, t in fields]
    cells = np.asarray(geo.cells, np.int64)
    if len(cells):
        head += [f"element face {len(cells)}", "property list uchar int vertex_indices"]
    head.append("end_header")
    faces = np.zeros(len(cells), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, cells
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode("ascii"))
        f.write(rows.tobytes())
        if len(cells):
            f.write(faces.tobytes())
