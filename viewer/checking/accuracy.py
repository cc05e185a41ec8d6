"""`viewer accuracy`: error against run time of flat, Gouraud and Phong.

The lecture says "increasing computation time, increasing quality"; this measures it. Exact
surfaces (sphere, torus) are tessellated from 80 to 1.3M cells and each render is compared
with the exact image: the model (viewer.model) evaluated per pixel on the true surface found
by an analytic ray cast (viewer.exact), sharing nothing with the mesh path but the camera and
the lights. Errors are over interior pixels (covered in both, eroded 1 px); silhouettes are
reported apart. A user mesh has no exact surface: it is compared with Phong on its Loop
subdivision (4x cells).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import ViewerError

if TYPE_CHECKING:
    from viewer.checking.exact import Sphere, Torus
    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry
    from viewer.rendering.camera import View
    from viewer.rendering.frame import Frame
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Light, Scene

METHODS = ("flat", "gouraud", "phong")
KINDS = {"flat": "cells", "gouraud": "nodes", "phong": "fragments"}
KEYS = (
    "surface",
    "method",
    "cells",
    "nodes",
    "evaluations",
    "evaluated_per",
    "wall_ms",
    "gpu_ms",
    "rmse",
    "mean",
    "max",
    "pixels",
    "silhouette_pixels",
    "silhouette_rmse",
    "reference",
)
GPU_NOTE = (
    "gpu_ms is a GL timer query; on llvmpipe it covers rasterisation and fragment work, "
    "not vertex work (done on the CPU at submission), so wall_ms (median, ctx.finish() "
    "included) is the main figure."
)
EVAL_NOTE = (
    "evaluations of the model: flat once per cell, Gouraud once per node (for each "
    "side), Phong once per shaded fragment (a samples-passed query: fragments that "
    "passed the depth test, back faces reached first included)."
)


def _size(text: str) -> tuple[int, int]:
    from viewer.scene.overrides import size_flag as parse

    return parse(text)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "mesh",
        nargs="?",
        help="a mesh file: compared with Phong on its Loop "
        "subdivision (default: the exact sphere and torus)",
    )
    p.add_argument("--json", action="store_true", help="stdout holds only a JSON list of records")
    p.add_argument("--csv", metavar="FILE", help="also write the records as CSV")
    p.add_argument("--plot", metavar="OUT.png", help="log-log error against time (matplotlib)")
    p.add_argument("--size", type=_size, default=(800, 600), metavar="WxH")
    p.add_argument(
        "--levels",
        type=int,
        default=8,
        metavar="K",
        help="tessellations of 80 * 4**k cells, k < K (default 8: 80 .. 1.3M)",
    )
    p.add_argument("--surfaces", default="sphere,torus", help="comma list of sphere, torus")
    p.add_argument("--repeats", type=int, default=5, help="timed frames per point (median)")
    p.add_argument("--backend", choices=["auto", "egl", "osmesa"], default="auto")


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- comparison


def error_against_exact(
    img: np.ndarray, covered: np.ndarray, ref: np.ndarray, ref_covered: np.ndarray
) -> dict:
    """RMSE, mean and max |difference| in levels of 255 over interior pixels, silhouettes apart."""
    from viewer.checking.reference import erode

    interior = erode(covered & ref_covered)
    d = img[..., :3].astype(np.float64) - ref[..., :3].astype(np.float64)
    di = np.abs(d[interior])
    band = (covered | ref_covered) & ~interior
    a = np.where(covered[..., None], img[..., :3], 0).astype(np.float64)
    b = np.where(ref_covered[..., None], ref[..., :3], 0).astype(np.float64)
    ds = (a - b)[band]
    return {
        "rmse": float(np.sqrt(np.mean(di**2))) if di.size else float("nan"),
        "mean": float(di.mean()) if di.size else float("nan"),
        "max": float(di.max()) if di.size else float("nan"),
        "pixels": int(interior.sum()),
        "silhouette_pixels": int(band.sum()),
        "silhouette_rmse": float(np.sqrt(np.mean(ds**2))) if ds.size else 0.0,
    }


def exact_image(
    surface: Sphere | Torus,
    view: View,
    lights: tuple[Light, ...],
    scene: Scene,
    width: int,
    height: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The model per pixel on the true surface: (H, W, 3) uint8 and the coverage mask."""
    from viewer.checking import exact, model

    origin, d = exact.pixel_rays(view, width, height)
    hits = surface.cast(origin, d)
    P, N = hits.P[hits.mask], hits.N[hits.mask]
    V = -d[hits.mask]  # unit, towards the eye along the ray
    N = np.where(np.sum(N * V, axis=-1, keepdims=True) < 0, -N, N)  # two-sided
    material = scene.meshes[0].material
    img = np.zeros((height, width, 3), np.uint8)
    img[hits.mask] = model.to_pixels(model.illuminate(P, N, V, material, scene.ambient, lights))
    return img, hits.mask


# --------------------------------------------------------------------------- timing


@dataclass
class Timed:
    wall_ms: float
    gpu_ms: float
    samples: int
    image: np.ndarray


def time_frames(
    r: Renderer, loaded: Loaded, frames: dict, repeats: int, warmup: int = 1
) -> dict[str, Timed]:
    """Per method: median wall time of `repeats` draws (each ending in ctx.finish()) after
    `warmup`. The methods take turns frame by frame, so load from elsewhere on the machine
    falls on all of them alike."""
    w, h = loaded.scene.render.width, loaded.scene.render.height
    target = r.target(w, h, 0)
    for _ in range(warmup):  # compiles, uploads, node normals
        for frame in frames.values():
            r.draw(loaded, frame, target.fbo)
    walls: dict[str, list[float]] = {m: [] for m in frames}
    gpus: dict[str, list[float]] = {m: [] for m in frames}
    samples: dict[str, int] = {}
    q = r.ctx.query(time=True, samples=True)
    for _ in range(max(1, repeats)):
        for m, frame in frames.items():
            t0 = time.perf_counter()
            with q:
                r.draw(loaded, frame, target.fbo)
            walls[m].append(time.perf_counter() - t0)
            gpus[m].append(q.elapsed / 1e6)
            samples[m] = int(q.samples)
    out = {}
    for m, frame in frames.items():  # the pictures, after the timing
        r.draw(loaded, frame, target.fbo)
        out[m] = Timed(
            1000 * statistics.median(walls[m]),
            statistics.median(gpus[m]),
            samples[m],
            target.read(alpha=True),
        )
    return out


# --------------------------------------------------------------------------- the report


def _loaded(scene: Scene, geo: Geometry, centre: np.ndarray, radius: float):
    from viewer.geometry.loading import Loaded

    return Loaded(
        scene,
        [geo],
        np.asarray(centre, np.float64),
        float(radius),
        np.asarray(centre, np.float64).copy(),
        [None],
    )


def _points(
    r: Renderer,
    scene: Scene,
    geo: Geometry,
    centre: np.ndarray,
    radius: float,
    frames: dict[str, Frame],
    ref: np.ndarray,
    ref_cov: np.ndarray,
    surface: str,
    reference: str,
    repeats: int,
) -> list[dict]:
    loaded = _loaded(scene, geo, centre, radius)
    timed = time_frames(r, loaded, frames, repeats)
    out = []
    for m in METHODS:
        t = timed[m]
        evals = {"flat": len(geo.cells), "gouraud": len(geo.nodes), "phong": t.samples}[m]
        rec = {
            "surface": surface,
            "method": m,
            "cells": len(geo.cells),
            "nodes": len(geo.nodes),
            "evaluations": evals,
            "evaluated_per": KINDS[m],
            "wall_ms": round(t.wall_ms, 3),
            "gpu_ms": round(t.gpu_ms, 3),
        }
        rec.update(error_against_exact(t.image[..., :3], t.image[..., 3] > 0, ref, ref_cov))
        rec["reference"] = reference
        out.append(rec)
        progress(
            f"  {surface:<8} {m:<8} {rec['cells']:>9,} cells  {rec['wall_ms']:8.1f} ms  "
            f"rmse {rec['rmse']:6.2f}"
        )
    r.release_uploads()  # GPU buffers of this level; programs stay compiled
    return out


def _scene(width: int, height: int, mesh: str | None = None):
    from viewer.scene.overrides import apply_overrides
    from viewer.scene.spec import scene_for_mesh

    s = scene_for_mesh(mesh or "<exact surface>")
    # The lecture's definitions, stated: node normals (mean of all adjacent cells), linear
    # output. The defaults ("auto" normals, sRGB for glTF) serve users' files, not the check.
    return apply_overrides(
        s, size=(width, height), samples=0, background=None, normals="node", output="linear"
    )


def _frames(scene: Scene, centre: np.ndarray, radius: float):
    from viewer.rendering import camera
    from viewer.rendering.frame import Frame
    from viewer.rendering.lights import default_lights

    view = camera.frame(scene.camera, centre, radius, scene.render.width / scene.render.height)
    # One light, stated: the default kit's key (the default light before issue 24, with which
    # docs/accuracy.md's measurements were made); the fill would only add a second term.
    lights = scene.lights if scene.lights is not None else default_lights(view)[:1]
    return (
        view,
        tuple(lights),
        {m: Frame(view=view, lights=tuple(lights), shading=m) for m in METHODS},
    )


def exact_report(
    r: Renderer, names: list[str], size: tuple[int, int], levels: int, repeats: int
) -> list[dict]:
    from viewer.checking.exact import SURFACES
    from viewer.geometry.mesh import Geometry

    w, h = size
    scene = _scene(w, h)
    records: list[dict] = []
    for name in names:
        surface = SURFACES[name]
        centre, radius = surface.bounds
        view, lights, frames = _frames(scene, centre, radius)
        t0 = time.perf_counter()
        ref, ref_cov = exact_image(surface, view, lights, scene, w, h)
        progress(
            f"{name}: exact image by ray cast in {time.perf_counter() - t0:.2f} s "
            f"({int(ref_cov.sum()):,} pixels covered)"
        )
        for k in range(levels):
            # Both give 80 * 4**k cells: icosphere level k+1, torus grid level k.
            nodes, cells = surface.tessellate(k + 1 if name == "sphere" else k)
            geo = Geometry(
                nodes=nodes, cells=cells, groups=np.arange(len(nodes)), name=f"{name}-{len(cells)}"
            )
            records += _points(
                r,
                scene,
                geo,
                centre,
                radius,
                frames,
                ref,
                ref_cov,
                name,
                "exact (analytic ray cast)",
                repeats,
            )
    return records


def subdivide(geo: Geometry) -> tuple[Geometry, str]:
    """One Loop subdivision (4x cells, smoothed nodes); midpoint split where Loop fails."""
    from viewer.geometry.mesh import Geometry

    try:
        from trimesh.remesh import subdivide_loop

        nodes, cells = subdivide_loop(geo.nodes, geo.cells.astype(np.int64), iterations=1)
        how = "Phong on the mesh Loop-subdivided once (4x cells)"
    except Exception:  # noqa: BLE001 (non-manifold input: Loop's stencil is undefined)
        from trimesh.remesh import subdivide

        nodes, cells = subdivide(geo.nodes, geo.cells.astype(np.int64))
        how = "Phong on the mesh midpoint-subdivided once (4x cells; Loop failed)"
    sub = Geometry(
        nodes=np.asarray(nodes, np.float64),
        cells=np.asarray(cells, np.uint32),
        groups=np.arange(len(nodes)),
        name=geo.name + " (subdivided)",
    )
    return sub, how


def mesh_report(r: Renderer, path: str, size: tuple[int, int], repeats: int) -> list[dict]:
    from viewer.geometry.mesh import load_geometry

    w, h = size
    scene = _scene(w, h, path)
    geo = load_geometry(path, use_file_colors=False)
    centre, radius = geo.bounding_sphere()
    _, _, frames = _frames(scene, centre, radius)
    fine, how = subdivide(geo)
    progress(
        f"{path}: no exact surface; reference = {how}; the material's colours are used "
        "(file colours are not subdivided)"
    )
    t = time_frames(r, _loaded(scene, fine, centre, radius), {"phong": frames["phong"]}, 1, 0)[
        "phong"
    ]
    r.release_uploads()
    ref, ref_cov = t.image[..., :3], t.image[..., 3] > 0
    return _points(
        r, scene, geo, centre, radius, frames, ref, ref_cov, Path(path).name, how, repeats
    )


# --------------------------------------------------------------------------- output


def table(records: list[dict]) -> str:
    head = (
        f"{'surface':<10} {'method':<8} {'cells':>10} {'evaluations':>12} {'wall_ms':>9} "
        f"{'gpu_ms':>8} {'rmse':>7} {'mean':>7} {'max':>5} {'sil_px':>7} {'sil_rmse':>8}"
    )
    lines = [f"reference: {records[0]['reference']}" if records else "no records", head]
    for x in records:
        lines.append(
            f"{x['surface']:<10} {x['method']:<8} {x['cells']:>10,} {x['evaluations']:>12,} "
            f"{x['wall_ms']:>9.2f} {x['gpu_ms']:>8.2f} {x['rmse']:>7.3f} {x['mean']:>7.3f} "
            f"{x['max']:>5.0f} {x['silhouette_pixels']:>7,} {x['silhouette_rmse']:>8.2f}"
        )
    lines += [
        (
            "errors in levels of 255 over interior pixels (covered in both, eroded 1 px); "
            "sil_*: the silhouette band, apart."
        ),
        EVAL_NOTE,
        GPU_NOTE,
    ]
    return "\n".join(lines)


def write_csv(path: str, records: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=KEYS)
        w.writeheader()
        w.writerows(records)


def _short(n: int) -> str:
    return (
        f"{n / 1e6:.1f}M"
        if n >= 1e6
        else f"{n / 1e3:.0f}k"
        if n >= 1e4
        else f"{n / 1e3:.1f}k"
        if n >= 1e3
        else str(n)
    )


def plot(path: str, records: list[dict]) -> None:
    """RMSE against wall time, log-log: one panel per surface, one curve per method."""
    plt = _pyplot()
    surfaces = list(dict.fromkeys(x["surface"] for x in records))
    fig, axes = plt.subplots(1, len(surfaces), figsize=(6.2 * len(surfaces), 4.8), squeeze=False)
    colors = {"flat": "tab:blue", "gouraud": "tab:orange", "phong": "tab:green"}
    for ax, s in zip(axes[0], surfaces, strict=True):
        for m in METHODS:
            pts = [x for x in records if x["surface"] == s and x["method"] == m]
            xs, ys = [x["wall_ms"] for x in pts], [max(x["rmse"], 1e-3) for x in pts]
            ax.plot(xs, ys, "o-", color=colors[m], label=m, ms=4)
            for x, y, p in zip(xs, ys, pts, strict=True):
                ax.annotate(
                    _short(p["cells"]),
                    (x, y),
                    textcoords="offset points",
                    xytext=(3, 3),
                    fontsize=6,
                    color=colors[m],
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("frame time, wall ms (median, ctx.finish())")
        ax.set_ylabel("RMSE vs reference (levels of 255, interior)")
        ax.set_title(f"{s}: error against run time")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pyplot():  # noqa: ANN202 (matplotlib.pyplot, imported only for --plot)
    """matplotlib's pyplot on the Agg backend; `run` asks for it before the sweep, so a
    missing matplotlib is refused at once, not after minutes of rendering."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ViewerError("--plot needs matplotlib: pip install 'viewer[plot]'") from None
    return plt


def _check_out(path: str | None, what: str) -> None:
    if path is None:
        return
    folder = Path(path).parent
    if str(folder) and not folder.is_dir():
        raise ViewerError(f"{path}: the {what} folder {folder} does not exist")


def run(args: argparse.Namespace) -> int:
    from viewer.rendering.renderer import Renderer

    _check_out(args.csv, "--csv")
    _check_out(args.plot, "--plot")
    if args.plot:
        _pyplot()  # before the sweep: no matplotlib is one line at once
    if args.levels < 1 or args.levels > 9:
        raise ViewerError(f"--levels: expected 1..9, got {args.levels}")
    names = [s.strip() for s in args.surfaces.split(",") if s.strip()]
    bad = [s for s in names if s not in ("sphere", "torus")]
    if bad or not names:
        raise ViewerError(f"--surfaces: expected sphere and/or torus, got {args.surfaces!r}")
    if args.mesh is not None:
        from viewer.geometry.readers import check_file

        check_file(Path(args.mesh))
    t0 = time.perf_counter()
    with Renderer(backend=args.backend) as r:
        if args.mesh is not None:
            records = mesh_report(r, args.mesh, args.size, args.repeats)
        else:
            records = exact_report(r, names, args.size, args.levels, args.repeats)
    if args.csv:
        write_csv(args.csv, records)
    if args.plot:
        plot(args.plot, records)
    if args.json:
        print(json.dumps(records, indent=1))
    else:
        print(table(records))
    progress(f"accuracy: {len(records)} points in {time.perf_counter() - t0:.1f} s")
    return 0
