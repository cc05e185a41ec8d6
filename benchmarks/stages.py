"""Where a cold shot's time goes, before and after: `viewer shot --explain`'s stage clocks for
two checkouts, interleaved (a benchmark, not a timed test).

usage: python benchmarks/stages.py BEFORE_DIR [--cells 1310720] [--size 800x600]
                                   [--rounds 5] [--samples 0] [--format ply] [--defaults]

BEFORE_DIR is another checkout of this repository (`git worktree add /tmp/before cbcf96d`);
both run with this interpreter, each from its own tree (PYTHONPATH), on the bench's icosphere
without normals in the file (`viewer bench`'s files), Phong, node normals. Each round runs
both, the order alternating; the table holds each stage's median in ms and the medians of the
shots' wall times (the interpreter's start included). Bytecode caching stays on, as users have
it (PYTHONDONTWRITEBYTECODE is dropped from the children's environment).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
STAGE = re.compile(r"^\s{4}([a-z-]+)\s+([0-9.]+)\s", re.M)


def _env(tree: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(tree)
    return env


def node_flags(tree: Path) -> list[str]:
    """`--normals node` where the tree has the flag (node normals were the only kind before
    the real-files issue added "auto")."""
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", "--help"],
        capture_output=True,
        text=True,
        env=_env(tree),
        cwd=tree,
    )
    return ["--normals", "node"] if "--normals" in r.stdout else []


def shot(
    tree: Path, mesh: Path, out: Path, size: str, samples: str | None, extra: list[str]
) -> tuple[dict, float]:
    """samples None: every default (`viewer shot MESH`: MSAA, "auto" normals, Phong)."""
    env = _env(tree)
    cmd = [sys.executable, "-m", "viewer", "shot", str(mesh), "-o", str(out), "--explain"]
    cmd += ["--size", size]
    if samples is not None:
        cmd += ["--samples", samples, "--shading", "phong", *extra]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"{tree}: viewer shot failed: {r.stderr.strip()[-500:]}")
    text = r.stdout + r.stderr
    block = text[text.index("timings (ms):") :]
    return {k: float(v) for k, v in STAGE.findall(block)}, wall


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("before", type=Path)
    p.add_argument("--cells", type=int, default=1310720)
    p.add_argument("--size", default="800x600")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--samples", default="0")
    p.add_argument("--format", default="ply", help="ply, meshlab, stl or obj (viewer bench's)")
    p.add_argument(
        "--defaults", action="store_true", help="every default instead (viewer shot MESH)"
    )
    a = p.parse_args()
    samples = None if a.defaults else a.samples
    sys.path.insert(0, str(HERE))
    from viewer.checking.bench import icosphere_file

    trees = {"before": a.before.resolve(), "after": HERE}
    extra = {k: node_flags(t) for k, t in trees.items()}
    got: dict[str, list] = {k: [] for k in trees}
    with tempfile.TemporaryDirectory(prefix="viewer-stages-") as tmp:
        mesh = icosphere_file(Path(tmp), a.cells, a.format)
        for i in range(a.rounds + 1):  # the first round warms the file cache: dropped
            order = list(trees) if i % 2 else list(trees)[::-1]
            for name in order:
                out = Path(tmp) / f"{name}.png"
                r = shot(trees[name], mesh, out, a.size, samples, extra[name])
                if i:
                    got[name].append(r)
    stages = list(dict.fromkeys(k for runs in got.values() for s, _ in runs for k in s))
    what = "every default" if a.defaults else f"samples {a.samples}, node normals, Phong"
    print(f"{a.cells:,} cells, {a.format}, {a.size}, {what}: medians of {a.rounds}")
    print("| stage | before | after |\n| --- | --- | --- |")
    for k in stages:
        cells = [f"{statistics.median(s.get(k, 0.0) for s, _ in got[n]):.0f}" for n in trees]
        print(f"| {k} | {' | '.join(cells)} |")
    walls = [f"{statistics.median(w for _, w in got[n]):.2f} s" for n in trees]
    print(f"| wall (the whole process) | {' | '.join(walls)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
