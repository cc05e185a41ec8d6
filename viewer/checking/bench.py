"""`viewer bench`: cold start, steady frames and node normals, as ratios to bare yardsticks.

The yardsticks (yardsticks/bare_cold.py, yardsticks/bare_frame.py beside this module, shipped
in the wheel as data files, not modules) are the fewest lines
moderngl allows for the same work: the limit of this stack. Ours and theirs are measured
side by side and interleaved (the machine may be shared), and every figure is a median.
Benchmarks live here, never as timed asserts in tests.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import ViewerError

if TYPE_CHECKING:
    from viewer.rendering.frame import Frame
    from viewer.rendering.renderer import Renderer

BENCH_DIR = Path(__file__).resolve().parent / "yardsticks"
CELLS = (1280, 81920, 1310720)
SIZES = ((800, 600), (1920, 1080))
METHODS = ("flat", "gouraud", "phong")
OTHERS = ("pyrender", "pyvista", "f3d")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cells",
        default=",".join(map(str, CELLS)),
        help="icosphere cell counts, 20 * 4**k (default 1280,81920,1310720)",
    )
    p.add_argument("--sizes", default="800x600,1920x1080", help="comma list of WxH")
    p.add_argument("--repeats", type=int, default=7, help="timed frames per method (median)")
    p.add_argument("--cold-repeats", type=int, default=5, help="cold processes each (median)")
    p.add_argument("--only", default="cold,frame,normals", help="comma list of parts to run")
    p.add_argument("--json", action="store_true", help="stdout holds only the JSON records")


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _med(xs: list[float]) -> float:
    return float(statistics.median(xs))


# --------------------------------------------------------------------------- meshes


def icosphere_file(folder: Path, cells: int) -> Path:
    from viewer.checking.exact import icosphere
    from viewer.checking.reference import write_ply

    level = round(np.log(cells / 20) / np.log(4))
    if 20 * 4**level != cells:
        raise ViewerError(f"--cells: {cells} is not 20 * 4**k (an icosphere)")
    path = folder / f"icosphere-{cells}.ply"
    if not path.exists():
        write_ply(path, *icosphere(level), single=True)  # float32 nodes, as files have
    return path


# --------------------------------------------------------------------------- cold


# A small launcher forks the child, so the child's peak RSS is its own (a child forked from
# this process would count the pages it inherited before exec).
LAUNCHER = (
    "import json, resource, subprocess, sys, time\n"
    "t = time.perf_counter()\n"
    "rc = subprocess.call(sys.argv[1:], stdout=subprocess.DEVNULL)\n"
    "w = time.perf_counter() - t\n"
    "print(json.dumps([rc, w, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss]))"
)


def run_child(cmd: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MiB) of one child process (getrusage(RUSAGE_CHILDREN))."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # Python's default: imports use cached bytecode
    p = subprocess.run(
        [sys.executable, "-c", LAUNCHER, *cmd], capture_output=True, text=True, check=False, env=env
    )
    try:
        rc, wall, rss_kib = json.loads(p.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        rc, wall, rss_kib = p.returncode or 1, 0.0, 0
    if rc != 0:
        err = p.stderr.strip().splitlines()
        raise ViewerError(f"{' '.join(cmd[:4])}...: failed: {err[-1] if err else rc}")
    return float(wall), rss_kib / 1024.0


def cold(mesh: Path, size: tuple[int, int], repeats: int, out: Path) -> dict:
    w, h = size
    ours = [
        sys.executable,
        "-m",
        "viewer",
        "shot",
        str(mesh),
        "-o",
        str(out / "ours.png"),
        "--size",
        f"{w}x{h}",
        "--samples",
        "0",
        "--shading",
        "phong",
    ]
    bare = [
        sys.executable,
        str(BENCH_DIR / "bare_cold.py"),
        str(mesh),
        str(out / "bare.png"),
        str(w),
        str(h),
    ]
    res: dict[str, list] = {"ours": [], "bare": []}
    for i in range(repeats + 1):  # the first round warms the file cache
        for name, cmd in (("ours", ours), ("bare", bare))[:: 1 if i % 2 else -1]:
            r = run_child(cmd)
            if i:
                res[name].append(r)
    o, b = res["ours"], res["bare"]
    return {
        "ours_s": _med([x[0] for x in o]),
        "bare_s": _med([x[0] for x in b]),
        "ours_mib": _med([x[1] for x in o]),
        "bare_mib": _med([x[1] for x in b]),
    }


# --------------------------------------------------------------------------- frames


def _bare_frame_module():
    spec = importlib.util.spec_from_file_location("bare_frame", BENCH_DIR / "bare_frame.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def frames(r: Renderer, mesh: Path, size: tuple[int, int], repeats: int) -> dict:
    """Ours (viewer.api.Renderer.draw, the one draw path) and bare, interleaved per frame."""
    from viewer.rendering.frame import resolve_frame
    from viewer.scene.overrides import apply_overrides
    from viewer.scene.spec import scene_for_mesh

    w, h = size
    scene = apply_overrides(scene_for_mesh(mesh), size=size, samples=0)
    loaded = r.load(scene)
    target = r.target(w, h, 0)
    mod = _bare_frame_module()
    bare = mod.build(str(mesh), w, h, r.ctx)
    bare_u = mod.build(str(mesh), w, h, r.ctx, uniforms=True)
    out = {}
    for m in METHODS:
        frame = resolve_frame(scene, loaded, m)

        def ours(frame: Frame = frame) -> None:
            r.draw(loaded, frame, target.fbo)

        def ours_uniform(frame: Frame = frame) -> None:
            # values stay uniforms: as when they change each frame
            keep, r.freeze_after = r.freeze_after, 0
            try:
                r.draw(loaded, frame, target.fbo)
            finally:
                r.freeze_after = keep

        runs = [
            ("ours", ours),
            ("ours_uniform", ours_uniform),
            ("bare", bare[m]),
            ("bare_uniform", bare_u[m]),
        ]
        times: dict[str, list[float]] = {name: [] for name, _ in runs}
        for i in range(repeats + 1):
            k = i % len(runs)
            for name, fn in runs[k:] + runs[:k]:  # rotate who goes first
                t0 = time.perf_counter()
                fn()
                if i:  # the first round compiles and uploads
                    times[name].append(time.perf_counter() - t0)
        out[m] = {f"{name}_ms": 1000 * _med(ts) for name, ts in times.items()}
    bare["fbo"].release()
    bare_u["fbo"].release()
    r.release_uploads()
    return out


# --------------------------------------------------------------------------- normals


def normals(mesh: Path, repeats: int) -> dict:
    import logging

    import trimesh

    from viewer.geometry.mesh import load_geometry
    from viewer.geometry.normals import node_normals

    logging.getLogger("trimesh").setLevel(logging.ERROR)  # its no-scipy fallback logs a traceback
    geo = load_geometry(mesh)
    ours, grouped, theirs = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        node_normals(geo.nodes, geo.cells, geo.groups)  # what the renderer calls
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        node_normals(geo.nodes, geo.cells)  # position grouping included
        grouped.append(time.perf_counter() - t0)
        tm = trimesh.Trimesh(vertices=geo.nodes, faces=geo.cells, process=False)
        t0 = time.perf_counter()
        tm.vertex_normals  # noqa: B018 (a cached property: fresh mesh each time)
        theirs.append(time.perf_counter() - t0)
    return {
        "ours_ms": 1000 * _med(ours),
        "ours_grouping_ms": 1000 * _med(grouped),
        "trimesh_ms": 1000 * _med(theirs),
        "trimesh_scipy": importlib.util.find_spec("scipy") is not None,
    }


def others_available() -> list[str]:
    """Other viewers to time, if importable (none is a dependency)."""
    return [n for n in OTHERS if importlib.util.find_spec(n) is not None]


def time_other(name: str, mesh: Path, size: tuple[int, int], repeats: int) -> float:
    """Median render (ms) of an already-loaded mesh in another viewer, offscreen."""
    import trimesh

    w, h = size
    tm = trimesh.load(str(mesh), force="mesh", process=False)
    if name == "pyvista":
        import pyvista as pv

        pl = pv.Plotter(off_screen=True, window_size=(w, h))
        pl.add_mesh(pv.wrap(tm), smooth_shading=True)
        fn = pl.screenshot
    elif name == "pyrender":
        import pyrender

        sc = pyrender.Scene()
        sc.add(pyrender.Mesh.from_trimesh(tm, smooth=True))
        c, rad = tm.bounding_sphere.primitive.center, tm.bounding_sphere.primitive.radius
        pose = np.eye(4)
        pose[:3, 3] = c + (0, 0, 1.05 * rad / np.sin(np.radians(15)))
        sc.add(pyrender.PerspectiveCamera(yfov=np.radians(30)), pose=pose)
        sc.add(pyrender.DirectionalLight(), pose=pose)
        rnd = pyrender.OffscreenRenderer(w, h)

        def fn():
            return rnd.render(sc)
    else:
        import f3d

        eng = f3d.Engine.create(True)
        eng.scene.add(str(mesh))
        eng.window.size = (w, h)

        def fn():
            return eng.window.render_to_image()

    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000 * _med(ts)


# --------------------------------------------------------------------------- report


def _ratio(a: float, b: float) -> str:
    return f"{a / b:5.2f}x" if b > 0 else "  n/a"


def report(records: list[dict]) -> str:
    lines = []
    for rec in records:
        n, size = rec["cells"], rec.get("size", "")
        per_m = 1e6 / n
        if rec["part"] == "cold":
            lines.append(
                f"cold shot   {n:>9,} cells {size:>9}: ours {rec['ours_s']:6.3f} s "
                f"{rec['ours_mib']:6.0f} MiB | bare {rec['bare_s']:6.3f} s {rec['bare_mib']:6.0f}"
                f" MiB | time {_ratio(rec['ours_s'], rec['bare_s'])} (target <= 1.25x), RSS "
                f"{_ratio(rec['ours_mib'], rec['bare_mib'])} (<= 1.2x)"
            )
        elif rec["part"] == "frame":
            lines.append(
                f"frame {rec['method']:<7} {n:>9,} cells {size:>9}: ours {rec['ours_ms']:8.2f} ms"
                f" | bare {rec['bare_ms']:8.2f} ms {_ratio(rec['ours_ms'], rec['bare_ms'])} "
                f"(<= 1.15x) | bare, material as uniforms {rec['bare_uniform_ms']:8.2f} ms "
                f"{_ratio(rec['ours_ms'], rec['bare_uniform_ms'])} | ours, values as uniforms "
                f"{rec['ours_uniform_ms']:8.2f} ms {_ratio(rec['ours_uniform_ms'], rec['bare_ms'])}"
                f" | {rec['ours_ms'] * per_m:7.1f} ms per M cells"
            )
        elif rec["part"] == "normals":
            lines.append(
                f"normals     {n:>9,} cells          : ours {rec['ours_ms']:8.2f} ms "
                f"(+grouping {rec['ours_grouping_ms']:.2f}) | trimesh {rec['trimesh_ms']:8.2f} ms"
                f"{'' if rec['trimesh_scipy'] else ' (no scipy: its slow fallback)'}"
                f" | {rec['trimesh_ms'] / rec['ours_ms']:5.2f}x faster (>= 3x at 1.3M) | "
                f"{rec['ours_ms'] * per_m:6.1f} ms per M cells"
            )
        else:
            lines.append(f"{rec['part']:<11} {n:>9,} cells {size:>9}: {rec['ms']:8.2f} ms")
    lines.append(
        "cold: whole process (python -m viewer shot --samples 0 --shading phong vs "
        "bare_cold.py, bytecode cache on), peak RSS per child (getrusage); frames: "
        "ctx.finish() included, interleaved with the bare frames in one context; all medians.\n"
        "bare: the material and light as GLSL constants (folded by the compiler); "
        "bare, material as uniforms: the same numbers as uniforms, as any viewer that "
        "takes a material has them.\n"
        "ours: the renderer as used (from the second draw with unchanged material and "
        "lights, those values are compiled in; the camera stays a uniform); ours, values "
        "as uniforms: freezing off, as when a value changes every frame (ratio to bare)."
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from viewer.scene.overrides import size_flag

    try:
        cells = [int(c) for c in args.cells.split(",") if c.strip()]
        sizes = [size_flag(s.strip()) for s in args.sizes.split(",") if s.strip()]
    except (ValueError, argparse.ArgumentTypeError) as e:
        raise ViewerError(f"--cells/--sizes: {e}") from None
    parts = set(args.only.split(","))
    records: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="viewer-bench-") as tmp:
        folder = Path(tmp)
        meshes = {n: icosphere_file(folder, n) for n in cells}
        if "cold" in parts:
            for n, mesh in meshes.items():
                for size in sizes:
                    rec = {
                        "part": "cold",
                        "cells": n,
                        "size": f"{size[0]}x{size[1]}",
                        **cold(mesh, size, args.cold_repeats, folder),
                    }
                    records.append(rec)
                    progress(report([rec]).splitlines()[0])
        if "normals" in parts:
            for n, mesh in meshes.items():
                rec = {"part": "normals", "cells": n, **normals(mesh, 5 if n < 1e6 else 3)}
                records.append(rec)
                progress(report([rec]).splitlines()[0])
        if "frame" in parts:
            from viewer.rendering.renderer import Renderer

            with Renderer(backend="egl") as r:
                for n, mesh in meshes.items():
                    for size in sizes:
                        res = frames(r, mesh, size, args.repeats)
                        for m, v in res.items():
                            rec = {
                                "part": "frame",
                                "method": m,
                                "cells": n,
                                "size": f"{size[0]}x{size[1]}",
                                **v,
                            }
                            records.append(rec)
                            progress(report([rec]).splitlines()[0])
        for name in others_available():
            for n, mesh in meshes.items():
                for size in sizes:
                    ms = time_other(name, mesh, size, args.repeats)
                    records.append(
                        {"part": name, "cells": n, "size": f"{size[0]}x{size[1]}", "ms": ms}
                    )
    print(json.dumps(records, indent=1) if args.json else report(records))
    return 0
