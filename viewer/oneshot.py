"""One shot: one input -> one PNG (and its passes, or an animation), headless.

`viewer shot` with one input runs it, and so does each item of a batch (viewer/batch.py,
with the worker's kept renderer), so a batch writes the very PNG a single shot writes. It
lives apart from the command (viewer/shot.py), which picks between one shot and a batch:
the batch needs this module and the command needs the batch, and neither needs the other's
half.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from viewer.errors import ViewerError
from viewer.files import describe

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Scene


def shoot(
    args: argparse.Namespace,
    renderer: Renderer | None = None,
    scene: Scene | None = None,
    stdout: TextIO | None = None,
    stderr: TextIO | None = None,
) -> int:
    """One shot: `viewer shot` with one input, and each item of a batch (with the worker's
    kept `renderer`, a manifest's `scene`, and the item's printing captured), so a batch
    writes the very PNG a single shot writes."""
    stdout = stdout or sys.stdout
    stderr = stderr or sys.stderr
    t_start = time.perf_counter()
    from viewer.errors import warn
    from viewer.rendering.frame import resolve_frame, resolved_scene
    from viewer.rendering.plan import check_drawable
    from viewer.rendering.visible import nothing_visible
    from viewer.scene import spec as sc
    from viewer.scene.overrides import check_meshes, naming
    from viewer.surfaces.arguments import scene_from_args
    from viewer.surfaces.offscreen import write_all_or_none, write_png

    out = Path(args.output)
    passes = _pass_outputs(args)  # --depth, --normal, --mask: refused before rendering
    if getattr(args, "turntable", None) is not None:
        from viewer.animation import check_output

        check_output(out)
    elif out.suffix.lower() != ".png":
        movie = out.suffix.lower() in (".gif", ".mp4")
        hint = " (a .gif or .mp4 needs --turntable N)" if movie else ""
        raise ViewerError(f"{out}: the output must be a .png file{hint}")
    for path in (out, args.reference, args.diff):  # fail before rendering, not after
        if path and not (Path(path).parent if str(Path(path).parent) else Path(".")).is_dir():
            raise ViewerError(f"{path}: the output folder {Path(path).parent} does not exist")
    t0 = time.perf_counter()
    shading = args.shading
    scene = scene_from_args(args, scene)  # the manifest's scene, or the file args.input names
    check_meshes(scene)  # before a context is made: a missing mesh fails fast
    t_parse = time.perf_counter() - t0
    if getattr(args, "turntable", None) is not None:
        return _shoot_turntable(args, scene, renderer, stdout)
    if shading == "all":  # the 3x1 figure of the three methods (viewer/figure.py)
        from viewer.figure import shoot_triptych

        return shoot_triptych(args, scene, renderer, stdout, t_start, t_parse)
    if renderer is None:  # a cold shot: the context is made while the mesh is read
        r, loaded = _renderer_while_loading(scene, args.backend, args.samples is not None)
    else:
        r = renderer
        r.check_scene(scene, samples_flag=args.samples is not None)
        with naming(scene):
            loaded = r.load(scene)
    sync, r.sync_draw = r.sync_draw, bool(args.explain)  # --explain times the GPU's draw
    with naming(scene):
        check_drawable(loaded.geometries)  # only zero-area cells: one line, no black PNG
    methods = [scene.render.shading]
    try:
        with naming(scene):
            frame = resolve_frame(scene, loaded, methods[0])
        spheres = [g.bounding_sphere() for g in loaded.geometries]
        why = nothing_visible(frame.view, spheres, scene.render.height)
        if why is not None:
            warn(why)  # exit 0 with an empty picture never goes unsaid
        img = r.render(scene, frame=frame)
    finally:
        r.sync_draw = sync  # a kept renderer (a batch) goes on as it was
    if passes:  # drawn before anything is written: a failure leaves no file behind
        from viewer.rendering.passes import draw_passes

        assert r.last_frame is not None  # the render above
        drawn = draw_passes(r, *r.last_frame[:2])
    t0 = time.perf_counter()
    resolved = resolved_scene(scene, frame)
    text = {
        "viewer:scene": sc.to_toml(resolved),
        "viewer:command": shlex.join(args.argv),
        "Software": "viewer",
    }
    if getattr(args, "made_from", None):  # a batch item: what --resume compares
        text["viewer:made-from"] = args.made_from
    # PNG text is UTF-8: a file name that is not (bytes undecodable on this system) is kept
    # escaped, so the chunk is written; its TOML then names the file as escaped text.
    text = {k: v.encode("utf-8", "backslashreplace").decode("utf-8") for k, v in text.items()}
    status = 0
    outputs: list[tuple[Path, Callable[[Path], object]]] = []  # all of them or none
    new_reference = None
    if args.reference:
        from viewer.checking import compare

        ref = Path(args.reference)
        if not ref.exists():
            new_reference = ref
            outputs.append((ref, lambda p: write_png(p, img, text)))
            status = 1
        else:
            status = compare.report_against(ref, img, diff=args.diff, out=stdout)
    # speed over bytes (lossless either way)
    outputs.append((out, lambda p: write_png(p, img, text, compress_level=1)))
    if passes:
        from viewer.surfaces.maps import WRITERS

        for kind, path in passes.items():

            def write_pass(p: Path, kind: str = kind) -> object:
                return WRITERS[kind](p, drawn, text)

            outputs.append((path, write_pass))
    write_all_or_none(outputs)
    if new_reference is not None:
        print(
            f"viewer shot: reference {new_reference} did not exist; wrote this render there",
            file=stderr,
        )
    r.timings["encode"] = time.perf_counter() - t0
    if args.explain:
        from viewer.rendering.explain import explain

        r.timings["parse"] = t_parse
        r.timings["total"] = time.perf_counter() - t_start
        print(explain(r, loaded, scene, methods), file=stdout)
    print(describe(out), file=stdout)
    return status


def _pass_outputs(args: argparse.Namespace) -> dict[str, Path]:
    """{"depth": path, ...} of the passes asked for, each checked (suffix, folder)."""
    wanted = {k: getattr(args, k, None) for k in ("depth", "normal", "mask")}
    out = {}
    if any(wanted.values()):  # imported only then: a plain shot's start stays as it was
        from viewer.surfaces.maps import check_pass_path

        out = {k: check_pass_path(k, v, f"--{k}") for k, v in wanted.items() if v}
    if out and getattr(args, "turntable", None) is not None:
        raise ViewerError(f"--{next(iter(out))}: not with --turntable (one picture's passes)")
    if getattr(args, "fps", None) is not None and getattr(args, "turntable", None) is None:
        raise ViewerError("--fps: only with --turntable N (the frames of an animation)")
    if "normal" in out and args.shading == "all":
        raise ViewerError("--normal: give one shading method, not all (the normal is its own)")
    return out


def _shoot_turntable(
    args: argparse.Namespace, scene: Scene, renderer: Renderer | None, stdout: TextIO | None
) -> int:
    """`--turntable N`: N frames of `viewer.turntable`, written as a GIF or MP4."""
    from viewer.animation import DEFAULT_FPS, check_fps, check_frames, write_animation
    from viewer.rendering.renderer import Renderer
    from viewer.snapshots import turntable

    n = check_frames(args.turntable, args.output, scene.render.width, scene.render.height)
    for flag in ("reference", "diff"):
        if getattr(args, flag, None):
            raise ViewerError(f"--{flag}: not with --turntable (compare PNG shots)")
    if args.shading == "all":
        raise ViewerError("--shading all: not with --turntable (one method per animation)")
    fps = check_fps(args.fps if args.fps is not None else DEFAULT_FPS)
    r = renderer or Renderer(backend=args.backend)
    try:  # the frames go to the writer as they are drawn (a generator, never a list)
        write_animation(args.output, turntable(scene, n, renderer=r), fps)
    finally:
        if renderer is None:
            r.release()
    print(describe(Path(args.output)), file=stdout or sys.stdout)
    return 0


def _renderer_while_loading(
    scene: Scene, backend: str, samples_flag: bool
) -> tuple[Renderer, Loaded]:
    """(Renderer, Loaded): EGL/llvmpipe start-up in a second thread while this one reads and
    prepares the meshes (numpy releases the GIL; the machines this targets have two cores).
    Errors come in the order a sequential shot gives them: the context's, then the samples
    check, then the mesh's."""
    import threading

    from viewer.geometry.loading import load_scene_geometry
    from viewer.rendering.renderer import Renderer
    from viewer.scene.overrides import naming

    made: dict = {}

    def make() -> None:
        try:
            made["r"] = Renderer(backend=backend)  # hands its context back when made
        except BaseException as e:  # noqa: BLE001 (raised in this thread below)
            made["error"] = e

    t = threading.Thread(target=make, name="viewer-context", daemon=True)
    t.start()
    cache: dict = {}
    timings: dict = {}
    failed: BaseException | None = None
    try:
        with naming(scene):
            loaded = load_scene_geometry(scene, cache, timings)
    except BaseException as e:  # noqa: BLE001 (raised after the context's errors)
        failed = e
    finally:
        t.join()
    if "error" in made:
        raise made["error"]
    r = made["r"]
    try:
        r.check_scene(scene, samples_flag=samples_flag)
        if failed is not None:
            raise failed
    except BaseException:
        r.release()
        raise
    for key, geo in cache.items():
        r.geometry_cache[key] = geo  # so that render() finds them
    r.timings.update(timings)
    return r, loaded
