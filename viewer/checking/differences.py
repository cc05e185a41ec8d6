"""Per-pixel differences of two images that a displacement of up to a few px does not raise.

`shift_tolerant_diff`: the distance outside the other image's +-shift px envelope (any
direction; edges and blobs). `directional_diff` / `signed_directional`: the distance outside
the other image's 2x2 block towards one global direction q (the interior), unsigned or split
by sign. Planes are padded (C, H+2, W+2) views, uint8 kept uint8, so a band costs little.
"""

from __future__ import annotations

import numpy as np


def _envelope(planes: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel min and max over each pixel's (2k+1)^2 neighbourhood (edges replicated).

    Separable: the min over the square is the min over columns of the min over rows."""
    h, w = planes.shape[1:]
    p = np.pad(planes, ((0, 0), (k, k), (k, k)), mode="edge")
    lo, hi = p[:, :, k : k + w].copy(), p[:, :, k : k + w].copy()
    for dx in range(-k, k + 1):
        view = p[:, :, k + dx : k + dx + w]
        np.minimum(lo, view, out=lo)
        np.maximum(hi, view, out=hi)
    rlo, rhi = lo, hi
    lo, hi = rlo[:, k : k + h].copy(), rhi[:, k : k + h].copy()
    for dy in range(-k, k + 1):
        np.minimum(lo, rlo[:, k + dy : k + dy + h], out=lo)
        np.maximum(hi, rhi[:, k + dy : k + dy + h], out=hi)
    return lo, hi


def _distance(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(above, below): how far x lies above hi / below lo, per channel, max over channels.

    Exact in x's own dtype (uint8 stays uint8, half the memory traffic of int16): max(x, hi)
    - hi and lo - min(x, lo) are never negative."""
    above = np.maximum(x, hi)
    above -= hi
    below = np.minimum(x, lo)
    np.subtract(lo, below, out=below)
    return above.max(axis=0), below.max(axis=0)


def shift_tolerant_diff(e: np.ndarray, a: np.ndarray, shift: int = 1) -> np.ndarray:
    """How far each pixel of one image lies outside the other's +-shift px envelope: (H, W).

    Per channel, the distance of a(p) from [min, max] of e over p's (2 shift + 1)^2
    neighbourhood, and the same the other way; the larger, over channels. Any displacement
    of up to `shift` px, in any direction, scores 0 (used for edges and blobs).
    """
    dt = np.uint8 if e.dtype == np.uint8 and a.dtype == np.uint8 else np.int16
    ce = np.moveaxis(e.astype(dt, copy=False), 2, 0)
    ca = np.moveaxis(a.astype(dt, copy=False), 2, 0)
    d = np.zeros(e.shape[:2], dt)
    for x, y in ((ca, ce), (ce, ca)):
        lo, hi = _envelope(y, shift)
        for part in _distance(x, lo, hi):
            np.maximum(d, part, out=d)
    return d.astype(np.int16)


QUADRANTS = [(0, 0), (0, 1), (0, -1), (1, 0), (-1, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)]


def _planes(img: np.ndarray) -> np.ndarray:
    """(H, W, C) -> (C, H+2, W+2) with replicated borders (uint8 stays uint8, else int16):
    views give 1 px shifts."""
    dt = np.uint8 if img.dtype == np.uint8 else np.int16
    return np.pad(np.moveaxis(img.astype(dt, copy=False), 2, 0), ((0, 0), (1, 1), (1, 1)), "edge")


class _Blocks:
    """The range (min, max) of padded planes over the 2x2 block towards each q, sharing the
    horizontal pairs between the quadrants (one min and one max per block, not three)."""

    def __init__(self, planes: np.ndarray) -> None:
        self.p = planes
        self.h, self.w = planes.shape[1] - 2, planes.shape[2] - 2
        self.pairs: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def pair(self, dx: int) -> tuple[np.ndarray, np.ndarray]:
        if dx not in self.pairs:
            w = self.w
            a, b = self.p[:, :, 1 : w + 1], self.p[:, :, 1 + dx : w + 1 + dx]
            self.pairs[dx] = (np.minimum(a, b), np.maximum(a, b))
        return self.pairs[dx]

    def range(self, qy: int, qx: int) -> tuple[np.ndarray, np.ndarray]:
        h = self.h
        lo, hi = self.pair(qx) if qx else (self.p[:, :, 1 : self.w + 1],) * 2
        if not qy:
            return lo[:, 1 : h + 1], hi[:, 1 : h + 1]
        return (
            np.minimum(lo[:, 1 : h + 1], lo[:, 1 + qy : h + 1 + qy]),
            np.maximum(hi[:, 1 : h + 1], hi[:, 1 + qy : h + 1 + qy]),
        )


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
    return _directional(_planes(e), _planes(a), q).astype(np.int16)


def _directional(
    pe: np.ndarray,
    pa: np.ndarray,
    q: tuple[int, int],
    be: _Blocks | None = None,
    ba: _Blocks | None = None,
) -> np.ndarray:
    d = _outside_block(pa, pe, *q) if be is None else np.maximum(*_signed(pa, be, *q))
    other = (
        _outside_block(pe, pa, -q[0], -q[1])
        if ba is None
        else np.maximum(*_signed(pe, ba, -q[0], -q[1]))
    )
    np.maximum(d, other, out=d)
    return d


def _signed(x: np.ndarray, blocks: _Blocks, qy: int, qx: int) -> tuple[np.ndarray, np.ndarray]:
    h, w = blocks.h, blocks.w
    lo, hi = blocks.range(qy, qx)
    return _distance(x[:, 1 : 1 + h, 1 : 1 + w], lo, hi)


def _signed_outside(
    x: np.ndarray, y: np.ndarray, qy: int, qx: int
) -> tuple[np.ndarray, np.ndarray]:
    """(above, below): how far x(p) lies above / below y's range over the 2x2 block towards q,
    max over channels, both >= 0."""
    return _signed(x, _Blocks(y), qy, qx)


def signed_directional(
    pe: np.ndarray,
    pa: np.ndarray,
    q: tuple[int, int],
    be: _Blocks | None = None,
    ba: _Blocks | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The directional difference split by sign: (actual brighter, actual darker) per pixel.

    A shading regression moves a region one way (kd -0.05 darkens it, a larger n narrows a
    highlight: darker around it); the residue of a displacement that the 2x2 range does not
    quite absorb alternates in sign along an edge. So coherent areas are measured per sign.
    """
    up1, dn1 = _signed(pa, be or _Blocks(pe), *q)  # a above / below e's range
    up2, dn2 = _signed(pe, ba or _Blocks(pa), -q[0], -q[1])  # e above / below a's range
    return np.maximum(up1, dn2), np.maximum(dn1, up2)
