"""The banded numpy building blocks of `viewer compare`: boolean masks in bounded memory.

Bands of rows (`_bands`) for the per-pixel stages; edge masks; square dilation and erosion;
4-connected labelling by vectorised union-find, and the largest component of a mask labelled
band by band (`_largest`: the answer of the whole mask at once, however it is cut); straight
axis-aligned lines (`axis_lines`).
"""

from __future__ import annotations

import numpy as np

# --------------------------------------------------------------------------- bands of rows

BAND_PIXELS = 1 << 20  # the per-pixel stages run on bands of rows of about this many pixels
BAND_HALOS = 4  # ... and at least this many times their halo tall


def _bands(h: int, w: int, halo: int):
    """(core rows r0:r1, crop rows s0:s1 = the core with `halo` rows either side, clipped)."""
    rows = max(1, BAND_PIXELS // w, BAND_HALOS * halo)  # a wide halo: taller bands
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        yield r0, r1, max(0, r0 - halo), min(h, r1 + halo)


# --------------------------------------------------------------------------- masks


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


def _to_roots(parent: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Union-find over the pairs (u, v): every round hooks the larger root of each still-split
    pair onto the smaller one, then pointer-jumps; returns each node's root (its minimum)."""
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
    return parent


def label(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """4-connected components: (labels (H, W) int32, 0 = unset, 1..k; sizes (k,) int64).

    Vectorised union-find (`_to_roots`), so a 1920x1080 mask takes a few dozen numpy passes
    however long its blobs snake. Labels are numbered in the raster order of their first
    pixel.
    """
    mask = np.asarray(mask, bool)
    h, w = mask.shape
    idx = np.flatnonzero(mask)
    labels = np.zeros(h * w, np.int32)
    if idx.size == 0:
        return labels.reshape(h, w), np.zeros(0, np.int64)
    it = np.int32 if h * w < 2**31 else np.int64  # half the memory of int64 indices
    idx = idx.astype(it)
    pos = np.full(h * w, -1, it)
    pos[idx] = np.arange(idx.size, dtype=it)
    ys, xs = np.nonzero(mask[:, :-1] & mask[:, 1:])
    p = ys.astype(it) * w + xs
    u, v = [pos[p]], [pos[p + 1]]
    ys, xs = np.nonzero(mask[:-1] & mask[1:])
    p = ys.astype(it) * w + xs
    u.append(pos[p])
    v.append(pos[p + w])
    del pos, ys, xs, p
    parent = _to_roots(np.arange(idx.size, dtype=it), np.concatenate(u), np.concatenate(v))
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


LABEL_PIXELS = 1 << 21  # masks larger than this are labelled in bands of rows of about this


def _largest(mask: np.ndarray) -> tuple[int, np.ndarray]:
    """The largest 4-connected component: (its size, its mask); ties go to the one whose first
    pixel comes first in raster order. A large mask is labelled band by band."""
    h, w = mask.shape
    rows = max(1, LABEL_PIXELS // max(w, 1))
    if rows >= h:
        labels, sizes = label(mask)
        if sizes.size == 0:
            return 0, np.zeros(mask.shape, bool)
        k = int(np.argmax(sizes))
        return int(sizes[k]), labels == k + 1
    return _largest_in_bands(mask, rows)


def _first_pixels(labels: np.ndarray, k: int) -> np.ndarray:
    """Raster index of each label's first pixel (labels are numbered in that order)."""
    flat = labels.ravel()
    rising = np.flatnonzero(np.diff(np.maximum.accumulate(flat), prepend=0) > 0)
    assert rising.size == k
    return rising.astype(np.int64)


def _largest_in_bands(mask: np.ndarray, rows: int) -> tuple[int, np.ndarray]:
    """`_largest` in bounded memory: label each band of `rows` rows; a component that touches
    a band's top or bottom row gets a global id, joined across bands by union-find; the others
    are complete. The winner's mask is then labelled again, band by band."""
    h, w = mask.shape
    starts = list(range(0, h, rows))
    none = np.iinfo(np.int64).max
    best = (0, none, -1, -1)  # size, first pixel, band, local label (a complete component)
    gsize, gfirst, links, members = [], [], [], []
    prev, ngid = None, 0
    for b, r0 in enumerate(starts):
        labels, sizes = label(mask[r0 : r0 + rows])
        k = sizes.size
        if k == 0:
            prev = None
            members.append((np.zeros(0, np.int64), np.zeros(0, np.int64)))
            continue
        first = r0 * w + _first_pixels(labels, k)
        touch = np.zeros(k + 1, bool)
        touch[labels[0]] = True
        touch[labels[-1]] = True
        touch[0] = False
        local = np.flatnonzero(touch)
        gids = ngid + np.arange(local.size, dtype=np.int64)
        ngid += local.size
        gsize.append(sizes[local - 1])
        gfirst.append(first[local - 1])
        members.append((local, gids))
        inner = ~touch[1:]
        if inner.any():
            s, f = sizes[inner], first[inner]
            top = s.max()
            j = int(np.argmin(np.where(s == top, f, none)))
            if (top, -f[j]) > (best[0], -best[1]):
                best = (int(top), int(f[j]), b, int(np.flatnonzero(inner)[j] + 1))
        lut = np.full(k + 1, -1, np.int64)
        lut[local] = gids
        top_row = lut[labels[0]]
        if prev is not None:
            both = (top_row >= 0) & (prev >= 0)
            links.append((prev[both], top_row[both]))
        prev = lut[labels[-1]]
    winner = None  # a root of the boundary components, if it beats every complete one
    if ngid:
        u = np.concatenate([x[0] for x in links]) if links else np.zeros(0, np.int64)
        v = np.concatenate([x[1] for x in links]) if links else np.zeros(0, np.int64)
        root = _to_roots(np.arange(ngid, dtype=np.int64), u, v)
        size = np.bincount(root, weights=np.concatenate(gsize), minlength=ngid).astype(np.int64)
        first = np.full(ngid, none, np.int64)
        np.minimum.at(first, root, np.concatenate(gfirst))
        top = size.max()
        r = int(np.argmin(np.where(size == top, first, none)))
        if (top, -first[r]) > (best[0], -best[1]):
            winner, best = r, (int(top), int(first[r]), -1, -1)
    out = np.zeros((h, w), bool)
    if best[0] == 0:
        return 0, out
    for b, r0 in enumerate(starts):
        if winner is None:
            if b != best[2]:
                continue
            want = np.array([best[3]])
        else:
            local, gids = members[b]
            want = local[root[gids] == winner]
            if not want.size:
                continue
        labels, _ = label(mask[r0 : r0 + rows])
        out[r0 : r0 + rows] = np.isin(labels, want)
    return best[0], out
