"""The HTML report of `viewer compare DIR_A DIR_B --html` (viewer/checking/report.py): written
worst first and self-contained, then opened in headless Chromium (Debian's `chromium`, driven
by playwright) to check what a person sees: the order, every image decoded at its size, the
numbers, and the same after the report is moved away from the folders it was made from."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import folder_pairs
import pytest

from viewer.checking.report import assets_folder, worst_first
from viewer.jobs import Outcome

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def viewer(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args], capture_output=True, text=True, timeout=300
    )


@pytest.fixture
def report(tmp_path) -> tuple[Path, dict]:
    a, b = folder_pairs.make(tmp_path)
    out = tmp_path / "ci" / "report.html"
    out.parent.mkdir()
    r = viewer("compare", str(a), str(b), "--html", str(out), "--json", "--workers", "2")
    assert r.returncode == 1, r.stderr
    return out, json.loads(r.stdout)


def test_worst_first_orders_errors_then_differences_by_score():
    outs = [
        Outcome("a", "a", status="ok", extra={"path": "a", "score": 0.5}),
        Outcome("b", "b", status="differ", extra={"path": "b", "score": 2.0}),
        Outcome("c", "", status="error", extra={"path": "c"}),
        Outcome("d", "d", status="differ", extra={"path": "d", "score": 9.0}),
        Outcome("e", "e", status="ok", extra={"path": "e", "score": 0.9}),
    ]
    assert [o.input for o in worst_first(outs)] == ["c", "d", "b", "e", "a"]


def test_the_report_is_self_contained(report):
    html_path, doc = report
    text = html_path.read_text(encoding="utf-8")
    assets = assets_folder(html_path)
    assert assets.name == "report_files" and assets.is_dir()
    sources = re.findall(r'src="([^"]+)"', text)
    assert sources and all(s.startswith("report_files/") for s in sources)
    assert "http://" not in text and "https://" not in text and "<script" not in text
    for s in sources:
        assert (html_path.parent / s).is_file(), s
    # Every pair compared has its two images and an overlay; a one-sided file its one side.
    for kind in ("expected", "actual", "overlay"):
        assert (assets / kind / "sub/deep/darker.png").is_file()
    assert (assets / "expected" / "gone.png").is_file()
    assert not (assets / "actual" / "gone.png").exists()
    assert len(re.findall(r'<section class="pair', text)) == len(doc["items"]) == 8


@pytest.mark.skipif(CHROMIUM is None, reason="no chromium on PATH (apt-get install chromium)")
def test_chromium_shows_the_pairs_worst_first(report, tmp_path):
    pytest.importorskip("playwright", reason="the test extra: pip install 'viewer[test]'")
    from playwright.sync_api import sync_playwright

    html_path, doc = report
    moved = tmp_path / "artifact"  # as a CI artifact: the report and its folder, nothing else
    moved.mkdir()
    shutil.copy(html_path, moved / "report.html")
    shutil.copytree(assets_folder(html_path), moved / "report_files")
    shutil.rmtree(tmp_path / "A")
    shutil.rmtree(tmp_path / "B")
    by = {it["path"]: it for it in doc["items"]}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000})
            page.goto((moved / "report.html").as_uri())
            page.wait_for_load_state("load")
            assert page.title() == "viewer compare: 2 different, 4 errors, 2 same of 8"
            sections = page.locator("section.pair")
            assert sections.count() == 8
            shown = sections.evaluate_all(
                "els => els.map(e => [e.dataset.path, e.dataset.status, e.dataset.score])"
            )
            statuses = [s for _, s, _ in shown]
            assert statuses == ["error"] * 4 + ["differ"] * 2 + ["ok"] * 2
            differ = [(path, float(score)) for path, status, score in shown if status == "differ"]
            assert [s for _, s in differ] == sorted((s for _, s in differ), reverse=True)
            assert {path for path, _ in differ} == {"blob.png", "sub/deep/darker.png"}
            assert differ[0][1] == pytest.approx(by[differ[0][0]]["score"], abs=0.01)
            # The worst differing pair: its three pictures decoded at the images' size, its
            # reason and its numbers on the page.
            worst = page.locator(f'section.pair[data-path="{differ[0][0]}"]')
            worst.scroll_into_view_if_needed()
            for kind in ("expected", "actual", "overlay"):
                img = worst.locator(f"img.{kind}")
                img.wait_for(state="visible")
                page.wait_for_function("img => img.complete && img.naturalWidth > 0",
                                       arg=img.element_handle())  # fmt: skip
                assert img.evaluate("i => [i.naturalWidth, i.naturalHeight]") == [80, 60]
            assert by[differ[0][0]]["error"][:40] in worst.locator("p.reason").inner_text()
            numbers = worst.locator("table.numbers").inner_text()
            assert f"{by[differ[0][0]]['numbers']['largest_blob']} px" in numbers
            # A file on one side only: its one picture, and 'no actual' for the other.
            gone = page.locator('section.pair[data-path="gone.png"]')
            assert "only in" in gone.inner_text() and "no actual" in gone.inner_text()
            # The pairs that pass are folded in the index, linked to their sections.
            assert page.locator("details.same summary").inner_text() == "2 the same"
            link = page.locator("details.same a").first.get_attribute("href")
            assert page.locator(f"section{link}").get_attribute("data-status") == "ok"
        finally:
            browser.close()
