"""The frames part of `viewer bench` as an A/A test: two identical bare yardsticks (each with
its own framebuffer, programs and buffers, in one context) take the places of ours and bare,
in the bench's order. Every ratio should be 1.00x; what it is instead is the order's bias.

usage: python benchmarks/frame_order.py [--cells 1280] [--size 800x600] [--repeats 100]

Two orders: "rotated" (the pairs of each kind rotate, A always first in its pair: the bench's
order before 2026-12-23) and "swapped" (viewer.checking.bench._rotated: every other cycle B
goes first). Measured 2026-12-23 on this 2-core machine, 100 rounds, 1,280 cells, 800x600,
two runs: rotated 1.001-1.033x (A, always first, the slower: orbits 1.017-1.033x), swapped
0.991-1.007x.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from viewer.checking import bench as B
from viewer.rendering.renderer import Renderer
from viewer.scene import spec as sc
from viewer.scene.overrides import apply_overrides


def _rotated_only(runs: list, i: int) -> list:
    k = 2 * (i % 3)
    return runs[k:] + runs[:k]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cells", type=int, default=1280)
    p.add_argument("--size", default="800x600")
    p.add_argument("--repeats", type=int, default=100)
    args = p.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    mesh = B.icosphere_file(Path(tempfile.mkdtemp()), args.cells)
    with Renderer() as r:
        scene = apply_overrides(sc.load(B.node_scene(mesh, fixed_light=True)), size=(w, h))
        geo = r.load(scene).geometries[0]
        mod = B._bare_frame_module()
        a = mod.build(str(mesh), w, h, r.ctx, mesh=(geo.nodes, geo.cells))
        b = mod.build(str(mesh), w, h, r.ctx, mesh=(geo.nodes, geo.cells))
        for order_name, order in (("rotated", _rotated_only), ("swapped", B._rotated)):
            for m in B.METHODS:
                orbits = {"A": [0], "B": [0]}

                def step(fn, k):
                    def go():
                        k[0] += 1
                        fn(eye=B._orbit(k[0]), read=True)

                    return go

                runs = [
                    ("A", a[m]),
                    ("B", b[m]),
                    ("A_read", lambda fn=a[m]: fn(read=True)),
                    ("B_read", lambda fn=b[m]: fn(read=True)),
                    ("A_orbit", step(a[m], orbits["A"])),
                    ("B_orbit", step(b[m], orbits["B"])),
                ]
                times: dict[str, list[float]] = {n: [] for n, _ in runs}
                for i in range(args.repeats + B.FRAME_WARMUP):
                    for name, fn in order(runs, i):
                        t0 = time.perf_counter()
                        fn()
                        if i >= B.FRAME_WARMUP:
                            times[name].append(time.perf_counter() - t0)
                bits = []
                for kind in ("", "_read", "_orbit"):
                    x, y = times["A" + kind], times["B" + kind]
                    ratio = statistics.median([p / q for p, q in zip(x, y, strict=True)])
                    bits.append(f"{kind.strip('_') or 'frame'} {ratio:.3f}x")
                print(f"{order_name:8s} {m:8s} A/B: " + " | ".join(bits), flush=True)
        a["fbo"].release()
        b["fbo"].release()


if __name__ == "__main__":
    main()
