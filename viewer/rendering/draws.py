"""Draw items and draw calls: what one frame draws (`DrawItem`: a part of a mesh, its
material and program plan), the uniform values of each, and the GL calls that draw them
(`DrawCall`: program, vertex array, textures, values, range), chosen once and issued again
while they hold (`Draws.valid`). Values compiled into a program after a streak of equal
draws (`freeze_after`) are chosen here too.
"""

from __future__ import annotations

import time
import weakref
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NamedTuple

from viewer.geometry.mesh import Geometry, Part
from viewer.rendering import transparency
from viewer.rendering.materials import part_colored, part_emissive, part_material, part_textured
from viewer.rendering.plan import MeshPlan, marks_plan, mesh_plan, transparent_plan
from viewer.rendering.programs import FROZEN_LIMIT, ProgramCache, ProgramKey, value_items
from viewer.rendering.uniforms import (
    VIEW_NAMES,
    alpha_cutoff,
    mark_values,
    mat_bytes,
    texture_transform_values,
    uniform_values,
    view_values,
    write_uniforms,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.rendering.frame import Frame
    from viewer.rendering.gpumeshes import GpuMeshes, TextureKey
    from viewer.rendering.legend import Legend
    from viewer.rendering.targets import GpuMesh
    from viewer.scene.spec import Material, Render

Values = dict[str, object]
WHITE = (1.0, 1.0, 1.0)
TEXTURE_UNITS = {"diffuse": 0, "emissive": 1, "cmap": 2}  # field.glsl's u_cmap: unit 2


@dataclass(frozen=True)
class DrawItem:
    """One draw call: part `index` of mesh `mesh`, its material and program plan."""

    mesh: int
    index: int
    part: Part
    material: Material
    plan: MeshPlan
    legend: Legend | None = None  # the scalar field's map (colormaps.py), if one is drawn
    opacity: float = 1.0  # u_opacity of a transparent item (rendering/transparency.py)


class DrawRange(NamedTuple):
    """A call's primitives: GL mode, vertices (-1: all), first vertex, point sprites."""

    mode: int
    vertices: int
    first: int
    points: bool


class CallDeps(NamedTuple):
    """The GL objects a draw call was made with: it holds while each is still the one."""

    geometry: Geometry
    gpu: GpuMesh
    key: ProgramKey
    vao: moderngl.VertexArray
    textures: tuple[tuple[TextureKey, moderngl.Texture], ...]


class DrawCall(NamedTuple):
    """One item's draw: what `Draws.run` issues."""

    program: moderngl.Program
    vao: moderngl.VertexArray
    textures: tuple[tuple[TextureKey, moderngl.Texture], ...]  # at units 0 and 1
    values: Values  # its uniform values
    names: frozenset[str]  # the uniforms the program keeps (compiled-in values are not)
    range: DrawRange
    key: ProgramKey  # plan.key or its frozen variant
    deps: CallDeps


class Streak(NamedTuple):
    """Draws in a row of one item with one program and one set of values (freezing)."""

    key: ProgramKey
    values: tuple
    draws: int
    frozen: ProgramKey | None


class Look(NamedTuple):
    """A frame's items and their view-free uniform values, with what they were made of
    (`key`; `geometries` held: their ids in the key stay theirs while it lives)."""

    key: tuple
    geometries: list[Geometry]
    items: list[DrawItem]
    base: list[Values]


_new = tuple.__new__  # a NamedTuple made without its Python-level __new__ (hot loops)


def with_values(calls: list[DrawCall], per_item: list[Values]) -> list[DrawCall]:
    """`calls` with each item's values replaced (only the camera moved since: an orbit's
    every frame, so each DrawCall is made by tuple.__new__, in the fields' order)."""
    return [
        _new(DrawCall, (c.program, c.vao, c.textures, v, c.names, c.range, c.key, c.deps))
        for c, v in zip(calls, per_item, strict=True)
    ]


def units(geo: Geometry, part: Part) -> int:
    """Draw units of one item: its part's cells, or the points or segments of marks."""
    if geo.kind == "points":
        return len(geo.nodes)
    if geo.kind == "lines":
        return 0 if geo.segments is None else len(geo.segments)
    return part.count


def begin(ctx: moderngl.Context, fbo: moderngl.Framebuffer, r: Render, clear: bool = True) -> None:
    """Bind `fbo`, clear it (to the background `r.background`, None: transparent) and
    set the depth test and culling every draw of the scene's render settings `r` uses."""
    import moderngl

    fbo.use()
    w, h = fbo.size
    ctx.viewport = (0, 0, w, h)
    bg = r.background
    if clear:
        a = (0.0, 0.0, 0.0, 0.0) if bg is None else (bg[0], bg[1], bg[2], 1.0)
        fbo.clear(*a, depth=1.0)
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.depth_func = "<"
    ctx.front_face = "ccw"
    if r.cull_back:
        ctx.enable(moderngl.CULL_FACE)
        ctx.cull_face = "back"
    else:
        ctx.disable(moderngl.CULL_FACE)


class Draws:
    """A renderer's draw items and calls, and what choosing them remembers: each item's
    streak (freezing), the programs' active uniform names and last written values."""

    def __init__(
        self,
        ctx: moderngl.Context,
        programs: ProgramCache,
        gpu: GpuMeshes,
        timings: dict[str, float],
        freeze_after: int,
    ) -> None:
        self.ctx = ctx
        self.programs = programs
        self.gpu = gpu
        self.timings = timings
        self.freeze_after = freeze_after
        self.streaks: dict[tuple[int, int], Streak] = {}  # by (mesh, part)
        self.active: dict[ProgramKey, frozenset[str]] = {}  # names a program keeps
        self.written: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # prog -> values
        self.piece_keys: dict[tuple[int, int], ProgramKey] = {}  # a frame's, by item
        self.looks: Look | None = None  # the last frame's items and view-free values
        self.n_items = 0  # draw items of the frame being drawn (items())
        # Replaces each mesh part's plan (None: plan.py's, as drawn). viewer never sets it:
        # benchmarks/specialisation.py draws its general, all-features program through it.
        self.plan_hook: Callable[[MeshPlan, Frame], MeshPlan] | None = None

    def items(self, loaded: Loaded, frame: Frame) -> list[DrawItem]:
        """What one frame draws: each part of each mesh, with the material it is drawn with
        (rendering/materials.py) and its program plan."""
        r = loaded.scene.render
        peel = transparency.transparent_scene(loaded, frame)
        srgb = loaded.scene.output == "srgb"
        out = []
        for i, (spec, geo) in enumerate(zip(loaded.scene.meshes, loaded.geometries, strict=True)):
            base = frame.materials[i] if frame.materials else spec.material
            if geo.kind != "cells":  # points, polylines: one mark program each
                colored = base.file_colors and geo.node_colors is not None
                part = Part(0, 0, None, colored)
                material = part_material(geo, part, base, frame.materials is not None)
                plan = marks_plan(
                    geo.kind,
                    material,
                    frame.lights,
                    loaded.scene.ambient,
                    has_node_colors=colored,
                    has_normals=geo.file_normals is not None,
                    orthographic=frame.view.projection == "orthographic",
                    terms=frame.terms,
                    srgb=srgb,
                    debug_nonfinite=r.debug_nonfinite,
                )
                out.append(DrawItem(i, 0, part, material, plan))
                continue
            legend = None
            if geo.field_values is not None:  # else the field code is never imported
                from viewer.rendering.legend import mesh_legend

                legend = mesh_legend(spec, geo)
            field = None if legend is None else (legend.log, legend.bands > 0)
            for j, part in enumerate(geo.draw_parts):
                material = part_material(geo, part, base, frame.materials is not None)
                if legend is not None:  # the mapped colour is Ca and Cd (as color= sets)
                    material = replace(material, ambient_color=WHITE, diffuse_color=WHITE)
                fm = part.material
                textured = part_textured(part, base)
                if (
                    fm is not None
                    and base.file_colors
                    and fm.alpha_mode == "MASK"
                    and not textured
                    and fm.alpha < fm.alpha_cutoff
                ):
                    continue  # glTF MASK: an untextured part below its cutoff is not drawn
                plan = mesh_plan(
                    frame.shading,
                    material,
                    frame.lights,
                    loaded.scene.ambient,
                    has_node_colors=part_colored(geo, part, base),
                    orthographic=frame.view.projection == "orthographic",
                    terms=frame.terms,
                    debug_nonfinite=r.debug_nonfinite,
                    has_texture=textured,
                    alpha_mask=textured and fm is not None and fm.alpha_mode == "MASK",
                    srgb=srgb,
                    has_emissive_texture=part_emissive(part, base),
                    transforms=(
                        fm is not None and fm.texture_transform is not None,
                        fm is not None and fm.emissive_transform is not None,
                    ),
                    field=field,
                    node_mask=transparency.node_mask(geo, part, base),
                )
                alpha = transparency.item_alpha(spec, part, base) if peel else (1.0, False)
                nodes_a = peel and legend is None and transparency.node_alpha(geo, part, base)
                if peel and (transparency.is_transparent(alpha) or nodes_a):
                    if alpha[0] <= 0.0:
                        continue  # opacity 0: it adds nothing to any pixel
                    plan = transparent_plan(plan, alpha[1], nodes_a)
                if self.plan_hook is not None:
                    plan = self.plan_hook(plan, frame)
                out.append(DrawItem(i, j, part, material, plan, legend, alpha[0]))
        self.n_items = len(out)
        return out

    def uniform_values(
        self, plan: MeshPlan, material: Material, frame: Frame, loaded: Loaded
    ) -> Values:
        return uniform_values(
            plan.features, material, frame, loaded.scene.ambient, loaded.origin, loaded.extent
        )

    def look(self, loaded: Loaded, frame: Frame) -> tuple[list[DrawItem], list[Values]]:
        """The items of a frame and their uniform values but for the view's (u_eye,
        u_to_viewer, u_mvp, the marks' facing): the same while only the camera moves (an
        orbit's frames), so computed once for them."""
        sc = loaded.scene
        key = (
            [id(g) for g in loaded.geometries],
            sc.meshes,
            sc.render,
            sc.ambient,
            frame.lights,
            frame.shading,
            frame.terms,
            frame.materials,
            frame.view.projection,
            tuple(loaded.origin),
            loaded.radius,
        )
        last = self.looks
        if last is not None and last.key == key:
            self.n_items = len(last.items)
            return last.items, last.base
        items = self.items(loaded, frame)
        base = []
        for item in items:
            values = self.uniform_values(item.plan, item.material, frame, loaded)
            for name in VIEW_NAMES:  # the view's: set per frame
                values.pop(name, None)
            fm = item.part.material
            if item.plan.features.transparent:
                values["u_opacity"] = item.opacity
            if fm is not None and item.plan.features.alpha_mask:
                values.update(alpha_cutoff(fm.alpha_cutoff, fm.alpha))
            if fm is not None:  # glTF's UV transforms, where the program has them
                values.update(
                    texture_transform_values(
                        item.plan.features, fm.texture_transform, fm.emissive_transform
                    )
                )
            if item.legend is not None and item.plan.features.field:
                from viewer.rendering.legend import field_values

                values.update(field_values(item.legend))
            base.append(values)
        self.looks = Look(key, list(loaded.geometries), items, base)
        return items, base

    def view_values(
        self, loaded: Loaded, frame: Frame, items: list[DrawItem], base: list[Values]
    ) -> tuple[bytes, list[Values]]:
        """(mvp bytes, each item's uniform values): the view-free `base` with the view's."""
        view = frame.view
        mvp_b = mat_bytes(view.projection_matrix() @ view.view_matrix(loaded.origin))
        own = view_values(view, loaded.origin, mvp_b)
        per_item = []
        for item, values in zip(items, base, strict=True):
            values = {**values, **own}
            if item.plan.key.method == "marks":
                values.update(
                    mark_values(
                        item.plan.features.node_colored,
                        item.material.diffuse_color,
                        loaded.scene.render.point_size,
                        view,
                        loaded.origin,
                    )
                )
            per_item.append(values)
        return mvp_b, per_item

    def valid(self, calls: list[DrawCall] | None) -> list[DrawCall] | None:
        """`calls`, if every GL object they use is still the one drawn with: none was
        released, re-made or evicted since."""
        if calls is None:
            return None
        gpu = self.gpu.meshes
        for c in calls:
            geo, g, key, vao, tex = c.deps
            if gpu.get(id(geo)) is not g or g.vaos.get(key) is not vao:
                return None
            if any(t is not g.textures.get(k) for k, t in tex):
                return None
        return calls

    def calls(
        self,
        loaded: Loaded,
        items: list[DrawItem],
        per_item: list[Values],
        cells: tuple[int, int] | None,
    ) -> list[DrawCall]:
        """Each item's draw (or its share of the piece `cells`)."""
        import moderngl

        origin = loaded.origin
        lo, hi = cells if cells is not None else (0, None)
        if lo <= 0:
            self.piece_keys = {}  # the programs of this frame's items, for its pieces
        whole = {i: len(g.draw_parts) == 1 for i, g in enumerate(loaded.geometries)}
        modes = {"points": moderngl.POINTS, "lines": moderngl.LINES}
        timings, gpu = self.timings, self.gpu
        calls = []
        at = 0  # draw units before this item
        for item, values in zip(items, per_item, strict=True):
            plan = item.plan
            geo = gpu.drawn(loaded.geometries[item.mesh], plan.needs_node_normals)
            n = units(geo, item.part)
            at, start = at + n, at
            a, b = max(lo - start, 0), n if hi is None else min(hi - start, n)
            if cells is not None and a >= b:
                continue  # outside this piece
            t0 = time.perf_counter()
            prog = self.programs.get(plan.key)
            if cells is not None and a > 0:  # a later piece: the program the first one had
                key = self.piece_keys.get((item.mesh, item.index), plan.key)
            else:
                key = self.frozen_key((item.mesh, item.index), plan.key, prog, values)
                self.piece_keys[(item.mesh, item.index)] = key
            if key is not plan.key:
                prog = self.programs.get(key)
            t_compile = time.perf_counter() - t0
            vao = gpu.vertex_array(geo, origin, plan, prog, key)
            maps = []  # (key, texture) at units 0 (diffuse) and 1 (emissive)
            f = plan.features
            for which, on in (("diffuse", f.textured), ("emissive", f.emissive_textured)):
                if on:
                    k = gpu.texture_key(item.index, item.part, loaded.scene, which)
                    maps.append((k, gpu.texture(geo, origin, k, item.part)))
            if f.field and item.legend is not None:
                maps.append(gpu.colormap(geo, origin, item.legend))  # unit 2
            tex = tuple(maps)
            t0 = time.perf_counter()
            self.programs.warm(vao, geo.kind)  # deferred code generation counts as compile
            t_compile += time.perf_counter() - t0
            timings["compile"] = timings.get("compile", 0.0) + t_compile
            mode = modes.get(geo.kind, moderngl.TRIANGLES)
            if cells is not None and (a, b) != (0, n):  # part of the item: a range of it
                per = {"points": 1, "lines": 2}.get(geo.kind, 3)
                first_unit = item.part.start if geo.kind == "cells" else 0
                count, first = per * (b - a), per * (first_unit + a)
            elif geo.kind != "cells" or whole[item.mesh]:
                count, first = -1, 0
            else:
                count, first = 3 * item.part.count, 3 * item.part.start
            deps = CallDeps(geo, gpu.meshes[id(geo)], key, vao, tex)
            names = self.names(key, prog)  # compiled-in values are not uniforms
            span = DrawRange(mode, count, first, geo.kind == "points")
            calls.append(DrawCall(prog, vao, tex, values, names, span, key, deps))
        return calls

    def run(self, calls: list[DrawCall]) -> None:
        """Issue the draws: uniforms a program does not hold already, texture, draw call."""
        import moderngl

        ctx, written = self.ctx, self.written
        for prog, vao, tex, values, names, (mode, count, first, points), _, _ in calls:
            before = written.get(prog)
            if before is not values:  # a program keeps its uniforms' values
                if before is not None:  # only those that are other objects (a new view's)
                    changed = {k: v for k, v in values.items() if before.get(k) is not v}
                    write_uniforms(prog, changed, names)
                else:
                    write_uniforms(prog, values, names)
                written[prog] = values
            for key, t in tex:
                t.use(location=TEXTURE_UNITS.get(key.which, 0))
            if points:
                ctx.enable(moderngl.PROGRAM_POINT_SIZE)
            vao.render(mode, vertices=count, first=first)
            if points:
                ctx.disable(moderngl.PROGRAM_POINT_SIZE)

    def frozen_key(
        self, i: tuple[int, int], key: ProgramKey, prog: moderngl.Program, values: Values
    ) -> ProgramKey:
        """`key`, or its frozen variant once mesh i has been drawn `freeze_after` times in a
        row with this program and these material and light values. Not with more draw items
        than half the frozen-program cache holds (a glTF of 412 parts would compile, evict and
        recompile hundreds of programs every frame)."""
        if not self.freeze_after or self.n_items > FROZEN_LIMIT // 2:
            return key
        seen = value_items(values, self.names(key, prog))
        last = self.streaks.get(i)
        if last is not None and last.key == key and last.values == seen:
            count, frozen = last.draws + 1, last.frozen
        else:
            count, frozen = 1, None
        if count >= self.freeze_after and seen and frozen is None:
            frozen = key.frozen(seen)
        self.streaks[i] = Streak(key, seen, count, frozen)
        return frozen or key

    def names(self, key: ProgramKey, prog: moderngl.Program) -> frozenset[str]:
        """The members `prog` keeps (`name in prog` would scan them on every draw)."""
        names = self.active.get(key)
        if names is None:
            names = self.active[key] = frozenset(prog)
        return names

    def forget_program(self, key: ProgramKey) -> None:
        """A program evicted from the cache: its names and vertex arrays go."""
        self.active.pop(key, None)
        self.gpu.forget_program(key)
