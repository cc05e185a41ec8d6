"""The figures' draw (figures.py lays them out): after the scene's cells and overlays, into
the same framebuffer, so the window, the PNG and the notebook show the same pixels.

One program (shaders/text.vert, text.frag; its only variant the output encoding) draws
1-px lines (the bounding box's edges depth-tested against the scene, the rest on top),
coverage images (text, label marks) blended as colour x coverage over the scene's
encoded pixels (blending in output space), and the scalar bar's table as a texture
sampled nearest. Lines and quads without multisampling: each pixel is wholly the
figure's or the scene's. Compiled only when a frame has figures (plan.figures_key).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from viewer.rendering.draws import units
from viewer.rendering.overlays import overlay_runs
from viewer.rendering.plan import figures_key
from viewer.rendering.uniforms import write_uniforms

if TYPE_CHECKING:
    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.rendering.draws import DrawItem
    from viewer.rendering.figures import Figure, ScalarBar
    from viewer.rendering.frame import Frame
    from viewer.rendering.gpumeshes import GpuMeshes
    from viewer.rendering.programs import ProgramCache
    from viewer.scene.spec import Scene


def wanted(scene: Scene) -> bool:
    """Whether the scene asks for any figure: without one, nothing extra is compiled or
    drawn (and a frame may be replayed from its settled draw calls)."""
    r = scene.render
    return bool(r.axes or r.bounds or r.title or r.scalar_bar or scene.labels)


def with_room(scene: Scene, frame: Frame, size: tuple[int, int], legend: ScalarBar | None) -> Frame:
    """figures.with_room: the frame with room for the scalar bar, where one is drawn."""
    if not (scene.render.scalar_bar and legend is not None):
        return frame
    from viewer.rendering import figures

    return figures.with_room(scene, frame, size, legend)


def figures_over(
    ctx: moderngl.Context,
    programs: ProgramCache,
    gpu: GpuMeshes,
    loaded: Loaded,
    frame: Frame,
    fbo: moderngl.Framebuffer,
    cells: tuple[int, int] | None,
    items: list[DrawItem],
    legend: ScalarBar | None,
) -> Figure | None:
    """The figures the scene asks for, laid out and drawn over the frame just drawn into
    `fbo` (by the last piece of a frame drawn in pieces, `cells`); None where none is
    asked: then nothing is compiled, laid out or drawn."""
    if not wanted(loaded.scene):
        return None
    from viewer.rendering import figures  # (only for a scene with figures: 3 ms of import)

    r = loaded.scene.render
    if cells is not None:  # a piece: only the one that ends the frame's units draws them
        total = sum(units(loaded.geometries[i.mesh], i.part) for i in items)
        if r.wireframe or r.node_normals:
            runs = overlay_runs(gpu, loaded, r.wireframe, r.node_normals)
            total += sum(run.lines for run in runs)
        if cells[1] < total:
            return None
    w, h = fbo.size
    fig = figures.layout(loaded.scene, loaded.bounds, frame.view, w, h, loaded.origin, legend)
    if fig:
        draw_figure(ctx, programs, (w, h), fig, loaded.scene.output == "srgb", r.cull_back)
    return fig


def _quad(x: float, y: float, w: float, h: float, v_top: float, v_bottom: float) -> np.ndarray:
    """Two triangles covering pixels [x, x + w) x [y, y + h), texture u 0..1 left to right."""
    rows = [
        (x, y, 0.0, 0.0, v_top),
        (x + w, y, 0.0, 1.0, v_top),
        (x, y + h, 0.0, 0.0, v_bottom),
        (x + w, y, 0.0, 1.0, v_top),
        (x + w, y + h, 0.0, 1.0, v_bottom),
        (x, y + h, 0.0, 0.0, v_bottom),
    ]
    return np.array(rows, np.float32)


def draw_figure(
    ctx: moderngl.Context,
    programs: ProgramCache,
    size: tuple[int, int],
    fig: Figure,
    srgb: bool,
    cull_back: bool,
) -> None:
    """Draw `fig` into the bound framebuffer of `size` (its viewport the whole of it)."""
    import moderngl

    prog = programs.get(figures_key(srgb))
    write_uniforms(prog, {"u_size": (float(size[0]), float(size[1]))})
    released: list[moderngl.Buffer | moderngl.VertexArray | moderngl.Texture] = []

    def run(
        data: np.ndarray,
        mode: int,
        color: tuple[float, float, float] = (1.0, 1.0, 1.0),
        tex: moderngl.Texture | None = None,
        prim: int | None = None,
    ) -> None:
        vbo = ctx.buffer(np.ascontiguousarray(data, np.float32).tobytes())
        vao = ctx.vertex_array(prog, [(vbo, "3f 2f", "a_pos", "a_uv")])
        released.extend((vao, vbo))
        values: dict[str, object] = {"u_mode": mode, "u_color": tuple(map(float, color))}
        if tex is not None:
            tex.use(0)
            values["u_tex"] = 0
        write_uniforms(prog, values)
        vao.render(moderngl.TRIANGLES if prim is None else prim)

    ctx.multisample = False
    ctx.disable(moderngl.CULL_FACE)
    try:
        # the box's edges first, depth-tested: a face in front of an edge hides it
        by_color: dict[tuple, list] = {}
        for ln in fig.lines:
            by_color.setdefault((ln.depth is not None, ln.color), []).append(ln)
        for depth in (True, False):
            if depth:
                ctx.enable(moderngl.DEPTH_TEST)
            else:
                ctx.disable(moderngl.DEPTH_TEST)
            for (d, color), lines in by_color.items():
                if d != depth:
                    continue
                rows = []
                for ln in lines:
                    z0, z1 = ln.depth if ln.depth is not None else (0.0, 0.0)
                    rows += [(ln.x0, ln.y0, z0, 0.0, 0.0), (ln.x1, ln.y1, z1, 0.0, 0.0)]
                run(np.array(rows), 0, color, prim=moderngl.LINES)
        for bar in fig.bars:  # the table's entries, bottom row = table[0]
            n = len(bar.table)
            tex = ctx.texture((1, n), 3, np.ascontiguousarray(bar.table).tobytes(), dtype="f4")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            released.append(tex)
            run(_quad(bar.x, bar.y, bar.width, bar.height, 1.0, 0.0), 2, tex=tex)
        ctx.enable(moderngl.BLEND)
        # colour: over; alpha: coverage added (a transparent background's alpha)
        ctx.blend_func = (  # type: ignore[assignment]  # (moderngl's stub: 2 values only)
            moderngl.SRC_ALPHA,
            moderngl.ONE_MINUS_SRC_ALPHA,
            moderngl.ONE,
            moderngl.ONE_MINUS_SRC_ALPHA,
        )
        try:
            for st in fig.stamps:  # image row 0 (the top) is the texture's first row
                h, w = st.image.shape
                tex = ctx.texture((w, h), 1, np.ascontiguousarray(st.image).tobytes())
                tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
                tex.repeat_x = tex.repeat_y = False
                released.append(tex)
                run(_quad(st.x, st.y, w, h, 0.0, 1.0), 1, st.color, tex=tex)
        finally:
            ctx.disable(moderngl.BLEND)
            ctx.blend_func = (moderngl.ONE, moderngl.ZERO)  # GL's own: no blending
    finally:
        for obj in released:
            obj.release()
        ctx.multisample = True
        ctx.enable(moderngl.DEPTH_TEST)
        if cull_back:
            ctx.enable(moderngl.CULL_FACE)
