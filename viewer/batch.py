"""`viewer shot` over many inputs: several paths, a folder, a glob or a manifest (a TOML file
of `[[shot]]` tables), into an output folder. docs/batch.md is the user's page.

Why one process per file is not the way: its cold start (imports, a GL context, compiling
programs) is some 0.3 s, drawing a small mesh a few milliseconds. Here each worker keeps one
`Renderer` (one context, compiled programs) for its whole share, and every item goes through
`viewer.oneshot.shoot`, the very code a single shot runs, so a batch writes the same PNGs.

Outputs mirror the inputs' paths relative to their common folder, with `.png` for the
suffix (`models/a/b.ply` -> `OUT/a/b.png`); an input whose name another's output would take
keeps its whole name (`b.ply.png`, `b.stl.png`; `unique_names`). A manifest names each output
itself.
"""

from __future__ import annotations

import argparse
import glob
import io
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

from viewer import jobs
from viewer.errors import SceneError, ViewerError
from viewer.files import describe, installed, stamp

if TYPE_CHECKING:
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Scene

GLOB_CHARS = frozenset("*?[")


@dataclass(frozen=True)
class Item:
    """One shot of a batch: where its scene comes from and where its PNG goes."""

    label: str  # the input as the summary names it: a path, or MANIFEST#shot[i]
    output: str
    path: str | None = None  # a scene or mesh file, loaded by the worker
    scene: Scene | None = None  # a manifest's table, parsed here
    error: str | None = None  # a manifest table that is no scene: fails without a render
    reference: str | None = None
    diff: str | None = None
    stamps: tuple[str, ...] = field(default=())  # files --resume compares the output with


# --------------------------------------------------------------------------- which mode


def is_batch(inputs: list[str] | None, output: str | None = None) -> bool:
    """Many inputs, a folder, a glob, a manifest, or an output folder (`-o DIR/`, or one
    that exists): the batch runner. One file (or none) into `-o OUT.png`: a single shot."""
    inputs = list(inputs or [])
    if output is not None and (output.endswith(("/", os.sep)) or Path(output).is_dir()):
        return True
    if len(inputs) != 1:
        return len(inputs) > 1
    p = Path(inputs[0])
    if p.is_dir():
        return True
    if not p.exists() and GLOB_CHARS & set(inputs[0]):
        # A pattern, unless nothing matches it and -o names a PNG: then `a[1].ply` is a
        # missing file, and the single shot says so (not "-o names a folder").
        if output is not None and output.lower().endswith(".png"):
            return bool(glob.glob(inputs[0], recursive=True))
        return True
    return p.suffix.lower() == ".toml" and _manifest(p) is not None


def refuse_batch_flags(args: argparse.Namespace) -> None:
    """With one input into OUT.png the batch flags have nothing to act on: say so."""
    flags = {**jobs.common_flags(args), "--json": args.json, "--resume": args.resume}
    jobs.only_with_many(
        args,
        flags,
        "many inputs (several, a folder, a glob or a manifest) or an output folder (-o DIR/)",
    )


def _manifest(path: Path) -> list | None:
    """The `shot` entries of a TOML file, or None when it is a scene (or unreadable: the
    single shot then says why)."""
    from viewer.files import read_regular
    from viewer.scene.spec import tomllib

    try:
        data = tomllib.loads(read_regular(path, "scene").decode("utf-8"))
    except (ViewerError, OSError, UnicodeDecodeError, RecursionError, tomllib.TOMLDecodeError):
        return None
    if "shot" not in data:
        return None
    name = describe(path)
    extra = sorted(set(data) - {"shot"})
    if extra:
        raise ViewerError(f"{name}: {extra[0]}: unknown key (a manifest holds [[shot]] tables)")
    shots = data["shot"]
    if not isinstance(shots, list) or not shots or not all(isinstance(t, dict) for t in shots):
        raise ViewerError(f"{name}: shot: expected [[shot]] tables, each a scene and its output")
    return shots


# --------------------------------------------------------------------------- inputs -> items


def expand(inputs: list[str], out_dir: Path) -> list[Item]:
    """Every input's items, in the order given (a folder's and a glob's sorted)."""
    from viewer.geometry.readers import SUPPORTED

    found: list[tuple[str, Path]] = []  # (root, file) of the path inputs
    for text in inputs:
        p = Path(text)
        if p.is_dir():
            found += [(text, f) for f in _walk(p, SUPPORTED)]
        elif not p.exists() and GLOB_CHARS & set(text):
            root = _glob_root(text)
            matches = sorted(glob.glob(text, recursive=True))
            if not matches:
                raise ViewerError(
                    f"{describe(text)}: no such file, and no file matches it as a pattern"
                )
            for m in matches:
                mp = Path(m)
                found += [(root, f) for f in _walk(mp, SUPPORTED)] if mp.is_dir() else [(root, mp)]
        else:
            found.append((str(p.parent), p))
    is_manifest = [f.suffix.lower() == ".toml" and _manifest(f) is not None for _, f in found]
    mirrored = {
        os.path.abspath(cast(str, it.path)): it  # _mirror gives every item its path
        for it in _mirror([rf for rf, m in zip(found, is_manifest, strict=True) if not m], out_dir)
    }
    items: list[Item] = []
    placed: set[str] = set()
    for (_, f), manifest in zip(found, is_manifest, strict=True):  # in the order given
        key = os.path.abspath(f)
        if manifest:
            items += _manifest_items(f, out_dir)
        elif key not in placed:
            placed.add(key)
            items.append(mirrored[key])
    if not items:
        raise ViewerError(f"no mesh or scene files in {', '.join(map(describe, inputs))}")
    seen: dict[str, str] = {}
    for it in items:
        other = seen.setdefault(os.path.normpath(it.output), it.label)
        if other != it.label:
            raise ViewerError(f"{describe(it.output)}: both {other} and {it.label} write it")
    return items


def _walk(folder: Path, suffixes: set[str]) -> list[Path]:
    """A folder's mesh files, below it too, sorted; hidden files and folders left out."""
    out = []
    for dirpath, dirnames, filenames in os.walk(folder, followlinks=False):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        out += [
            Path(dirpath, n)
            for n in sorted(filenames)
            if not n.startswith(".") and Path(n).suffix.lower() in suffixes
        ]
    return out


def _glob_root(pattern: str) -> str:
    """The folder a pattern's matches are relative to: its parts before the first wildcard."""
    parts = Path(pattern).parts
    fixed = []
    for part in parts[:-1]:
        if GLOB_CHARS & set(part):
            break
        fixed.append(part)
    return str(Path(*fixed)) if fixed else "."


def _mirror(found: list[tuple[str, Path]], out_dir: Path) -> list[Item]:
    if not found:
        return []
    unique: dict[str, tuple[str, Path]] = {}
    for root, f in found:
        unique.setdefault(os.path.abspath(f), (root, f))
    common = os.path.commonpath([os.path.abspath(r) for r, _ in unique.values()])
    rels = {a: os.path.relpath(a, common) for a in unique}
    names = unique_names(rels)
    return [
        Item(label=str(f), output=str(out_dir / names[a]), path=str(f), stamps=(str(f),))
        for a, (_, f) in unique.items()
    ]


def unique_names(rels: dict[str, str]) -> dict[str, str]:
    """Each input's output name (docs/batch.md "Names"): its relative path with the suffix
    replaced by .png (`b.ply` -> `b.png`), unless another input's output would have that name;
    then it keeps its whole name and adds .png (`b.ply.png`). Repeated until no two share one:
    a.ply, a.stl and a.ply.stl give a.ply.png, a.stl.png and a.ply.stl.png. Whole names are
    distinct paths, so this ends and never collides."""
    names = {a: str(Path(rel).with_suffix(".png")) for a, rel in rels.items()}
    while True:
        users: dict[str, list[str]] = {}
        for a, n in names.items():
            users.setdefault(os.path.normpath(n), []).append(a)
        moved = False
        for group in users.values():
            for a in group if len(group) > 1 else ():
                whole = rels[a] + ".png"
                if names[a] != whole:
                    names[a], moved = whole, True
        if not moved:
            return names


def _manifest_items(path: Path, out_dir: Path) -> list[Item]:
    """A manifest's shots: each table a scene (its paths relative to the manifest) plus its
    `output` (relative to -o DIR). A table that is no valid scene fails alone."""
    from viewer.scene import spec as sc

    name = describe(path)
    default_mesh = installed("viewer.assets", "default.ply")
    items = []
    for i, table in enumerate(_manifest(path) or []):
        label = f"{path}#shot[{i}]"
        where = f"{name}: shot[{i}]"
        output = table.get("output")
        if not isinstance(output, str) or not output.lower().endswith(".png"):
            raise ViewerError(f"{where}.output: expected a file name ending in .png")
        rel = Path(output)
        if rel.is_absolute() or ".." in rel.parts:
            raise ViewerError(f"{where}.output: {describe(output)}: must lie inside -o DIR")
        data = {k: v for k, v in table.items() if k != "output"}
        scene, error, source = None, None, None
        try:
            if "scene" in data:
                if set(data) != {"scene"} or not isinstance(data["scene"], str):
                    raise SceneError(f"{where}: give scene = PATH or the scene's tables, not both")
                source = str(path.parent / data["scene"])
                scene = sc.load(source)
            else:
                scene = sc.parse_scene(data, where, path.resolve().parent, default_mesh)
        except ViewerError as e:
            error = str(e)
        meshes = [str(m.path) for m in scene.meshes] if scene is not None else []
        stamps = (str(path), *([source] if source else []), *meshes)
        items.append(
            Item(label=label, output=str(out_dir / rel), scene=scene, error=error, stamps=stamps)
        )
    return items


def _stamps(it: Item) -> tuple[str, ...]:
    """The files an output is made from: a scene file's meshes too (a scene that does not
    load has only itself: its output, if any, is then older or made from it alone)."""
    if it.path is None or Path(it.path).suffix.lower() != ".toml":
        return it.stamps
    from viewer.scene import spec as sc

    try:
        meshes = tuple(str(m.path) for m in sc.load(it.path).meshes)
    except ViewerError:
        meshes = ()
    return (*it.stamps, *meshes)


def _newer(output: str, stamps: tuple[str, ...]) -> bool:
    """--resume: the output exists and is newer than every file it was made from."""
    made = stamp(output)
    if not made.exists:
        return False
    for s in stamps:
        st = stamp(s)
        if not st.exists or st.mtime_ns >= made.mtime_ns:
            return False
    return True


def _resumable(it: Item, args: argparse.Namespace) -> bool:
    """--resume: the output is newer than its files and its PNG records these files and the
    flags that shape its pixels (viewer/resume.py: another --size draws it again)."""
    from viewer.resume import up_to_date

    stamps = _stamps(it)
    return _newer(it.output, stamps) and up_to_date(it.output, args, stamps)


# --------------------------------------------------------------------------- the run


def run(args: argparse.Namespace) -> int:
    """Expand, skip what --resume allows, render the rest, summarise (exit 0, 1 or 2)."""
    t0 = time.perf_counter()
    if args.explain:
        raise ViewerError("--explain: only with one input (it explains one render)")
    out_dir = Path(args.output)
    if out_dir.suffix.lower() == ".png" or (out_dir.exists() and not out_dir.is_dir()):
        if args.input and len(args.input) == 1 and Path(args.input[0]).is_dir():
            raise ViewerError(  # most likely a mesh path that is a folder, not a batch
                f"{describe(args.input[0])}: is a directory, not a mesh file; to render the "
                "meshes in it (with many inputs, -o names a folder) give -o DIR"
            )
        raise ViewerError(f"{describe(out_dir)}: with many inputs, -o names a folder")
    ref_dir = Path(args.reference) if args.reference else None
    diff_dir = Path(args.diff) if args.diff else None
    for flag, d in (("--reference", ref_dir), ("--diff", diff_dir)):
        if d is not None and (d.suffix.lower() == ".png" or (d.exists() and not d.is_dir())):
            raise ViewerError(f"{flag} {describe(d)}: with many inputs, names a folder")
    if args.dask and args.workers is not None and args.dask != "local":
        raise ViewerError("--workers: with --dask ADDRESS the cluster has its own workers")
    if not args.input:
        raise ViewerError(
            f"{describe(out_dir)}: an output folder needs inputs to render into it (one shot "
            "without inputs writes -o OUT.png)"
        )
    items = expand(args.input, out_dir)
    items = [_with_checks(it, out_dir, ref_dir, diff_dir) for it in items]
    given = {it.label: it.output for it in items}  # the summary names outputs as given
    if args.dask:  # a cluster's workers have their own working folders: absolute paths
        items = [_absolute(it) for it in items]
        if args.side_files is not None:
            args.side_files = Path(os.path.abspath(args.side_files))
    todo, skipped = [], []
    for it in items:
        if args.resume and it.error is None and _resumable(it, args):
            skipped.append(jobs.Outcome(it.label, it.output, status="skipped"))
        else:
            todo.append(it)
    for it in todo:  # the folders every output (and reference, diff) lands in
        for f in (it.output, it.reference, it.diff):
            if f:
                Path(f).parent.mkdir(parents=True, exist_ok=True)
    workers = jobs.workers_of(args, dask=bool(args.dask))
    options = argparse.Namespace(**{k: v for k, v in vars(args).items() if k != "func"})
    outcomes, engine = jobs.run_all(
        "viewer.batch:shoot_item",
        todo,
        options,
        workers=workers,
        dask=args.dask,
        progress=args.progress,
        what="shot",
        on_outcome=lambda o: _say(o, args.json, given),
        timeout=jobs.timeout_of(args),
    )
    by_label = {o.input: o for o in outcomes + skipped}
    ordered = [by_label[it.label] for it in items]
    seconds = time.perf_counter() - t0
    doc = jobs.summary("shot", ordered, engine, workers, seconds) if args.json else None
    jobs.print_summary("shot", ordered, seconds, doc)
    return jobs.exit_status(ordered)


def _with_checks(it: Item, out_dir: Path, ref_dir: Path | None, diff_dir: Path | None) -> Item:
    rel = os.path.relpath(it.output, out_dir)
    return Item(
        label=it.label,
        output=it.output,
        path=it.path,
        scene=it.scene,
        error=it.error,
        reference=str(ref_dir / rel) if ref_dir else None,
        diff=str(diff_dir / rel) if diff_dir else None,
        stamps=it.stamps,
    )


def _absolute(it: Item) -> Item:
    """The same item with its files named absolutely (its label, as given, stays)."""

    def fix(p: str | None) -> str | None:
        return None if p is None else os.path.abspath(p)

    return Item(
        label=it.label,
        output=fix(it.output) or it.output,
        path=fix(it.path),
        scene=it.scene,
        error=it.error,
        reference=fix(it.reference),
        diff=fix(it.diff),
        stamps=it.stamps,
    )


def _say(o: jobs.Outcome, as_json: bool, given: dict[str, str]) -> None:
    """Each outcome as it arrives: warnings and errors on stderr, written paths on stdout
    (named as given, though a cluster was sent absolute ones)."""
    o.output = given.get(o.input, o.output)
    for w in o.warnings:
        jobs.say(f"viewer: warning: {w}")
    if o.status == "error":
        jobs.say(f"viewer shot: error: {o.error}")
    elif o.status == "differ":
        jobs.say(f"viewer shot: differs: {describe(o.input)}: {o.error}")
    if not as_json and o.status in ("ok", "differ"):
        jobs.say(describe(o.output), err=False)


# --------------------------------------------------------------------------- in the worker

_kept = threading.local()  # this thread's Renderer, kept for every item it draws


def kept_renderer(backend: str) -> Renderer:
    """One Renderer per worker thread (a pool process, a Dask worker's thread), made on its
    first item and kept: one context and compiled programs for the whole share."""
    from viewer.rendering.renderer import Renderer

    have = getattr(_kept, "renderer", None)
    if have is None or have[0] != backend:
        if have is not None:
            have[1].release()
        _kept.renderer = (backend, Renderer(backend=backend))
        _kept.items = 0
    _kept.items += 1
    return _kept.renderer[1]


def _worker() -> dict[str, object]:
    """Where an item ran, for the summary: the worker, and how many items its kept renderer
    has drawn (1, 2, ... over a worker's share: one context, compiled once)."""
    import socket

    name = f"{socket.gethostname()}:{os.getpid()}"
    if threading.current_thread() is not threading.main_thread():
        name += f":{threading.current_thread().name}"
    return {"worker": name, "renderer_items": getattr(_kept, "items", 0)}


def shoot_item(item: Item, options: argparse.Namespace) -> jobs.Outcome:
    """One item in a worker: `viewer.oneshot.shoot` with the kept renderer, its printing caught
    (a differing reference's reason becomes the outcome's line)."""
    from viewer.oneshot import shoot

    if item.error is not None:
        return jobs.Outcome(item.label, item.output, status="error", error=describe(item.error))
    from viewer.resume import made_from

    args = argparse.Namespace(**vars(options))
    args.input, args.output = item.path, item.output
    args.reference, args.diff = item.reference, item.diff
    args.made_from = made_from(options, _stamps(item))  # for a later --resume
    stdout, stderr = io.StringIO(), io.StringIO()
    status = shoot(args, kept_renderer(options.backend), item.scene, stdout, stderr)
    if status == 0:
        return jobs.Outcome(item.label, item.output, extra=_worker())
    said = (stderr.getvalue() + stdout.getvalue()).strip().splitlines()
    why = said[0].removeprefix("viewer shot: ") if said else "differs from its reference"
    return jobs.Outcome(
        item.label, item.output, status="differ", error=describe(why), extra=_worker()
    )
