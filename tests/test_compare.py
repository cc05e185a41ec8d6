"""viewer.compare: the rule on synthetic images with known answers, the CLI's exit codes, and
the benign variants / regressions of benchmarks/compare_thresholds.py on three scenes."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from datapaths import ROOT
from PIL import Image

from viewer.checking.compare import Thresholds, compare
from viewer.checking.differences import directional_diff, shift_tolerant_diff
from viewer.checking.images import load_image
from viewer.checking.masks import axis_lines, label
from viewer.errors import ViewerError
from viewer.surfaces.offscreen import LABEL_HEIGHT

pytest_plugins = ["pytester"]


def _bfs_sizes(mask: np.ndarray) -> list[int]:
    """Component sizes by a plain breadth-first search: the independent reference for label."""
    seen = np.zeros_like(mask, bool)
    sizes = []
    h, w = mask.shape
    for y0, x0 in zip(*np.nonzero(mask), strict=True):
        if seen[y0, x0]:
            continue
        seen[y0, x0] = True
        queue, n = deque([(y0, x0)]), 0
        while queue:
            y, x = queue.popleft()
            n += 1
            for yy, xx in ((y + 1, x), (y - 1, x), (y, x + 1), (y, x - 1)):
                if 0 <= yy < h and 0 <= xx < w and mask[yy, xx] and not seen[yy, xx]:
                    seen[yy, xx] = True
                    queue.append((yy, xx))
        sizes.append(n)
    return sorted(sizes)


def _write(path: Path, img: np.ndarray) -> Path:
    Image.fromarray(img).save(path)
    return path


def _viewer(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )


def _ramp(h: int = 60, w: int = 80, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    """A smooth shaded disc on black sampled at pixel centres offset by (dx, dy)."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    x, y = x + 0.5 - dx, y + 0.5 - dy
    r2 = ((x - w / 2) ** 2 + (y - h / 2) ** 2) / (0.4 * h) ** 2
    inside = r2 < 1
    shade = np.where(inside, 40 + 200 * np.sqrt(np.clip(1 - r2, 0, 1)) ** 3, 0)
    img = np.stack([shade, 0.6 * shade, 0.3 * shade], axis=2)
    return np.rint(img).astype(np.uint8)


# --------------------------------------------------------------------------- imports


def test_compare_imports_neither_moderngl_nor_trimesh():
    code = (
        "import sys, viewer.checking.compare, viewer.cli; "
        "bad = [m for m in ('moderngl', 'trimesh', 'glfw') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stdout + r.stderr


# --------------------------------------------------------------------------- labelling


def test_label_known_shapes():
    m = np.zeros((7, 9), bool)
    m[1, 1:4] = True  # a bar of 3
    m[3:6, 6:9] = True  # a 3x3 square
    m[5, 0] = True  # a single pixel
    m[4, 3] = m[5, 4] = True  # diagonal neighbours: two components under 4-connectivity
    labels, sizes = label(m)
    assert sorted(sizes.tolist()) == [1, 1, 1, 3, 9]
    assert labels[m].min() == 1 and (labels[~m] == 0).all()
    assert len(np.unique(labels[3:6, 6:9])) == 1
    assert labels[4, 3] != labels[5, 4]


def test_label_spiral_is_one_component():
    # A long snake defeats plain neighbour-min propagation; union-find must still join it.
    n = 41
    m = np.zeros((n, n), bool)
    y, x, dy, dx, lo, hi = 0, 0, 0, 1, 0, n - 1
    for _ in range(n * n):
        m[y, x] = True
        ny, nx = y + 2 * dy, x + 2 * dx
        if not (lo <= ny <= hi and lo <= nx <= hi) or m[ny, nx]:
            dy, dx = dx, -dy
            ny, nx = y + 2 * dy, x + 2 * dx
            if not (0 <= ny < n and 0 <= nx < n) or m[ny, nx]:
                break
        m[y + dy, x + dx] = True
        y, x = ny, nx
    _, sizes = label(m)
    assert sizes.tolist() == _bfs_sizes(m) and len(sizes) == 1 and sizes[0] > 700


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_label_matches_bfs_on_random_masks(seed):
    m = np.random.default_rng(seed).random((50, 70)) < 0.55
    _, sizes = label(m)
    assert sorted(sizes.tolist()) == _bfs_sizes(m)


def _run_lengths_by_loops(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, its horizontal and vertical run lengths, by walking each row and column."""
    h, w = mask.shape
    rows, cols = np.zeros((h, w), int), np.zeros((h, w), int)
    for out, m in ((rows, mask), (cols.T, mask.T)):
        for y in range(m.shape[0]):
            x = 0
            while x < m.shape[1]:
                end = x
                while end < m.shape[1] and m[y, end]:
                    end += 1
                out[y, x:end] = end - x
                x = max(end, x + 1)
    return rows, cols


@pytest.mark.parametrize("seed", range(4))
def test_axis_lines_match_run_lengths_walked_by_loops(seed):
    rng = np.random.default_rng(seed)
    for _ in range(60):
        h, w = rng.integers(1, 30, 2)
        mask = rng.random((h, w)) < rng.uniform(0.1, 0.95)
        n = int(rng.integers(1, 12))
        rows, cols = _run_lengths_by_loops(mask)
        expected = ((rows >= n) & (cols <= 2)) | ((cols >= n) & (rows <= 2))
        assert np.array_equal(axis_lines(mask, n), expected)


def test_label_empty_and_full():
    assert label(np.zeros((4, 5), bool))[1].size == 0
    assert label(np.ones((4, 5), bool))[1].tolist() == [20]


# --------------------------------------------------------------------------- shift tolerance


def test_whole_pixel_shift_scores_zero_in_the_envelope():
    img = np.random.default_rng(3).integers(0, 256, (30, 40, 3)).astype(np.uint8)
    moved = np.roll(img, 1, axis=1)
    d = shift_tolerant_diff(img, moved, 1)
    assert d[:, 1:-1].max() == 0  # away from the wrapped column
    assert shift_tolerant_diff(img, np.roll(img, 2, axis=1), 1)[:, 2:-2].max() > 50


def test_sub_pixel_shift_passes_and_a_level_change_fails():
    e = _ramp()
    a = _ramp(dx=0.3, dy=0.2)
    assert np.abs(e.astype(int) - a).max() > 20  # a plain difference sees a lot
    res = compare(e, a)
    assert res.passed, res.summary()
    assert res.direction == (-1, -1)  # a(p) samples e up and to the left: moved right, down
    # The directional test gives exactly 0 for a displacement along its direction...
    assert directional_diff(e, a, (-1, -1))[5:-5, 5:-5].max() <= 1
    # ...while a 9-level change of a 12x12 patch (not a displacement) fails as an area.
    b = e.copy()
    b[20:32, 30:42] = np.clip(b[20:32, 30:42].astype(int) - 9, 0, 255)
    res = compare(e, b)
    assert not res.passed and res.largest_area >= 60 and res.max_interior_diff == 9


def test_coherent_area_is_measured_per_sign():
    e = np.full((60, 80, 3), 120, np.uint8)  # flat: no displacement explains a change
    same = e.astype(int)
    same[20:30, 30:40] -= 3  # 3 levels: below interior_level, above area_level, one sign
    res = compare(e, np.clip(same, 0, 255).astype(np.uint8))
    assert not res.passed and res.largest_area == 100 and res.interior_failing == 0
    mixed = e.astype(int)
    yy, xx = np.mgrid[20:30, 30:40]
    mixed[20:30, 30:40] += np.where((yy + xx) % 2 == 0, 3, -3)[:, :, None]  # +- pairs
    res = compare(e, np.clip(mixed, 0, 255).astype(np.uint8))
    assert res.passed and res.largest_area == 1, res.summary()


def test_gentle_gradient_shift_is_absorbed_at_the_area_level():
    # 8 levels/px: a half-pixel shift moves every pixel by 4 levels, one sign, over the whole
    # image; no pixel exceeds interior_level, so the displacement direction must be chosen at
    # area_level or the whole image becomes one "coherent area".
    x = np.arange(28, dtype=float)[None, :].repeat(40, axis=0)

    def img(dx: float) -> np.ndarray:
        return np.repeat(np.rint(20 + 8 * (x + dx))[:, :, None], 3, 2).astype(np.uint8)

    res = compare(img(0.0), img(0.5))
    assert res.passed and res.direction[1] == 1 and res.max_diff == 4, res.summary()
    assert compare(img(0.0), img(0.5), area_level=5).largest_area == 0


def _rimmed_disc(
    h: int = 90, w: int = 120, dx: float = 0.0, dy: float = 0.0, rim_gain: float = 1.0
) -> np.ndarray:
    """A dark disc on light grey whose outer 2 px carry a steep lit rim (a back-lit tube's
    silhouette), sampled at pixel centres offset by (dx, dy): every rim pixel is edge zone."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    r = np.hypot(x + 0.5 - dx - w / 2, y + 0.5 - dy - h / 2)
    R = 0.4 * h
    t = np.clip((r - (R - 2.0)) / 2.0, 0, 1)  # 0 inside, 1 at the silhouette
    rim = np.where(t > 0, 60 + 150 * t**2, 20) * rim_gain
    shade = np.where(r < R, rim, 230)
    img = np.stack(
        [shade, np.where(r < R, 0.5 * shade, shade), np.where(r < R, 0.4 * shade, shade)], axis=2
    )
    return np.rint(img).astype(np.uint8)


def test_one_way_change_of_thin_rims_fails_and_their_displacement_passes():
    e = _rimmed_disc()
    moved = compare(e, _rimmed_disc(dx=0.25, dy=0.1))
    assert moved.passed, moved.summary()
    assert moved.edge_brighter > 0 and moved.edge_darker > 0  # a displacement: both ways
    # The rim 5% darker (kd -0.05 on a back-lit silhouette): all in the tolerated edge zone,
    # no interior area, no blob; only its one-way direction gives it away.
    dim = compare(e, _rimmed_disc(rim_gain=0.95))
    assert not dim.passed and "edge px are darker" in dim.reason, dim.summary()
    assert dim.largest_area < dim.thresholds.area_pixels and dim.largest_blob == 0
    assert dim.edge_brighter == 0 and dim.edge_darker >= dim.thresholds.oneway_pixels
    assert compare(e, _rimmed_disc(rim_gain=0.95), oneway_share=0.0, oneway_pixels=10**6).passed


def test_axis_aligned_sub_pixel_face_appearing_is_not_one_way():
    # A box seen square-on: after a quarter-pixel move its grazing side face, thinner than a
    # pixel, is sampled along the whole vertical silhouette at once, all one way.
    e = np.full((120, 100, 3), 255, np.uint8)
    e[10:110, 40:70] = (120, 60, 40)  # the front face
    a = e.copy()
    a[10:110, 39] = (60, 30, 20)  # the side face's column appears
    res = compare(e, a)
    assert res.passed, res.summary()
    assert res.edge_darker == 0 and res.largest_blob == 0
    counted = compare(e, a, line_pixels=0)  # counted, the column would fail as one-way
    assert not counted.passed and counted.edge_darker == 100, counted.summary()


def test_gentle_change_on_an_axis_gradient_is_an_area_not_lines():
    # A vertical gradient of 0.3 levels/row darkened by 3 levels over a soft window: after
    # rounding, the pixels more than area_level outside come out as 1 px horizontal stripes,
    # but the change under them is one broad area (measured on the support, > 0 levels).
    y, x = np.mgrid[0:200, 0:300].astype(float)
    window = (
        np.clip((x - 40) / 30, 0, 1)
        * np.clip((260 - x) / 30, 0, 1)
        * np.clip((y - 20) / 20, 0, 1)
        * np.clip((180 - y) / 20, 0, 1)
    )
    v = 60 + 0.3 * y

    def grey(z: np.ndarray) -> np.ndarray:
        return np.repeat(np.rint(z)[:, :, None], 3, 2).astype(np.uint8)

    res = compare(grey(v), grey(v - 3.0 * window))
    assert not res.passed and res.largest_area >= res.thresholds.area_pixels, res.summary()
    stripes = np.zeros((9, 40), bool)
    stripes[::2, 5:35] = True  # thin lines with nothing between them
    assert axis_lines(stripes, 8).sum() == 5 * 30
    assert axis_lines(stripes, 8, support=np.ones_like(stripes)).sum() == 0


def test_single_outliers_pass_and_a_hole_fails_as_a_blob():
    e = _ramp()
    a = e.copy()
    a[10, 10] = 255  # one bad pixel: tolerated
    assert compare(e, a).passed
    a[25:31, 36:42] = 0  # a 6x6 hole of large difference
    res = compare(e, a)
    assert not res.passed and res.largest_blob == 36
    assert "blob" in res.reason


def test_thresholds_are_parameters():
    e = _ramp()
    b = e.copy()
    b[20:32, 30:42] -= 9
    assert not compare(e, b).passed
    assert not compare(e, b, interior_level=9).passed  # still a coherent area above area_level
    assert compare(e, b, interior_level=9, area_level=9).passed
    assert compare(e, b, Thresholds(interior_level=9, area_level=9)).passed
    with pytest.raises(TypeError):
        compare(e, b, nonsense=1)


def test_size_mismatch_and_unusable_input(tmp_path):
    with pytest.raises(ViewerError, match="different sizes"):
        compare(np.zeros((4, 5, 3), np.uint8), np.zeros((5, 4, 3), np.uint8))
    with pytest.raises(ViewerError, match="missing"):
        load_image(tmp_path / "nope.png")
    (tmp_path / "t.png").write_text("not a png")
    with pytest.raises(ViewerError, match="not an image"):
        load_image(tmp_path / "t.png")
    with pytest.raises(ViewerError, match="not an image: it is empty"):
        compare(np.zeros((0, 0, 3), np.uint8), np.zeros((0, 0, 3), np.uint8))


def test_rgb_equals_opaque_rgba():
    e = _ramp()
    a = np.concatenate([e, np.full(e.shape[:2] + (1,), 255, np.uint8)], axis=2)
    assert compare(e, a).max_diff == 0


def test_to_dict_is_json():
    d = json.loads(json.dumps(compare(_ramp(), _ramp()).to_dict()))
    assert d["passed"] is True and d["max_diff"] == 0 and d["thresholds"]["interior_level"] >= 1


# --------------------------------------------------------------------------- CLI


def test_cli_exit_codes(tmp_path):
    e = _write(tmp_path / "e.png", _ramp())
    same = _write(tmp_path / "same.png", _ramp(dx=0.25))
    b = _ramp()
    b[20:32, 30:42] -= 10
    diff = _write(tmp_path / "b.png", b)
    r = _viewer("compare", str(e), str(same))
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.startswith("same:") and "interior" in r.stdout
    r = _viewer("compare", str(e), str(diff))
    assert r.returncode == 1 and r.stdout.startswith("DIFFERENT:") and "coherent" in r.stdout
    r = _viewer("compare", str(e), str(tmp_path / "missing.png"))
    assert r.returncode == 2 and "missing" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "junk.png").write_bytes(b"\x89PNG junk")
    r = _viewer("compare", str(e), str(tmp_path / "junk.png"))
    assert r.returncode == 2 and "not an image" in r.stderr and "junk.png" in r.stderr
    small = _write(tmp_path / "small.png", _ramp(30, 40))
    r = _viewer("compare", str(e), str(small))
    assert r.returncode == 2 and "different sizes" in r.stderr and len(r.stderr.splitlines()) == 1


def test_cli_json_and_diff_picture(tmp_path):
    e = _ramp()
    b = e.copy()
    b[20:32, 30:42] -= 10
    b[5:11, 5:11] = 255
    pe, pb = _write(tmp_path / "e.png", e), _write(tmp_path / "b.png", b)
    out = tmp_path / "diff.png"
    r = _viewer("compare", str(pe), str(pb), "--json", "--diff", str(out))
    assert r.returncode == 1, r.stderr
    d = json.loads(r.stdout)
    assert d["passed"] is False and d["largest_area"] >= 100 and d["largest_blob"] == 36
    pic = np.asarray(Image.open(out).convert("RGB"))
    h, w = e.shape[:2]
    assert pic.shape == (h + LABEL_HEIGHT, 4 * w, 3)
    assert np.array_equal(pic[:h, :w], e) and np.array_equal(pic[:h, w : 2 * w], b)
    amp = pic[:h, 2 * w : 3 * w]
    assert amp[25, 35].max() >= 4 * 8 and amp[50, 5].max() == 0
    overlay = pic[:h, 3 * w :]
    assert tuple(overlay[25, 35]) == (255, 0, 0)  # failing interior
    assert tuple(overlay[7, 7]) == (0, 160, 255)  # the blob


@pytest.mark.gpu
def test_shot_reference_missing_writes_it_and_exits_1(tmp_path):
    ref, out = tmp_path / "ref.png", tmp_path / "out.png"
    args = ["shot", "-o", str(out), "--size", "160x120", "--samples", "0", "--reference", str(ref)]
    r = _viewer(*args)
    assert r.returncode == 1, r.stderr
    assert ref.exists() and "did not exist" in r.stderr
    assert np.array_equal(np.asarray(Image.open(ref)), np.asarray(Image.open(out)))
    r = _viewer(*args, "--diff", str(tmp_path / "d.png"))
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "d.png").exists()
    r = _viewer(
        "shot",
        "-o",
        str(out),
        "--size",
        "160x120",
        "--samples",
        "0",
        "--shading",
        "flat",
        "--reference",
        str(ref),
    )
    assert r.returncode == 1 and "DIFFERENT" in r.stdout


# --------------------------------------------------------------------------- variants


def _bench():
    spec = importlib.util.spec_from_file_location(
        "compare_thresholds", ROOT / "benchmarks" / "compare_thresholds.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


BLUE_CYLINDER = {"orbit": (0, 25), "background": (0.1, 0.2, 0.5)}  # held-out set 1, MSAA 4


@pytest.mark.parametrize(
    "scene,size,samples,setup",
    [
        ("knot-close", (320, 240), 0, None),
        ("icosphere", (240, 180), 0, None),
        ("bunny", (320, 240), 0, None),
        ("prim:cylinder", (400, 300), 4, BLUE_CYLINDER),
    ],
)
def test_benign_variants_pass_and_regressions_fail(renderer, tmp_path, scene, size, samples, setup):
    bench = _bench()
    seen = {}
    for name, kind, e, a in bench.variants(
        renderer, scene, size, tmp_path, samples=samples, setup=setup
    ):
        res = compare(e, a)
        seen[name] = res
        assert res.passed == (kind == "benign"), f"{scene} {name}: {res.summary()}"
    expected = set(bench.BENIGN) | set(bench.REGRESSIONS)
    if scene == "bunny":  # no bunny cell covers dozens of pixels at 320x240
        expected.discard("missing triangle")
    assert set(seen) == expected
    # The variants are what they claim: benign ones differ (except the exact re-renders)...
    assert seen["1/4 px pan"].max_diff > 20 and seen["+-1 LSB noise"].max_diff == 1
    # ...and each regression changes a coherent area a person sees.
    for name in bench.REGRESSIONS:
        if name in seen:
            r = seen[name]
            assert r.largest_area >= 24 or r.largest_blob >= 16, name


# --------------------------------------------------------------------------- pytest plugin

PLUGIN_TEST = """
import os
import numpy as np

def test_picture(assert_matches_golden):
    assert_matches_golden(np.load(os.environ["GOLDEN_TEST_IMAGE"]), "picture")
"""


def _pytest(pytester, image: np.ndarray, *args: str):
    """Run the inner test session in-process (pytester): the same interpreter and plugin."""
    np.save(pytester.path / "img.npy", image)
    return pytester.runpytest_inprocess("-q", "-p", "no:cacheprovider", *args)


def test_plugin_update_alternates_and_artifacts(pytester, monkeypatch):
    tmp_path = pytester.path
    monkeypatch.setenv("GOLDEN_TEST_IMAGE", str(tmp_path / "img.npy"))
    (tmp_path / "test_picture.py").write_text(PLUGIN_TEST)
    img = _ramp()
    golden, arts = tmp_path / "golden", tmp_path / "test-artifacts"
    r = _pytest(pytester, img)  # no golden yet: fails and leaves the render for CI
    assert r.ret == 1 and "--update-goldens" in r.stdout.str()
    assert (arts / "picture-actual.png").exists() and not golden.exists()
    r = _pytest(pytester, img, "--update-goldens")
    assert r.ret == 0, r.stdout.str()
    assert np.array_equal(load_image(golden / "picture.png"), img)
    other = img.copy()
    other[20:32, 30:42] -= 10  # a regression
    r = _pytest(pytester, other, "--golden-artifacts", "kept")
    assert r.ret == 1 and "coherent interior area" in r.stdout.str()
    for kind in ("actual", "expected", "diff"):
        assert (tmp_path / "kept" / f"picture-{kind}.png").exists(), kind
    assert load_image(tmp_path / "kept" / "picture-diff.png").shape[1] == 4 * img.shape[1]
    # an alternate baseline (another driver's rendering) makes it pass; the primary is kept
    Image.fromarray(other).save(golden / "picture_1.png")
    assert _pytest(pytester, other).ret == 0
    # --update-goldens rewrites the primary when no baseline matches
    third = img.copy()
    third[5:20, 5:20] = 255
    assert _pytest(pytester, third).ret == 1
    assert _pytest(pytester, third, "--update-goldens").ret == 0
    assert np.array_equal(load_image(golden / "picture.png"), third)
