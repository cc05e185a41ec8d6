"""The one draw path: Renderer.draw(loaded scene, frame state, target framebuffer).

The window and the screenshot CLI both call `draw`; nothing here knows which surface it
draws into. Geometry is uploaded once per mesh and reused across frames; programs come from
the cache keyed by their defines (see plan.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import camera as cam
from .errors import SceneError
from .geometry import Geometry, load_geometry
from .plan import MeshPlan, Terms, mesh_plan
from .programs import ProgramCache, ProgramKey, value_items
from .scene import Light, Scene

WIRE_COLOR = (0.05, 0.05, 0.05)
NORMAL_COLOR = (1.0, 0.85, 0.0)
NORMAL_LENGTH = 0.03  # of the scene's bounding radius


@dataclass
class Loaded:
    """A scene's meshes in world space, with the scene origin for camera-relative upload."""

    scene: Scene
    geometries: list[Geometry]
    centre: np.ndarray
    radius: float
    origin: np.ndarray
    keys: list[tuple]

    @property
    def extent(self) -> float:
        return 2.0 * self.radius


@dataclass(frozen=True)
class Frame:
    """Everything that may change from frame to frame (the window's state)."""

    view: cam.View
    lights: tuple[Light, ...]
    shading: str
    terms: Terms = Terms()
    materials: tuple | None = None  # per-mesh Material override (window's n, ks keys)


def _file_key(spec) -> tuple:
    p = Path(spec.path)
    try:
        st = p.stat()
        stamp = (st.st_mtime_ns, st.st_size)
    except OSError:
        stamp = None
    return (str(p.resolve()), stamp, spec.transform, spec.normals, spec.material.file_colors)


def load_scene_geometry(scene: Scene, cache: dict | None = None,
                        timings: dict | None = None) -> Loaded:
    """Load (or reuse) each mesh of the scene in world space."""
    t0 = time.perf_counter()
    geos, keys = [], []
    for spec in scene.meshes:
        key = _file_key(spec)
        geo = cache.get(key) if cache is not None else None
        if geo is None:
            m = None if spec.transform.is_identity else spec.transform.matrix()
            geo = load_geometry(spec.path, m, use_file_colors=spec.material.file_colors,
                                file_normals=(spec.normals == "file"))
            if cache is not None:
                cache[key] = geo
        geos.append(geo)
        keys.append(key)
    if len(geos) == 1:  # the general case below, without a second pass over the nodes
        centre, radius = geos[0].bounding_sphere()
    else:
        lo = np.min([g.nodes.min(axis=0) for g in geos], axis=0)
        hi = np.max([g.nodes.max(axis=0) for g in geos], axis=0)
        centre = (lo + hi) * 0.5
        radius = 0.0
        for g in geos:
            c, r = g.bounding_sphere()
            radius = max(radius, float(np.linalg.norm(c - centre)) + r)
    if timings is not None:
        timings["load"] = timings.get("load", 0.0) + time.perf_counter() - t0
    return Loaded(scene, geos, centre, radius if radius > 0 else 1.0, centre.copy(), keys)


def resolve_frame(scene: Scene, loaded: Loaded, shading: str | None = None) -> Frame:
    """The scene's initial frame: its camera framed on the bounds and its lights resolved."""
    r = scene.render
    view = cam.frame(scene.camera, loaded.centre, loaded.radius, r.width / r.height)
    lights = scene.lights if scene.lights is not None else cam.default_lights(view)
    return Frame(view=view, lights=tuple(lights), shading=shading or r.shading)


def _mat_bytes(m: np.ndarray) -> bytes:
    return np.ascontiguousarray(m.T, dtype="f4").tobytes()


def uniform_values(defines, material, frame: Frame, ambient, origin: np.ndarray,
                   extent: float, lights: list[Light] | None = None) -> dict[str, object]:
    """The program's uniforms for one mesh (`lights` in the order of the light arrays).

    Products of constants (Ie + ka*Ca*Ia, Ii*kd*Cd,
    Ii*ks*Cs) are formed here once, in float64, so shaders spend their time on geometry."""
    d = dict(defines)
    node_color = "HAS_NODE_COLOR" in d
    f64 = np.asarray
    Ia = f64(ambient, np.float64)
    base = np.zeros(3)
    if "HAS_EMISSION" in d:
        base += f64(material.emission, np.float64)
    if "HAS_AMBIENT" in d and not node_color:
        base += material.ka * f64(material.ambient_color, np.float64) * Ia
    kd_C = material.kd * (np.ones(3) if node_color else f64(material.diffuse_color, np.float64))
    ks_C = material.ks * f64(material.specular_color, np.float64)
    view = frame.view
    values: dict[str, object] = {
        "u_base": tuple(base), "u_ka_Ia": tuple(material.ka * Ia), "u_n": material.n,
        "u_eye": tuple(view.eye - origin), "u_to_viewer": tuple(-view.forward),
        "u_tiny2": (1e-7 * extent) ** 2,
    }
    if lights is None:  # the plan compiles in only lights of non-zero intensity, in order
        lights = [light for light in frame.lights if any(x != 0 for x in light.intensity)]
    for kind, prefix in (("directional", "u_dir"), ("point", "u_point")):
        ls = [light for light in lights if light.type == kind]
        if not ls or not int(d.get("NUM_DIR_LIGHTS" if kind == "directional"
                                   else "NUM_POINT_LIGHTS", 0)):
            continue
        I = np.asarray([light.intensity for light in ls], np.float64)
        values[f"{prefix}_diffuse"] = (I * kd_C).astype("f4").tobytes()
        values[f"{prefix}_specular"] = (I * ks_C).astype("f4").tobytes()
        vec = np.asarray([light.vector for light in ls], np.float64)
        if kind == "directional":
            L = -vec / np.linalg.norm(vec, axis=1, keepdims=True)
            values["u_dir_L"] = L.astype("f4").tobytes()
        else:
            values["u_point_pos"] = (vec - origin).astype("f4").tobytes()
    return values


def write_uniforms(prog, values: dict[str, object], active=None) -> None:
    """Set the uniforms the program has active (the compiler drops unused ones); `active`:
    their names, if known (`name in prog` scans the program's members)."""
    if active is None:
        active = frozenset(prog)
    for name, v in values.items():
        if name in active:
            if isinstance(v, bytes):
                prog[name].write(v)
            else:
                prog[name].value = v


@dataclass
class GpuMesh:
    """GL buffers of one geometry; created lazily, only for what a program reads."""

    geometry: Geometry
    origin: np.ndarray
    buffers: dict = field(default_factory=dict)
    vaos: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)

    def release(self) -> None:
        for v in self.vaos.values():
            v.release()
        for b in self.buffers.values():
            b.release()
        self.vaos.clear()
        self.buffers.clear()


class Target:
    """An offscreen framebuffer (multisampled if asked) with its single-sample resolve."""

    def __init__(self, ctx, width: int, height: int, samples: int = 0) -> None:
        self.ctx, self.size, self.samples = ctx, (width, height), samples
        if samples > 1:
            color = ctx.renderbuffer((width, height), 4, samples=samples)
            depth = ctx.depth_renderbuffer((width, height), samples=samples)
            self.fbo = ctx.framebuffer([color], depth)
            self.resolved = ctx.framebuffer([ctx.renderbuffer((width, height), 4)])
            self._objects = [color, depth, self.fbo, self.resolved]
        else:
            color = ctx.renderbuffer((width, height), 4)
            depth = ctx.depth_renderbuffer((width, height))
            self.fbo = self.resolved = ctx.framebuffer([color], depth)
            self._objects = [color, depth, self.fbo]

    def resolve(self):
        if self.fbo is not self.resolved:
            self.ctx.copy_framebuffer(self.resolved, self.fbo)
        return self.resolved

    def read(self, alpha: bool) -> np.ndarray:
        """RGBA8 pixels, row 0 at the top of the view."""
        fbo = self.resolve()
        w, h = self.size
        data = fbo.read(components=4, alignment=1)
        img = np.frombuffer(data, np.uint8).reshape(h, w, 4)[::-1]
        return np.ascontiguousarray(img if alpha else img[:, :, :3])

    def release(self) -> None:
        for o in self._objects:
            o.release()


class Renderer:
    """Keeps a GL context, its program cache and uploaded meshes; renders many frames.

    `freeze_after`: once a mesh has been drawn this many times in a row with the same
    program and the same material and light values, it is drawn with a program that has
    those values compiled in as constants (the camera stays a uniform, so an orbit keeps
    it). llvmpipe folds them, which makes fragment-bound Phong frames 1.3-1.5x faster;
    one draw (a screenshot) never pays the extra compile. 0 turns it off.
    """

    def __init__(self, ctx=None, backend: str = "auto", freeze_after: int = 2) -> None:
        if ctx is None:
            from . import contexts

            ctx = contexts.create(backend)
        self.ctx = ctx
        self.programs = ProgramCache(ctx)
        self.programs.on_evict = self._forget_vaos
        self.freeze_after = freeze_after
        self._streaks: dict[int, tuple] = {}  # mesh -> (key, values, draws in a row, frozen key)
        self._active: dict[ProgramKey, frozenset[str]] = {}  # names a program keeps
        self._memo: tuple | None = None  # the last draw's set-up, reused for the same frame
        self.geometry_cache: dict = {}
        self._gpu: dict[int, GpuMesh] = {}
        self._targets: dict[tuple, Target] = {}
        self.timings: dict[str, float] = {}
        self.plans: list[MeshPlan] = []
        self.uploaded: dict[str, int] = {}

    # ------------------------------------------------------------------ scene level

    def load(self, scene: Scene) -> Loaded:
        return load_scene_geometry(scene, self.geometry_cache, self.timings)

    def check_samples(self, samples: int) -> None:
        mx = int(self.ctx.max_samples)
        if samples > 1 and (samples > mx or samples & (samples - 1)):
            raise SceneError(f"render.samples: {samples} is not supported by this context "
                             f"(powers of two up to {mx}; 0 = off)")

    def target(self, width: int, height: int, samples: int) -> Target:
        key = (width, height, samples)
        t = self._targets.get(key)
        if t is None:
            self.check_samples(samples)
            # Create before releasing: moderngl rebinds the framebuffer bound before a
            # creation, and rebinding a released one is GL_INVALID_OPERATION.
            t = Target(self.ctx, width, height, samples)
            for old in self._targets.values():
                old.release()
            self._targets = {key: t}
        return t

    def render(self, scene: Scene, shading: str | None = None, frame: Frame | None = None
               ) -> np.ndarray:
        """One call: scene -> (H, W, 3) uint8 (RGBA when the background is "none")."""
        loaded = self.load(scene)
        frame = frame or resolve_frame(scene, loaded, shading)
        r = scene.render
        target = self.target(r.width, r.height, r.samples if r.samples > 1 else 0)
        self.draw(loaded, frame, target.fbo)
        t0 = time.perf_counter()
        img = target.read(alpha=r.background is None)
        self.timings["read-back"] = self.timings.get("read-back", 0.0) + time.perf_counter() - t0
        return img

    # ------------------------------------------------------------------ the draw path

    def plan(self, loaded: Loaded, frame: Frame) -> list[MeshPlan]:
        r = loaded.scene.render
        plans = []
        for i, (spec, geo) in enumerate(zip(loaded.scene.meshes, loaded.geometries)):
            material = frame.materials[i] if frame.materials else spec.material
            plans.append(mesh_plan(frame.shading, material, frame.lights, loaded.scene.ambient,
                                   has_node_colors=geo.node_colors is not None,
                                   orthographic=frame.view.projection == "orthographic",
                                   terms=frame.terms, debug_nonfinite=r.debug_nonfinite))
        return plans

    def draw(self, loaded: Loaded, frame: Frame, fbo) -> None:
        """Draw the frame into `fbo` (any framebuffer: offscreen target or window)."""
        import moderngl

        ctx = self.ctx
        t_start = time.perf_counter()
        setup = ("compile", "upload", "normals")  # timed on their own, not as drawing
        before = sum(self.timings.get(k, 0.0) for k in setup)
        r = loaded.scene.render
        fbo.use()
        w, h = fbo.size
        ctx.viewport = (0, 0, w, h)
        bg = r.background
        if bg is None:
            fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        else:
            fbo.clear(bg[0], bg[1], bg[2], 1.0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        ctx.front_face = "ccw"
        if r.cull_back:
            ctx.enable(moderngl.CULL_FACE)
            ctx.cull_face = "back"
        else:
            ctx.disable(moderngl.CULL_FACE)
        origin = loaded.origin
        memo = self._memo
        if memo is not None and memo[0] is loaded and memo[1] is frame:
            # The same frame again (both are frozen dataclasses): skip the Python set-up.
            mvp_b, self.plans, per_mesh = memo[2:]
        else:
            view = frame.view
            mvp_b = _mat_bytes(view.projection_matrix() @ view.view_matrix(origin))
            self.plans = self.plan(loaded, frame)
            per_mesh = []
            for i, plan in enumerate(self.plans):
                material = (frame.materials[i] if frame.materials
                            else loaded.scene.meshes[i].material)
                values = self._uniform_values(plan, material, frame, loaded)
                values["u_mvp"] = mvp_b
                per_mesh.append(values)
            self._memo = (loaded, frame, mvp_b, self.plans, per_mesh)
        for i, (geo, plan, values) in enumerate(zip(loaded.geometries, self.plans, per_mesh)):
            t0 = time.perf_counter()
            prog = self.programs.get(plan.key)
            key = self._frozen_key(i, plan.key, prog, values)
            if key is not plan.key:
                prog = self.programs.get(key)
            t_compile = time.perf_counter() - t0
            vao = self._vao(geo, origin, plan, prog, key)
            write_uniforms(prog, values, self._names(key, prog))  # compiled-in: not uniforms
            t0 = time.perf_counter()
            self.programs.warm(vao)  # the driver's deferred code generation counts as compile
            t_compile += time.perf_counter() - t0
            self.timings["compile"] = self.timings.get("compile", 0.0) + t_compile
            vao.render(moderngl.TRIANGLES)
        if r.wireframe or r.node_normals:
            self._overlays(loaded, mvp_b, r.wireframe, r.node_normals)
        ctx.finish()  # GL is asynchronous: drawing is done when the driver says so
        spent = sum(self.timings.get(k, 0.0) for k in setup) - before
        self.timings["draw"] = (self.timings.get("draw", 0.0)
                                + time.perf_counter() - t_start - spent)

    def _uniform_values(self, plan: MeshPlan, material, frame: Frame, loaded: Loaded) -> dict:
        return uniform_values(plan.key.defines, material, frame, loaded.scene.ambient,
                              loaded.origin, loaded.extent)

    def _frozen_key(self, i: int, key: ProgramKey, prog, values: dict) -> ProgramKey:
        """`key`, or its frozen variant once mesh i has been drawn `freeze_after` times in a
        row with this program and these material and light values."""
        if not self.freeze_after:
            return key
        seen = value_items(values, self._names(key, prog))
        last = self._streaks.get(i)
        if last is not None and last[0] == key and last[1] == seen:
            count, frozen = last[2] + 1, last[3]
        else:
            count, frozen = 1, None
        if count >= self.freeze_after and seen and frozen is None:
            frozen = key.frozen(seen)
        self._streaks[i] = (key, seen, count, frozen)
        return frozen or key

    def _names(self, key: ProgramKey, prog) -> frozenset[str]:
        """The members `prog` keeps (`name in prog` would scan them on every draw)."""
        names = self._active.get(key)
        if names is None:
            names = self._active[key] = frozenset(prog)
        return names

    def _forget_vaos(self, key: ProgramKey) -> None:
        self._active.pop(key, None)
        for g in self._gpu.values():
            vao = g.vaos.pop(key, None)
            if vao is not None:
                vao.release()

    # ------------------------------------------------------------------ uploads

    def _gpu_mesh(self, geo: Geometry, origin: np.ndarray) -> GpuMesh:
        g = self._gpu.get(id(geo))
        if g is None or g.geometry is not geo or not np.array_equal(g.origin, origin):
            if g is not None:
                g.release()
            g = self._gpu[id(geo)] = GpuMesh(geo, origin.copy())
        return g

    def _buffer(self, g: GpuMesh, name: str):
        buf = g.buffers.get(name)
        if buf is not None:
            return buf
        t0 = time.perf_counter()
        t_normals = 0.0  # node normals are their own stage, not part of the upload
        geo = g.geometry
        if name == "a_pos":
            data = (geo.nodes - g.origin).astype("f4")
        elif name == "a_normal":
            t1 = time.perf_counter()
            normals = geo.node_normals()
            t_normals = time.perf_counter() - t1
            self.timings["normals"] = self.timings.get("normals", 0.0) + t_normals
            data = normals.astype("f4")
        elif name == "a_color":
            data = np.asarray(geo.node_colors, "f4")
        elif name == "cells":
            data = np.ascontiguousarray(geo.cells, dtype="u4")
        elif name == "edges":
            e = np.sort(geo.cells[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1).astype(np.int64)
            key = np.unique(e[:, 0] << 32 | e[:, 1])
            data = np.stack([key >> 32, key & 0xFFFFFFFF], axis=1).astype("u4")
        elif name == "normal_lines":
            n = geo.node_normals()
            p = geo.nodes - g.origin
            length = NORMAL_LENGTH * max(geo.bounding_sphere()[1], 1e-300)
            data = np.stack([p, p + n * length], axis=1).astype("f4")
        else:  # pragma: no cover
            raise KeyError(name)
        buf = self.ctx.buffer(np.ascontiguousarray(data))  # buffer protocol: no bytes copy
        g.buffers[name] = buf
        g.counts[name] = data.size
        self.uploaded[f"{Path(geo.name).name}:{name}"] = data.nbytes
        self.timings["upload"] = (self.timings.get("upload", 0.0)
                                  + time.perf_counter() - t0 - t_normals)
        return buf

    def _vao(self, geo: Geometry, origin: np.ndarray, plan: MeshPlan, prog, key: ProgramKey):
        """The vertex array of `geo` for the program of `key` (plan.key or its frozen one)."""
        g = self._gpu_mesh(geo, origin)
        vao = g.vaos.get(key)
        if vao is None:
            content = [(self._buffer(g, a), "3f", a) for a in plan.attributes if a in prog]
            vao = self.ctx.vertex_array(prog, content, index_buffer=self._buffer(g, "cells"),
                                        index_element_size=4)
            g.vaos[key] = vao
        return vao

    def _overlays(self, loaded: Loaded, mvp_b: bytes, wire: bool, normals: bool) -> None:
        import moderngl

        prog = self.programs.get(ProgramKey("lines", ()))
        prog["u_mvp"].write(mvp_b)
        for geo in loaded.geometries:
            g = self._gpu_mesh(geo, loaded.origin)
            if wire:
                key = ("wire",)
                vao = g.vaos.get(key)
                if vao is None:
                    vao = g.vaos[key] = self.ctx.vertex_array(
                        prog, [(self._buffer(g, "a_pos"), "3f", "a_pos")],
                        index_buffer=self._buffer(g, "edges"), index_element_size=4)
                prog["u_color"].value = WIRE_COLOR
                prog["u_depth_bias"].value = 2e-4
                vao.render(moderngl.LINES)
            if normals:
                key = ("normals",)
                vao = g.vaos.get(key)
                if vao is None:
                    vao = g.vaos[key] = self.ctx.vertex_array(
                        prog, [(self._buffer(g, "normal_lines"), "3f", "a_pos")])
                prog["u_color"].value = NORMAL_COLOR
                prog["u_depth_bias"].value = 0.0
                vao.render(moderngl.LINES)

    def forget_unused(self, loaded: Loaded) -> None:
        """After a reload: free the buffers and cached geometry `loaded` no longer uses."""
        keep = {id(g): g for g in loaded.geometries}
        for k in [k for k, g in self._gpu.items() if keep.get(k) is not g.geometry]:
            self._gpu.pop(k).release()
        self.geometry_cache = {k: g for k, g in self.geometry_cache.items() if id(g) in keep}

    def release(self) -> None:
        for g in self._gpu.values():
            g.release()
        self._gpu.clear()
        for t in self._targets.values():
            t.release()
        self._targets.clear()
