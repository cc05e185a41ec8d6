"""`viewer bench` end to end on the smallest sizes (a smoke test: no timing is asserted), and
its frame order: every pair's two sides go first equally often (an order that always ran
ours first cost the first side 1-2%: benchmarks/frame_order.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from PIL import Image

from viewer.checking import bench as B

pytestmark = pytest.mark.gpu


def test_every_pair_goes_first_equally_often_in_each_place():
    runs = [(f"{side}{kind}", None) for kind in ("", "_read", "_orbit") for side in ("o", "b")]
    first = Counter()
    places = Counter()
    for i in range(12):  # two cycles of rotation and swap
        order = [name for name, _ in B._rotated(runs, i)]
        assert sorted(order) == sorted(name for name, _ in runs)
        for j in range(0, 6, 2):
            a, b = order[j], order[j + 1]
            assert a[1:] == b[1:]  # a pair stays together
            first[a] += 1
            places[(a[1:], j)] += 1
    assert all(first[f"o{k}"] == first[f"b{k}"] == 6 for k in ("", "_read", "_orbit"))
    assert len(set(places.values())) == 1  # each kind in each place equally often


def test_the_bench_runs_end_to_end_and_counts_its_targets(tmp_path):
    got = subprocess.run(
        [sys.executable, "-m", "viewer", "bench", "--cells", "1280", "--sizes", "64x48"]
        + ["--cold-size", "64x48", "--rounds", "1", "--repeats", "2", "--formats", "ply"]
        + ["--peers-python", str(tmp_path / "no-python")],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "VIEWER_BENCH_CACHE": str(tmp_path / "cache")},
    )
    assert got.returncode == 0, got.stderr[-2000:]
    out = got.stdout
    assert "targets met:" in out and "scipy" in out
    assert list((tmp_path / "cache").glob("icosphere-1280-ply-trimesh*.ply"))
    for part in ("cold ply", "cold scan", "frame flat", "frame phong", "normals"):
        assert part in out, part


def test_the_floor_draws_with_networkx_and_scipy_hidden(tmp_path):
    mesh = B.icosphere_file(tmp_path, 1280)
    png = tmp_path / "floor.png"
    floor = str(B.BENCH_DIR / "bare_cold.py")
    code = (
        "import runpy, sys; sys.argv = [sys.argv[1]] + sys.argv[2:]; "
        "runpy.run_path(sys.argv[0], run_name='__main__'); "
        "assert sys.modules.get('networkx') is None and sys.modules.get('scipy') is None"
    )
    got = subprocess.run(
        [sys.executable, "-c", code, floor, str(mesh), str(png), "64", "48"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert got.returncode == 0, got.stderr[-2000:]
    img = np.asarray(Image.open(png))
    assert img.shape == (48, 64, 3) and img.max() > 50  # the sphere, lit
