"""The library's front door: what the CLI does, in one call from Python."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from viewer.rendering.renderer import Renderer
from viewer.scene.spec import Scene

__all__ = ["Renderer", "render", "save_scene"]


def render(
    scene: Any = None, *, backend: str = "auto", return_scene: bool = False, **overrides: Any
) -> np.ndarray | tuple[np.ndarray, Scene]:
    """Scene, scene file, mesh file, or a mesh in memory (a trimesh object, (vertices, faces)
    arrays, a viewer.Mesh, or a list of these) -> (H, W, 3) uint8 pixels, row 0 at the top.
    Keywords as Renderer.render's (`size`, `shading`, `view`, `color`, `lights`, ...).
    `return_scene=True`: (pixels, the scene drawn with its fitted camera and lights explicit).

    Creates and releases a context per call; keep a `Renderer` for many frames.
    """
    with Renderer(backend=backend) as r:
        img = r.render(scene, **overrides)
        return (img, r.last_scene) if return_scene else img


def save_scene(scene: Scene, path: str | Path) -> Path:
    """Write `scene` as TOML at `path`; meshes given in memory are written beside it as PLY
    (`<stem>-mesh-<i>.ply`), so the file re-renders to the same pixels."""
    import dataclasses

    from viewer.files import describe
    from viewer.rendering.frame import load_scene_geometry
    from viewer.scene.spec import to_toml

    path = Path(path)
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
    text = to_toml(dataclasses.replace(scene, meshes=tuple(meshes)))
    try:
        path.write_text(text)
    except OSError as e:
        from viewer.errors import ViewerError

        raise ViewerError(f"{describe(path)}: cannot write the scene ({e.strerror})") from None
    return path


def _write_ply(path: Path, geo: Any) -> None:
    """A geometry's nodes, cells, colours and normals (the file's, where it had them)."""
    import trimesh

    colors = None
    if geo.node_colors is not None:
        colors = np.clip(np.rint(np.asarray(geo.node_colors) * 255), 0, 255).astype(np.uint8)
    if geo.kind == "points":
        obj = trimesh.PointCloud(geo.nodes, colors=colors)
    else:
        obj = trimesh.Trimesh(
            geo.nodes,
            np.asarray(geo.cells, np.int64),
            vertex_colors=colors,
            vertex_normals=geo.file_normals,
            process=False,
        )
    obj.export(path)


# ---------------------------------------------------------------- turntables, passes, notebooks


def _turn_about(axis: np.ndarray, angle: float, v: np.ndarray) -> np.ndarray:
    """`v` turned by `angle` (radians, right-handed) about the unit `axis` (Rodrigues)."""
    c, s = np.cos(angle), np.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * np.dot(axis, v) * (1.0 - c)


def turntable(
    scene: Any = None,
    frames: int = 36,
    *,
    degrees: float = 360.0,
    renderer: Renderer | None = None,
    backend: str = "auto",
    **overrides: Any,
) -> Iterator[np.ndarray]:
    """Yield `frames` images of the eye turning about the scene's up axis through the target.

    Frame 0 is `render(scene, **overrides)`; frame k has the eye turned by k * degrees /
    frames (right-handed about up, so the model seems to turn the other way) and is
    `render(scene, eye=..., target=..., up=..., **overrides)` of that eye, near and far fitted
    again. 360 degrees never repeats frame 0: the animation loops. The scene's lights stay
    where it puts them; the default light follows the eye. One context for all the frames
    (`renderer`, or one made and released here).
    """
    if isinstance(frames, bool) or int(frames) != frames or frames < 1:
        from viewer.errors import ViewerError

        raise ViewerError(f"turntable: frames must be an integer >= 1, got {frames!r}")
    own = renderer is None
    r = Renderer(backend=backend) if own else renderer
    try:
        yield r.render(scene, **overrides)
        cam = r.last_scene.camera
        eye, target = np.asarray(cam.eye, np.float64), np.asarray(cam.target, np.float64)
        up = np.asarray(cam.up, np.float64)
        up = up / np.linalg.norm(up)
        for k in range(1, int(frames)):
            angle = np.radians(degrees) * k / frames
            turned = target + _turn_about(up, angle, eye - target)
            kw = {**overrides, "eye": tuple(turned), "target": tuple(target), "up": tuple(up)}
            kw.pop("view", None)  # an explicit eye: the named view has been applied
            yield r.render(scene, **kw)
    finally:
        if own:
            r.release()


class Snapshot:
    """One render with the scene it was drawn with; shows itself inline in notebooks.

    `.array`: (H, W, 3) uint8 (4 channels with background "none"); `.scene`: the resolved
    scene (`Renderer.last_scene`: fitted camera and lights explicit, re-renders the same
    pixels); `.passes`: depth, normals and mask of the same frame (None if not asked for).
    """

    def __init__(self, array: np.ndarray, scene: Scene, passes: Any = None) -> None:
        self.array, self.scene, self.passes = array, scene, passes

    @property
    def depth(self) -> np.ndarray:
        return self._passes().depth

    @property
    def normal(self) -> np.ndarray:
        return self._passes().normal

    @property
    def mask(self) -> np.ndarray:
        return self._passes().mask

    def _passes(self) -> Any:
        if self.passes is None:
            from viewer.errors import ViewerError

            raise ViewerError("snapshot: made with passes=False; no depth, normal or mask")
        return self.passes

    def _repr_png_(self) -> bytes:
        import io

        from viewer.surfaces.offscreen import encode_png

        f = io.BytesIO()
        encode_png(f, np.ascontiguousarray(self.array), {"Software": "viewer"}, 1)
        return f.getvalue()

    def save(
        self,
        path: str | Path | None = None,
        *,
        depth: str | Path | None = None,
        normal: str | Path | None = None,
        mask: str | Path | None = None,
    ) -> None:
        """Write the colour PNG (its scene in the text chunks, as `viewer shot` does) and
        the passes asked for, each to its own path, as `viewer shot --depth ...` writes them."""
        from viewer.scene.spec import to_toml
        from viewer.surfaces import maps
        from viewer.surfaces.offscreen import write_png

        wanted = {"depth": depth, "normal": normal, "mask": mask}
        for kind, p in wanted.items():
            if p is not None:
                maps.check_pass_path(kind, p)
        passes = self._passes() if any(wanted.values()) else None
        text = {"viewer:scene": to_toml(self.scene), "Software": "viewer"}
        if path is not None:
            if Path(path).suffix.lower() != ".png":
                from viewer.errors import ViewerError

                raise ViewerError(f"{path}: the output must be a .png file")
            write_png(path, self.array, text, compress_level=1)
        for kind, p in wanted.items():
            if p is not None:
                maps.WRITERS[kind](p, passes, text)

    def __repr__(self) -> str:
        h, w = self.array.shape[:2]
        return f"<viewer.Snapshot {w}x{h} {self.scene.render.shading}>"


def snapshot(
    scene: Any = None,
    *,
    passes: bool = True,
    renderer: Renderer | None = None,
    backend: str = "auto",
    **overrides: Any,
) -> Snapshot:
    """`render` that keeps what it drew: `.array`, `.scene`, and (unless passes=False) the
    frame's depth, normals and mask (`.depth`, `.normal`, `.mask`; rendering/passes.py).
    In a notebook it shows itself as the image."""
    from viewer.rendering.passes import draw_passes

    own = renderer is None
    r = Renderer(backend=backend) if own else renderer
    try:
        img = r.render(scene, **overrides)
        loaded, frame, _ = r.last_frame
        extra = draw_passes(r, loaded, frame) if passes else None
        return Snapshot(img, r.last_scene, extra)
    finally:
        if own:
            r.release()


def depth(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W) float32 distance from the eye along the view axis; inf where nothing is."""
    return snapshot(scene, **kw).depth


def normals(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W, 3) float32 view-space shading normal (flat: cell, else node); 0 where nothing."""
    return snapshot(scene, **kw).normal


def mask(scene: Any = None, **kw: Any) -> np.ndarray:
    """(H, W) bool: True where a cell covers the pixel."""
    return snapshot(scene, **kw).mask


def widget(scene: Any = None, *, backend: str = "auto", **overrides: Any) -> Any:
    """An interactive view in Jupyter (a jupyter_rfb remote-frame-buffer widget): the same
    Renderer, controller and key bindings as `viewer show`; frames drawn on demand."""
    from viewer.surfaces.notebook import make_widget

    return make_widget(scene, backend=backend, **overrides)
