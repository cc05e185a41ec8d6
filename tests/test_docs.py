"""The front door cannot drift: every shell and Python block of README.md and docs/*.md runs
as written, from a copy of the repository's `examples/`, and exits as the text says.

Conventions (stated in docs/README.md):
- A fenced block tagged `sh` or `python` runs; `text`, `toml` and the rest are shown only.
- The blocks of one page run in order in one temporary folder (a later block may read what an
  earlier one wrote), with `examples/` copied there and the installed `viewer` on PATH.
- `<!-- doc-test: exit N -->` on the line before a block: the block must exit with N (default 0).
- `<!-- doc-test: skip WHY -->` skips a block; WHY is one of `display` (needs a screen),
  `cluster`, `network`, or `ci` (CI runs it itself: every line of the block must appear in
  .ci/run, which this test checks).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from datapaths import EXAMPLES, ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(
    r"(?:^ *<!-- doc-test: (?P<mark>[^>]*?) -->\n)?^(?P<indent> *)```(?P<lang>\w*)\n"
    r"(?P<body>.*?)^(?P=indent)```",
    re.M | re.S,
)
SKIPS = {"display", "cluster", "network", "ci"}


def blocks(page: Path) -> list[tuple[int, str, str, str]]:
    """(line, lang, mark, body) of every fenced block; blocks indented in lists included."""
    text = page.read_text(encoding="utf-8")
    out = []
    for m in FENCE.finditer(text):
        line = text[: m.start("lang")].count("\n") + 1
        body = textwrap.dedent(m.group("body"))
        out.append((line, m.group("lang"), (m.group("mark") or "").strip(), body))
    return out


def runnable(page: Path) -> list[tuple[int, str, str, str]]:
    return [b for b in blocks(page) if b[1] in ("sh", "python")]


RUN = [p for p in PAGES if any(not b[2].startswith("skip") for b in runnable(p))]


def test_marks_are_known_and_the_readme_has_runnable_blocks():
    for page in PAGES:
        for line, lang, mark, _body in blocks(page):
            if mark:
                kind, _, arg = mark.partition(" ")
                assert kind in ("skip", "exit"), f"{page.name}:{line}: unknown mark {mark!r}"
                if kind == "skip":
                    assert arg in SKIPS, f"{page.name}:{line}: skip needs one of {sorted(SKIPS)}"
                else:
                    assert arg.isdigit(), f"{page.name}:{line}: exit needs a number"
                assert lang in ("sh", "python"), f"{page.name}:{line}: mark on a {lang!r} block"
    assert len(runnable(ROOT / "README.md")) >= 5


def test_blocks_ci_runs_itself_are_in_ci_run():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for page in PAGES:
        for line, _, mark, body in runnable(page):
            if mark == "skip ci":
                for cmd in body.strip().splitlines():
                    assert cmd.split("  #")[0].strip() in ci, f"{page.name}:{line}: {cmd!r}"


@pytest.mark.gpu
@pytest.mark.slow
@pytest.mark.parametrize("page", RUN, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_block_runs_as_written(page, tmp_path):
    shutil.copytree(EXAMPLES, tmp_path / "examples")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    env.pop("DISPLAY", None)
    ran = 0
    for line, lang, mark, body in runnable(page):
        if mark.startswith("skip"):
            continue
        expected = int(mark.split()[1]) if mark.startswith("exit") else 0
        cmd = (
            ["bash", "-euo", "pipefail", "-c", body]
            if lang == "sh"
            else [sys.executable, "-c", body]
        )
        r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == expected, (
            f"{page.name}:{line}: exit {r.returncode}, the text says {expected}\n{body}\n"
            f"stdout: {r.stdout[-2000:]}\nstderr: {r.stderr[-2000:]}"
        )
        assert "Traceback" not in r.stderr, f"{page.name}:{line}: {r.stderr[-2000:]}"
        ran += 1
    assert ran
    if page.name == "README.md":  # the tour writes under out/ only (.gitignore's /out/)
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == ["examples", "out"], f"the tour wrote beside out/: {left}"
