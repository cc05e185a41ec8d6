"""The overlays drawn over a frame's cells: the wireframe (each edge once) and the node
normals (a short line per node), from the geometries' shared GPU buffers (GpuMeshes).
Lines without multisampling, so that each line pixel is exactly the overlay's colour.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple

from viewer.rendering.programs import ProgramKey
from viewer.rendering.uniforms import overlay_values, write_uniforms

if TYPE_CHECKING:
    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry
    from viewer.rendering.gpumeshes import GpuMeshes
    from viewer.rendering.programs import ProgramCache

LINES = ProgramKey("lines", ())


class OverlayRun(NamedTuple):
    """One overlay of one geometry, in drawing order: "wire" or "normals", its lines."""

    geometry: Geometry
    kind: str
    lines: int


def overlay_runs(gpu: GpuMeshes, loaded: Loaded, wire: bool, normals: bool) -> list[OverlayRun]:
    """The overlays of `loaded`, in drawing order (their buffers uploaded to count them)."""
    out = []
    for geo in loaded.geometries:
        if geo.kind != "cells":
            continue  # points and lines are their own wireframe
        geo = gpu.drawn(geo, normals)  # the normals' lines: maybe the crease split
        g = gpu.mesh(geo, loaded.origin)
        if wire:
            gpu.buffer(g, "edges")
            out.append(OverlayRun(geo, "wire", g.counts["edges"] // 2))
        if normals:
            gpu.buffer(g, "normal_lines")
            out.append(OverlayRun(geo, "normals", g.counts["normal_lines"] // 6))
    return out


def overlays_after(
    ctx: moderngl.Context,
    programs: ProgramCache,
    gpu: GpuMeshes,
    loaded: Loaded,
    memo: Any,
    cells: tuple[int, int] | None,
) -> None:
    """The wireframe and normals overlays after the cells of `memo` (draws.Memo), or the
    part of them in the piece `cells` of a frame drawn in pieces; nothing when not asked."""
    r = loaded.scene.render
    if not (r.wireframe or r.node_normals):
        return
    from viewer.rendering.draws import units

    at = sum(units(loaded.geometries[i.mesh], i.part) for i in memo.items)  # before them
    span = None if cells is None else (max(cells[0] - at, 0), cells[1] - at)
    if span is None or span[1] > 0:
        draw_overlays(ctx, programs, gpu, loaded, memo.mvp, r.wireframe, r.node_normals, span)


def draw_overlays(
    ctx: moderngl.Context,
    programs: ProgramCache,
    gpu: GpuMeshes,
    loaded: Loaded,
    mvp_b: bytes,
    wire: bool,
    normals: bool,
    span: tuple[int, int] | None = None,
) -> None:
    """The wireframe and normals overlays; `span`: only that range of their lines (a
    piece of a frame drawn in pieces, `Renderer.draw(cells=...)`)."""
    prog = programs.get(LINES)
    write_uniforms(prog, {"u_mvp": mvp_b})
    # Lines without multisampling, in an MSAA target too: each line pixel's samples all
    # take the line's colour (a crisp 1-px line, exactly WIRE_COLOR), and llvmpipe draws
    # them 2.3x faster (1.3M cells with 4x MSAA: the wireframe frame 1.26x the shaded one,
    # against 1.9x with multisampled lines).
    ctx.multisample = False
    try:
        _lines(gpu, loaded, prog, wire, normals, span)
    finally:
        ctx.multisample = True


def _lines(
    gpu: GpuMeshes,
    loaded: Loaded,
    prog: moderngl.Program,
    wire: bool,
    normals: bool,
    span: tuple[int, int] | None,
) -> None:
    import moderngl

    ranges: dict[tuple[int, str], tuple[int, int]] = {}
    if span is not None:
        at = 0
        for run in overlay_runs(gpu, loaded, wire, normals):
            a, b = max(span[0] - at, 0), min(span[1] - at, run.lines)
            ranges[(id(run.geometry), run.kind)] = (a, b) if a < b else (0, 0)
            at += run.lines

    def render(vao: moderngl.VertexArray, geo: Geometry, kind: str) -> None:
        a, b = ranges.get((id(geo), kind), (0, -1))
        if b < 0:
            vao.render(moderngl.LINES)
        elif b > a:
            vao.render(moderngl.LINES, vertices=2 * (b - a), first=2 * a)

    ctx = gpu.ctx
    for geo in loaded.geometries:
        if geo.kind != "cells":
            continue  # points and lines are their own wireframe
        geo = gpu.drawn(geo, normals)  # as overlay_runs counted it
        g = gpu.mesh(geo, loaded.origin)
        if wire:
            key = ("wire",)
            vao = g.vaos.get(key)
            if vao is None:
                vao = g.vaos[key] = ctx.vertex_array(
                    prog,
                    [(gpu.buffer(g, "a_pos"), "3f", "a_pos")],
                    index_buffer=gpu.buffer(g, "edges"),
                    index_element_size=4,
                )
            write_uniforms(prog, overlay_values("wire"))
            render(vao, geo, "wire")
        if normals:
            key = ("normals",)
            vao = g.vaos.get(key)
            if vao is None:
                vao = g.vaos[key] = ctx.vertex_array(
                    prog, [(gpu.buffer(g, "normal_lines"), "3f", "a_pos")]
                )
            write_uniforms(prog, overlay_values("normals"))
            render(vao, geo, "normals")
