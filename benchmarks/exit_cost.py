"""What the interpreter's teardown costs a cold `viewer shot`: the program as installed
(`python -m viewer shot`, which leaves through viewer.cli.leave once its outputs are written)
against the same main() left by sys.exit (every object and module freed, Mesa's and LLVM's
destructors run). Whole-process wall times, the two interleaved with their order alternating,
a warm-up round dropped; medians and the median of per-round ratios.

usage: python benchmarks/exit_cost.py MESH_OR_SCENE [MORE ...] [--rounds 11] [--size 800x600]

Measured 2026-12-24 (issue 28, round four) on the 2-core machine: see docs/benchmarks.md
("Leaving the process").
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NORMAL_EXIT = "import sys; from viewer.cli import main; sys.exit(main(sys.argv[1:]))"


def wall(cmd: list[str], env: dict[str, str]) -> float:
    t = time.perf_counter()
    p = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, check=False)
    dt = time.perf_counter() - t
    if p.returncode:
        raise SystemExit(f"{' '.join(cmd[:5])}...: exit {p.returncode}: {p.stderr.decode()[-300:]}")
    return dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("inputs", nargs="+", type=Path)
    p.add_argument("--rounds", type=int, default=11)
    p.add_argument("--size", default="800x600")
    a = p.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    out = Path(tempfile.mkdtemp(prefix="exit_cost-"))
    print(f"{'input':48s} {'leave ms':>9s} {'sys.exit ms':>12s} {'ratio':>7s}")
    for item in a.inputs:
        shot = ["shot", str(item), "-o", str(out / "a.png"), "--size", a.size]
        cmds = {
            "leave": [sys.executable, "-m", "viewer", *shot],
            "exit": [sys.executable, "-c", NORMAL_EXIT, *shot],
        }
        times: dict[str, list[float]] = {k: [] for k in cmds}
        for r in range(a.rounds + 1):
            for name in cmds if r % 2 else reversed(list(cmds)):
                t = wall(cmds[name], env)
                if r:
                    times[name].append(t)
        ratio = statistics.median(x / y for x, y in zip(times["leave"], times["exit"], strict=True))
        print(
            f"{item.name[:48]:48s} {1e3 * statistics.median(times['leave']):9.1f} "
            f"{1e3 * statistics.median(times['exit']):12.1f} {ratio:7.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
