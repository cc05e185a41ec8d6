"""The naive floor's own cost per stage: viewer/checking/yardsticks/bare_cold.py cut at its
`# stage:` comments and run chunk by chunk in one fresh process per round, a clock between
chunks (a benchmark, not a timed test; docs/benchmarks.md states what it gave).

usage: python benchmarks/yardstick_stages.py MESH [--size 800x600] [--samples 0] [--rounds 5]
                                             [--cpu]

Each round is a new interpreter (the imports are cold, as in the bench); the only line added
to the program is a ctx.finish() after the draw, so that the draw's time is its own and not
the read-back's (the program itself lets glReadPixels wait for it). Medians in ms per stage,
and the medians of the whole child's wall time. `--cpu`: each stage's CPU time instead (all
threads: time.process_time), which a machine shared with other work disturbs far less than
the wall clock. PYTHONDONTWRITEBYTECODE is dropped.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

YARDSTICK = Path(__file__).resolve().parents[1] / "viewer/checking/yardsticks/bare_cold.py"

CHILD = r"""
import json, sys, time
if sys.argv.pop(1) == "cpu":
    time.perf_counter = time.process_time
t_start = time.perf_counter()
src = open(sys.argv[1]).read()
chunks, name, lines = [], "start", []
for line in src.splitlines():
    if line.startswith("# stage: "):
        chunks.append((name, "\n".join(lines)))
        name, lines = line[len("# stage: "):].strip(), []
    else:
        lines.append(line)
chunks.append((name, "\n".join(lines)))
sys.argv = [sys.argv[1]] + sys.argv[2:]
ns = {"__name__": "__main__"}
out = {}
for name, code in chunks:
    if name == "draw":
        code += "\nctx.finish()"
    t = time.perf_counter()
    exec(compile(code, sys.argv[0], "exec"), ns)
    out[name] = 1000 * (time.perf_counter() - t)
out["total"] = 1000 * (time.perf_counter() - t_start)
print(json.dumps(out))
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mesh")
    p.add_argument("--size", default="800x600")
    p.add_argument("--samples", type=int, default=0)
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--cpu", action="store_true", help="CPU time (all threads), not wall time")
    a = p.parse_args()
    w, h = a.size.split("x")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    out = Path(os.environ.get("TMPDIR", "/tmp")) / "yardstick-stages.png"
    clock = "cpu" if a.cpu else "wall"
    cmd = [sys.executable, "-c", CHILD, clock, str(YARDSTICK), a.mesh, str(out), w, h]
    cmd.append(str(a.samples))
    stages: dict[str, list[float]] = {}
    walls = []
    for _ in range(a.rounds + 1):  # the first warms the file cache, dropped
        t = time.perf_counter()
        r = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        walls.append(time.perf_counter() - t)
        for k, v in json.loads(r.stdout.strip().splitlines()[-1]).items():
            stages.setdefault(k, []).append(v)
    print(f"{a.mesh}, {a.size}, samples {a.samples}, {clock} ms, medians of {a.rounds} rounds:")
    for k, v in stages.items():
        print(f"  {k:<10} {statistics.median(v[1:]):8.1f}")
    print(f"  wall       {1000 * statistics.median(walls[1:]):8.1f}  (the whole process)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
