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
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from viewer.errors import ViewerError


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


# --------------------------------------------------------------------------- image input


def load_image(path: str | Path) -> np.ndarray:
    """PNG (or any image pillow reads) -> (H, W, 3|4) uint8. Unusable input is a ViewerError."""
    from PIL import Image, UnidentifiedImageError

    p = Path(path)
    if not p.exists():
        raise ViewerError(f"{p}: missing: no such file")
    if p.is_dir():
        raise ViewerError(f"{p}: not an image: is a directory")
    try:
        with Image.open(p) as im:
            im.load()
            has_alpha = im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info
            arr = np.asarray(im.convert("RGBA" if has_alpha else "RGB"))
    except (UnidentifiedImageError, SyntaxError, ValueError):
        raise ViewerError(f"{p}: not an image: pillow cannot read it") from None
    except OSError as e:
        raise ViewerError(f"{p}: not an image: {e}") from None
    return np.ascontiguousarray(arr)


def _as_image(x: np.ndarray | str | Path, what: str) -> np.ndarray:
    if isinstance(x, (str, Path)):
        return load_image(x)
    a = np.asarray(x)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.dtype != np.uint8:
        raise ViewerError(
            f"{what}: not an image: expected (H, W, 3|4) uint8, got {a.dtype} {a.shape}"
        )
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ViewerError(f"{what}: not an image: it is empty ({a.shape[1]}x{a.shape[0]})")
    return a


def _matched(e: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if e.shape[:2] != a.shape[:2]:
        raise ViewerError(
            f"different sizes: expected is {e.shape[1]}x{e.shape[0]}, "
            f"actual is {a.shape[1]}x{a.shape[0]}"
        )
    if e.shape[2] != a.shape[2]:  # RGB equals RGBA with opaque alpha

        def opaque(x: np.ndarray) -> np.ndarray:
            return np.concatenate([x, np.full(x.shape[:2] + (1,), 255, np.uint8)], 2)

        e, a = (opaque(e) if e.shape[2] == 3 else e), (opaque(a) if a.shape[2] == 3 else a)
    return e.astype(np.int16), a.astype(np.int16)


# --------------------------------------------------------------------------- pixel operations


def _envelope(planes: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel min and max over each pixel's (2k+1)^2 neighbourhood (edges replicated)."""
    h, w = planes.shape[1:]
    p = np.pad(planes, ((0, 0), (k, k), (k, k)), mode="edge")
    lo, hi = planes.copy(), planes.copy()
    for dy in range(-k, k + 1):
        for dx in range(-k, k + 1):
            view = p[:, k + dy : k + dy + h, k + dx : k + dx + w]
            np.minimum(lo, view, out=lo)
            np.maximum(hi, view, out=hi)
    return lo, hi


def shift_tolerant_diff(e: np.ndarray, a: np.ndarray, shift: int = 1) -> np.ndarray:
    """How far each pixel of one image lies outside the other's +-shift px envelope: (H, W).

    Per channel, the distance of a(p) from [min, max] of e over p's (2 shift + 1)^2
    neighbourhood, and the same the other way; the larger, over channels. Any displacement
    of up to `shift` px, in any direction, scores 0 (used for edges and blobs).
    """
    ce = np.moveaxis(e.astype(np.int16), 2, 0)
    ca = np.moveaxis(a.astype(np.int16), 2, 0)
    d = np.zeros(e.shape[:2], np.int16)
    for x, y in ((ca, ce), (ce, ca)):
        lo, hi = _envelope(y, shift)
        np.maximum(d, np.maximum(x - hi, lo - x).max(axis=0), out=d)
    return np.maximum(d, 0)


QUADRANTS = [(0, 0), (0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]


def _planes(img: np.ndarray) -> np.ndarray:
    """(H, W, C) -> (C, H+2, W+2) int16 with replicated borders: views give 1 px shifts."""
    return np.pad(np.moveaxis(img.astype(np.int16), 2, 0), ((0, 0), (1, 1), (1, 1)), mode="edge")


def _outside_block(x: np.ndarray, y: np.ndarray, qy: int, qx: int) -> np.ndarray:
    """max over channels of the distance of x(p) from y's range over the 2x2 block towards q
    (0 inside the range)."""
    above, below = _signed_outside(x, y, qy, qx)
    return np.maximum(above, below)


def directional_diff(e: np.ndarray, a: np.ndarray, q: tuple[int, int]) -> np.ndarray:
    """Distance of a(p) from e's range over the 2x2 block towards q (and e from a's towards -q).

    If a is e displaced by up to 1 px towards q (a(p) = e(p + t q), 0 <= t <= 1: a camera
    jitter, another rasteriser's sample position), a(p) lies between e's values in that block,
    at smooth gradients and at steps alike, so the score is 0. A change of shading is not a
    displacement and is not absorbed, even where the gradient is steep (a highlight).
    """
    return _directional(_planes(e), _planes(a), q)


def _directional(pe: np.ndarray, pa: np.ndarray, q: tuple[int, int]) -> np.ndarray:
    d = _outside_block(pa, pe, *q)
    np.maximum(d, _outside_block(pe, pa, -q[0], -q[1]), out=d)
    return np.maximum(d, 0, out=d)


def _signed_outside(
    x: np.ndarray, y: np.ndarray, qy: int, qx: int
) -> tuple[np.ndarray, np.ndarray]:
    """(above, below): how far x(p) lies above / below y's range over the 2x2 block towards q,
    max over channels, both >= 0."""
    h, w = x.shape[1] - 2, x.shape[2] - 2

    def at(p: np.ndarray, dy: int, dx: int) -> np.ndarray:
        return p[:, 1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]

    lo = at(y, 0, 0).copy()
    hi = lo.copy()
    for dy, dx in {(qy, 0), (0, qx), (qy, qx)} - {(0, 0)}:
        v = at(y, dy, dx)
        np.minimum(lo, v, out=lo)
        np.maximum(hi, v, out=hi)
    xv = at(x, 0, 0)
    return np.maximum((xv - hi).max(axis=0), 0), np.maximum((lo - xv).max(axis=0), 0)


def signed_directional(
    pe: np.ndarray, pa: np.ndarray, q: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """The directional difference split by sign: (actual brighter, actual darker) per pixel.

    A shading regression moves a region one way (kd -0.05 darkens it, a larger n narrows a
    highlight: darker around it); the residue of a displacement that the 2x2 range does not
    quite absorb alternates in sign along an edge. So coherent areas are measured per sign.
    """
    up1, dn1 = _signed_outside(pa, pe, *q)  # a above / below e's range
    up2, dn2 = _signed_outside(pe, pa, -q[0], -q[1])  # e above / below a's range
    return np.maximum(up1, dn2), np.maximum(dn1, up2)


def edge_mask(img: np.ndarray, level: int) -> np.ndarray:
    """Pixels whose max-channel jump to a 4-neighbour exceeds `level` (both sides marked)."""
    planes = np.moveaxis(img.astype(np.int16), 2, 0)
    h, w = img.shape[:2]
    jx = np.zeros((h, w - 1), bool)
    jy = np.zeros((h - 1, w), bool)
    for c in planes:
        jx |= np.abs(c[:, 1:] - c[:, :-1]) > level
        jy |= np.abs(c[1:] - c[:-1]) > level
    m = np.zeros((h, w), bool)
    m[:, 1:] |= jx
    m[:, :-1] |= jx
    m[1:] |= jy
    m[:-1] |= jy
    return m


def dilate(mask: np.ndarray, r: int = 1) -> np.ndarray:
    """Square (2r+1)^2 dilation."""
    if r <= 0:
        return mask.copy()
    out = mask.copy()
    for _ in range(r):
        m = out.copy()
        m[1:] |= out[:-1]
        m[:-1] |= out[1:]
        rows = m.copy()
        rows[:, 1:] |= m[:, :-1]
        rows[:, :-1] |= m[:, 1:]
        out = rows
    return out


def erode(mask: np.ndarray, r: int = 1) -> np.ndarray:
    """Square (2r+1)^2 erosion; outside the image counts as set (a blob may touch the border)."""
    return ~dilate(~mask, r)


def label(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-connected components: (labels (H, W) int32, 0 = unset, 1..k; sizes (k,) int64).

    Vectorised union-find: every round hooks the larger root of each still-split neighbour
    pair onto the smaller one, then pointer-jumps to the roots, so a 1920x1080 mask takes a
    few dozen numpy passes however long its blobs snake.
    """
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    idx = np.flatnonzero(mask)
    labels = np.zeros(h * w, np.int32)
    if idx.size == 0:
        return labels.reshape(h, w), np.zeros(0, np.int64)
    pos = np.full(h * w, -1, np.int64)
    pos[idx] = np.arange(idx.size)
    ys, xs = np.nonzero(mask[:, :-1] & mask[:, 1:])
    p = ys * w + xs
    u, v = [pos[p]], [pos[p + 1]]
    ys, xs = np.nonzero(mask[:-1] & mask[1:])
    p = ys * w + xs
    u.append(pos[p])
    v.append(pos[p + w])
    u, v = np.concatenate(u), np.concatenate(v)
    parent = np.arange(idx.size)
    while u.size:
        ru, rv = parent[u], parent[v]
        split = ru != rv
        if not split.any():
            break
        u, v, ru, rv = u[split], v[split], ru[split], rv[split]
        parent[np.maximum(ru, rv)] = np.minimum(ru, rv)  # roots only: stays a forest
        while True:
            pp = parent[parent]
            if np.array_equal(pp, parent):
                break
            parent = pp
    _, inverse = np.unique(parent, return_inverse=True)
    labels[idx] = inverse.astype(np.int32) + 1
    return labels.reshape(h, w), np.bincount(inverse).astype(np.int64)


def _in_run(mask: np.ndarray, n: int, axis: int) -> np.ndarray:
    """Pixels of `mask` in a run of at least `n` set pixels along `axis` (boolean window AND,
    then OR back over the window: 2n passes, no per-run work)."""
    m = np.moveaxis(mask, axis, 1)
    w = m.shape[1]
    if n > w:
        return np.zeros(mask.shape, bool)
    starts = m[:, : w - n + 1].copy()
    for k in range(1, n):
        starts &= m[:, k : w - n + 1 + k]
    out = np.zeros(m.shape, bool)
    for k in range(n):
        out[:, k : w - n + 1 + k] |= starts
    return np.moveaxis(out, 1, axis)


def axis_lines(
    mask: np.ndarray, n: int, thickness: int = 2, support: np.ndarray | None = None
) -> np.ndarray:
    """Pixels of `mask` on a straight horizontal or vertical line at least `n` px long and at
    most `thickness` px thick across: a sub-pixel face along an axis-aligned edge.

    Thickness is measured on `support` (a superset of `mask`, default `mask`): a broad, gentle
    change whose pixels over a threshold come out as 1 px stripes is thick in its support.
    """
    mask = np.asarray(mask, bool)
    support = mask if support is None else np.asarray(support, bool) | mask
    out = np.zeros(mask.shape, bool)
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if n <= 0 or not rows.size:
        return out
    # Nothing outside the mask's box is set; the support's thickness needs a margin of it.
    r0, r1 = max(rows[0] - thickness, 0), rows[-1] + thickness + 1
    c0, c1 = max(cols[0] - thickness, 0), cols[-1] + thickness + 1
    m, sup = mask[r0:r1, c0:c1], support[r0:r1, c0:c1]
    along, across = _in_run(m, n, 1), _in_run(m, n, 0)
    thick_along, thick_across = (
        _in_run(sup, thickness + 1, 1) & m,
        _in_run(sup, thickness + 1, 0) & m,
    )
    out[r0:r1, c0:c1] = (along & ~thick_across) | (across & ~thick_along)
    return out


def _largest(mask: np.ndarray) -> tuple[int, np.ndarray]:
    labels, sizes = label(mask)
    if sizes.size == 0:
        return 0, np.zeros(mask.shape, bool)
    k = int(np.argmax(sizes))
    return int(sizes[k]), labels == k + 1


# --------------------------------------------------------------------------- the rule


def compare(
    expected: np.ndarray | str | Path,
    actual: np.ndarray | str | Path,
    thresholds: Thresholds | None = None,
    **overrides: float,
) -> CompareResult:
    """Judge `actual` against `expected` (arrays or paths). Different sizes: ViewerError."""
    t = thresholds or Thresholds()
    if overrides:
        unknown = set(overrides) - set(asdict(t))
        if unknown:
            raise TypeError(f"unknown thresholds: {', '.join(sorted(unknown))}")
        t = Thresholds(**{**asdict(t), **overrides})
    e, a = _matched(_as_image(expected, "expected"), _as_image(actual, "actual"))
    h, w = e.shape[:2]
    plain = int(np.abs(e - a).max()) if e.size else 0
    d = shift_tolerant_diff(e, a, t.shift)
    edges = dilate(edge_mask(e, t.edge_level) | edge_mask(a, t.edge_level), t.edge_radius)
    if t.shift > 0:  # a displacement brings in what lies beyond the frame: unknown, tolerated
        k = t.shift
        edges[:k], edges[-k:], edges[:, :k], edges[:, -k:] = True, True, True, True
    interior = ~edges
    over = d > t.interior_level
    # Interior: one displacement direction for the whole image, the one that explains most.
    best = None
    pe, pa = _planes(e), _planes(a)
    for q in QUADRANTS if t.shift > 0 else QUADRANTS[:1]:
        dq = _directional(pe, pa, q)
        n = int((interior & (dq > min(t.interior_level, t.area_level))).sum())
        if best is None or n < best[0]:
            best = (n, q, dq)
    _, direction, d_int = best
    failing = interior & (d_int > t.interior_level)
    n_int = int(interior.sum())
    n_fail = int(failing.sum())
    share = n_fail / n_int if n_int else 0.0
    pos, neg = signed_directional(pe, pa, direction)
    area, area_mask = 0, np.zeros((h, w), bool)
    for sign in (pos, neg):
        m = (sign > t.area_level) & interior
        n_area, m_area = _largest(m & ~axis_lines(m, t.line_pixels, support=sign > 0))
        if n_area > area:
            area, area_mask = n_area, m_area
    # Edges: one-way change (a displacement moves content both ways).
    oneway = []
    for sign in (pos, neg):
        m = (sign > t.area_level) & edges
        oneway.append(m & ~axis_lines(m, t.line_pixels, support=sign > 0))
    brighter, darker = int(oneway[0].sum()), int(oneway[1].sum())
    many, few = max(brighter, darker), min(brighter, darker)
    oneway_fail = many >= max(t.oneway_pixels, 1) and few <= t.oneway_share * many
    big = d > t.blob_level
    opened = dilate(erode(big, 1), 1) & big
    blob_size, blob = _largest(opened)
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
            f"within the limits; {int((edges & over).sum())} edge px tolerated"
        )
    else:
        reason = "; ".join(reasons)
    return CompareResult(
        width=w,
        height=h,
        thresholds=t,
        max_diff=plain,
        max_shifted_diff=int(d.max()),
        edge_pixels=int(edges.sum()),
        tolerated_edge_pixels=int((edges & over).sum()),
        interior_pixels=n_int,
        interior_failing=n_fail,
        interior_share=share,
        max_interior_diff=int(d_int[interior].max()) if n_int else 0,
        direction=direction,
        largest_area=area,
        edge_brighter=brighter,
        edge_darker=darker,
        largest_blob=blob_size,
        passed=passed,
        reason=reason,
        diff=np.where(interior, d_int, d),
        edges=edges,
        failing=failing | area_mask | (oneway[0] | oneway[1] if oneway_fail else False),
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
    amp = np.clip(d.astype(np.int32) * DIFF_GAIN, 0, 255).astype(np.uint8)
    amp = np.repeat(amp[:, :, None], 3, axis=2)
    grey = (e.astype(np.float32).mean(axis=2) * 0.35).astype(np.uint8)
    overlay = np.repeat(grey[:, :, None], 3, axis=2)
    over = d > result.thresholds.interior_level
    overlay[result.edges & over] = EDGE_COLOR
    overlay[result.failing] = FAIL_COLOR
    overlay[result.blob] = BLOB_COLOR
    return side_by_side(
        [e, a, amp, overlay],
        ["expected", "actual", f"difference x{DIFF_GAIN}", "yellow edge, red fail, blue blob"],
    )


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
    result = compare(ref, image)
    print(f"reference {ref_path}: {result.summary()}", file=out)
    if diff:
        write_diff(diff, ref, image, result)
    return 0 if result.passed else 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    t = Thresholds()
    p.add_argument("expected", metavar="EXPECTED.png")
    p.add_argument("actual", metavar="ACTUAL.png")
    p.add_argument(
        "--diff",
        metavar="DIFF.png",
        help="write expected | actual | amplified difference | overlay",
    )
    p.add_argument("--json", action="store_true", help="print the numbers as JSON")
    for name, help_ in (
        ("shift", "shift tolerance in px"),
        ("edge_level", "neighbour jump (levels) that marks an edge"),
        ("edge_radius", "edge mask dilation in px"),
        ("interior_level", "interior tolerance in levels"),
        ("outlier_share", "allowed share of failing interior pixels"),
        ("area_level", "level of the signed coherent-area test"),
        ("area_pixels", "a same-signed interior area this large fails"),
        ("oneway_pixels", "this many edge pixels changed one way fail"),
        ("oneway_share", "... when at most this share of that changed the other way"),
        ("line_pixels", "axis-aligned lines (<= 2 px thick) this long are not counted"),
        ("blob_level", "a blob's difference level"),
        ("blob_pixels", "a blob this large fails"),
    ):
        default = getattr(t, name)
        p.add_argument(
            "--" + name.replace("_", "-"),
            dest=name,
            type=type(default),
            default=default,
            help=f"{help_} (default {default})",
        )


def run(args: argparse.Namespace) -> int:
    t = Thresholds(**{k: getattr(args, k) for k in asdict(Thresholds())})
    e, a = load_image(args.expected), load_image(args.actual)
    result = compare(e, a, t)
    if args.diff:
        write_diff(args.diff, e, a, result)
    if args.json:
        print(json.dumps(result.to_dict(), indent=2))
    else:
        print(result.summary())
    return 0 if result.passed else 1
