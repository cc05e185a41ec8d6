"""Regenerate assets/default.ply: a (2,3) torus-knot tube, smooth, with highlights to show.

Run: python assets/make_default.py  (deterministic; the committed file came from this).
"""

from pathlib import Path

import numpy as np


def torus_knot(p: int = 2, q: int = 3, n_u: int = 360, n_v: int = 32, tube: float = 0.16):
    t = np.linspace(0.0, 2.0 * np.pi, n_u, endpoint=False)

    def curve(t):
        r = 0.6 + 0.3 * np.cos(q * t)
        return np.stack([r * np.cos(p * t), r * np.sin(p * t), -0.3 * np.sin(q * t)], axis=1)

    c = curve(t)
    d = curve(t + 1e-4) - curve(t - 1e-4)
    tan = d / np.linalg.norm(d, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0])
    nrm = np.cross(tan, ref)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    bin_ = np.cross(tan, nrm)
    v = np.linspace(0.0, 2.0 * np.pi, n_v, endpoint=False)
    ring = np.cos(v)[None, :, None] * nrm[:, None] + np.sin(v)[None, :, None] * bin_[:, None]
    nodes = (c[:, None] + tube * ring).reshape(-1, 3)
    from viewer.checking.exact import periodic_grid_cells

    cells = periodic_grid_cells(n_u, n_v)
    return nodes, cells


if __name__ == "__main__":
    import trimesh

    nodes, cells = torus_knot()
    m = trimesh.Trimesh(nodes, cells, process=False)
    # Orientation check: normals point out of the tube.
    if m.volume < 0:
        cells = cells[:, ::-1]
        m = trimesh.Trimesh(nodes, cells, process=False)
    out = Path(__file__).with_name("default.ply")
    out.write_bytes(trimesh.exchange.ply.export_ply(m, encoding="binary", include_attributes=False))
    print(out, len(nodes), "nodes", len(cells), "cells", "volume", m.volume)
