"""Throughput of many meshes at once (issue #16's targets): a benchmark, not a timed test.

usage: python benchmarks/batch.py [--items 1000] [--per-file 20] [--size 400x300]
                                  [--repeats 2] [--no-dask] [--only all|shot|compare]
                                  [--keep DIR]

- N meshes of 1,280 cells (icospheres, each scaled a little: N distinct files), rendered at
  400x300 with PNGs written, by
  - a Python loop over one kept `Renderer` (read, render, write): the yardstick;
  - `viewer shot DIR -o OUT` with one worker (target: cost per item <= 1.5x the loop's),
    with `--workers 2` (>= 1.7x one worker's throughput, and >= 10x that of `viewer shot`
    run once per file, measured on `--per-file` files and scaled),
    and with `--dask` on a running LocalCluster of 2 worker processes (>= 0.9x the pool: the
    median of per-round ratios, pool and cluster interleaved);
    `--dask local` (the command starts its own cluster) is shown beside it;
- a folder compare of the N renders against N others, half benign (a sub-pixel change of
  the field of view) and half regressions (Gouraud instead of Phong), 2 workers (< 30 s).

Each timing is the best of `--repeats` runs (the machine may be shared). Commands run as
subprocesses, as a user runs them; their wall time includes the interpreter's start. The CPU
time of a command and its pool's workers is shown too: it does not depend on what else runs.

Measured 2026-12-23 from a clean clone (the one `.ci/run` had just passed in), the machine
otherwise idle, `--only shot --repeats 5` and `--only compare --repeats 2`:

- a Python loop over one kept Renderer: 16.6 ms/item;
- `viewer shot DIR`, 1 worker: 19.3 ms/item = 1.17x the loop: met (<= 1.5x);
- `--workers 2`: 9.0 s, 2.13x one worker: met (>= 1.7x);
- `viewer shot` once per file: 2 workers give 33.2x its throughput: met (>= 10x);
- `--dask` on a running LocalCluster of 2: 0.96x the pool (rounds 0.93, 0.79, 0.96, 1.01,
  1.01): met (>= 0.9x); `--dask local`, its cluster's start included: 0.79x;
- `viewer compare`, 1000 pairs, 2 workers: 7.7 s, every benign pair the same and every
  regression different: met (< 30 s).

Over every interleaved Dask round measured so far (19, in three sessions' runs) single rounds
range over 0.65-1.11x; their median is 0.93x.

Measured 2026-12-15 on the 2-core development machine, which other jobs shared the whole
time (load average 3 to 10, so the parallel rows are understated and vary run to run):

- a Python loop over one kept Renderer: 15.0 ms/item (1000 items, load ~3);
- `viewer shot DIR`, 1 worker: 15.5 ms/item = 1.03x the loop (load ~3), 1.13x at load ~9:
  met (<= 1.5x);
- `--workers 2`: 1.45x one worker (load ~3); interleaved at load ~6, 1.16-1.98x (best of
  three each: 1.44x): missed under load (>= 1.7x; the CPU time per item is no larger, what
  is missing are free cores);
- `viewer shot` once per file: 0.37-0.94 s a file, so 2 workers give 34-73x its
  throughput: met (>= 10x);
- `--dask` on a running LocalCluster of 2: 0.90x the pool (1000 items, load ~3), 1.03x
  interleaved with the pool (400 items, load ~7); `--dask local`, its cluster's start
  included: 0.69x;
- re-measured idle (load ~1), the pool and the cluster interleaved round by round: 0.87, 0.80
  and 0.74x (median 0.80x, missed); in other sessions of three rounds 1.04, 1.10, 0.90x and
  0.78, 0.89, 0.85x. What a dask run pays beyond the pool, from the processes' CPU times: the
  client's `import distributed` and connection (0.8-1.0 s of CPU on the critical path,
  against the pool's two spawned workers starting in parallel), the scheduler and nannies
  (0.3 s more than idle), and idle workers' heartbeats; the per-item work inside a worker is
  the pool's (300 items in a worker thread: 4.2-4.9 s against 4.8-5.0 s in a plain process).
  On 9-10 s of work that is 5-10 %, and the machine's speed drifts more than that between
  rounds;
- `viewer compare`, 1000 pairs, 2 workers: the 500 benign pairs the same, the 500
  regressions different; 43-97 s wall at load 8-10, for 21.4 s of CPU in all (about 11 s
  on two free cores): missed under load (< 30 s).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

LOOP = """
import sys, time
from pathlib import Path
from viewer.rendering.renderer import Renderer
from viewer.surfaces.offscreen import write_png
files, out = sorted(Path(sys.argv[1]).rglob("*.ply")), Path(sys.argv[2])
w, h = int(sys.argv[3]), int(sys.argv[4])
out.mkdir(parents=True, exist_ok=True)
t0 = time.perf_counter()
r = Renderer()
for f in files:
    write_png(out / (f.stem + ".png"), r.render(str(f), size=(w, h)), compress_level=1)
print(time.perf_counter() - t0)
"""


CPU: dict[str, float] = {}  # CPU seconds of the last run of each command name


def viewer(*args: str) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    c0 = _children_cpu()
    r = subprocess.run(
        [sys.executable, "-m", "viewer", *args], capture_output=True, text=True, check=False
    )
    CPU["last"] = _children_cpu() - c0  # the command and its pool's workers (not Dask's)
    return time.perf_counter() - t0, r


def _children_cpu() -> float:
    import resource

    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def check(r: subprocess.CompletedProcess, ok: tuple[int, ...] = (0,)) -> None:
    if r.returncode not in ok:
        raise SystemExit(f"failed ({r.returncode}): {r.args}\n{r.stderr[-2000:]}")


def meshes(folder: Path, n: int) -> None:
    """n distinct icospheres of 1,280 cells, half under a/ and half under b/."""
    from viewer.checking.exact import icosphere
    from viewer.checking.reference import write_ply

    nodes, cells = icosphere(3)
    assert len(cells) == 1280
    for i in range(n):
        sub = folder / ("a" if i < n // 2 else "b")
        sub.mkdir(parents=True, exist_ok=True)
        write_ply(sub / f"m{i:04d}.ply", nodes * (1.0 + 1e-4 * i), cells, single=True)


def best(runs: int, measure) -> float:
    return min(measure() for _ in range(runs))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--items", type=int, default=1000)
    p.add_argument("--per-file", type=int, default=20, help="files for `viewer shot` per file")
    p.add_argument("--size", default="400x300")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--no-dask", action="store_true")
    p.add_argument("--only", choices=["all", "shot", "compare"], default="all")
    p.add_argument("--keep", type=Path, help="work in this folder and keep it")
    a = p.parse_args()
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)  # timings with compiled bytecode
    w, h = map(int, a.size.split("x"))
    n = a.items
    root = a.keep or Path(tempfile.mkdtemp(prefix="viewer-batch-bench-"))
    root.mkdir(parents=True, exist_ok=True)
    src = root / "meshes"
    if not src.is_dir():
        meshes(src, n)
    size = ["--size", a.size]
    rows: list[tuple[str, str, str, str]] = []

    def fresh(name: str) -> Path:
        d = root / name
        shutil.rmtree(d, ignore_errors=True)
        return d

    def shot(name: str, *extra: str) -> float:
        t, r = viewer("shot", str(src), "-o", str(fresh(name)), *size, "--json", *extra)
        check(r)
        assert json.loads(r.stdout)["counts"]["ok"] == n, r.stdout[:400]
        CPU[name] = min(CPU.get(name, float("inf")), CPU["last"])
        return t

    def loop() -> float:
        r = subprocess.run(
            [sys.executable, "-c", LOOP, str(src), str(fresh("loop")), str(w), str(h)],
            capture_output=True,
            text=True,
            check=False,
        )
        check(r)
        return float(r.stdout.strip())

    print(f"{n} meshes of 1280 cells at {a.size} in {root}", file=sys.stderr)
    if a.only in ("all", "shot"):
        t_loop = best(a.repeats, loop)
        t_one = best(a.repeats, lambda: shot("one"))
        t_two = best(a.repeats, lambda: shot("two", "--workers", "2"))
        files = sorted(src.rglob("*.ply"))[: a.per_file]

        def per_file() -> float:
            out = fresh("per-file")
            out.mkdir()
            t0 = time.perf_counter()
            for f in files:
                check(viewer("shot", str(f), "-o", str(out / (f.stem + ".png")), *size)[1])
            return (time.perf_counter() - t0) / len(files) * n

        t_each = best(a.repeats, per_file)
        per = 1000.0 / n
        rows += [
            (
                "Python loop, one kept Renderer",
                f"{t_loop:.1f} s",
                f"{t_loop * per:.1f} ms/item",
                "",
            ),
            (
                "viewer shot DIR, 1 worker",
                f"{t_one:.1f} s",
                f"{t_one * per:.1f} ms/item = {t_one / t_loop:.2f}x the loop "
                f"(CPU {CPU['one'] * per:.1f} ms/item)",
                _target(t_one / t_loop <= 1.5, "<= 1.5x"),
            ),
            (
                "viewer shot DIR --workers 2",
                f"{t_two:.1f} s",
                f"{t_one / t_two:.2f}x 1 worker's throughput (CPU {CPU['two'] * per:.1f} ms/item)",
                _target(t_one / t_two >= 1.7, ">= 1.7x"),
            ),
            (
                f"viewer shot per file ({len(files)} run, scaled to {n})",
                f"{t_each:.1f} s",
                f"2 workers: {t_each / t_two:.1f}x its throughput",
                _target(t_each / t_two >= 10, ">= 10x"),
            ),
        ]
        if not a.no_dask:
            from distributed import LocalCluster

            with LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
            ) as cluster:
                address = cluster.scheduler_address
                shot("dask", "--dask", address)  # the workers' first task makes their Renderer
                # Interleaved with the pool, round by round, order alternating: this machine's
                # speed drifts by 1.3x over minutes, so runs apart compare the drift.
                ratios, t_pool, t_dasks = [], [], []
                for k in range(max(3, a.repeats)):
                    runs = [("two", ("--workers", "2")), ("dask", ("--dask", address))]
                    got = {name: shot(name, *extra) for name, extra in runs[:: 1 - 2 * (k % 2)]}
                    ratios.append(got["two"] / got["dask"])
                    t_pool.append(got["two"])
                    t_dasks.append(got["dask"])
                t_dask = statistics.median(t_dasks)
                ratio = statistics.median(ratios)
            t_local = best(
                a.repeats, lambda: shot("dask-local", "--dask", "local", "--workers", "2")
            )
            rows += [
                (
                    "viewer shot DIR --dask (LocalCluster, 2 workers)",
                    f"{t_dask:.1f} s",
                    f"{ratio:.2f}x the pool's throughput (median of {len(ratios)} interleaved "
                    f"rounds: {', '.join(f'{x:.2f}' for x in ratios)}; the pool "
                    f"{statistics.median(t_pool):.1f} s)",
                    _target(ratio >= 0.9, ">= 0.9x"),
                ),
                (
                    "viewer shot DIR --dask local (its start included)",
                    f"{t_local:.1f} s",
                    f"{t_two / t_local:.2f}x the pool's throughput",
                    "",
                ),
            ]
    if a.only in ("all", "compare"):
        # The folder compare: fresh renders against benign (a/) and regressed (b/) ones, made
        # one after the other (so both come from the same code).
        expected = fresh("expected")
        check(viewer("shot", str(src), "-o", str(expected), *size, "--workers", "2")[1])
        actual = fresh("actual")
        for sub, extra in (("a", ["--fov", "30.02"]), ("b", ["--shading", "gouraud"])):
            t, r = viewer("shot", str(src / sub), "-o", str(actual / sub), *size, "--workers", "2",
                          *extra)  # fmt: skip
            check(r)

        def folder_compare() -> tuple[float, dict]:
            t, r = viewer("compare", str(expected), str(actual), "--workers", "2", "--json")
            check(r, (0, 1))
            return t, json.loads(r.stdout)

        runs = [folder_compare() for _ in range(a.repeats)]
        t_cmp, doc = min(runs, key=lambda x: x[0])
        status = {
            sub: {
                s: sum(
                    1 for i in doc["items"] if i["path"].startswith(sub + "/") and i["status"] == s
                )
                for s in ("ok", "differ")
            }  # fmt: skip
            for sub in ("a", "b")
        }
        verdicts = (
            f"benign: {status['a']['ok']} same, {status['a']['differ']} differ; "
            f"regressions: {status['b']['differ']} differ, {status['b']['ok']} same"
        )
        rows.append(
            (
                f"viewer compare, {n} pairs, 2 workers",
                f"{t_cmp:.1f} s",
                verdicts,
                _target(t_cmp < 30 * n / 1000, "< 30 s per 1000"),
            )  # fmt: skip
        )
    _table(rows)
    if not a.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 1 if any(r[3].startswith("MISSED") for r in rows) else 0


def _target(met: bool, what: str) -> str:
    return f"met ({what})" if met else f"MISSED ({what})"


def _table(rows: list[tuple[str, str, str, str]]) -> None:
    head = ("measure", "wall", "result", "target")
    widths = [max(len(r[i]) for r in [head, *rows]) for i in range(4)]
    line = "| " + " | ".join("-" * x for x in widths) + " |"
    for k, r in enumerate([head, *rows]):
        print("| " + " | ".join(c.ljust(x) for c, x in zip(r, widths, strict=True)) + " |")
        if k == 0:
            print(line)
    print(
        f"({os.cpu_count()} CPUs; load average now {os.getloadavg()[0]:.1f}: other processes "
        "share the CPUs when it is above the workers' count)"
    )


if __name__ == "__main__":
    sys.exit(main())
