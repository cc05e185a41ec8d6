"""What shader specialisation saves: specialised vs general program on the 1.3M-cell sphere.

The scene leaves features out: one directional light, ks = 0, no emission (flat and Phong).
"Specialised" is what `viewer` compiles for it (plan.py). "General" is the same shaders with
every feature compiled in (emission, ambient, diffuse, specular; one directional and one
point-light slot, the point light of zero intensity) and the absent terms fed as zero
uniforms: the program a viewer without specialisation would run. Both draw through
`Renderer.draw`, the one draw path (the general one with `Draws.plan_hook` =
`general_plan`; the script stops if it drew the specialised key), and give the same pixels
(tests/test_programs.py).

Frame time: median of interleaved frames (draw until ctx.finish(), no read-back) in one
process. Cold start: fresh processes, alternating, from interpreter start to the first
image read back; the compile stage (GLSL compile + link + the driver's code generation at
first draw) is reported alone as well, since it is the only stage the program changes.

usage: python benchmarks/specialisation.py [--frames 9] [--cold 3] [--size 800x600]
"""

from __future__ import annotations

import time

T_START = time.perf_counter()

import argparse
import dataclasses
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from viewer.rendering.frame import Frame, resolve_frame
from viewer.rendering.plan import (
    HAS_AMBIENT,
    HAS_DIFFUSE,
    HAS_EMISSION,
    HAS_NODE_COLOR,
    HAS_SPECULAR,
    NUM_DIR_LIGHTS,
    NUM_POINT_LIGHTS,
    MeshPlan,
)
from viewer.rendering.programs import ProgramKey
from viewer.rendering.renderer import Renderer
from viewer.scene import spec as sc

DIR = sc.Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


def general_plan(plan: MeshPlan, frame: Frame) -> MeshPlan:
    """The all-features plan in place of plan.py's (Draws.plan_hook): every term and one
    light slot of each kind compiled in. The slots the scene has no light for get no
    uniform values (uniforms.py writes only the scene's lights), so GL's zeros: a light of
    zero intensity, as a viewer without specialisation would feed it."""
    d = dict(plan.key.defines)
    defines = [
        (f"SHADING_{frame.shading.upper()}", ""),
        (HAS_EMISSION, ""),
        (HAS_AMBIENT, ""),
        (HAS_DIFFUSE, ""),
        (HAS_SPECULAR, ""),
        (NUM_DIR_LIGHTS, str(max(1, int(d.get(NUM_DIR_LIGHTS, 0))))),
        (NUM_POINT_LIGHTS, str(max(1, int(d.get(NUM_POINT_LIGHTS, 0))))),
    ]
    defines += [(k, v) for k, v in plan.key.defines if k in ("ORTHOGRAPHIC", HAS_NODE_COLOR)]
    return MeshPlan(ProgramKey(plan.key.method, tuple(defines)), plan.attributes)


def general_renderer(ctx=None, backend: str = "auto") -> Renderer:
    """The same renderer drawing every mesh part with the all-features program."""
    rr = Renderer(ctx, backend)
    rr.draws.plan_hook = general_plan
    return rr


def upload_all_data(rr: Renderer, scene: sc.Scene) -> None:
    """What a viewer that leaves nothing out prepares: node normals computed and uploaded
    for every mesh, whether the method reads them or not (timed as "normals", "upload")."""
    loaded = rr.load(scene)
    gpu = rr.gpu
    with rr.guard.using():
        for geo in loaded.geometries:
            gpu.buffer(gpu.mesh(gpu.drawn(geo, True), loaded.origin), "a_normal")


def key_text(plan: MeshPlan) -> str:
    return " ".join(k if not v else f"{k}={v}" for k, v in plan.key.defines)


def check_general(spec_key: ProgramKey | None, general: Renderer, where: str) -> None:
    """Fail loudly unless the general renderer really drew the all-features program."""
    got = general.plans[0].key if general.plans else None
    if got is None or got == spec_key or HAS_SPECULAR not in dict(got.defines):
        raise SystemExit(
            f"specialisation.py: {where}: the general renderer drew {got} "
            f"(the specialised key: {spec_key}); Draws.plan_hook is not applied"
        )


def sphere_scene(path: Path, shading: str, size: tuple[int, int]) -> sc.Scene:
    s = sc.load(None)
    mat = dataclasses.replace(s.meshes[0].material, ks=0.0, emission=(0.0, 0.0, 0.0))
    mesh = dataclasses.replace(s.meshes[0], path=path, material=mat)
    render = dataclasses.replace(s.render, shading=shading, width=size[0], height=size[1])
    return dataclasses.replace(s, meshes=(mesh,), lights=(DIR,), render=render)


def write_sphere(folder: Path) -> Path:
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=8)
    path = folder / "icosphere8.ply"
    m.export(path)
    return path


def frame_times(path: Path, size, n_frames: int) -> dict:
    out = {}
    spec = Renderer(backend="egl")
    gen = general_renderer(ctx=spec.ctx)
    for shading in ("flat", "phong"):
        scene = sphere_scene(path, shading, size)
        r = scene.render
        times: dict[str, list[float]] = {"specialised": [], "general": []}
        renderers = {"specialised": spec, "general": gen}
        loaded = spec.load(scene)
        frame = resolve_frame(scene, loaded, shading)
        images = {}
        for name, rr in renderers.items():  # compile, upload, warm
            images[name] = rr.render(scene, frame=frame)
        diff = int(np.abs(images["specialised"].astype(int) - images["general"]).max())
        check_general(spec.plans[0].key, gen, shading)
        for _ in range(n_frames):
            for name, rr in renderers.items():
                target = rr.target(r.width, r.height, r.samples if r.samples > 1 else 0)
                rr.timings.pop("draw", None)
                rr.draw(loaded, frame, target.fbo)
                times[name].append(rr.timings["draw"])
        out[shading] = {
            "specialised_ms": 1000 * statistics.median(times["specialised"]),
            "general_ms": 1000 * statistics.median(times["general"]),
            "specialised_min_ms": 1000 * min(times["specialised"]),
            "general_min_ms": 1000 * min(times["general"]),
            "max_pixel_difference": diff,
            "specialised_key": key_text(spec.plans[0]),
            "general_key": key_text(gen.plans[0]),
        }
    spec.release()
    return out


def cold_child(path: Path, variant: str, shading: str, size) -> None:
    """One cold start: context, load, (normals), upload, compile, draw, read-back."""
    t0 = time.perf_counter()
    if variant == "specialised":
        rr = Renderer(backend="egl")
    else:
        rr = general_renderer(backend="egl")
    t_ctx = time.perf_counter() - t0
    scene = sphere_scene(path, shading, size)
    if variant == "general+data":
        upload_all_data(rr, scene)
    rr.render(scene)
    if variant != "specialised":
        check_general(None, rr, f"{variant} {shading} cold start")
    total = time.perf_counter() - T_START
    print(json.dumps({"total": total, "context": t_ctx, **rr.timings}))


def cold_starts(path: Path, size, runs: int) -> dict:
    res: dict = {}
    for shading in ("flat", "phong"):
        acc: dict[str, list[dict]] = {"specialised": [], "general": [], "general+data": []}
        for _ in range(runs):
            for variant, results in acc.items():
                cmd = [
                    sys.executable,
                    __file__,
                    "--child",
                    variant,
                    shading,
                    str(path),
                    f"{size[0]}x{size[1]}",
                ]
                for attempt in (1, 2):  # a shared machine can fail a context once; say so
                    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
                    if p.returncode == 0:
                        break
                    print(
                        f"  ({variant} {shading} cold start failed, attempt {attempt}: "
                        f"{(p.stderr.strip().splitlines() or ['?'])[-1]})",
                        file=sys.stderr,
                    )
                else:
                    raise SystemExit(f"cold start of {variant} {shading} failed twice")
                results.append(json.loads(p.stdout.strip().splitlines()[-1]))
        res[shading] = {
            v: {k: 1000 * statistics.median(d.get(k, 0.0) for d in runs_) for k in runs_[0]}
            for v, runs_ in acc.items()
        }
        for v, runs_ in acc.items():  # the fastest run: contention only ever adds time
            res[shading][v]["fastest total"] = 1000 * min(d["total"] for d in runs_)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=9)
    ap.add_argument("--cold", type=int, default=3, help="fresh processes per variant")
    ap.add_argument("--size", default="800x600")
    ap.add_argument(
        "--child", nargs=4, metavar=("VARIANT", "SHADING", "MESH", "SIZE"), help=argparse.SUPPRESS
    )
    a = ap.parse_args()
    if a.child:
        variant, shading, mesh, sz = a.child
        w, h = (int(x) for x in sz.split("x"))
        cold_child(Path(mesh), variant, shading, (w, h))
        return
    size = tuple(int(x) for x in a.size.split("x"))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_sphere(Path(tmp))
        from viewer.geometry.mesh import load_geometry

        g = load_geometry(path)
        print(
            f"mesh: icosphere(subdivisions=8): {len(g.nodes):,} nodes, {len(g.cells):,} cells;"
            f" {size[0]}x{size[1]}, 4x MSAA, llvmpipe/EGL unless the driver says otherwise"
        )
        print("scene: one directional light, ks = 0, no emission (ka = 0.1, kd = 0.7)")
        ft = frame_times(path, size, a.frames)
        for shading, d in ft.items():
            print(f"\n{shading}: specialised {d['specialised_key']}")
            print(f"{'':{len(shading)}}  general     {d['general_key']}")
            print(
                f"  frame time  specialised {d['specialised_ms']:8.1f} ms   general "
                f"{d['general_ms']:8.1f} ms   general/specialised "
                f"{d['general_ms'] / d['specialised_ms']:.2f}x   (median of {a.frames}; "
                f"fastest: {d['specialised_min_ms']:.1f} vs {d['general_min_ms']:.1f} ms, "
                f"{d['general_min_ms'] / d['specialised_min_ms']:.2f}x; "
                f"max pixel difference {d['max_pixel_difference']} levels)"
            )
        cold = cold_starts(path, size, a.cold)
        for shading, d in cold.items():
            print(
                f"\n{shading} cold start, ms (median of {a.cold} fresh processes each; "
                "ratio = other / specialised):"
            )
            print(
                f"  {'stage':<13} {'specialised':>11} {'general':>9} {'ratio':>6} "
                f"{'general+data':>13} {'ratio':>6}"
            )
            for stage in (
                "total",
                "fastest total",
                "context",
                "load",
                "normals",
                "upload",
                "compile",
                "draw",
                "read-back",
            ):
                vals = [d[v].get(stage, 0.0) for v in ("specialised", "general", "general+data")]
                if not any(vals):
                    continue
                ratios = [f"{x / vals[0]:5.2f}x" if vals[0] > 0 else "    -" for x in vals[1:]]
                print(
                    f"  {stage:<13} {vals[0]:11.1f} {vals[1]:9.1f} {ratios[0]:>6} "
                    f"{vals[2]:13.1f} {ratios[1]:>6}"
                )


if __name__ == "__main__":
    main()
