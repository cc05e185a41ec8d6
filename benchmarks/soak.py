"""Long use: one `Renderer` through many meshes, sizes and sample counts; the window resized.

    .venv/bin/python benchmarks/soak.py [--meshes 500] [--resizes 150] [--cache-mib 512]

Part 1 makes N different meshes with trimesh.creation (icospheres, capsules, cylinders,
boxes; each scaled its own way), writes them as PLY to a temporary folder, and renders each
once with one Renderer at a size and MSAA count of its own. It prints the process's RSS at
the start, every 100 meshes and at the end, the two caches (entries and bytes of the
geometry cache, bytes of the GPU buffers), and the RSS after `release()`.
Part 2, when `Xvfb` and `xdotool` are on PATH: `viewer show` (samples = 4) resized N times
through XTEST, its RSS before and after. A benchmark, not a test: it prints numbers and
asserts nothing.
"""

from __future__ import annotations

import argparse
import gc
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from xvfb import display  # benchmarks/xvfb.py


def rss_mb(pid: int | str = "self") -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def make_meshes(folder: Path, n: int) -> list[Path]:
    import trimesh

    makers = (
        lambda i: trimesh.creation.icosphere(subdivisions=4 + i % 3),
        lambda i: trimesh.creation.capsule(height=1.0 + 0.01 * i, radius=0.4, count=[96, 96]),
        lambda i: trimesh.creation.cylinder(radius=0.5, height=1.0 + 0.01 * i, sections=512),
        lambda i: trimesh.creation.box(extents=(1.0, 1.0 + 0.01 * i, 0.5)),
    )
    out = []
    for i in range(n):
        m = makers[i % len(makers)](i)
        m.apply_scale(1.0 + 0.001 * i)
        p = folder / f"m{i:04d}.ply"
        m.export(p)
        out.append(p)
    return out


def soak_renderer(n: int, cache_mib: float) -> None:
    from viewer.rendering.renderer import Renderer

    with tempfile.TemporaryDirectory(prefix="viewer-soak-") as tmp:
        t0 = time.perf_counter()
        paths = make_meshes(Path(tmp), n)
        made = sum(p.stat().st_size for p in paths) / 2**20
        print(f"{n} meshes written ({made:.1f} MiB of PLY) in {time.perf_counter() - t0:.1f} s")
        r = Renderer(cache_bytes=int(cache_mib * 2**20))
        r.render(paths[0], size=(64, 48), samples=0)
        gc.collect()
        start = rss_mb()
        print(f"renderer: RSS at start {start:.0f} MB (cache bound {cache_mib:g} MiB)")
        t0 = time.perf_counter()
        for i, p in enumerate(paths):
            size = (160 + (i * 37) % 640, 120 + (i * 23) % 480)
            r.render(
                p, shading=("flat", "gouraud", "phong")[i % 3], size=size, samples=(0, 2, 4)[i % 3]
            )
            if (i + 1) % 100 == 0 or i + 1 == n:
                gc.collect()
                print(
                    f"  {i + 1:4d} meshes: RSS {rss_mb():6.0f} MB, geometry cache "
                    f"{len(r.geometry_cache)} entries {r.geometry_cache.bytes / 2**20:.1f} MiB, "
                    f"GPU buffers {len(r.gpu)} meshes {r.gpu_bytes / 2**20:.1f} MiB"
                )
        end = rss_mb()
        print(
            f"renderer: RSS at end {end:.0f} MB ({end - start:+.0f} MB over {n} meshes, "
            f"{time.perf_counter() - t0:.1f} s)"
        )
        r.release()
        gc.collect()
        print(
            f"after release(): RSS {rss_mb():.0f} MB, geometry cache {len(r.geometry_cache)} "
            f"entries {r.geometry_cache.bytes} bytes, GPU buffers {r.gpu_bytes} bytes"
        )
        if malloc_trim():  # glibc keeps freed memory in its arenas until asked
            print(f"after malloc_trim(0): RSS {rss_mb():.0f} MB")


def malloc_trim() -> bool:
    import ctypes
    import ctypes.util

    try:
        return bool(ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim(0) + 1)
    except (OSError, AttributeError):
        return False


SCENE = """[mesh]
path = "sphere.ply"
[render]
width = 320
height = 240
samples = 4
"""


def soak_window(resizes: int, rewrite_s: float) -> None:
    if any(shutil.which(t) is None for t in ("Xvfb", "xdotool")):
        print("window: skipped (needs Xvfb and xdotool on PATH)")
        return
    import trimesh

    with display() as (env, xdo), tempfile.TemporaryDirectory(prefix="viewer-soak-win-") as tmp:
        folder = Path(tmp)
        trimesh.creation.icosphere(subdivisions=4).export(folder / "sphere.ply")
        (folder / "scene.toml").write_text(SCENE)
        show = subprocess.Popen(
            [sys.executable, "-m", "viewer", "show", "scene.toml"],
            cwd=folder,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            wid = xdo("search", "--sync", "--name", r"^viewer: scene\.toml \|").split()[0]
            time.sleep(1.0)
            start = rss_mb(show.pid)
            t0 = time.perf_counter()
            for i in range(resizes):
                w, h = 200 + (i * 53) % 900, 150 + (i * 31) % 700
                xdo("windowsize", "--sync", wid, str(w), str(h))
                time.sleep(0.03)  # a frame at this size
            time.sleep(1.0)
            end = rss_mb(show.pid)
            print(
                f"window: RSS {start:.0f} MB -> {end:.0f} MB ({end - start:+.0f} MB) over "
                f"{resizes} resizes (samples = 4), {time.perf_counter() - t0:.1f} s"
            )
            # Its files rewritten for `rewrite_s` seconds: the mesh (a new level each time,
            # so each reload is real work) and the scene, as an editor saving would.
            t0, writes = time.perf_counter(), 0
            while time.perf_counter() - t0 < rewrite_s:
                level = 2 + writes % 3
                tmp_mesh = folder / "sphere.tmp.ply"
                trimesh.creation.icosphere(subdivisions=level).export(tmp_mesh)
                os.replace(tmp_mesh, folder / "sphere.ply")
                if writes % 5 == 4:
                    (folder / "scene.toml").write_text(SCENE + f"# save {writes}\n")
                writes += 1
                time.sleep(0.2)
            time.sleep(2.0)  # the last reload lands
            after = rss_mb(show.pid)
            alive = show.poll() is None
            print(
                f"window: RSS {end:.0f} MB -> {after:.0f} MB ({after - end:+.0f} MB) over "
                f"{writes} rewrites in {rewrite_s:.0f} s; still running: {alive}"
            )
        finally:
            if show.poll() is None:
                show.terminate()
            try:
                show.wait(10)
            except subprocess.TimeoutExpired:
                show.kill()
                show.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", type=int, default=500)
    ap.add_argument("--resizes", type=int, default=150)
    ap.add_argument("--cache-mib", type=float, default=512.0, help="Renderer(cache_bytes=...)")
    ap.add_argument("--rewrite-s", type=float, default=60.0, help="seconds of file rewrites")
    a = ap.parse_args()
    if a.meshes:
        soak_renderer(a.meshes, a.cache_mib)
    if a.resizes:
        soak_window(a.resizes, a.rewrite_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
