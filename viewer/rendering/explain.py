"""`viewer shot --explain`: the plan for a scene, as text a person reads.

It reports what the renderer actually did, not what it would do: the program variants come
from the renderer's cache (with the uniforms the driver kept active), the buffers from its
upload log, and the timings from its stage clocks.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    import moderngl
    import numpy as np

    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Light, MeshSpec, Scene

# Each stage of a shot and what its clock covers (renderer.timings, shot.py).
TIMED_STAGES = (
    ("parse", "scene TOML and flags -> Scene"),
    ("load", "mesh file read, repaired, merged (geometry.py)"),
    ("normals", "node normals (Gouraud and Phong only)"),
    ("upload", "vertex and index buffers to the GPU"),
    ("compile", "GLSL compile + link + the driver's code generation"),
    ("draw", "clear, uniforms, draw calls, until ctx.finish() (--explain waits for it)"),
    ("read-back", "MSAA resolve + glReadPixels + row flip"),
    ("encode", "PNG encode and atomic write"),
)


# What a scene without a scalar field leaves out (issue #26: --explain says so).
NO_FIELD_LINE = "  scalar field: left out (none asked): no field code, no a_field buffer, no table"


def field_line(spec: MeshSpec, geo: Geometry) -> str | None:
    """What a drawn scalar field adds to the plan, or None without one."""
    if geo.field_values is None:
        return None
    from viewer.rendering.legend import mesh_legend

    legend = mesh_legend(spec, geo)
    if legend is None or geo.field_values is None:
        return None
    kind = "cell field, on its cells' corners" if geo.field_cells else "node field"
    how = f"{legend.bands} bands" if legend.bands else f"{len(legend.table)}-entry table"
    log = ", log scale" if legend.log else ""
    return (
        f"    field {legend.title} ({kind}): {legend.cmap} over {legend.lo:g} .. "
        f"{legend.hi:g}{log}, {how} (unit 2); adds HAS_FIELD and the a_field buffer "
        f"({geo.field_values.nbytes:,} bytes)"
    )


def _defines(defines: tuple[tuple[str, str], ...]) -> str:
    return " ".join(f"{k}={v}" if v else k for k, v in defines)


def active_uniforms(prog: moderngl.Program) -> list[str]:
    """The uniforms the driver kept after compiling (arrays as name[length])."""
    import moderngl

    names = []
    for name in prog:
        member = prog[name]
        if isinstance(member, moderngl.Uniform):
            n = member.array_length
            names.append(f"{name}[{n}]" if n > 1 or name.startswith(("u_dir", "u_point")) else name)
    return sorted(names)


def _shown(path: str | Path) -> str:
    """A path as the user would type it: relative to the working folder when inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def _lights(scene: Scene, lights: tuple[Light, ...]) -> str:
    n_dir = sum(1 for light in lights if light.type == "directional")
    kinds = f"{n_dir} directional, {len(lights) - n_dir} point"
    return kinds + (" (the default light kit: key and fill)" if scene.lights is None else "")


def explain(renderer: Renderer, loaded: Loaded, scene: Scene, methods: list[str]) -> str:
    """The plan of the shot just rendered by `renderer` (call after rendering)."""
    from viewer.rendering.frame import resolve_frame

    r = scene.render
    frames = [resolve_frame(scene, loaded, m) for m in methods]
    what = (
        _shown(scene.source)
        if scene.source
        else (_shown(scene.meshes[0].path) if len(scene.meshes) == 1 else "the scene")
    )
    lines = [f"plan for {what}:"]
    samples = f"{r.samples}x MSAA" if r.samples > 1 else "no MSAA"
    lines.append(
        f"  render: {', '.join(methods)}; {r.width}x{r.height}, {samples}, "
        f"{frames[0].view.projection}; lights: {_lights(scene, frames[0].lights)}"
    )
    n_fields = 0
    for i, (spec, geo) in enumerate(zip(scene.meshes, loaded.geometries, strict=True)):
        colours = "node colours" if geo.node_colors is not None else "no node colours"
        what = (
            f"{len(geo.cells):,} cells"
            if geo.kind == "cells"
            # lines always have segments (mesh.build)
            else (
                "points"
                if geo.kind == "points"
                else f"{len(cast('np.ndarray', geo.segments)):,} line segments"
            )
        )
        extra = ""
        if geo.parts:
            n_tex = sum(1 for p in geo.parts if p.material is not None and p.material.has_texture)
            extra = f", {len(geo.parts)} parts with the file's materials, {n_tex} textured"
            n_glow = sum(1 for p in geo.parts if p.material and p.material.has_emissive_texture)
            extra += f", {n_glow} with an emissive map" if n_glow else ""
        lines.append(
            f"  mesh {i}: {_shown(spec.path)} ({len(geo.drawn().nodes):,} nodes, {what}, {colours}"
            f"{extra}); output {scene.output}"
        )
        field = field_line(spec, geo)
        if field:  # a mesh without a field: no line, no define, no buffer, no table
            lines.append(field)
            n_fields += 1
    if not n_fields:
        lines.append(NO_FIELD_LINE)
    for m, frame in zip(methods, frames, strict=True):
        groups: dict[tuple, list] = {}  # parts of one mesh drawn with one program: one entry
        for item in renderer.items(loaded, frame):
            groups.setdefault((item.mesh, item.plan.key), []).append(item)
        for (mesh, _), items in groups.items():
            plan = items[0].plan
            n_parts = len(loaded.geometries[mesh].draw_parts)
            which = f"mesh {mesh}"
            if n_parts > 1:
                ids = [it.index for it in items]
                shown = ", ".join(map(str, ids[:6])) + (", ..." if len(ids) > 6 else "")
                which += f", {len(ids)} of its {n_parts} parts: {shown}"
            lines.append(f"  program {m} ({which}): {_defines(plan.key.defines)}")
            lines.append(f"    attributes: {', '.join(plan.attributes)}")
            prog = renderer.programs.peek(plan.key)
            if prog is not None:
                lines.append(f"    uniforms:   {', '.join(active_uniforms(prog))}")
            for why in plan.left_out:
                lines.append(f"    left out:   {why}")
    from viewer.rendering.peeling import explain_line

    lines.append(explain_line(renderer.peeled))
    lines.append("  buffers uploaded (bytes):")
    total = 0
    for name, nbytes in renderer.uploaded.items():
        lines.append(f"    {name:<40} {nbytes:>13,}")
        total += nbytes
    lines.append(f"    {'total':<40} {total:>13,}")
    for i, geo in enumerate(loaded.geometries):
        if not geo.has_node_normals:  # the geometry computes them only when asked
            lines.append(f"  data left out: mesh {i}: node normals never computed")
    lines.append(_figures_line(renderer, scene))
    n = len(renderer.programs.compiled)
    lines.append(f"  programs compiled: {n} ({len(set(renderer.programs.compiled))} distinct)")
    if renderer.freeze_after:
        lines.append(
            f"  values compiled in: {len(renderer.programs.frozen_compiled)} "
            "program(s); material and light values are uniforms until a mesh is "
            f"drawn {renderer.freeze_after} times in a row with them unchanged"
        )
    else:
        lines.append("  values compiled in: never (freeze_after = 0)")
    t = renderer.timings
    lines.append("  timings (ms):")
    accounted = 0.0
    for stage, what in TIMED_STAGES:
        if stage in t:
            accounted += t[stage]
            lines.append(f"    {stage:<10} {1000 * t[stage]:9.2f}  {what}")
    if "total" in t:
        lines.append(
            f"    {'other':<10} {1000 * (t['total'] - accounted):9.2f}  "
            "imports, GL context creation, framing"
        )
        lines.append(f"    {'total':<10} {1000 * t['total']:9.2f}")
    return "\n".join(lines)


def _figures_line(renderer: Renderer, scene: Scene) -> str:
    """What the figures drew (rendering/figures.py), or that they were left out."""
    r = scene.render
    asked = [n for n, on in (("axes", r.axes), ("bounds", r.bounds), ("title", r.title)) if on]
    asked += [f"{len(scene.labels)} label(s)"] if scene.labels else []
    if r.scalar_bar:
        fig = renderer.figure
        drawn = fig is not None and bool(fig.bars)
        asked.append("scalar bar" if drawn else "scalar bar (no field)")
    if not asked:
        return "  figures: left out (none asked): no text program, no overlay draws"
    fig = renderer.figure
    notes = "; ".join(fig.notes) if fig is not None and fig.notes else ""
    return f"  figures: {', '.join(asked)}; program text" + (f"; {notes}" if notes else "")


__all__ = ["TIMED_STAGES", "active_uniforms", "explain"]
