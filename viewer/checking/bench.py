"""`viewer bench`: cold shots against the naive floor and other viewers, steady frames against
bare yardsticks drawing the same cells in the same order, node normals against trimesh's.

The floor (yardsticks/bare_cold.py) is the fastest plain program for the work a screenshot
needs: trimesh load with process=False, float32 arrays, one bincount pass for the normals,
one Phong draw, Pillow. The frame yardsticks (yardsticks/bare_frame.py) are the fewest lines
moderngl allows per method. Both ship in the wheel as data files. Everything is interleaved
(the machine may be shared): each round runs every program once, in a rotated order, and a
ratio is the median of the per-round ratios. Each target the issue (#17) sets is judged on
its line, and a summary line counts them. Benchmarks live here, never as timed asserts.
"""

from __future__ import annotations

import argparse
import importlib.metadata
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
    from collections.abc import Callable

    from viewer.rendering.frame import Frame
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Scene

BENCH_DIR = Path(__file__).resolve().parent / "yardsticks"
# Untimed rounds before a method's frames are timed, on both sides alike: the first compiles
# and uploads, the next freeze our programs' values (freeze_after) and let the machine settle
# after the part before (1.3M-cell loads and normals).
FRAME_WARMUP = 5
CELLS = (1280, 81920, 1310720)
SIZES = ((800, 600), (1920, 1080))
METHODS = ("flat", "gouraud", "phong")
PEERS = ("f3d", "pyvista", "pyrender")
FORMATS = {
    "ply": "trimesh's icosphere, binary PLY as trimesh exports it",
    "meshlab": "the same nodes and cells, binary PLY in MeshLab's layout (_write_meshlab)",
    "stl": "binary STL as trimesh exports it (a soup: the floor merges it with trimesh)",
    "obj": "OBJ as trimesh exports it",
}
# One real scan in its scanner's order (ASCII PLY as the Stanford zipper wrote it, with its
# confidence and intensity columns), shipped in examples/ (source and licence there).
SCAN = Path(__file__).resolve().parents[2] / "examples" / "bunny.ply"
# The issue's targets (#28, and #17's kept)
NODE_TARGET = 0.8  # node normals, no MSAA: at most this share of the floor ...
NODE_TARGET_CELLS = CELLS  # ... at every size, on every file
DEFAULT_TARGET = 0.8  # every default: at most this share of the 4x MSAA floor ...
DEFAULT_TARGET_CELLS = (1280, 1310720)  # ... at these sizes (the only ones it runs at)
DEFAULT_PLAIN_TARGET = 1.1  # #17's: every default at most this share of the plain floor, 1.3M
FRAME_TARGET = 1.1  # steady frames, read-back included, against the same cell order
MIN_ROUNDS = 11


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--cells",
        default=",".join(map(str, CELLS)),
        help="icosphere cell counts, 20 * 4**k (default 1280,81920,1310720)",
    )
    p.add_argument("--sizes", default="800x600,1920x1080", help="frames: comma list of WxH")
    p.add_argument("--cold-size", default="800x600", help="cold shots: WxH (default 800x600)")
    p.add_argument("--repeats", type=int, default=7, help="timed frames per method (median)")
    p.add_argument(
        "--rounds",
        "--cold-repeats",
        dest="rounds",
        type=int,
        default=MIN_ROUNDS,
        help=f"interleaved cold rounds, after one warm-up (default {MIN_ROUNDS})",
    )
    p.add_argument(
        "--formats",
        default=",".join(FORMATS),
        help="the cold rows' files, each at every --cells: "
        + ", ".join(f"{k} ({v})" for k, v in FORMATS.items()),
    )
    p.add_argument(
        "--peers-python",
        default=os.environ.get("VIEWER_BENCH_PEERS_PYTHON", sys.executable),
        metavar="PYTHON",
        help="the Python whose f3d, pyvista and pyrender are timed, where installed "
        "(default: this one; pyrender needs numpy<2, so often another environment)",
    )
    p.add_argument(
        "--scan",
        default=str(SCAN) if SCAN.is_file() else "",
        help="a real scan in its scanner's order, timed cold as it is ('' for none; "
        "default: the repository's examples/bunny.ply)",
    )
    p.add_argument(
        "--cache",
        default="",
        help="where the generated meshes are kept (default $VIEWER_BENCH_CACHE, else "
        "~/.cache/viewer-bench)",
    )
    p.add_argument("--only", default="cold,frame,normals", help="comma list of parts to run")
    p.add_argument("--json", action="store_true", help="stdout holds only the JSON records")


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _med(xs: list[float]) -> float:
    return float(statistics.median(xs)) if xs else float("nan")


# --------------------------------------------------------------------------- meshes


def _cells_of(path: Path) -> int:
    """The cell count a PLY header states (the scan's row says its size)."""
    from viewer.geometry.plyheader import MAX_HEADER, parse_header

    with open(path, "rb") as f:
        h = parse_header(f.read(MAX_HEADER))
    return next(e.count for e in h.elements if e.name == "face")


def _level(cells: int) -> int:
    level = round(np.log(cells / 20) / np.log(4))
    if 20 * 4**level != cells:
        raise ViewerError(f"--cells: {cells} is not 20 * 4**k (an icosphere)")
    return level


def cache_folder() -> Path:
    """Where the bench's generated meshes are kept between runs (not in the repository):
    $VIEWER_BENCH_CACHE, else $XDG_CACHE_HOME/viewer-bench, else ~/.cache/viewer-bench."""
    env = os.environ.get("VIEWER_BENCH_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "viewer-bench"


def icosphere_file(folder: Path, cells: int, fmt: str = "ply") -> Path:
    """The bench's meshes, written by others' tools in their own order: trimesh's own
    `icosphere` (its node and cell order, float64 nodes), exported by trimesh (PLY, STL, OBJ)
    or in MeshLab's PLY layout; no normals in any file (so no path skips the work the floor
    does). Made once into `folder` (named by trimesh's version, which decides the order)."""
    import trimesh

    version = importlib.metadata.version("trimesh")
    ext = {"meshlab": "ply"}.get(fmt, fmt)
    path = folder / f"icosphere-{cells}-{fmt}-trimesh{version}.{ext}"
    if path.exists():
        return path
    folder.mkdir(parents=True, exist_ok=True)
    tm = trimesh.creation.icosphere(subdivisions=_level(cells))
    tmp = path.with_name(path.name + ".part")
    if fmt == "meshlab":
        _write_meshlab(tmp, np.asarray(tm.vertices), np.asarray(tm.faces))
    else:
        tm.export(tmp, file_type=ext)
    tmp.replace(path)  # a run cut short leaves no half-written mesh under the real name
    return path


def _write_meshlab(path: Path, nodes: np.ndarray, faces: np.ndarray) -> None:
    """Binary PLY in the layout MeshLab's exporter (vcglib's PLY writer) gives a mesh with
    no normals, colours or quality: its comment line, float x y z, and the faces as
    `list uchar int vertex_indices`; nodes and cells in the order given (MeshLab keeps the
    order it read). Written here, since MeshLab is not a Python package."""
    head = (
        "ply\nformat binary_little_endian 1.0\ncomment VCGLIB generated\n"
        f"element vertex {len(nodes)}\n"
        + "".join(f"property float {k}\n" for k in ("x", "y", "z"))
        + f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    f = np.zeros(len(faces), [("k", "u1"), ("i", "<i4", 3)])
    f["k"], f["i"] = 3, faces
    path.write_bytes(head.encode() + np.asarray(nodes, "<f4").tobytes() + f.tobytes())


def node_scene(mesh: Path, fixed_light: bool = False, folder: Path | None = None) -> Path:
    """The floor's work: node normals, no MSAA, Phong. `fixed_light`: the yardsticks' one
    light, fixed in the world (the default kit's two follow the eye, which an orbit would
    change); the cold floor draws that light too. The scene file goes into `folder` (default:
    beside the mesh)."""
    folder = mesh.parent if folder is None else folder
    path = folder / (mesh.stem + (".frames.toml" if fixed_light else ".node.toml"))
    light = '\n[[light]]\ntype = "directional"\ndirection = [-1.0, -1.0, -1.0]\n'
    path.write_text(
        f'[mesh]\npath = {json.dumps(str(mesh))}\nnormals = "node"\n\n'
        '[render]\nsamples = 0\nshading = "phong"\n' + (light if fixed_light else "")
    )
    return path


# --------------------------------------------------------------------------- packages


def packages(peers_python: str) -> dict[str, str | None]:
    """Versions of what the timings depend on (None: absent); peers from `peers_python`."""
    out: dict[str, str | None] = {}
    for name in ("numpy", "trimesh", "moderngl", "Pillow", "scipy", "networkx"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    code = (
        "import importlib.metadata as m, json\n"
        "out = {}\n"
        f"for n in {list(PEERS)!r}:\n"
        "    try: out[n] = m.version(n)\n"
        "    except m.PackageNotFoundError: out[n] = None\n"
        "print(json.dumps(out))"
    )
    try:
        p = subprocess.run(
            [peers_python, "-c", code], capture_output=True, text=True, timeout=60, check=False
        )
        peers = json.loads(p.stdout.strip().splitlines()[-1])
    except (OSError, ValueError, IndexError, subprocess.TimeoutExpired):
        peers = dict.fromkeys(PEERS)
    out.update({f"peer {k}": v for k, v in peers.items()})
    return out


def packages_line(pk: dict[str, str | None]) -> str:
    return "packages: " + ", ".join(f"{k} {v}" if v else f"{k} absent" for k, v in pk.items())


# --------------------------------------------------------------------------- cold


# A small launcher forks the child, so the child's peak RSS is its own (a child forked from
# this process would count the pages it inherited before exec).
LAUNCHER = (
    "import json, resource, subprocess, sys, time\n"
    "t = time.perf_counter()\n"
    "rc = subprocess.call(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)\n"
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


def cold_commands(
    mesh: Path,
    size: tuple[int, int],
    out: Path,
    peers: list[str],
    peers_python: str,
    defaults: bool = True,
) -> dict[str, list[str]]:
    """The cold programs of one row: ours (node normals, no MSAA, the floor's one light)
    against the floor; with `defaults`, every default (4x MSAA, "auto" normals, the default
    light kit) against the floor doing the same (bare_cold.py SAMPLES=4); the peers."""
    w, h = size
    shot = [sys.executable, "-m", "viewer", "shot"]
    scene = node_scene(mesh, fixed_light=True, folder=out)
    floor = [sys.executable, str(BENCH_DIR / "bare_cold.py"), str(mesh)]
    cmds = {
        "ours": [*shot, str(scene), "-o", str(out / "ours.png"), "--size", f"{w}x{h}"],
        "floor": [*floor, str(out / "floor.png"), str(w), str(h)],
    }
    if defaults:
        cmds["defaults"] = [*shot, str(mesh), "-o", str(out / "defaults.png"), "--size", f"{w}x{h}"]
        cmds["floor4"] = [*floor, str(out / "floor4.png"), str(w), str(h), "4"]
    for name in peers:
        cmds[name] = [
            peers_python,
            str(BENCH_DIR / "peer_cold.py"),
            name,
            str(mesh),
            str(out / f"{name}.png"),
            str(w),
            str(h),
        ]
    return cmds


def cold_order(names: list[str], i: int) -> list[str]:
    """Round i's order: rotated by one every two rounds, and reversed every other round, so
    each program runs before and after each other one equally often."""
    k = (i // 2) % len(names)
    order = names[k:] + names[:k]
    return order[::-1] if i % 2 else order


def cold(cmds: dict[str, list[str]], rounds: int) -> dict:
    """Every program once per round in cold_order(); the first round warms the file cache
    and is dropped. Ratios: medians of the per-round ratios to the floor (every default: to
    the 4x MSAA floor, and to the plain one)."""
    names = list(cmds)
    runs: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
    for i in range(rounds + 1):
        for name in cold_order(names, i):
            r = run_child(cmds[name])
            if i:
                runs[name].append(r)
    rec: dict = {"rounds": rounds}
    for name, rs in runs.items():
        rec[f"{name}_s"] = _med([x[0] for x in rs])
        rec[f"{name}_mib"] = _med([x[1] for x in rs])

    def ratio(a: str, b: str, k: int = 0) -> float:
        return _med([x[k] / y[k] for x, y in zip(runs[a], runs[b], strict=True)])

    for name in runs:
        if name not in ("floor", "floor4"):
            rec[f"{name}/floor"] = ratio(name, "floor")
    if "floor4" in runs:
        rec["defaults/floor4"] = ratio("defaults", "floor4")
    rec["ours/floor_mib"] = ratio("ours", "floor", 1)
    if "f3d" in runs:
        rec["ours/f3d"] = ratio("ours", "f3d")
    return rec


# --------------------------------------------------------------------------- frames


def _bare_frame_module():
    spec = importlib.util.spec_from_file_location("bare_frame", BENCH_DIR / "bare_frame.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _orbit(k: int) -> np.ndarray:
    """The k-th eye direction of an orbit about the vertical axis (12 degrees a frame)."""
    a = np.radians(12.0 * (k % 30))
    return np.array([np.sin(a), 0.25, np.cos(a)])


def _rotated(runs: list, i: int) -> list:
    """Round i's order of `runs` (pairs: ours, then bare, of each kind): the pairs rotate, and
    every other cycle of three rounds each pair's bare goes first. Without the swap the side
    that always goes first paid 1-2% (two identical bare yardsticks in these places measured
    1.01-1.02x; with it 1.00x; benchmarks/frame_order.py)."""
    k = 2 * (i % 3)
    order = runs[k:] + runs[:k]
    if (i // 3) % 2:
        order = [order[j ^ 1] for j in range(len(order))]
    return order


def frames(r: Renderer, mesh: Path, size: tuple[int, int], repeats: int) -> dict:
    """Ours (the Renderer as used) and bare, interleaved per frame, drawing the same nodes and
    cells in the same order (ours, canonical): a steady frame (draw, finish), a screenshot's
    frame (render(), RGB read back), and an orbit (a new eye every frame, read back)."""
    import dataclasses

    from viewer.rendering import camera as cam
    from viewer.rendering.frame import resolve_frame
    from viewer.scene import spec as sc
    from viewer.scene.overrides import apply_overrides

    w, h = size
    scene = apply_overrides(sc.load(node_scene(mesh, fixed_light=True)), size=size, samples=0)
    loaded = r.load(scene)
    geo = loaded.geometries[0]
    target = r.target(w, h, 0)
    mod = _bare_frame_module()
    same = (geo.nodes, geo.cells)
    bare = mod.build(str(mesh), w, h, r.ctx, mesh=same)
    free = dataclasses.replace(scene.camera, eye=None, target=None)
    framed = cam.frame(free, loaded.centre, loaded.radius, w / h)
    dist = float(np.linalg.norm(framed.eye - framed.target))  # the orbit's distance
    out = {}
    centre = tuple(loaded.centre)
    for m in METHODS:
        frame = resolve_frame(scene, loaded, m)
        orbit = [0]
        # What a script calls: render() of one Scene, then of it with a new eye each frame
        # (as viewer.turntable does).
        scene_m = apply_overrides(scene, shading=m)

        def ours(frame: Frame = frame) -> None:
            r.draw(loaded, frame, target.fbo)

        def ours_read(scene_m: Scene = scene_m) -> None:
            r.render(scene_m)

        def ours_orbit(scene_m: Scene = scene_m, orbit: list = orbit) -> None:
            orbit[0] += 1
            d = _orbit(orbit[0])
            eye = loaded.centre + d / np.linalg.norm(d) * dist
            r.render(scene_m, eye=tuple(eye), target=centre)

        bare_orbit = [0]

        def bare_step(fn: Callable = bare[m], orbit: list = bare_orbit) -> None:
            orbit[0] += 1
            fn(eye=_orbit(orbit[0]), read=True)

        runs = [
            ("ours", ours),
            ("bare", bare[m]),
            ("ours_read", ours_read),
            ("bare_read", lambda fn=bare[m]: fn(read=True)),
            ("ours_orbit", ours_orbit),
            ("bare_orbit", bare_step),
        ]
        times: dict[str, list[float]] = {name: [] for name, _ in runs}
        for i in range(repeats + FRAME_WARMUP):
            for name, fn in _rotated(runs, i):
                r.ctx  # noqa: B018 (render() hands the context back: current again, untimed)
                t0 = time.perf_counter()
                fn()
                if i >= FRAME_WARMUP:
                    times[name].append(time.perf_counter() - t0)
        rec = {f"{name}_ms": 1000 * _med(ts) for name, ts in times.items()}
        for kind in ("", "_read", "_orbit"):
            o, b = times[f"ours{kind}"], times[f"bare{kind}"]
            rec[f"ratio{kind}"] = _med([x / y for x, y in zip(o, b, strict=True)])
        out[m] = rec
    bare["fbo"].release()
    r.release_uploads()
    return out


# --------------------------------------------------------------------------- normals


def normals(mesh: Path, repeats: int) -> dict:
    """Ours (what the renderer calls) against trimesh's vertex_normals, which without scipy
    takes a fallback that runs for hours at 1.3M cells: then only ours is timed."""
    from viewer.geometry.mesh import load_geometry
    from viewer.geometry.normals import node_normals

    geo = load_geometry(mesh, normals="node")
    have_scipy = importlib.util.find_spec("scipy") is not None
    ours, grouped, theirs = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        node_normals(geo.nodes, geo.cells, geo.groups)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        node_normals(geo.nodes, geo.cells)  # position grouping included
        grouped.append(time.perf_counter() - t0)
        if have_scipy:
            import logging

            import trimesh

            logging.getLogger("trimesh").setLevel(logging.ERROR)
            tm = trimesh.Trimesh(vertices=geo.nodes, faces=geo.cells, process=False)
            t0 = time.perf_counter()
            tm.vertex_normals  # noqa: B018 (a cached property: fresh mesh each time)
            theirs.append(time.perf_counter() - t0)
    return {
        "ours_ms": 1000 * _med(ours),
        "ours_grouping_ms": 1000 * _med(grouped),
        "trimesh_ms": 1000 * _med(theirs) if theirs else None,
    }


# --------------------------------------------------------------------------- report


def _x(a: float) -> str:
    return f"{a:5.2f}x" if np.isfinite(a) else "  n/a"


def _judge(ok: bool, what: str, targets: list) -> str:
    targets.append((ok, what))
    return f"{what}: {'met' if ok else 'MISSED'}"


def report(records: list[dict], targets: list | None = None) -> str:
    """One line per record, each target judged on its line; `targets` collects them."""
    targets = [] if targets is None else targets
    lines = []
    for rec in records:
        n, size = rec.get("cells", 0), rec.get("size", "")
        part = rec["part"]
        if part == "packages":
            lines.append(packages_line(rec["packages"]))
        elif part == "cold":
            peers = [p for p in PEERS if f"{p}_s" in rec]
            has_defaults = "defaults_s" in rec
            head = (
                f"cold {rec['format']:<8}{n:>10,} cells {size:>9}: ours {rec['ours_s']:6.3f} s "
                f"{rec['ours_mib']:5.0f} MiB | floor {rec['floor_s']:6.3f} s "
                f"{rec['floor_mib']:5.0f} MiB"
                + (
                    f" | defaults {rec['defaults_s']:6.3f} s | floor 4x MSAA "
                    f"{rec['floor4_s']:6.3f} s"
                    if has_defaults
                    else ""
                )
                + "".join(f" | {p} {rec[f'{p}_s']:6.3f} s" for p in peers)
            )
            judged = [f"ours/floor {_x(rec['ours/floor'])}"]
            tag = f"{rec['format']} {n:,}"
            if n in NODE_TARGET_CELLS or rec["format"] == "scan":
                judged.append(
                    _judge(rec["ours/floor"] <= NODE_TARGET, f"<= {NODE_TARGET}x ({tag})", targets)
                )
            if "ours/f3d" in rec:
                judged.append(
                    f"ours/f3d {_x(rec['ours/f3d'])} "
                    + _judge(rec["ours/f3d"] < 1.0, f"ahead of f3d ({tag})", targets)
                )
            judged.append(
                f"RSS {_x(rec['ours/floor_mib'])} "
                + _judge(rec["ours/floor_mib"] <= 1.0, f"RSS <= floor's ({tag})", targets)
            )
            if has_defaults:
                judged.append(
                    f"defaults/floor4 {_x(rec['defaults/floor4'])} "
                    + _judge(
                        rec["defaults/floor4"] <= DEFAULT_TARGET,
                        f"defaults <= {DEFAULT_TARGET}x 4x MSAA floor ({tag})",
                        targets,
                    )
                )
                judged.append(f"defaults/floor {_x(rec['defaults/floor'])}")
                if n >= 1310720:
                    judged.append(
                        _judge(
                            rec["defaults/floor"] <= DEFAULT_PLAIN_TARGET,
                            f"defaults <= {DEFAULT_PLAIN_TARGET}x plain floor ({tag})",
                            targets,
                        )
                    )
            judged += [f"{p}/floor {_x(rec[f'{p}/floor'])}" for p in peers]
            if rec["rounds"] < MIN_ROUNDS:
                judged.append(f"({rec['rounds']} rounds: fewer than {MIN_ROUNDS})")
            lines.append(head + "\n    " + " | ".join(judged))
        elif part == "frame":
            tag = f"{rec['method']} {n:,} {size}"
            bits = []
            for kind, label in (("", "frame"), ("_read", "read back"), ("_orbit", "orbit")):
                ratio = rec[f"ratio{kind}"]
                bits.append(
                    f"{label} {rec[f'ours{kind}_ms']:7.2f}/{rec[f'bare{kind}_ms']:7.2f} ms "
                    f"{_x(ratio)} "
                    + _judge(ratio <= FRAME_TARGET, f"<= {FRAME_TARGET}x ({label} {tag})", targets)
                )
            lines.append(f"frame {rec['method']:<7} {n:>9,} cells {size:>9}: " + " | ".join(bits))
        elif part == "normals":
            per_m = 1e6 / n
            theirs = rec["trimesh_ms"]
            lines.append(
                f"normals     {n:>9,} cells          : ours {rec['ours_ms']:8.2f} ms "
                f"(+grouping {rec['ours_grouping_ms']:.2f}) | "
                + (
                    f"trimesh {theirs:8.2f} ms, {theirs / rec['ours_ms']:5.2f}x ours"
                    if theirs is not None
                    else "trimesh: skipped (without scipy its vertex_normals take hours at "
                    "1.3M cells; pip install 'viewer[bench]' to time it)"
                )
                + f" | {rec['ours_ms'] * per_m:6.1f} ms per M cells"
            )
    return "\n".join(lines)


def summary(targets: list) -> str:
    met = sum(1 for ok, _ in targets if ok)
    missed = [what for ok, what in targets if not ok]
    return f"targets met: {met} of {len(targets)}" + (
        f"; missed: {', '.join(missed)}" if missed else ""
    )


LEGEND = (
    "cold: whole processes, bytecode cache on, peak RSS per child (getrusage); ours = viewer "
    "shot with node normals, no MSAA, Phong, the floor's one light; floor = "
    "yardsticks/bare_cold.py (trimesh.load(path, process=False), merge_vertices() for an STL); "
    "defaults = viewer shot MESH (4x MSAA, 'auto' normals, the default key and fill lights) "
    "against floor 4x MSAA = bare_cold.py with 4x multisampled renderbuffers, one resolve and "
    "the same two lights; files: trimesh's icosphere as trimesh exports it, in MeshLab's PLY "
    "layout, and a scan in its scanner's order; ratios are medians of per-round ratios over "
    "interleaved rounds, the order rotated and reversed (cold_order).\n"
    "frames: ours (Renderer.draw; render() with RGB read back; render() with a new eye each "
    "frame) and bare (yardsticks/bare_frame.py) drawing our nodes and cells in our order, "
    "interleaved in one context; medians of per-frame ratios."
)


def run(args: argparse.Namespace) -> int:
    from viewer.scene.overrides import size_flag

    try:
        cells = [int(c) for c in args.cells.split(",") if c.strip()]
        sizes = [size_flag(s.strip()) for s in args.sizes.split(",") if s.strip()]
        cold_size = size_flag(args.cold_size.strip())
        formats = [f.strip() for f in args.formats.split(",") if f.strip()]
        for c in cells:
            _level(c)
    except (ValueError, argparse.ArgumentTypeError) as e:
        raise ViewerError(f"--cells/--sizes: {e}") from None
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ViewerError(f"--formats: unknown {', '.join(unknown)}; use {', '.join(FORMATS)}")
    parts = set(args.only.split(","))
    pk = packages(args.peers_python)
    peers = [p for p in PEERS if pk.get(f"peer {p}")]
    records: list[dict] = [{"part": "packages", "packages": pk}]
    progress(packages_line(pk))
    targets: list = []
    cache = Path(args.cache) if args.cache else cache_folder()
    with tempfile.TemporaryDirectory(prefix="viewer-bench-") as tmp:
        folder = Path(tmp)
        meshes = {n: icosphere_file(cache, n, "ply") for n in cells}
        if "cold" in parts:
            rows: list[tuple[str, int, Path]] = [
                (fmt, n, icosphere_file(cache, n, fmt)) for fmt in formats for n in cells
            ]
            if args.scan and Path(args.scan).is_file():
                rows.append(("scan", 0, Path(args.scan)))
            for fmt, n, mesh in rows:
                defaults = n in DEFAULT_TARGET_CELLS or fmt == "scan"
                cmds = cold_commands(
                    mesh, cold_size, folder, peers, args.peers_python, defaults=defaults
                )
                rec = {
                    "part": "cold",
                    "format": fmt,
                    "cells": n or _cells_of(mesh),
                    "file": str(mesh),
                    "size": f"{cold_size[0]}x{cold_size[1]}",
                    **cold(cmds, args.rounds),
                }
                records.append(rec)
                progress(report([rec], []))
        if "normals" in parts:
            for n, mesh in meshes.items():
                rec = {"part": "normals", "cells": n, **normals(mesh, 5 if n < 1e6 else 3)}
                records.append(rec)
                progress(report([rec]))
        if "frame" in parts:
            from viewer.rendering.renderer import Renderer

            with Renderer(backend="egl") as r:
                for n, mesh in meshes.items():
                    for size in sizes:
                        for m, v in frames(r, mesh, size, args.repeats).items():
                            rec = {
                                "part": "frame",
                                "method": m,
                                "cells": n,
                                "size": f"{size[0]}x{size[1]}",
                                **v,
                            }
                            records.append(rec)
                            progress(report([rec], []))
    text = report(records, targets)
    if args.json:
        print(json.dumps(records, indent=1))
    elif _one_terminal():  # each line is on the screen already, from progress()
        print(f"{summary(targets)}\n{LEGEND}")
    else:
        print(f"{text}\n{summary(targets)}\n{LEGEND}")
    return 0


def _one_terminal() -> bool:
    """stdout and stderr the same terminal: progress() has shown every record's line there,
    so the report would print each a second time. Redirected, stdout gets them all."""
    try:
        out, err = sys.stdout.fileno(), sys.stderr.fileno()
        return os.isatty(out) and os.isatty(err) and os.path.samestat(os.fstat(out), os.fstat(err))
    except (OSError, ValueError, AttributeError):
        return False
