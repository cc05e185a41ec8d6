"""What the cell order costs a frame on llvmpipe: the canonical order (repair.py's
_sorted_cells: by largest, smallest, middle node), the ascending order it replaced (by
smallest, middle, largest), a Morton (Z-order) order of the cells' centroids
quantised to 2**BITS steps in the bounds (ties in the canonical order), and the file's own
order where the file's nodes are the loaded ones. Frames from the bare yardstick's frame
module (viewer.checking.bench), one context, the orders interleaved, medians of per-round
ratios to the canonical order; and what the Morton order costs to make.

usage: python benchmarks/cell_order.py MESH [--rounds 11] [--bits 10]

Measured 2026-12-24 (issue 28, round two) on the 2-core machine, 1.3M cells, 800x600: see
docs/benchmarks.md ("Cell order and the draw").
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from viewer.checking import bench as B
from viewer.rendering.renderer import Renderer
from viewer.scene import spec as sc
from viewer.scene.overrides import apply_overrides

_MASKS = (
    (32, 0x1F00000000FFFF),
    (16, 0x1F0000FF0000FF),
    (8, 0x100F00F00F00F00F),
    (4, 0x10C30C30C30C30C3),
    (2, 0x1249249249249249),
)


def _spread(q: np.ndarray) -> np.ndarray:
    """Bits 0..20 of q to every third bit of a 63-bit code."""
    q = q.astype(np.uint64) & np.uint64(0x1FFFFF)
    for s, m in _MASKS:
        q = (q | (q << np.uint64(s))) & np.uint64(m)
    return q


def morton_order(nodes: np.ndarray, cells: np.ndarray, bits: int) -> np.ndarray:
    """Cell indices by the Morton code of their centroids (stable: ties keep the order in)."""
    code = np.zeros(len(cells), np.uint64)
    for k in range(3):
        col = np.ascontiguousarray(nodes[:, k])
        c = col.take(cells[:, 0]) + col.take(cells[:, 1]) + col.take(cells[:, 2])
        lo, hi = c.min(), c.max()
        q = ((c - lo) * ((1 << bits) / max(hi - lo, 1e-300))).astype(np.int64)
        code |= _spread(q.clip(0, (1 << bits) - 1)) << np.uint64(k)
    return np.argsort(code, kind="stable")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mesh", type=Path)
    p.add_argument("--rounds", type=int, default=11)
    p.add_argument("--bits", type=int, default=10)
    p.add_argument("--size", default="800x600")
    args = p.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    import trimesh

    with Renderer() as r:
        scene = apply_overrides(sc.load(B.node_scene(args.mesh, fixed_light=True)), size=(w, h))
        geo = r.load(scene).geometries[0]
        nodes, cells = geo.nodes, geo.cells
        cost = []
        for _ in range(5):
            t0 = time.perf_counter()
            morton = np.ascontiguousarray(cells[morton_order(nodes, cells, args.bits)])
            cost.append(time.perf_counter() - t0)
        print(f"Morton order and gather: {1e3 * statistics.median(cost):.1f} ms (median of 5)")
        mod = B._bare_frame_module()
        mesh = str(args.mesh)
        s = np.sort(cells, axis=1)  # the key before (largest, smallest, middle): ascending
        ascending = np.ascontiguousarray(cells[np.lexsort((s[:, 2], s[:, 1], s[:, 0]))])
        builds = {
            "canonical": mod.build(mesh, w, h, r.ctx, mesh=(nodes, cells)),
            "ascending": mod.build(mesh, w, h, r.ctx, mesh=(nodes, ascending)),
            "morton": mod.build(mesh, w, h, r.ctx, mesh=(nodes, morton)),
        }
        own = trimesh.load(mesh, process=False)
        if np.array_equal(np.asarray(own.vertices, np.float64), nodes):
            faces = np.asarray(own.faces, cells.dtype)
            builds["file"] = mod.build(mesh, w, h, r.ctx, mesh=(nodes, faces))
        for m in B.METHODS:
            t: dict[str, list[float]] = {k: [] for k in builds}
            for i in range(args.rounds + 1):
                for k in list(builds) if i % 2 else list(builds)[::-1]:
                    t0 = time.perf_counter()
                    builds[k][m](read=True)
                    if i:
                        t[k].append(time.perf_counter() - t0)
            base = t["canonical"]
            line = " | ".join(
                f"{k} {1e3 * statistics.median(v):.1f} ms "
                f"({statistics.median([a / b for a, b in zip(v, base, strict=True)]):.3f}x)"
                for k, v in t.items()
            )
            print(f"{m:8s} {line}", flush=True)
        for b in builds.values():
            b["fbo"].release()


if __name__ == "__main__":
    main()
