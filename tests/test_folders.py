"""`viewer compare DIR_A DIR_B` (viewer/checking/folders.py): pairs by relative path, files on
one side only reported as errors, one summary, the verdicts those of compare() pair by pair,
--workers giving the same answer, --diff writing pictures of differing pairs only. No GL."""

from __future__ import annotations

import json
import subprocess
import sys

import folder_pairs
import pytest

from viewer.checking import folders
from viewer.checking.compare import compare
from viewer.checking.images import load_image


def viewer(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args], capture_output=True, text=True, timeout=300
    )


@pytest.fixture
def pair_folders(tmp_path):
    return folder_pairs.make(tmp_path)


def test_pngs_are_listed_by_relative_path(pair_folders):
    a, b = pair_folders
    assert folders.pngs(a) == {
        "same.png",
        "sub/shifted.png",
        "sub/deep/darker.png",
        "blob.png",
        "gone.png",
        "sizes.png",
        "broken.png",
    }
    assert "sub/new.png" in folders.pngs(b) and "gone.png" not in folders.pngs(b)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_every_pair_judged_by_the_rule_and_one_summary(pair_folders, workers):
    a, b = pair_folders
    r = viewer("compare", str(a), str(b), "--json", "--workers", workers)
    assert r.returncode == 1, r.stderr
    doc = json.loads(r.stdout)
    assert doc["schema"] == "viewer-batch/1" and doc["command"] == "compare"
    got = {it["path"]: it["status"] for it in doc["items"]}
    assert got == folder_pairs.EXPECTED
    assert doc["only_in_expected"] == ["gone.png"] and doc["only_in_actual"] == ["sub/new.png"]
    assert doc["counts"] == {"ok": 2, "differ": 2, "error": 4, "skipped": 0}
    by = {it["path"]: it for it in doc["items"]}
    assert by["same.png"]["identical"] and by["same.png"]["score"] == 0  # ended early
    assert "numbers" not in by["same.png"]
    for rel in ("sub/shifted.png", "sub/deep/darker.png", "blob.png"):
        truth = compare(load_image(a / rel), load_image(b / rel))  # the rule, pair by pair
        assert by[rel]["numbers"] == json.loads(json.dumps(truth.to_dict()))
        assert (by[rel]["status"] == "ok") == truth.passed
        assert (by[rel]["score"] >= 1) == (not truth.passed)
    assert "different sizes" in by["sizes.png"]["error"] and "80x60" in by["sizes.png"]["error"]
    assert "not an image" in by["broken.png"]["error"]
    assert by["gone.png"]["error"] == f"only in {a}" and by["gone.png"]["output"] == ""
    assert by["sub/new.png"]["error"] == f"only in {b}" and by["sub/new.png"]["input"] == ""
    # stderr: one line per pair that is not the same, and the counts; no traceback.
    assert "DIFFERENT sub/deep/darker.png" in r.stderr and "Traceback" not in r.stderr
    assert "sub/new.png: only in" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("viewer compare: 8 items: 2 ok, 2 differ")


def test_same_folders_exit_0_and_print_only_the_counts(pair_folders):
    a, _ = pair_folders
    (a / "broken.png").unlink()
    r = viewer("compare", str(a), str(a))
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr.startswith("viewer compare: 6 items: 6 ok")


def test_diff_folder_holds_pictures_of_differing_pairs_only(pair_folders, tmp_path):
    a, b = pair_folders
    r = viewer("compare", str(a), str(b), "--diff", str(tmp_path / "d"))
    assert r.returncode == 1
    written = sorted(p.relative_to(tmp_path / "d").as_posix() for p in (tmp_path / "d").rglob("*"))
    assert written == ["blob.png", "sub", "sub/deep", "sub/deep/darker.png"]


def test_score_is_the_worst_rule_over_its_limit():
    t = {
        "blob_pixels": 16,
        "outlier_share": 0.005,
        "area_pixels": 32,
        "oneway_pixels": 32,
        "oneway_share": 0.1,
    }
    n = {"largest_blob": 8, "interior_share": 0.0025, "largest_area": 64, "thresholds": t}
    assert folders.score({**n, "edge_brighter": 0, "edge_darker": 0}) == 2.0  # the area rule
    assert folders.score({**n, "edge_brighter": 96, "edge_darker": 5}) == 3.0  # one-way edges
    assert folders.score({**n, "edge_brighter": 96, "edge_darker": 50}) == 2.0  # both ways: no


@pytest.mark.parametrize(
    "extra, fragment",
    [
        (["{a}/same.png"], "compare takes two files or two folders"),
        (["{b}", "--diff", "{t}/d.png"], "--diff"),
        (["{b}", "--html", "{t}/r.txt"], "must be an .html file"),
        (["{b}", "--html", "{t}/no/r.html"], "does not exist"),
    ],
)
def test_bad_invocations_exit_2(pair_folders, tmp_path, extra, fragment):
    a, b = pair_folders
    r = viewer("compare", str(a), *[e.format(a=a, b=b, t=tmp_path) for e in extra])
    assert r.returncode == 2 and fragment in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_many_item_flags_with_two_files_are_refused(pair_folders):
    a, b = pair_folders
    r = viewer("compare", str(a / "same.png"), str(b / "same.png"), "--workers", "2")
    assert r.returncode == 2 and "--workers: only with two folders" in r.stderr
    r = viewer("compare", str(a / "same.png"), str(b / "same.png"), "--html", "r.html")
    assert r.returncode == 2 and "--html: only with two folders" in r.stderr


def test_folder_compare_imports_neither_moderngl_nor_trimesh(pair_folders):
    a, b = pair_folders
    code = (
        "import sys; from viewer.cli import main; "
        f"rc = main(['compare', {str(a)!r}, {str(b)!r}, '--json']); "
        "bad = [m for m in ('moderngl', 'trimesh', 'glfw') if m in sys.modules]; "
        "sys.exit(10 + len(bad) if bad else rc)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 1, r.stderr  # differences found, and no GL module imported


@pytest.mark.slow
def test_through_a_dask_local_cluster_the_same_verdicts(pair_folders, tmp_path):
    pytest.importorskip("distributed", reason="the dask extra: pip install 'viewer[dask]'")
    a, b = pair_folders
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "compare", "A", "B", "--json", "--dask", "local"],
        capture_output=True, text=True, timeout=300, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 1, r.stderr
    doc = json.loads(r.stdout)
    assert doc["engine"] == "dask" and doc["workers"] == 2
    assert {it["path"]: it["status"] for it in doc["items"]} == folder_pairs.EXPECTED
    assert {it["input"] for it in doc["items"]} >= {"A/same.png", "A/blob.png"}
