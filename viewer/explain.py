"""`viewer shot --explain`: the plan for a scene, as text a person reads."""

from __future__ import annotations

from pathlib import Path


def explain(renderer, loaded, scene, methods: list[str]) -> str:
    lines = ["plan:"]
    for i, (spec, geo) in enumerate(zip(scene.meshes, loaded.geometries)):
        lines.append(f"  mesh {i}: {spec.path} ({len(geo.nodes):,} nodes, {len(geo.cells):,} cells)")
    from .renderer import resolve_frame

    for m in methods:
        frame = resolve_frame(scene, loaded, m)
        for i, plan in enumerate(renderer.plan(loaded, frame)):
            defs = " ".join(f"{k}={v}" if v else k for k, v in plan.key.defines)
            lines.append(f"  program {m} (mesh {i}): {defs}")
            lines.append(f"    attributes: {', '.join(plan.attributes)}")
            for why in plan.left_out:
                lines.append(f"    left out: {why}")
    lines.append("  buffers uploaded:")
    total = 0
    for name, nbytes in renderer.uploaded.items():
        lines.append(f"    {name:<32} {nbytes:>12,} bytes")
        total += nbytes
    lines.append(f"    {'total':<32} {total:>12,} bytes")
    lines.append(f"  programs compiled: {len(renderer.programs.compiled)}")
    lines.append("  timings (ms):")
    for stage in ("parse", "load", "normals", "upload", "compile", "draw", "read-back", "encode",
                  "total"):
        if stage in renderer.timings:
            lines.append(f"    {stage:<10} {1000 * renderer.timings[stage]:9.2f}")
    return "\n".join(lines)


__all__ = ["explain", "Path"]
