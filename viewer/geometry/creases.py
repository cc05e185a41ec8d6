"""Crease-aware node normals ("auto" normals): nodes split where adjacent cells meet at more
than a crease angle, so a planar face's nodes carry its own normal (VTK's normals filter with
splitting, Blender's smooth by angle).

The rule (docs/normals.md): edges are found on position groups (colour and UV seams are no
edges); an edge between two non-degenerate cells (a manifold edge, or a consistently wound
pair on a non-manifold one) is sharp when the angle between their unit cell normals
- exceeds the crease angle and the surface there is built of planar pieces (one of the two
  cells has a coplanar neighbour, within FLAT_ANGLE) or of lone faces (neither cell has a
  coplanar or gently bent neighbour, nor touches a gently bent cell: a polyhedron's faces), or
- exceeds FACET_ANGLE and one of the two cells lies on a planar facet (a coplanar neighbour and
  no gently bent one, FLAT_ANGLE .. FACET_ANGLE).
So an octagonal prism's 45-degree walls and a countersink's rim are crisp while a 16 x 8 torus
(45.8-degree edges, bent 8.7-20.8 degrees the other way) and an icosahedron (41.8 degrees)
stay smooth, and a scan (no coplanar neighbours; its noisy folds lie among gently bent cells)
keeps the node normals. Boundary edges and degenerate cells join nothing.

The corners around each node are split into fans connected across edges that are not sharp;
each fan is one output node whose normal is the normalised mean of its cells' unit normals
(normals.node_normals' rules, its cancellation fallback included), sliver cells' corners
weighted by their angles (slivers.py). Nodes whose corners form one fan and touch no sliver
keep node_normals' value bit for bit; without any sharp edge and any sliver the result is
exactly (arange(N), cells, node_normals(...)).
"""

from __future__ import annotations

import math

import numpy as np

from viewer.geometry.normals import CANCELLED, _halves, node_normals_and_cells
from viewer.geometry.slivers import corner_weights

# Below this angle (degrees) two adjacent cells lie in one plane: float32 CAD nodes put a
# planar face's cells up to ~0.05 degree apart, while a scan's neighbours are rarely this
# close (the bunny has 142 planar facet cells at 1 degree, none at 0.1).
FLAT_ANGLE = 0.1
# Non-manifold edges with more cells than this join nothing (pairs grow as its square).
MAX_EDGE_CELLS = 8
# From this angle (degrees) up to the crease angle, an edge that borders a planar facet is
# sharp; gentler bends mark a tessellated curved surface (a 16 x 8 torus bends 8.7-20.8).
FACET_ANGLE = 30.0


def _propagate(n: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Connected components of n items joined by pairs (u, v): the smallest item of each
    component, per item. Hooking roots onto the smaller root, then pointer jumping; labels
    never exceed the item's own index, so the forest has no cycles (a few rounds in practice)."""
    label = np.arange(n, dtype=np.int64)
    while len(u):
        lu, lv = label[u], label[v]
        diff = lu != lv
        if not diff.any():
            break
        u, v, lu, lv = u[diff], v[diff], lu[diff], lv[diff]
        lo = np.minimum(lu, lv)
        np.minimum.at(label, lu, lo)
        np.minimum.at(label, lv, lo)
        while True:  # pointer jumping to the roots
            nxt = label[label]
            if np.array_equal(nxt, label):
                break
            label = nxt
    return label


def _sliver_weighted(
    nn: np.ndarray, cols: tuple, groups: np.ndarray, u: tuple, cw: np.ndarray
) -> np.ndarray:
    """Node normals with corners weighted by `cw` (slivers.corner_weights), on position groups
    as node_normals' mean: the normalised weighted sum of the adjacent unit cell normals. Only
    nodes at a sliver's corner change; where the weighted sum cancels, or points away from the
    plain mean (a scan's fold, where a flipped cell would outweigh its sliver neighbours),
    the plain mean stays."""
    n_groups = int(groups.max()) + 1
    corner = [groups.take(c) for c in cols]
    acc = np.zeros((n_groups, 3))
    total = np.zeros(n_groups)
    touched = np.zeros(n_groups, bool)
    for k, g in enumerate(corner):
        wk = cw[:, k]
        for j in range(3):
            acc[:, j] += np.bincount(g, weights=u[j] * wk, minlength=n_groups)
        total += np.bincount(g, weights=wk, minlength=n_groups)
        touched[g[wk != 1.0]] = True
    length = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    use = touched & (length > CANCELLED * np.maximum(total, 1.0))
    at = use[groups]
    at[at] = np.einsum("ij,ij->i", acc[groups[at]], nn[at]) > 0.0  # a fold: not turned over
    out = nn.copy()
    out[at] = acc[groups[at]] / length[groups[at], None]
    return out


# Rounding slack of _no_odd_corner's bound: per corner, the computed cosine and unit normals
# are within a few ulps (1e-15) of their exact values; this is 1e5 times that, per corner.
BOUND_SLACK = 1e-10


def _no_odd_corner(sums: dict, cos_half: float) -> bool:
    """Is every non-degenerate corner's unit cell normal within the half angle of its node
    normal, proven from node_normals' sums alone (per position group, no pass over cells)?

    A group's node normal n is its sum s of unit normals u_i over its length |s|, so
    sum_i (1 - u_i . n) = count - |s|, and every term is >= 0: each corner has
    u_i . n >= 1 - (count - |s|). Where that is >= cos_half (with rounding slack) in every
    group, the corner test below would mark no corner; elsewhere it runs as before. A
    smooth mesh's corners (an icosphere's, a scan's) pass here: 18 ms of gathers saved at
    1.3M cells. A group whose mean cancelled (its normal another) has count - |s| near
    count >= 1, so it is never proven; one without corners (count 0) has none to test."""
    count = sums["count"]
    if not len(count):
        return False
    worst = float((count - sums["length"]).max())
    slack = BOUND_SLACK * (float(count.max()) + 1.0)
    return bool(1.0 - worst - slack >= cos_half)


def split_creases(
    nodes: np.ndarray, cells: np.ndarray, groups: np.ndarray, angle_deg: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(source, cells, normals): for each output node the input node it copies (int64), the
    cells re-indexed to the output nodes, and the unit normal of each output node (float64).
    Without a crease sharper than `angle_deg` and without a sliver cell: (arange(N), cells,
    node_normals(...)) exactly."""
    n, m = len(nodes), len(cells)
    sums: dict = {}
    nn, cols, (ux, uy, uz, area2) = node_normals_and_cells(nodes, cells, groups, sums)
    # Sliver cells count by their corner angles (slivers.py): None where there are none.
    cw = corner_weights(nodes, cols, area2, sums["longest"]) if m and n else None
    if cw is not None:
        nn = _sliver_weighted(nn, cols, groups, (ux, uy, uz), cw)
    plain = (np.arange(n, dtype=np.int64), cells, nn)
    if m == 0 or n == 0:
        return plain
    angle = float(angle_deg)
    lowest = min(angle, FACET_ANGLE)  # no edge below this angle can be sharp
    ok_cell = area2 > 0
    # Sufficient test: if every corner's cell normal is within lowest/2 of its node normal,
    # two cells at a node are at most `lowest` apart and no edge is sharp.
    cos_half = math.cos(math.radians(lowest) / 2.0)
    if cw is None and _no_odd_corner(sums, cos_half):
        return plain
    nx, ny, nz = (np.ascontiguousarray(nn[:, j]) for j in range(3))
    odd: np.ndarray = np.empty((m, 3), bool)  # (m, 3), then flat

    def odd_part(lo: int, hi: int) -> None:  # column gathers, as normals.py's: rows are slow
        x, y, z = ux[lo:hi], uy[lo:hi], uz[lo:hi]
        for j, c in enumerate(cols):
            cj = c[lo:hi]
            d = nx.take(cj)
            d *= x
            d += ny.take(cj) * y
            d += nz.take(cj) * z
            np.less(d, cos_half, out=odd[lo:hi, j])
        odd[lo:hi] &= ok_cell[lo:hi, None]

    _halves(odd_part, m)
    if not odd.any():
        return plain
    odd = odd.reshape(-1)
    corner_node = np.stack(cols, axis=1).reshape(-1)  # corner 3c + k: node cells[c, k]
    n_groups = int(groups.max()) + 1
    # Merged meshes have one node per group (groups = 0..n-1): no remapping needed.
    identity = n_groups == n and np.array_equal(groups, np.arange(n))
    corner_group = corner_node if identity else groups[corner_node]
    suspect = np.zeros(n_groups, bool)
    suspect[corner_group[odd]] = True  # only these groups can have a sharp edge

    # --- edges: corner 3c+k runs to corner 3c+(k+1)%3 of cell c, on position groups
    nxt = np.tile(np.array([1, 1, -2], np.int64), m)  # corner -> next corner of its cell
    ga = corner_group
    gb = corner_group[np.arange(3 * m) + nxt]
    sel = suspect[ga]
    sel |= suspect[gb]
    sel &= ga != gb
    if not ok_cell.all():
        sel &= np.repeat(ok_cell, 3)
    e_start = np.flatnonzero(sel)
    ga, gb = ga[e_start], gb[e_start]
    key = np.minimum(ga, gb) * n_groups + np.maximum(ga, gb)
    order = np.argsort(key)  # the order within an edge's run does not matter below
    k = key[order]
    bounds = np.flatnonzero(np.r_[True, k[1:] != k[:-1], True])
    length = np.diff(bounds)
    pair = bounds[:-1][length == 2]  # manifold edges: exactly two cells
    e1, e2 = e_start[order[pair]], e_start[order[pair + 1]]  # their start corners
    many = length > 2
    if many.any():
        # Non-manifold edges (3+ cells: flaps, folds, touching sheets): each pair of cells that
        # runs the edge in opposite directions (consistently wound) may join, as a manifold
        # edge would; the others do not.
        run_end = np.repeat(bounds[1:], length)
        in_many = np.flatnonzero(np.repeat(many, length))
        extra1, extra2 = [], []
        for d in range(1, int(min(length.max(), MAX_EDGE_CELLS))):
            p = in_many[in_many + d < run_end[in_many]]
            extra1.append(e_start[order[p]])
            extra2.append(e_start[order[p + d]])
        x1, x2 = np.concatenate(extra1), np.concatenate(extra2)
        keep = corner_group[x1] == corner_group[x2 + nxt[x2]]  # x2 runs the edge backwards
        e1, e2 = np.concatenate([e1, x1[keep]]), np.concatenate([e2, x2[keep]])
    c1, c2 = e1 // 3, e2 // 3
    cos_ij = ux.take(c1) * ux.take(c2) + uy.take(c1) * uy.take(c2) + uz.take(c1) * uz.take(c2)
    over = cos_ij < math.cos(math.radians(angle))
    gentle = cos_ij >= math.cos(math.radians(FACET_ANGLE))
    band = ~over & ~gentle
    if not (over.any() or band.any()):
        return plain
    # What each cell's neighbours say about its surface. Every edge of a cell with an edge
    # steeper than `lowest` was selected above (the corners on that edge are suspect), so
    # these flags see all of that cell's neighbours.
    flat = cos_ij >= math.cos(math.radians(FLAT_ANGLE))
    gentle &= ~flat
    planar = np.zeros(m, bool)  # a coplanar neighbour: tessellated from planar pieces
    curved = np.zeros(m, bool)  # a gently bent neighbour: a tessellated curved surface
    planar[c1[flat]] = planar[c2[flat]] = True
    curved[c1[gentle]] = curved[c2[gentle]] = True
    facet = planar & ~curved  # on a planar face bounded by creases
    # A face by itself (every edge steep) with no curved neighbour: a polyhedron's face (a
    # scan's noisy cell lies among curved ones).
    lone = ~planar & ~curved
    by_curved = np.zeros(m, bool)
    by_curved[c1[curved[c2]]] = by_curved[c2[curved[c1]]] = True
    lone &= ~by_curved
    sharp = over & (planar[c1] | planar[c2] | (lone[c1] & lone[c2]))
    sharp |= band & (facet[c1] | facet[c2])
    if not sharp.any():
        return plain

    # --- fans: corners of suspect groups joined across edges that are not sharp
    in_s = suspect[corner_group]
    members = np.flatnonzero(in_s)  # corner ids, ascending
    local = np.full(3 * m, -1, np.int64)
    local[members] = np.arange(len(members))
    join = ~sharp
    s1, s2 = e1[join], e2[join]
    t1, t2 = s1 + nxt[s1], s2 + nxt[s2]
    same = corner_group[s1] == corner_group[s2]  # both cells run the edge the same way
    a = np.concatenate([s1, t1])
    b = np.concatenate([np.where(same, s2, t2), np.where(same, t2, s2)])
    keep = in_s[a]  # only joins at suspect groups matter
    label = _propagate(len(members), local[a[keep]], local[b[keep]])
    mg = corner_group[members]
    mok = ok_cell[members // 3]
    # Degenerate cells' corners join the group's first fan (they cover no pixels).
    if not mok.all():
        first = np.full(n_groups, len(members), np.int64)
        np.minimum.at(first, mg[mok], label[mok])
        dg = ~mok & (first[mg] < len(members))
        label[dg] = first[mg[dg]]
    # A fan is named by its root, the smallest member; groups with one fan keep the node
    # normal, the others are split.
    is_root = label == np.arange(len(members))
    n_fans = np.bincount(mg[is_root], minlength=n_groups)
    split = n_fans[mg] > 1
    if not split.any():
        return plain
    corners = members[split]  # corner ids in split groups, ascending
    fan_index = np.cumsum(is_root) - 1  # roots numbered 0.. in order
    f_inv = fan_index[label[split]]
    roots = np.flatnonzero(is_root)
    f_used = np.zeros(len(roots), bool)
    f_used[f_inv] = True
    f_inv = (np.cumsum(f_used) - 1)[f_inv]  # fans of split groups, numbered 0..nf-1
    nf = int(f_used.sum())

    # --- fan normals: the normalised mean of the fan's non-degenerate unit cell normals
    cell = corners // 3
    w = ok_cell[cell]
    if cw is None:
        acc = np.stack(
            [np.bincount(f_inv, weights=u.take(cell), minlength=nf) for u in (ux, uy, uz)], 1
        )
        count = np.bincount(f_inv[w], minlength=nf)
    else:  # slivers' corners by their angles, every other corner 1; folds as the plain mean
        wc = cw.reshape(-1)[corners]
        acc = np.stack(
            [np.bincount(f_inv, weights=u.take(cell) * wc, minlength=nf) for u in (ux, uy, uz)],
            1,
        )
        count = np.bincount(f_inv[w], weights=wc[w], minlength=nf)
        mean = np.stack(
            [np.bincount(f_inv, weights=u.take(cell), minlength=nf) for u in (ux, uy, uz)], 1
        )
        fold = np.einsum("ij,ij->i", acc, mean) <= 0.0
        if fold.any():
            acc[fold] = mean[fold]
            count[fold] = np.bincount(f_inv[w], minlength=nf)[fold]
    ln = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    bad = ln <= CANCELLED * np.maximum(count, 1.0)
    fnorm = np.zeros_like(acc)
    np.divide(acc, ln[:, None], out=fnorm, where=~bad[:, None])
    if bad.any():
        fnorm[bad] = (0.0, 0.0, 1.0)
        pick = np.flatnonzero(bad[f_inv] & w)  # largest adjacent cell of a cancelled fan
        if len(pick):
            o = np.lexsort((area2[cell[pick]], f_inv[pick]))
            pick = pick[o]
            fp = f_inv[pick]
            last = np.r_[fp[1:] != fp[:-1], True]
            fnorm[fp[last]] = np.stack([u.take(cell[pick[last]]) for u in (ux, uy, uz)], 1)

    # --- output nodes: one per (node, fan); a node's first fan keeps its index
    nid = corner_node[corners]
    if identity:  # a fan is at one node: its pair is the fan itself
        p_inv = f_inv
        p_node = np.zeros(nf, np.int64)
        p_node[f_inv] = nid
        p_fan = np.arange(nf)
    else:
        pairs, p_inv = np.unique(nid * nf + f_inv, return_inverse=True)
        p_node, p_fan = pairs // nf, pairs % nf
    # Fans are numbered by their root, ascending; per node the first listed keeps its index.
    o = np.argsort(p_node, kind="stable")
    first_of_node = np.zeros(len(p_node), bool)
    first_of_node[o] = np.r_[True, p_node[o][1:] != p_node[o][:-1]]
    out_id = np.where(first_of_node, p_node, 0)
    extra = np.flatnonzero(~first_of_node)
    out_id[extra] = n + np.arange(len(extra))
    source = np.concatenate([np.arange(n, dtype=np.int64), p_node[extra]])
    normals = np.concatenate([nn, np.empty((len(extra), 3))])
    normals[out_id] = fnorm[p_fan]
    flat_cells = corner_node.astype(np.int64)
    flat_cells[corners] = out_id[p_inv]
    out_cells = flat_cells.reshape(m, 3).astype(cells.dtype, copy=False)
    return source, out_cells, normals
