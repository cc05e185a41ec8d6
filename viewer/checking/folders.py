"""`viewer compare DIR_A DIR_B`: every PNG of one folder against the file of the same
relative path in the other, by the one rule (`compare.compare`), with one summary.

A golden suite is a folder; what CI wants to know is which pictures changed, which are new
and which went missing, worst first. Files present on one side only are errors (a golden
that is no longer rendered, or a render without its golden), never silently skipped. Pairs
run as items of `viewer.jobs` (`--workers N`, `--dask`), so a bad PNG fails its pair alone.
"""

from __future__ import annotations

import argparse
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from viewer import jobs
from viewer.errors import ViewerError
from viewer.files import describe


@dataclass(frozen=True)
class Pair:
    """One relative path present in both folders."""

    label: str  # the expected file, as the summary names it (jobs' Outcome.input)
    output: str  # the actual file
    rel: str


@dataclass(frozen=True)
class Options:
    thresholds: dict
    diff_dir: str | None
    assets: str | None  # the HTML report's folder: images and overlays copied there


def pngs(folder: Path) -> set[str]:
    """Relative paths of the PNGs below a folder (hidden files and folders left out)."""
    out = set()
    for dirpath, dirnames, filenames in os.walk(folder):
        dirnames[:] = [d for d in dirnames if not d.startswith(".")]
        rel = os.path.relpath(dirpath, folder)
        for n in filenames:
            if n.lower().endswith(".png") and not n.startswith("."):
                out.add(os.path.normpath(os.path.join(rel, n)))
    return out


def score(numbers: dict) -> float:
    """How far a pair is from passing, the worst of its rules as a share of each rule's limit
    (1 or more fails): the report's order, worst first."""
    t = numbers["thresholds"]

    def share(value: float, limit: float) -> float:
        return value / limit if limit > 0 else (float("inf") if value > 0 else 0.0)

    many = max(numbers["edge_brighter"], numbers["edge_darker"])
    few = min(numbers["edge_brighter"], numbers["edge_darker"])
    oneway = share(many, t["oneway_pixels"]) if few <= t["oneway_share"] * many else 0.0
    return max(
        share(numbers["largest_blob"], t["blob_pixels"]),
        share(numbers["interior_share"], t["outlier_share"]),
        share(numbers["largest_area"], t["area_pixels"]),
        oneway,
    )


def compare_pair(pair: Pair, options: Options) -> jobs.Outcome:
    """One pair in a worker: the rule, and what the diff picture and the report need. Pixels
    that are identical end early (nothing to judge: `identical`, no numbers)."""
    from viewer.checking.compare import Thresholds, compare, overlay, write_diff
    from viewer.checking.images import load_image
    from viewer.surfaces.offscreen import write_png

    e, a = load_image(pair.label), load_image(pair.output)
    if e.shape == a.shape and np.array_equal(e, a):  # a golden suite is mostly these
        out = jobs.Outcome(
            pair.label, pair.output, extra={"path": pair.rel, "score": 0.0, "identical": True}
        )
        if options.assets:
            _copy_both(pair, options.assets)
        return out
    result = compare(e, a, Thresholds(**options.thresholds))
    numbers = result.to_dict()
    out = jobs.Outcome(
        pair.label,
        pair.output,
        status="ok" if result.passed else "differ",
        error=None if result.passed else result.reason,
        extra={"path": pair.rel, "score": round(score(numbers), 4), "numbers": numbers},
    )
    if options.diff_dir and not result.passed:
        target = Path(options.diff_dir, pair.rel)
        target.parent.mkdir(parents=True, exist_ok=True)
        write_diff(target, e, a, result)
    if options.assets:
        _copy_both(pair, options.assets)
        target = Path(options.assets, "overlay", pair.rel)
        target.parent.mkdir(parents=True, exist_ok=True)
        assert result.diff is not None  # compare() always fills its maps
        write_png(target, overlay(e[:, :, :3], result.diff, result), compress_level=1)
    return out


def _copy_both(pair: Pair, assets: str) -> None:
    """Both images into the report, by the rules of every input (report.copy_input): a
    file that breaks them is shown as missing."""
    from viewer.checking.report import copy_input

    for kind, src in (("expected", pair.label), ("actual", pair.output)):
        root = src[: len(src) - len(pair.rel)] or "."  # the folder the pair was found in
        copy_input(src, Path(assets, kind, pair.rel), root)


def run(args: argparse.Namespace) -> int:
    """Pair by relative path, compare every pair, report one-sided files; 0, 1 or 2."""
    from viewer.checking.compare import Thresholds

    t0 = time.perf_counter()
    a, b = Path(args.expected), Path(args.actual)
    if not (a.is_dir() and b.is_dir()):
        folder, file = (a, b) if a.is_dir() else (b, a)
        raise ViewerError(
            f"{describe(folder)}: is a directory and {describe(file)} is not: compare takes two "
            "files or two folders, not one each"
        )
    if args.diff and Path(args.diff).suffix.lower() == ".png":
        raise ViewerError(f"--diff {describe(args.diff)}: with two folders, names a folder")
    html = Path(args.html) if args.html else None
    if html is not None and html.suffix.lower() not in (".html", ".htm"):
        raise ViewerError(f"--html {describe(html)}: the report must be an .html file")
    if html is not None and not (html.parent if str(html.parent) else Path(".")).is_dir():
        raise ViewerError(f"--html {describe(html)}: the folder {html.parent} does not exist")
    if getattr(args, "live", False) and html is None:
        raise ViewerError("--live: needs --html REPORT.html (the live views are in the report)")
    in_a, in_b = pngs(a), pngs(b)
    if not in_a and not in_b:
        raise ViewerError(f"no PNG files in {describe(a)} or {describe(b)}")
    both = sorted(in_a & in_b)
    # A cluster's workers have their own working folders: they are sent absolute paths.
    fix = os.path.abspath if args.dask else str
    pairs = [Pair(fix(a / rel), fix(b / rel), rel) for rel in both]
    assets = None
    if html is not None:
        from viewer.checking.report import assets_folder

        assets = assets_folder(html)
        shutil.rmtree(assets, ignore_errors=True)  # a report of this run only
    thresholds = asdict(Thresholds(**{k: getattr(args, k) for k in asdict(Thresholds())}))
    diff_dir = fix(args.diff) if args.diff else None
    options = Options(thresholds, diff_dir, fix(assets) if assets else None)
    workers = jobs.workers_of(args, dask=bool(args.dask))
    outcomes, engine = jobs.run_all(
        "viewer.checking.folders:compare_pair",
        pairs,
        options,
        workers=workers,
        dask=args.dask,
        progress=args.progress,
        what="pair",
        on_outcome=_say,
        timeout=jobs.timeout_of(args),
    )
    for o, rel in zip(outcomes, both, strict=True):  # the files named as given
        o.input, o.output = str(a / rel), str(b / rel)
        o.extra.setdefault("path", rel)  # a pair that failed before the rule
    one_side = [
        jobs.Outcome(str(a / rel), "", status="error", error=f"only in {a}", extra={"path": rel})
        for rel in sorted(in_a - in_b)
    ] + [
        jobs.Outcome("", str(b / rel), status="error", error=f"only in {b}", extra={"path": rel})
        for rel in sorted(in_b - in_a)
    ]
    for o in one_side:
        jobs.say(f"viewer compare: {o.extra['path']}: {o.error}")
    everything = outcomes + one_side
    seconds = time.perf_counter() - t0
    extra = {
        "expected": str(a),
        "actual": str(b),
        "only_in_expected": sorted(in_a - in_b),
        "only_in_actual": sorted(in_b - in_a),
    }
    if html is not None:
        from viewer.checking.report import write_report

        write_report(html, everything, {**extra, "live": getattr(args, "live", False)}, seconds)
        jobs.say(f"viewer compare: report {describe(html)}")
    doc = (
        jobs.summary("compare", everything, engine, workers, seconds, **extra)
        if args.json
        else None
    )
    jobs.print_summary("compare", everything, seconds, doc)
    return jobs.exit_status(everything)


def _say(o: jobs.Outcome) -> None:
    rel = o.extra.get("path") or o.input
    if o.status == "differ":
        jobs.say(f"viewer compare: DIFFERENT {describe(rel)}: {o.error}")
    elif o.status == "error":
        jobs.say(f"viewer compare: error: {o.error}")
