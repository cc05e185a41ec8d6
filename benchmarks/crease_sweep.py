"""Choose the default crease angle by measurement (docs/normals.md, "The default angle").

    .venv/bin/python benchmarks/crease_sweep.py [--angles 20:90:5] [--timing]

Splits the nodes of the repository's meshes (tests/data/meshes) and of generated objects with
known angles (icosahedron 41.8 degrees, a 16 x 8 torus 44.2-45.8, a cube 90, cylinders with
8..64 sides, an octagonal and a hexagonal prism) at each crease angle, and prints per angle
which come out as polyhedra (every corner carries its cell's normal: "facets"), which exactly
as "node" (nothing split: "=node") and, for the rest, the share of nodes split.
`--timing` times split_creases against node_normals at 1.3M cells: an icosphere subdivided 8
times (no crease: the fast path), a cube whose faces are 330 x 330 grids (creases along its
12 edges) and 110,592 separate boxes (every node on a crease: the worst case).
It reads meshes from tests/data/meshes only, so it runs from a clean clone.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from viewer.errors import ViewerError, log  # noqa: E402
from viewer.geometry import creases  # noqa: E402
from viewer.geometry.mesh import load_geometry  # noqa: E402
from viewer.geometry.normals import cell_normals, node_normals, position_groups  # noqa: E402

MESHES = ROOT / "tests" / "data" / "meshes"


# --------------------------------------------------------------------------- objects


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.icosahedron()
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def torus16x8() -> tuple[np.ndarray, np.ndarray]:
    from viewer.checking.reference import torus

    return torus(1.0, 0.35, 16, 8)


def prism(sides: int, height: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """trimesh's cylinder: a prism of `sides` walls with fanned caps."""
    import trimesh

    m = trimesh.creation.cylinder(radius=1.0, height=height, sections=sides)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def cube() -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    m = trimesh.creation.box((1.0, 1.0, 1.0))
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def grid_cube(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A cube whose six faces are n x n grids of quads (two cells each), merged, outwards."""
    t = np.linspace(-1.0, 1.0, n + 1)
    uu, vv = (a.reshape(-1) for a in np.meshgrid(t, t, indexing="ij"))
    a = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).reshape(-1)
    quads = np.stack([a, a + n + 1, a + n + 2, a + 1], 1)
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    nodes, cells = [], []
    for axis in range(3):
        o = [i for i in range(3) if i != axis]
        for sign in (-1.0, 1.0):
            p = np.zeros((len(uu), 3))
            p[:, axis], p[:, o[0]], p[:, o[1]] = sign, uu, vv
            cells.append(tri + sum(len(x) for x in nodes))
            nodes.append(p)
    nodes, cells = np.concatenate(nodes), np.concatenate(cells)
    groups, _ = position_groups(nodes)
    first = np.full(groups.max() + 1, len(nodes))
    np.minimum.at(first, groups, np.arange(len(nodes)))
    nodes, cells = nodes[first], groups[cells]
    tri = nodes[cells]
    out = np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), tri[:, 0])
    cells[out < 0] = cells[out < 0][:, ::-1]
    return nodes, cells


def boxes(k: int) -> tuple[np.ndarray, np.ndarray]:
    """k**3 separate unit boxes: every node on a crease."""
    v, f = cube()
    off = np.stack(np.meshgrid(*[np.arange(k) * 2.0] * 3, indexing="ij"), -1).reshape(-1, 3)
    nodes = (v[None] + off[:, None]).reshape(-1, 3)
    cells = (f[None] + len(v) * np.arange(len(off))[:, None, None]).reshape(-1, 3)
    return nodes, cells


def generated() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {"icosahedron": icosahedron(), "torus 16x8": torus16x8(), "cube": cube()}
    for sides in (8, 12, 16, 24, 32, 64):
        out[f"cylinder {sides}"] = prism(sides)
    out["octagonal prism"] = prism(8, height=0.5)
    out["hexagonal prism"] = prism(6, height=0.5)
    return out


def repo_meshes() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for p in sorted(MESHES.iterdir()):
        if p.suffix.lower() not in (".stl", ".ply", ".obj", ".off", ".glb", ".gltf"):
            continue
        try:
            g = load_geometry(p, normals="node")
        except ViewerError:
            continue  # point clouds, empty and broken files
        if len(g.cells):
            out[p.name] = (g.nodes, g.cells.astype(np.int64), g.groups)
    return out


# --------------------------------------------------------------------------- measuring


def classify(nodes: np.ndarray, cells: np.ndarray, groups: np.ndarray, angle: float) -> str:
    """ "=node" (nothing split), "facets" (every corner carries its cell's normal within 0.5
    degree: a polyhedron drawn crisp) or the share of nodes split."""
    source, out_cells, normals = creases.split_creases(nodes, cells, groups, angle)
    if len(source) == len(nodes):
        return "=node"
    cn, area2 = cell_normals(nodes, cells)
    ok = area2 > 0
    dev = np.einsum("ijk,ik->ij", normals[out_cells[ok]], cn[ok])
    if (dev >= math.cos(math.radians(0.5))).all():
        return "facets"
    split = len(np.unique(source[len(nodes) :]))
    return f"{100 * split / len(nodes):.1f}%"


def sweep(angles: list[float]) -> None:
    objects = {}
    for name, (v, f) in generated().items():
        g, _ = position_groups(v)
        objects[name] = (v, f, g)
    objects.update(repo_meshes())
    table = {name: [classify(*obj, a) for a in angles] for name, obj in objects.items()}
    width = max(len(n) for n in table)
    print("Per object and crease angle: =node (nothing split), facets (every corner carries")
    print("its cell's normal) or the share of nodes split.")
    print(f"| {'object':{width}s} | " + " | ".join(f"{a:>6g}" for a in angles) + " |")
    print(f"|{'-' * (width + 2)}|" + "|".join("-" * 8 for _ in angles) + "|")
    for name, row in table.items():
        print(f"| {name:{width}s} | " + " | ".join(f"{s:>6s}" for s in row) + " |")
    print()
    for i, a in enumerate(angles):
        crisp = [n for n in table if table[n][i] == "facets"]
        same = [n for n in table if table[n][i] == "=node"]
        print(f"{a:g} deg: facets: {', '.join(crisp) or '-'}; as node: {', '.join(same) or '-'}")


def timing(angle: float) -> None:
    from viewer.checking.reference import icosphere

    for name, (v, f) in (
        ("icosphere(8)", icosphere(8)),
        ("grid cube 330", grid_cube(330)),
        ("boxes 48^3", boxes(48)),
    ):
        f = f.astype(np.uint32)
        g, _ = position_groups(v)
        node_normals(v, f, g)  # warm up
        best_node = best_split = math.inf
        for _ in range(3):
            t0 = time.perf_counter()
            node_normals(v, f, g)
            t1 = time.perf_counter()
            source, _, _ = creases.split_creases(v, f, g, angle)
            t2 = time.perf_counter()
            best_node, best_split = min(best_node, t1 - t0), min(best_split, t2 - t1)
        print(
            f"{name}: {len(f):,} cells, {len(v):,} -> {len(source):,} nodes: node_normals "
            f"{best_node * 1e3:.0f} ms, split_creases {best_split * 1e3:.0f} ms (best of 3)"
        )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--angles", default="20:90:5", help="first:last:step, degrees")
    p.add_argument("--timing", action="store_true", help="time 1.3M-cell meshes instead")
    p.add_argument("--angle", type=float, default=None, help="with --timing; default: the default")
    p.add_argument("--facet-angle", type=float, default=None, help="creases.FACET_ANGLE to use")
    a = p.parse_args()
    log.disabled = True  # the meshes' repair warnings are not what this measures
    if a.facet_angle is not None:
        creases.FACET_ANGLE = a.facet_angle
    if a.timing:
        from viewer.scene.spec import DEFAULT_CREASE_ANGLE

        timing(a.angle if a.angle is not None else DEFAULT_CREASE_ANGLE)
        return
    first, last, step = (float(x) for x in a.angles.split(":"))
    sweep(list(np.arange(first, last + step / 2, step)))


if __name__ == "__main__":
    main()
