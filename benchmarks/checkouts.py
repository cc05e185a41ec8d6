"""Frames of two checkouts, interleaved: does a change (a redesign, a refactor) move the
per-frame cost? A benchmark, not a timed test.

usage: python benchmarks/checkouts.py BEFORE_DIR [--cells 1280,1310720] [--size 800x600]
                                      [--rounds 7] [--frames 40] [--methods flat,gouraud,phong]
                                      [--cold]

BEFORE_DIR is another checkout of this repository (`git worktree add /tmp/before REV`). Each
round starts one child process per checkout (the order alternating round by round), each
from its own tree (PYTHONPATH), which draws the bench's icosphere through the public API as a
script does: `Renderer.render(scene)` again and again (a screenshot loop: the settled frame
replayed, RGB read back) and `Renderer.render(scene, eye=..., target=...)` with a new eye
every frame (an orbit, as viewer.turntable draws), for flat, Gouraud and Phong, 4x MSAA off,
the node-normal scene with a fixed light. A child prints its medians; the table holds the
medians over rounds and the median of the per-round ratios after/before. Bytecode caching
stays on (PYTHONDONTWRITEBYTECODE is dropped from the children's environment).

`--cold`: instead of frames, `viewer shot MESH -o PNG` (every default: auto normals, 4x MSAA,
the default lights) and the same with `--normals node --samples 0`, each a whole process,
file to PNG, timed from outside. A tree with its own `.venv/bin/python` runs with it (its
editable install maps `viewer.shaders` and `viewer.assets` to that tree's own folders).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
from pathlib import Path
import viewer
from viewer.checking.bench import node_scene
from viewer.scene import spec as sc
from viewer.scene.overrides import apply_overrides

mesh, w, h, frames = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
methods = sys.argv[5].split(",")
r = viewer.Renderer()
base = apply_overrides(sc.load(node_scene(mesh, fixed_light=True)), size=(w, h), samples=0)
out = {}
for method in methods:
    scene = apply_overrides(base, shading=method)
    r.render(scene)
    steady = []
    for _ in range(frames + 5):
        t0 = time.perf_counter()
        r.render(scene)
        steady.append(time.perf_counter() - t0)
    orbit = []
    for k in range(frames + 5):
        a = np.radians(12.0 * (k % 30))
        eye = (3.0 * np.sin(a), 0.75, 3.0 * np.cos(a))
        t0 = time.perf_counter()
        r.render(scene, eye=eye, target=(0.0, 0.0, 0.0))
        orbit.append(time.perf_counter() - t0)
    out[method] = {
        "steady": 1e3 * float(np.median(steady[5:])),
        "orbit": 1e3 * float(np.median(orbit[5:])),
    }
r.release()
print(json.dumps(out))
"""


def _env(tree: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(tree)
    return env


def python(tree: Path) -> str:
    own = tree / ".venv" / "bin" / "python"
    return str(own) if own.exists() else sys.executable


def cold(tree: Path, mesh: Path, size: tuple[int, int], out: Path) -> dict:
    """Seconds of `viewer shot` file to PNG, every default and node normals without MSAA."""
    import time

    got = {}
    for name, extra in (("every default", []), ("node, samples 0", ["--normals", "node",
                                                                   "--samples", "0"])):  # fmt: skip
        cmd = [python(tree), "-m", "viewer", "shot", str(mesh), "-o", str(out),
               "--size", f"{size[0]}x{size[1]}", *extra]  # fmt: skip
        t0 = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, env=_env(tree), cwd=tree)
        got[name] = time.perf_counter() - t0
        if r.returncode != 0:
            sys.exit(f"{tree}: viewer shot failed: {r.stderr.strip()[-800:]}")
    return got


def child(tree: Path, mesh: Path, size: tuple[int, int], frames: int, methods: str) -> dict:
    cmd = [python(tree), "-c", CHILD, str(mesh), str(size[0]), str(size[1]), str(frames)]
    cmd.append(methods)
    r = subprocess.run(cmd, capture_output=True, text=True, env=_env(tree), cwd=tree)
    if r.returncode != 0:
        sys.exit(f"{tree}: the frame child failed: {r.stderr.strip()[-800:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before", type=Path)
    p.add_argument("--cells", default="1280,1310720")
    p.add_argument("--size", default="800x600")
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--methods", default="flat,gouraud,phong")
    p.add_argument("--cold", action="store_true", help="whole `viewer shot` runs, not frames")
    a = p.parse_args()
    w, h = (int(v) for v in a.size.lower().split("x"))
    sys.path.insert(0, str(HERE))
    from viewer.checking.bench import icosphere_file

    trees = {"before": a.before.resolve(), "after": HERE}
    with tempfile.TemporaryDirectory(prefix="viewer-checkouts-") as tmp:
        for cells in (int(c) for c in a.cells.split(",")):
            mesh = icosphere_file(Path(tmp), cells, "ply")
            got: dict[str, list[dict]] = {k: [] for k in trees}
            for i in range(a.rounds):
                order = list(trees) if i % 2 else list(trees)[::-1]
                for name in order:
                    if a.cold:
                        png = Path(tmp) / f"{name}.png"
                        got[name].append(cold(trees[name], mesh, (w, h), png))
                    else:
                        got[name].append(child(trees[name], mesh, (w, h), a.frames, a.methods))
                print(f"  {cells:,} cells: round {i + 1} of {a.rounds}", file=sys.stderr)
            if a.cold:
                print(f"\n{cells:,} cells, {a.size}, cold, medians of {a.rounds} rounds (s)")
                print("| viewer shot | before | after | after / before |")
                print("| --- | --- | --- | --- |")
                for k in got["before"][0]:
                    b = [run[k] for run in got["before"]]
                    f = [run[k] for run in got["after"]]
                    ratio = statistics.median(x / y for x, y in zip(f, b, strict=True))
                    mb, mf = statistics.median(b), statistics.median(f)
                    print(f"| {k} | {mb:.3f} | {mf:.3f} | {ratio:.3f}x |")
                continue
            print(f"\n{cells:,} cells, {a.size}, samples 0, medians of {a.rounds} rounds (ms)")
            print("| method, frame | before | after | after / before |")
            print("| --- | --- | --- | --- |")
            for m in a.methods.split(","):
                for kind in ("steady", "orbit"):
                    b = [run[m][kind] for run in got["before"]]
                    f = [run[m][kind] for run in got["after"]]
                    ratio = statistics.median(x / y for x, y in zip(f, b, strict=True))
                    mb, mf = statistics.median(b), statistics.median(f)
                    print(f"| {m}, {kind} | {mb:.2f} | {mf:.2f} | {ratio:.3f}x |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
