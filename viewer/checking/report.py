"""The static HTML report of `viewer compare DIR_A DIR_B --html REPORT.html`: every pair's two
images, the diff overlay and the numbers, worst first.

Why static and self-contained: CI keeps it as an artifact and a person opens it from there,
with no server and nothing fetched. REPORT.html plus the folder REPORT_files/ beside it (the
images copied, the overlays drawn) is the whole report; it names no path outside itself.
No script: the index is a table of links, the order is fixed when written; only `--live`
adds one, which keeps each pair's two live views' cameras together (liveviews.py).
"""

from __future__ import annotations

import datetime
import html
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

from viewer.jobs import Outcome, counts

RANK = {"error": 0, "differ": 1, "ok": 2, "skipped": 3}
KINDS = ("expected", "actual", "overlay")
STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; }
h1 { font-size: 1.4em; margin: 0 0 .3em; }
h2 { font-size: 1.05em; margin: 0 0 .4em; }
code { font-size: .95em; }
.summary b { font-size: 1.1em; }
table { border-collapse: collapse; }
td, th { padding: .15em .6em; border-bottom: 1px solid #ddd; text-align: left; }
td.n { text-align: right; font-variant-numeric: tabular-nums; }
.index { margin: 1em 0 2em; }
.pair { border: 1px solid #ccc; border-left-width: 6px; padding: .8em; margin: 0 0 1.2em; }
.pair.error { border-left-color: #a0a; }
.pair.differ { border-left-color: #d22; }
.pair.ok { border-left-color: #2a2; }
.status { font-weight: bold; }
.error .status { color: #a0a; }
.differ .status { color: #d22; }
.ok .status { color: #2a2; }
.images { display: flex; flex-wrap: wrap; gap: .6em; margin: .6em 0; }
figure { margin: 0; }
figure img { max-width: 420px; height: auto; border: 1px solid #999; image-rendering: pixelated; }
figcaption { font-size: .85em; color: #555; }
.missing { width: 200px; height: 60px; border: 1px dashed #999; color: #777; padding: .4em; }
"""
SHOWN = {"error": "ERROR", "differ": "DIFFERENT", "ok": "same", "skipped": "skipped"}


def assets_folder(report: str | Path) -> Path:
    """REPORT.html's images live in REPORT_files/ beside it."""
    report = Path(report)
    return report.with_name(report.stem + "_files")


def copy_input(src: str | os.PathLike, target: Path, root: str | os.PathLike) -> str | None:
    """Copy one input PNG into the report by the rules of every input: a regular file
    (`read_regular`: no FIFO or device, at most files.LIMITS["image"] bytes, read once, so
    a 3 GiB sparse file is refused from its size), inside its folder after resolving symlinks
    (a link to /etc/shadow stays out, as a side file does), a PNG by its signature. Returns
    None when copied, else why not (the report then shows it as missing)."""
    from viewer.errors import ViewerError
    from viewer.files import describe, read_regular
    from viewer.surfaces.offscreen import atomic_file

    real, top = os.path.realpath(src), os.path.realpath(root)
    if os.path.commonpath([real, top]) != top:
        return f"{describe(src)} is a link to outside {describe(root)}"
    try:
        data = read_regular(src, "image")
    except ViewerError as e:
        return str(e)
    if not data.startswith(b"\x89PNG\r\n\x1a\n"):
        return f"{describe(src)}: not a PNG image"
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(target) as tmp:
            tmp.write_bytes(data)
    except OSError as e:
        return f"{describe(target)}: cannot write: {e.strerror or e}"
    except ViewerError as e:  # atomic_file's OSError, as one line
        return str(e)
    return None


def worst_first(outcomes: Sequence[Outcome]) -> list[Outcome]:
    """Errors (one-sided files, unreadable pairs), then differing pairs, then the same; each
    by score, highest first; ties by path."""
    return sorted(
        outcomes,
        key=lambda o: (RANK[o.status], -float(o.extra.get("score", 0.0)), o.extra.get("path", "")),
    )


def write_report(
    path: str | Path, outcomes: Sequence[Outcome], about: dict[str, Any], seconds: float
) -> Path:
    """Write REPORT.html (atomically) beside its REPORT_files/; the pairs' images are already
    there (the workers copied them); the one-sided files are copied here."""
    path = Path(path)
    assets = assets_folder(path)
    roots = {"expected": about.get("expected", ""), "actual": about.get("actual", "")}
    for o in outcomes:  # a file on one side only: show the side that exists
        rel = o.extra.get("path", "")
        for kind, src in (("expected", o.input), ("actual", o.output)):
            target = assets / kind / rel
            if src and rel and not target.exists() and roots[kind]:
                why = copy_input(src, target, roots[kind])
                if why and o.error and "not copied" not in o.error:
                    o.error = f"{o.error}; not shown: {why}"
    ordered = worst_first(outcomes)
    c = counts(outcomes)
    title = (
        f"viewer compare: {c['differ']} different, {c['error']} errors, {c['ok']} same "
        f"of {len(outcomes)}"
    )
    when = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{_e(title)}</title>",
        f"<style>{STYLE}</style></head><body>",
        "<header><h1>viewer compare</h1>",
        f'<p class="summary">expected <code>{_e(about.get("expected", ""))}</code>, actual '
        f"<code>{_e(about.get('actual', ''))}</code>: <b>{len(outcomes)}</b> files; "
        f'<b class="n-differ">{c["differ"]}</b> different, <b class="n-error">{c["error"]}</b> '
        f"errors (files on one side only: {len(about.get('only_in_expected', []))} only "
        f"expected, {len(about.get('only_in_actual', []))} only actual), "
        f'<b class="n-ok">{c["ok"]}</b> the same; {seconds:.1f} s, {_e(when)}.</p>',
        '<p class="legend">Overlay: the expected picture dimmed; yellow = an edge pixel that '
        "differs (tolerated), red = failing pixels (interior, the largest one-way area, one-way "
        "edges), blue = the largest blob. Score: the worst rule's value over its limit (1 or "
        "more fails).</p></header>",
        '<nav><table class="index"><tr><th>#</th><th>path</th><th>status</th><th>score</th>'
        "<th>why</th></tr>",
    ]
    rows = [_row(i, o) for i, o in enumerate(ordered)]
    bad = sum(o.status in ("error", "differ") for o in ordered)
    parts += rows[:bad]
    parts.append("</table>")
    if len(rows) > bad:  # the pairs that pass, folded: a golden suite is mostly those
        parts.append(
            f'<details class="same"><summary>{len(rows) - bad} the same</summary>'
            f'<table class="index">{"".join(rows[bad:])}</table></details>'
        )
    parts.append("</nav><main>")
    live = about.get("live", False)
    for i, o in enumerate(ordered):
        parts.append(_section(i, o, assets, _live(i, o, assets, roots) if live else ""))
    if live:
        from viewer.checking.liveviews import SYNC_SCRIPT

        parts.append(SYNC_SCRIPT)
    parts.append("</main></body></html>\n")
    from viewer.surfaces.offscreen import atomic_file

    with atomic_file(path) as tmp:  # a reader never sees half a report; none left on failure
        tmp.write_text("\n".join(parts), encoding="utf-8")
    return path


def _row(i: int, o: Outcome) -> str:
    return (
        f'<tr class="{o.status}"><td class="n">{i + 1}</td>'
        f'<td><a href="#p{i}"><code>{_e(o.extra.get("path", ""))}</code></a></td>'
        f'<td class="status">{SHOWN[o.status]}</td>'
        f'<td class="n">{_score(o)}</td><td>{_e(_short(o.error or ""))}</td></tr>'
    )


def _live(i: int, o: Outcome, assets: Path, roots: dict[str, str]) -> str:
    """A differing pair's live views (liveviews.py), or the one line saying why not."""
    if o.status != "differ" or not (o.input and o.output):
        return ""
    from viewer.checking.liveviews import live_pair
    from viewer.errors import ViewerError

    out = assets / "live" / f"p{i}"
    try:
        live_pair(
            Path(o.input), Path(o.output), (Path(roots["expected"]), Path(roots["actual"])), out
        )
    except ViewerError as e:
        return f'<p class="no-live">no live views: {_e(e)}</p>'
    frames = "".join(
        f'<iframe class="live {side}" title="{side}, live" '
        f'src="{quote(Path(assets.name, "live", f"p{i}", f"{side}.html").as_posix())}" '
        'style="border:1px solid #999;width:48%;height:520px"></iframe>'
        for side in ("expected", "actual")
    )
    return f'<div class="live-pair">{frames}</div>'


def _section(i: int, o: Outcome, assets: Path, live: str = "") -> str:
    rel = o.extra.get("path", "")
    figures = []
    for kind in KINDS:
        local = Path(assets.name, kind, rel)  # relative to the report: the folder moves with it
        caption = {"expected": "expected", "actual": "actual", "overlay": "diff overlay"}[kind]
        if kind == "overlay" and o.extra.get("identical"):
            figures.append(
                '<figure><div class="missing identical">identical pixels</div>'
                f"<figcaption>{caption}</figcaption></figure>"
            )
            continue
        if not rel or not (assets / kind / rel).is_file():
            figures.append(
                f'<figure><div class="missing">no {caption}</div>'
                f"<figcaption>{caption}</figcaption></figure>"
            )
            continue
        src = quote(os.fsencode(local.as_posix()))  # a name's own bytes, UTF-8 or not
        figures.append(
            f'<figure><img src="{src}" alt="{caption} of {_e(rel)}" loading="lazy" '
            f'class="{kind}"><figcaption>{caption}</figcaption></figure>'
        )
    numbers = o.extra.get("numbers")
    return (
        f'<section class="pair {o.status}" id="p{i}" data-path="{_e(rel)}" '
        f'data-status="{o.status}" data-score="{_score(o)}">'
        f'<h2><span class="status">{SHOWN[o.status]}</span> <code>{_e(rel)}</code> '
        + (f'<span class="score">score {_score(o)}</span>' if _score(o) else "")
        + "</h2>"
        + (f'<p class="reason">{_e(o.error)}</p>' if o.error else "")
        + f'<div class="images">{"".join(figures)}</div>'
        + live
        + (_numbers(numbers) if numbers else "")
        + "</section>"
    )


def _numbers(n: dict) -> str:
    t = n["thresholds"]
    rows = [
        ("size", f"{n['width']} x {n['height']}", ""),
        ("max difference", f"{n['max_diff']} levels", ""),
        ("outside the shift envelope", f"{n['max_shifted_diff']} levels", f"+-{t['shift']} px"),
        (
            "interior failing",
            f"{n['interior_failing']} of {n['interior_pixels']} px "
            f"({100 * n['interior_share']:.3f}%)",
            f"allowed {100 * t['outlier_share']:.3f}%",
        ),
        ("largest one-way area", f"{n['largest_area']} px", f"fails at {t['area_pixels']}"),
        (
            "edge pixels one way",
            f"{n['edge_brighter']} brighter / {n['edge_darker']} darker",
            f"fails at {t['oneway_pixels']}",
        ),
        ("largest blob", f"{n['largest_blob']} px", f"fails at {t['blob_pixels']}"),
        ("edge pixels (tolerated)", f"{n['edge_pixels']} ({n['tolerated_edge_pixels']})", ""),
        ("displacement direction", f"{tuple(n['direction'])}", ""),
    ]
    body = "".join(
        f'<tr><th>{_e(k)}</th><td class="n">{_e(v)}</td><td>{_e(lim)}</td></tr>'
        for k, v, lim in rows
    )
    return f'<table class="numbers">{body}</table>'


def _score(o: Outcome) -> str:
    s = o.extra.get("score")
    return "" if s is None else f"{float(s):.2f}"


def _short(text: str, n: int = 120) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def _e(text: object) -> str:
    """Escaped for HTML, and printable UTF-8 (a name's undecodable bytes as `\\udcXX`)."""
    from viewer.files import describe

    return html.escape(describe(str(text)), quote=True)
