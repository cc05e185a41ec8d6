"""`viewer compare`: tell a benign difference from a regression (numpy + pillow only).

No single global number separates the two (a half-pixel camera jitter moves RMS more than a
shininess change does), so edges and interiors are judged apart:

1. Edges: pixels where either image jumps by more than `edge_level` to a 4-neighbour,
   dilated by `edge_radius`. Drivers disagree there (silhouettes, depth edges): tolerated.
2. Interior rule, shift-tolerant: a pixel of one image may take any value between the other
   image's values over the 2x2 block towards one global direction (one of 8, or none, the
   one that explains the most pixels at `area_level`): that is what any displacement of up
   to 1 px does, sub-pixel or whole, at gradients and at steps. A change of shading is no
   displacement. The outer `shift` px ring is tolerated (a shift brings in unknown content).
   a) Coherent area, signed: the residue above the range (actual brighter) and below it
      (actual darker) are labelled apart; a 4-connected same-signed area of `area_pixels`
      or more, each pixel more than `area_level` outside, is a shading regression. A
      regression moves a region one way (kd -0.05 darkens it, n +25% darkens a highlight's
      rim); what a displacement leaves unexplained alternates in sign, so it stays small.
   b) Scattered outliers: more than `outlier_share` of the interior further than
      `interior_level` outside the range.
3. One-way edge rule: the edge zone is tolerated pixel by pixel, but a displacement moves
   content both ways there (a silhouette advances on one side and retreats on the other, a
   thin highlight shifts), so what the 2x2 range leaves unexplained comes in both signs. A
   coefficient change (kd -0.05 darkening lit rims, n +25% narrowing highlights on thin
   tubes) moves every changed edge pixel the same way. Fails when `oneway_pixels` or more
   edge pixels lie more than `area_level` outside the range on one side and at most
   `oneway_share` of that number on the other.
   Neither this rule nor the area rule counts pixels on straight horizontal or vertical
   lines of `line_pixels` px or more and at most 2 px thick: a face thinner than a pixel
   along an axis-aligned edge (a box seen square-on, a sheet seen edge-on) appears or
   vanishes along its whole length at once, one way, under a sub-pixel displacement.
4. Blob rule, on edges too: the difference outside the other image's +-`shift` px envelope
   (any direction, per pixel); its 4-connected blobs above `blob_level`, after a 3x3 opening
   that drops the 1-2 px wide lines silhouettes leave, fail at `blob_pixels` or more: a
   geometry regression (a missing cell).

The defaults come from benchmarks/compare_thresholds.py (see docs/compare.md).

Input: `viewer.checking.images` (PNG only, exact, within MAX_SIDE px a side). Every stage
runs on bands of rows (`viewer.checking.masks`), so memory stays near 16 bytes a pixel.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO, cast

import numpy as np

from viewer.checking.differences import (
    QUADRANTS,
    _Blocks,
    _directional,
    _planes,
    shift_tolerant_diff,
    signed_directional,
)
from viewer.checking.images import MAX_PIXELS, _as_image, _matched, load_image
from viewer.checking.masks import (
    _bands,
    _largest,
    axis_lines,
    dilate,
    edge_mask,
    erode,
)
from viewer.errors import ViewerError
from viewer.files import describe


@dataclass(frozen=True)
class Thresholds:
    """The rule's parameters; defaults derived from measurements (docs/compare.md)."""

    shift: int = 1
    edge_level: int = 64
    edge_radius: int = 1
    interior_level: int = 5
    outlier_share: float = 0.005
    area_level: int = 2
    area_pixels: int = 32
    oneway_pixels: int = 32
    oneway_share: float = 0.1
    line_pixels: int = 8
    blob_level: int = 20
    blob_pixels: int = 16


@dataclass
class CompareResult:
    """The numbers the decision was made on, and the decision."""

    width: int
    height: int
    thresholds: Thresholds
    max_diff: int  # plain per-pixel max-channel difference, before shift tolerance
    max_shifted_diff: int
    edge_pixels: int
    tolerated_edge_pixels: int  # edge pixels with d > interior_level
    interior_pixels: int
    interior_failing: int
    interior_share: float
    max_interior_diff: int  # after the best global displacement direction
    direction: tuple[int, int]  # (dy, dx): actual(p) samples expected towards p + t (dy, dx)
    largest_area: int  # largest 4-connected same-signed interior area over area_level
    edge_brighter: int  # edge px over area_level above the range (off axis-aligned lines)
    edge_darker: int  # ... and below it
    largest_blob: int  # largest blob of d > blob_level after the 3x3 opening
    passed: bool
    reason: str
    # Per-pixel maps for write_diff (the judged difference: directional inside, envelope on
    # edges); left out of to_dict().
    diff: np.ndarray | None = field(default=None, repr=False)
    edges: np.ndarray | None = field(default=None, repr=False)
    failing: np.ndarray | None = field(default=None, repr=False)  # and the largest area
    blob: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        d = {k: v for k, v in asdict(self).items() if k not in ("diff", "edges", "failing", "blob")}
        d["thresholds"] = asdict(self.thresholds)
        d["direction"] = list(self.direction)
        return d

    def brief(self) -> str:
        return (
            f"share {100 * self.interior_share:.3f} area {self.largest_area} "
            f"edge +{self.edge_brighter}/-{self.edge_darker} blob {self.largest_blob}"
        )

    def summary(self) -> str:
        """The numbers and the verdict, as lines a person reads."""
        t = self.thresholds
        verdict = "same" if self.passed else "DIFFERENT"
        lines = [
            f"{verdict}: {self.reason}",
            (
                f"  size {self.width}x{self.height}; max difference {self.max_diff} levels, "
                f"{self.max_shifted_diff} outside the +-{t.shift} px envelope"
            ),
            (
                f"  edges: {self.edge_pixels} px (jump > {t.edge_level}, dilated "
                f"{t.edge_radius} px); {self.tolerated_edge_pixels} of them differ by > "
                f"{t.interior_level} (tolerated one by one)"
            ),
            (
                f"  interior: {self.interior_failing} of {self.interior_pixels} px differ by > "
                f"{t.interior_level} levels ({100 * self.interior_share:.3f}%, allowed "
                f"{100 * t.outlier_share:.3f}%) with displacement direction {self.direction}; "
                f"max {self.max_interior_diff}; largest same-signed area over {t.area_level} "
                f"levels {self.largest_area} px (fails at {t.area_pixels})"
            ),
            (
                f"  edge pixels over {t.area_level} levels outside the range: {self.edge_brighter} "
                f"brighter, {self.edge_darker} darker (fails if the larger is >= "
                f"{t.oneway_pixels} and the smaller <= {100 * t.oneway_share:g}% of it)"
            ),
            (
                f"  blobs: largest {self.largest_blob} px of difference > {t.blob_level} levels "
                f"(fails at {t.blob_pixels})"
            ),
        ]
        return "\n".join(lines)


# --------------------------------------------------------------------------- the rule


# name -> (kind, lowest, highest): the allowed values of each threshold (CLI and Python).
LIMITS: dict[str, tuple[type, float, float]] = {
    "shift": (int, 0, 64),
    "edge_level": (int, 0, 255),
    "edge_radius": (int, 0, 64),
    "interior_level": (int, 0, 255),
    "outlier_share": (float, 0.0, 1.0),
    "area_level": (int, 0, 255),
    "area_pixels": (int, 0, MAX_PIXELS),
    "oneway_pixels": (int, 0, MAX_PIXELS),
    "oneway_share": (float, 0.0, 1.0),
    "line_pixels": (int, 0, 64),
    "blob_level": (int, 0, 255),
    "blob_pixels": (int, 0, MAX_PIXELS),
}


def _allowed(name: str) -> str:
    kind, lo, hi = LIMITS[name]
    if kind is int:
        return f"an integer in {int(lo)}..{int(hi)}"
    return f"a number in {lo:g}..{hi:g}"


def _check_threshold(name: str, value: object) -> None:
    kind, lo, hi = LIMITS[name]
    ok = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    num = cast(float, value)  # read as a number only where ok says it is one
    if ok and kind is int:
        ok = float(num).is_integer()
    if not ok or not lo <= num <= hi:  # NaN fails the range test
        raise ViewerError(f"{name} must be {_allowed(name)}, got {value!r}")


def compare(
    expected: np.ndarray | str | Path,
    actual: np.ndarray | str | Path,
    thresholds: Thresholds | None = None,
    **overrides: float,
) -> CompareResult:
    """Judge `actual` against `expected` (arrays or paths). Different sizes: ViewerError.

    Every per-pixel stage runs on bands of rows (with the halo its reach needs, so the numbers
    are those of the whole image at once) and keeps uint8 / bool maps, so memory is about
    16 bytes a pixel however large the image (docs/compare.md, inputs and limits).
    """
    t = thresholds or Thresholds()
    if overrides:
        unknown = set(overrides) - set(asdict(t))
        if unknown:
            raise TypeError(f"unknown thresholds: {', '.join(sorted(unknown))}")
        t = Thresholds(**{**asdict(t), **overrides})
    for name, value in asdict(t).items():
        _check_threshold(name, value)
    t = Thresholds(**{name: LIMITS[name][0](value) for name, value in asdict(t).items()})
    e, a = _matched(_as_image(expected, "expected"), _as_image(actual, "actual"))
    h, w = e.shape[:2]
    k = int(t.shift)
    if k > min(h, w):
        raise ViewerError(f"shift {k} px is larger than the image ({w}x{h})")
    quadrants = QUADRANTS if k > 0 else QUADRANTS[:1]
    level = min(t.interior_level, t.area_level)
    # Pass 1: the envelope difference, edges, the 3x3 opening of blobs, and each direction's
    # count. Reach: the envelope k rows, the opening 2 more, edges 1 + edge_radius.
    d_all = np.empty((h, w), np.uint8)
    edges_all = np.empty((h, w), bool)
    opened_all = np.empty((h, w), bool)
    counts = np.zeros(len(quadrants), np.int64)
    plain = 0
    for r0, r1, s0, s1 in _bands(h, w, max(k + 2, t.edge_radius + 1, 1)):
        ce, ca, c = e[s0:s1], a[s0:s1], slice(r0 - s0, r1 - s0)
        plain = max(plain, int(np.abs(ce[c].astype(np.int16) - ca[c]).max()))
        d = shift_tolerant_diff(ce, ca, k)
        d_all[r0:r1] = d[c]
        big = d > t.blob_level
        opened_all[r0:r1] = (dilate(erode(big, 1), 1) & big)[c]
        del big
        edges = dilate(edge_mask(ce, t.edge_level) | edge_mask(ca, t.edge_level), t.edge_radius)
        edges = edges[c]
        if k > 0:  # a displacement brings in what lies beyond the frame: unknown, tolerated
            rows = np.arange(r0, r1)
            edges[(rows < k) | (rows >= h - k)] = True
            edges[:, :k], edges[:, -k:] = True, True
        edges_all[r0:r1] = edges
        interior = ~edges
        pe, pa = _planes(ce), _planes(ca)
        be, ba = _Blocks(pe), _Blocks(pa)
        for i, q in enumerate(quadrants):
            counts[i] += np.count_nonzero(interior & (_directional(pe, pa, q, be, ba)[c] > level))
        del d, pe, pa, be, ba
    direction = quadrants[int(np.argmin(counts))]  # the first of the fewest, as one pass would
    # Pass 2: in the chosen direction, failing pixels, the judged difference, and the signed
    # residue off axis-aligned lines. Reach: the 2x2 block 1 row, the lines line_pixels - 1.
    diff = np.empty((h, w), np.uint8)
    failing = np.empty((h, w), bool)
    areas = [np.empty((h, w), bool), np.empty((h, w), bool)]
    oneway_all = np.zeros((h, w), bool)
    n_fail = n_int = tolerated = max_int = 0
    oneway_n = [0, 0]
    for r0, r1, s0, s1 in _bands(h, w, max(t.line_pixels - 1, 2) + 1):
        pe, pa, c = _planes(e[s0:s1]), _planes(a[s0:s1]), slice(r0 - s0, r1 - s0)
        be, ba = _Blocks(pe), _Blocks(pa)
        edges = edges_all[s0:s1]
        interior = ~edges
        d_int = _directional(pe, pa, direction, be, ba)[c]
        ic = interior[c]
        f = ic & (d_int > t.interior_level)
        failing[r0:r1] = f
        n_fail += int(np.count_nonzero(f))
        n_int += int(np.count_nonzero(ic))
        if ic.any():
            max_int = max(max_int, int(d_int[ic].max()))
        d = d_all[r0:r1]
        tolerated += int((edges[c] & (d > t.interior_level)).sum())
        diff[r0:r1] = np.where(ic, d_int, d)
        del d_int, f
        for i, sign in enumerate(signed_directional(pe, pa, direction, be, ba)):
            above, support = sign > t.area_level, sign > 0
            m = above & interior
            areas[i][r0:r1] = (m & ~axis_lines(m, t.line_pixels, support=support))[c]
            m = above & edges
            way = (m & ~axis_lines(m, t.line_pixels, support=support))[c]
            oneway_n[i] += int(np.count_nonzero(way))
            oneway_all[r0:r1] |= way
        del pe, pa, be, ba
    share = n_fail / n_int if n_int else 0.0
    area, area_mask = 0, None
    for i in (0, 1):
        n_area, m_area = _largest(areas[i])
        areas[i] = None  # type: ignore[call-overload]  # free it: not read again
        if n_area > area:
            area, area_mask = n_area, m_area
        del m_area
    brighter, darker = oneway_n
    many, few = max(brighter, darker), min(brighter, darker)
    oneway_fail = many >= max(t.oneway_pixels, 1) and few <= t.oneway_share * many
    blob_size, blob = _largest(opened_all)
    del opened_all
    reasons = []
    if blob_size >= t.blob_pixels:
        reasons.append(
            f"a blob of {blob_size} px differs by more than {t.blob_level} levels "
            f"(geometry: fails at {t.blob_pixels} px)"
        )
    if share > t.outlier_share:
        reasons.append(
            f"{100 * share:.3f}% of interior pixels differ by more than "
            f"{t.interior_level} levels (allowed {100 * t.outlier_share:.3f}%)"
        )
    if area >= t.area_pixels:
        reasons.append(
            f"a coherent interior area of {area} px differs by more than "
            f"{t.area_level} levels, all one way (fails at {t.area_pixels} px)"
        )
    if oneway_fail:
        way = "darker" if darker > brighter else "brighter"
        reasons.append(
            f"{many} edge px are {way} by more than {t.area_level} levels and only "
            f"{few} the other way (a displacement moves both ways; fails at "
            f"{t.oneway_pixels} px with at most {100 * t.oneway_share:g}% opposite)"
        )
    passed = not reasons
    if passed:
        reason = (
            f"{n_fail} interior px ({100 * share:.3f}%) differ by more than "
            f"{t.interior_level} levels, largest cluster {area} px, largest blob "
            f"{blob_size} px, edge change {brighter} brighter / {darker} darker: all "
            f"within the limits; {tolerated} edge px tolerated"
        )
    else:
        reason = "; ".join(reasons)
    if area_mask is not None:
        failing |= area_mask
    if oneway_fail:
        failing |= oneway_all
    del oneway_all
    return CompareResult(
        width=w,
        height=h,
        thresholds=t,
        max_diff=plain,
        max_shifted_diff=int(d_all.max()),
        edge_pixels=int(edges_all.sum()),
        tolerated_edge_pixels=tolerated,
        interior_pixels=n_int,
        interior_failing=n_fail,
        interior_share=share,
        max_interior_diff=max_int,
        direction=direction,
        largest_area=area,
        edge_brighter=brighter,
        edge_darker=darker,
        largest_blob=blob_size,
        passed=passed,
        reason=reason,
        diff=diff,
        edges=edges_all,
        failing=failing,
        blob=blob,
    )


# --------------------------------------------------------------------------- the diff picture

DIFF_GAIN = 8
EDGE_COLOR = (255, 200, 0)  # tolerated edge pixel (yellow)
FAIL_COLOR = (255, 0, 0)  # failing interior pixel, area, one-way edge pixel (red)
BLOB_COLOR = (0, 160, 255)  # the largest blob (blue)


def diff_panels(expected: np.ndarray, actual: np.ndarray, result: CompareResult) -> np.ndarray:
    """expected | actual | difference x DIFF_GAIN | overlay, labelled, as one RGB array."""
    from viewer.surfaces.offscreen import side_by_side

    e = _as_image(expected, "expected")[:, :, :3]
    a = _as_image(actual, "actual")[:, :, :3]
    d = result.diff if result.diff is not None else compare(e, a, result.thresholds).diff
    assert d is not None  # compare() always fills its maps
    amp = np.clip(d.astype(np.int32) * DIFF_GAIN, 0, 255).astype(np.uint8)
    amp = np.repeat(amp[:, :, None], 3, axis=2)
    return side_by_side(
        [e, a, amp, overlay(e, d, result)],
        ["expected", "actual", f"difference x{DIFF_GAIN}", "yellow edge, red fail, blue blob"],
    )


def overlay(expected: np.ndarray, diff: np.ndarray, result: CompareResult) -> np.ndarray:
    """The expected picture dimmed, with tolerated edge pixels (yellow), failing pixels (red)
    and the largest blob (blue) marked: the diff picture's last panel and the HTML report's."""
    grey = (expected[:, :, :3].astype(np.float32).mean(axis=2) * 0.35).astype(np.uint8)
    out = np.repeat(grey[:, :, None], 3, axis=2)
    over = diff > result.thresholds.interior_level
    # edges is None only in a CompareResult that compare() did not make: numpy's TypeError
    out[result.edges & over] = EDGE_COLOR  # type: ignore[operator]
    out[result.failing] = FAIL_COLOR
    out[result.blob] = BLOB_COLOR
    return out


def write_diff(
    path: str | Path, expected: np.ndarray, actual: np.ndarray, result: CompareResult
) -> Path:
    """Write the four-panel diff picture a person reads at a glance."""
    from viewer.surfaces.offscreen import write_png

    return write_png(path, diff_panels(expected, actual, result))


# --------------------------------------------------------------------------- CLI hooks


def report_against(
    ref_path: str | Path,
    image: np.ndarray,
    diff: str | Path | None = None,
    out: TextIO | None = None,
) -> int:
    """`viewer shot --reference`: compare a fresh render with REF; 0 same, 1 different."""
    out = out or sys.stdout
    ref = load_image(ref_path)
    if ref.shape[:2] != image.shape[:2]:  # name the file: the user gave no "expected"
        (h, w), (ih, iw) = ref.shape[:2], image.shape[:2]
        raise ViewerError(
            f"--reference {describe(ref_path)}: the reference is {w}x{h}, this render "
            f"{iw}x{ih}; render at --size {w}x{h}, or remove the reference to write it anew"
        )
    result = compare(ref, image)
    print(f"reference {ref_path}: {result.summary()}", file=out)
    if diff:
        write_diff(diff, ref, image, result)
    return 0 if result.passed else 1
