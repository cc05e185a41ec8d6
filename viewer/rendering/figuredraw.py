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

import weakref
from typing import TYPE_CHECKING, Any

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


_BARS: dict[int, tuple[Any, ScalarBar | None]] = {}  # the last scene's bar (a weak ref)


def bar_for(loaded: Loaded, given: ScalarBar | None) -> ScalarBar | None:
    """The scalar bar a frame of `loaded` draws: `given` (Renderer.legend, set by code), or
    with `render.scalar_bar` on, the bar of the field drawn (legend.legend_of: its table,
    range, log scale, bands and name), made once per scene; None without a field."""
    if given is not None or not loaded.scene.render.scalar_bar:
        return given
    key = id(loaded)
    hit = _BARS.get(key)
    if hit is not None and hit[0]() is loaded:
        return hit[1]
    from viewer.rendering import figures
    from viewer.rendering.legend import legend_of

    legend = legend_of(loaded)
    bar = None
    if legend is not None:
        lo, hi = legend.lo, legend.hi
        if not hi > lo:  # one value everywhere: a bar of a range around it
            pad = abs(lo) * 1e-3 or 1e-3
            lo, hi = (lo / (1 + 1e-3), lo * (1 + 1e-3)) if legend.log else (lo - pad, lo + pad)
        bar = figures.scalar_bar(
            legend.table, lo, hi, legend.title, legend.log, legend.bands or None
        )
    _BARS.clear()
    _BARS[key] = (weakref.ref(loaded), bar)
    return bar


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


RGB3 = tuple[float, float, float]
ATLAS_WIDTH = 2048  # the strings' texture: shelves of this width (wider: one string's)


def _quad(
    x: float, y: float, w: float, h: float, uv: tuple[float, float, float, float], c: RGB3
) -> list[tuple[float, ...]]:
    """Two triangles covering pixels [x, x + w) x [y, y + h); uv (left, top, right,
    bottom) the texture's coordinates at those edges, c the colour of every corner."""
    u0, v0, u1, v1 = uv
    corners = [(x, y, u0, v0), (x + w, y, u1, v0), (x, y + h, u0, v1), (x + w, y + h, u1, v1)]
    return [(px, py, 0.0, u, v, *c) for px, py, u, v in (corners[i] for i in (0, 1, 2, 1, 3, 2))]


def atlas(images: list[np.ndarray]) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The coverage images packed on shelves into one (H, W) uint8 texture, 1 px apart, and
    each image's top-left corner in it: one upload and one draw call for every string."""
    width = max([ATLAS_WIDTH, *(im.shape[1] + 1 for im in images)])
    at, x, y, shelf = [], 0, 0, 0
    for im in images:
        h, w = im.shape
        if x + w > width:
            x, y, shelf = 0, y + shelf + 1, 0
        at.append((x, y))
        x, shelf = x + w + 1, max(shelf, h)
    out = np.zeros((y + shelf, width), np.uint8)
    for im, (x, y) in zip(images, at, strict=True):
        out[y : y + im.shape[0], x : x + im.shape[1]] = im
    return out, at


def draw_figure(
    ctx: moderngl.Context,
    programs: ProgramCache,
    size: tuple[int, int],
    fig: Figure,
    srgb: bool,
    cull_back: bool,
) -> None:
    """Draw `fig` into the bound framebuffer of `size` (its viewport the whole of it): the
    depth-tested lines, the lines on top, the scalar bars, then every string at once."""
    import moderngl

    prog = programs.get(figures_key(srgb))
    write_uniforms(prog, {"u_size": (float(size[0]), float(size[1]))})
    released: list[moderngl.Buffer | moderngl.VertexArray | moderngl.Texture] = []

    def run(
        rows: list, mode: int, tex: moderngl.Texture | None = None, lines: bool = False
    ) -> None:
        vbo = ctx.buffer(np.asarray(rows, np.float32).tobytes())
        vao = ctx.vertex_array(prog, [(vbo, "3f 2f 3f", "a_pos", "a_uv", "a_color")])
        released.extend((vao, vbo))
        values: dict[str, object] = {"u_mode": mode}
        if tex is not None:
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)  # each pixel one texel
            tex.repeat_x = tex.repeat_y = False
            released.append(tex)
            tex.use(0)
            values["u_tex"] = 0
        write_uniforms(prog, values)
        vao.render(moderngl.LINES if lines else moderngl.TRIANGLES)

    ctx.multisample = False
    ctx.disable(moderngl.CULL_FACE)
    try:
        for depth in (True, False):  # the box's edges first: a face in front hides them
            rows = [
                row
                for ln in fig.lines
                if (ln.depth is not None) == depth
                for row in (
                    (ln.x0, ln.y0, ln.depth[0] if ln.depth else 0.0, 0.0, 0.0, *ln.color),
                    (ln.x1, ln.y1, ln.depth[1] if ln.depth else 0.0, 0.0, 0.0, *ln.color),
                )
            ]
            if depth:
                ctx.enable(moderngl.DEPTH_TEST)
            else:
                ctx.disable(moderngl.DEPTH_TEST)
            if rows:
                run(rows, 0, lines=True)
        for bar in fig.bars:  # the table's entries, bottom row = table[0]
            data = np.ascontiguousarray(bar.table).tobytes()
            tex = ctx.texture((1, len(bar.table)), 3, data, dtype="f4")
            run(_quad(bar.x, bar.y, bar.width, bar.height, (0, 1, 1, 0), (1, 1, 1)), 2, tex)
        if not fig.stamps:
            return
        img, at = atlas([st.image for st in fig.stamps])
        ah, aw = img.shape
        quads: list[tuple[float, ...]] = []
        for st, (ax, ay) in zip(fig.stamps, at, strict=True):
            h, w = st.image.shape  # image row 0 (the top) is the texture's row ay
            uv = (ax / aw, ay / ah, (ax + w) / aw, (ay + h) / ah)
            quads += _quad(st.x, st.y, w, h, uv, st.color)
        ctx.enable(moderngl.BLEND)
        # colour: over; alpha: coverage added (a transparent background's alpha)
        ctx.blend_func = (  # type: ignore[assignment]  # (moderngl's stub: 2 values only)
            moderngl.SRC_ALPHA,
            moderngl.ONE_MINUS_SRC_ALPHA,
            moderngl.ONE,
            moderngl.ONE_MINUS_SRC_ALPHA,
        )
        try:
            run(quads, 1, ctx.texture((aw, ah), 1, np.ascontiguousarray(img).tobytes()))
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
