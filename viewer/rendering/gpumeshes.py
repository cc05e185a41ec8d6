"""GPU resources of the geometries a renderer draws: their buffers, vertex arrays and
textures (`GpuMeshes`, one `GpuMesh` per geometry, made lazily, only for what a program
reads), bounded by bytes and trimmed least recently drawn first. Draws, overlays and the
extra passes all take their buffers here: one upload per geometry, whoever draws it.
"""

from __future__ import annotations

import time
import weakref
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from viewer.rendering.targets import GpuMesh

if TYPE_CHECKING:
    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry, Part
    from viewer.rendering.guard import ContextGuard
    from viewer.rendering.legend import Legend
    from viewer.rendering.plan import MeshPlan
    from viewer.rendering.programs import ProgramKey
    from viewer.scene.spec import Scene

NORMAL_LENGTH = 0.03  # of the scene's bounding radius
UPLOADED_NAMES = 1024  # `uploaded` keeps the most recent this many buffer names
SRGB8_ALPHA8 = 0x8C43  # GL_SRGB8_ALPHA8: texels decoded to linear by GL


class CmapKey(NamedTuple):
    """A colour map's table on the GPU (unit 2): made once per map, size and filter."""

    name: str
    size: int
    nearest: bool  # bands: nearest entries; else linear between them
    which: str = "cmap"


class TextureKey(NamedTuple):
    """One texture of a part: glTF's base colour and emissive texels are sRGB."""

    part: int
    srgb: bool
    nearest: bool
    which: str  # "diffuse" (unit 0) or "emissive" (unit 1)


def _add(timings: dict[str, float], stage: str, seconds: float) -> None:
    timings[stage] = timings.get(stage, 0.0) + seconds


class GpuMeshes:
    """The uploaded geometries of one context, by geometry id, least recently drawn first.

    `cache_bytes` bounds them (what the frame being drawn uses is never evicted);
    `uploaded`: bytes per buffer name, the most recent UPLOADED_NAMES (`--explain`);
    `timings`: the renderer's, where "upload" and "normals" are added."""

    def __init__(self, guard: ContextGuard, cache_bytes: int, timings: dict[str, float]) -> None:
        self.guard = guard
        self.cache_bytes = int(cache_bytes)
        self.timings = timings
        self.meshes: dict[int, GpuMesh] = {}  # in insertion order: least recently drawn first
        self.uploaded: dict[str, int] = {}

    @property
    def ctx(self) -> moderngl.Context:
        """The context, current in this thread."""
        self.guard.bind()
        return self.guard.ctx

    def __len__(self) -> int:
        return len(self.meshes)

    @property
    def nbytes(self) -> int:
        """Bytes of the GPU buffers uploaded and kept (bounded by `cache_bytes`)."""
        return sum(g.nbytes for g in self.meshes.values())

    def mesh(self, geo: Geometry, origin: np.ndarray) -> GpuMesh:
        """The GPU side of `geo` uploaded relative to `origin` (remade if either changed)."""
        meshes = self.meshes
        g = meshes.get(id(geo))
        if g is None or g.geometry is not geo or not np.array_equal(g.origin, origin):
            if g is not None:
                g.release()
            g = meshes[id(geo)] = GpuMesh(weakref.ref(geo), origin.copy())
        else:
            meshes[id(geo)] = meshes.pop(id(geo))  # the most recently drawn: last
        return g

    def drawn(self, geo: Geometry, normals: bool) -> Geometry:
        """The geometry `geo` is drawn as: with_node_normals() where a program reads
        `normals` (computed at first, timed as "normals"), else geo.drawn()."""
        if not normals:
            return geo.drawn()
        if geo.has_node_normals:
            return geo.with_node_normals()
        t0 = time.perf_counter()
        out = geo.with_node_normals()
        _add(self.timings, "normals", time.perf_counter() - t0)
        return out

    def buffer(self, g: GpuMesh, name: str) -> moderngl.Buffer:
        """The buffer `name` of `g` (a_pos, a_normal, a_color, a_uv, cells, segments, edges,
        normal_lines), uploaded at first use."""
        buf = g.buffers.get(name)
        if buf is not None:
            return buf
        t0 = time.perf_counter()
        t_normals = 0.0  # node normals are their own stage, not part of the upload
        geo = _alive(g)
        if name in ("a_normal", "normal_lines"):
            t1 = time.perf_counter()
            normals = geo.normals()  # geo: as GpuMeshes.drawn(geo, True) gave it
            t_normals = time.perf_counter() - t1
            if name == "a_normal":
                _add(self.timings, "normals", t_normals)
            else:
                t_normals = 0.0  # (counted as upload, as before)
            data = _buffer_data(geo, name, g.origin, normals)
        else:
            data = _buffer_data(geo, name, g.origin, None)
        buf = self.ctx.buffer(np.ascontiguousarray(data))  # buffer protocol: no bytes copy
        g.buffers[name] = buf
        g.counts[name] = data.size
        label = f"{Path(geo.name).name}:{name}"
        self.uploaded.pop(label, None)  # a plain dict keeps insertion order: newest last
        self.uploaded[label] = data.nbytes
        while len(self.uploaded) > UPLOADED_NAMES:
            del self.uploaded[next(iter(self.uploaded))]
        _add(self.timings, "upload", time.perf_counter() - t0 - t_normals)
        return buf

    def vertex_array(
        self,
        geo: Geometry,
        origin: np.ndarray,
        plan: MeshPlan,
        prog: moderngl.Program,
        key: ProgramKey,
    ) -> moderngl.VertexArray:
        """The vertex array of `geo` (as drawn(): `geo` or its crease split) for the program
        of `key` (plan.key or its frozen one)."""
        g = self.mesh(geo, origin)
        vao = g.vaos.get(key)
        if vao is None:
            content = [
                (self.buffer(g, a), _FORMATS.get(a, "3f"), a) for a in plan.attributes if a in prog
            ]
            if geo.kind == "points":
                vao = self.ctx.vertex_array(prog, content)
            else:
                index = self.buffer(g, "segments" if geo.kind == "lines" else "cells")
                vao = self.ctx.vertex_array(prog, content, index_buffer=index, index_element_size=4)
            g.vaos[key] = vao
        return vao

    @staticmethod
    def texture_key(index: int, part: Part, scene: Scene, which: str = "diffuse") -> TextureKey:
        """The key of part `index`'s map `which` (sRGB or linear, nearest or linear filter)."""
        fm = part.material
        if fm is None:  # pragma: no cover (plans sample maps of file materials only)
            raise KeyError(index)
        return TextureKey(
            index,
            fm.emissive_srgb if which == "emissive" else fm.texture_srgb,
            scene.render.texture_filter == "nearest",
            which,
        )

    def texture(
        self, geo: Geometry, origin: np.ndarray, key: TextureKey, part: Part
    ) -> moderngl.Texture:
        """The part's texture `key.which` on the GPU (made once per part, encoding, filter)."""
        import moderngl

        g = self.mesh(geo, origin)
        tex = g.textures.get(key)
        if tex is None:
            t0 = time.perf_counter()
            fm = part.material
            if fm is None:  # pragma: no cover (plans sample maps of file materials only)
                raise KeyError(key)
            source = fm.emissive_texture if key.which == "emissive" else fm.texture
            if source is None:  # pragma: no cover
                raise KeyError(key)
            image = source[::-1]  # row 0 at the bottom: GL's t = 0 is v = 0 (OBJ's UVs)
            h, w = image.shape[:2]
            ctx = self.guard.ctx
            limit = ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384)
            if max(w, h) > limit:
                step = -(-max(w, h) // limit)
                image = image[::step, ::step]
                h, w = image.shape[:2]
            tex = ctx.texture(
                (w, h),
                4,
                np.ascontiguousarray(image),
                alignment=1,
                internal_format=SRGB8_ALPHA8 if key.srgb else None,
            )
            f = moderngl.NEAREST if key.nearest else moderngl.LINEAR
            tex.filter = (f, f)
            tex.repeat_x = tex.repeat_y = True
            g.textures[key] = tex
            kind = "emissive" if key.which == "emissive" else "texture"
            label = f"{Path(geo.name).name}:{kind}[{key.part}]"
            self.uploaded[label] = image.nbytes
            _add(self.timings, "upload", time.perf_counter() - t0)
        return tex

    def colormap(self, geo: Geometry, origin: np.ndarray, legend: Legend) -> tuple:
        """(key, texture) of `legend`'s table: K x 1 RGB float texels at unit 2, linear
        filtering (nearest for bands), clamped at the ends (shaders/field.glsl)."""
        import moderngl

        g = self.mesh(geo, origin)
        table = legend.table
        key = CmapKey(legend.cmap, len(table), bool(legend.bands))
        tex = g.textures.get(key)
        if tex is None:
            tex = self.guard.ctx.texture(
                (len(table), 1), 3, np.ascontiguousarray(table), dtype="f4"
            )
            f = moderngl.NEAREST if key.nearest else moderngl.LINEAR
            tex.filter = (f, f)
            tex.repeat_x = tex.repeat_y = False
            g.textures[key] = tex
        return key, tex

    def trim(self, loaded: Loaded) -> None:
        """Free the buffers of geometries that are gone, then the least recently drawn ones
        beyond `cache_bytes`; never those of the frame just drawn."""
        meshes = self.meshes
        keep = {id(g) for g in loaded.geometries} | {id(g.drawn()) for g in loaded.geometries}
        dead = [k for k, g in meshes.items() if g.geometry is None]
        if not dead and keep.issuperset(meshes):
            return  # every upload is this frame's: nothing may go (a steady frame's case)
        total = self.nbytes
        if not dead and total <= self.cache_bytes:
            return
        with self.guard.using():
            for k in dead:
                meshes.pop(k).release()
            total = self.nbytes
            for k in list(meshes):  # oldest first
                if total <= self.cache_bytes:
                    break
                if k not in keep:
                    g = meshes.pop(k)
                    total -= g.nbytes
                    g.release()

    def forget_program(self, key: ProgramKey) -> None:
        """A program evicted from the cache: its vertex arrays go with it."""
        for g in self.meshes.values():
            vao = g.vaos.pop(key, None)
            if vao is not None:
                vao.release()

    def forget_unused(self, loaded: Loaded) -> None:
        """Free the buffers of geometries `loaded` does not use (after a reload)."""
        keep = {id(d): d for g in loaded.geometries for d in (g, g.drawn())}
        with self.guard.using():
            for k in [k for k, g in self.meshes.items() if keep.get(k) is not g.geometry]:
                self.meshes.pop(k).release()

    def release(self) -> None:
        """Free every buffer, vertex array and texture (under the guard)."""
        for g in self.meshes.values():
            g.release()
        self.meshes.clear()


_FORMATS = {"a_uv": "2f", "a_field": "1f", "a_alpha": "1f"}  # per node; others 3 floats


def _alive(g: GpuMesh) -> Geometry:
    """The geometry of `g` (being drawn: held by the caller, so never freed here)."""
    geo = g.geometry
    if geo is None:  # pragma: no cover
        raise ReferenceError("a GpuMesh's geometry was freed while it was drawn")
    return geo


def _buffer_data(
    geo: Geometry, name: str, origin: np.ndarray, normals: np.ndarray | None
) -> np.ndarray:
    """The host array of buffer `name` (`normals`: the node normals, for the two that read
    them)."""
    if name == "a_pos":
        return (geo.nodes - origin).astype("f4")
    if name in ("a_normal", "normal_lines"):
        if normals is None:  # pragma: no cover
            raise ValueError(f"{name}: the node normals are needed")
        if name == "a_normal":
            return normals.astype("f4")
        p = geo.nodes - origin
        length = NORMAL_LENGTH * max(geo.bounding_sphere()[1], 1e-300)
        return np.stack([p, p + normals * length], axis=1).astype("f4")
    if name == "a_color":  # RGB: a fourth column (BLEND's COLOR_0 alpha) is a_alpha's
        return np.ascontiguousarray(np.asarray(geo.node_colors)[:, :3], "f4")
    if name == "a_alpha":
        return np.ascontiguousarray(np.asarray(geo.node_colors)[:, 3], "f4")
    if name == "a_uv":
        return np.asarray(geo.uv, "f4")
    if name == "a_field":
        return np.asarray(geo.field_values, "f4")
    if name == "segments":
        return np.ascontiguousarray(geo.segments, dtype="u4")
    if name == "cells":
        return np.ascontiguousarray(geo.cells, dtype="u4")
    if name == "edges":
        e = np.sort(geo.cells[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
        key = np.unique(e[:, 0] << 32 | e[:, 1])
        return np.stack([key >> 32, key & 0xFFFFFFFF], axis=1).astype("u4")
    raise KeyError(name)  # pragma: no cover
