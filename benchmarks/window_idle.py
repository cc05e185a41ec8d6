"""`viewer show` under Xvfb: idle CPU over 5 s, and frame times while orbiting.

    .venv/bin/python benchmarks/window_idle.py [--subdivisions 2 5 7] [--size 800x600]

For each icosphere (20 * 4^s cells) it starts Xvfb and `viewer show`, waits for the first
frame, measures the process's CPU time (all threads) over 5 s of idling, then drags the
mouse through XTEST N times and reads the frame time the title reports after each drag.
A benchmark, not a test: it prints numbers and asserts nothing.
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

from xvfb import display  # benchmarks/xvfb.py

SCENE = """[mesh]
path = "sphere.ply"
[render]
width = {w}
height = {h}
samples = {samples}
"""


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> int:
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--subdivisions", type=int, nargs="+", default=[2, 5, 7])
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--drags", type=int, default=10)
    a = ap.parse_args()
    w, h = (int(x) for x in a.size.split("x"))
    with display() as (env, xdo):
        for s in a.subdivisions:
            with tempfile.TemporaryDirectory() as d:
                mesh = trimesh.creation.icosphere(subdivisions=s)
                mesh.export(Path(d) / "sphere.ply")
                (Path(d) / "scene.toml").write_text(SCENE.format(w=w, h=h, samples=a.samples))
                t0 = time.perf_counter()
                p = subprocess.Popen(
                    [sys.executable, "-m", "viewer", "show", "scene.toml"],
                    cwd=d,
                    env=env,
                    stdout=subprocess.DEVNULL,
                )
                wid = xdo("search", "--sync", "--name", r"^viewer: scene.toml \|").split()[0]
                t_open = time.perf_counter() - t0
                xdo("windowfocus", "--sync", wid)
                time.sleep(1.0)
                c0, t0 = cpu_seconds(p.pid), time.perf_counter()
                time.sleep(5.0)
                idle = (cpu_seconds(p.pid) - c0) / (time.perf_counter() - t0)
                xdo("mousemove", "--window", wid, str(w // 2), str(h // 2))
                times = []
                for i in range(a.drags):
                    xdo("mousedown", "1")
                    xdo("mousemove_relative", "--", "15", "0")
                    xdo("mouseup", "1")
                    time.sleep(0.05)
                    for _ in range(200):  # wait for the title of the new frame
                        m = re.search(r"\| ([0-9.]+) ms$", xdo("getwindowname", wid).strip())
                        if m and (not times or m.group(1) != times[-1][1]):
                            break
                        time.sleep(0.02)
                    times.append((i, m.group(1) if m else "nan"))
                ms = [float(t) for _, t in times]
                xdo("key", "Escape")
                p.wait(30)
                print(
                    f"icosphere s={s}: {len(mesh.faces):,} cells at {w}x{h} samples={a.samples}: "
                    f"first frame after {t_open:.2f} s; idle CPU {100 * idle:.2f} % of one core "
                    f"over 5 s; frame time median {statistics.median(ms):.1f} ms "
                    f"(min {min(ms):.1f}, max {max(ms):.1f}) over {len(ms)} orbit drags"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
