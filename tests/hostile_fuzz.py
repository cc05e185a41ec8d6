"""Mutations of real mesh files, for every reader: run as a child process by
tests/test_hostile_fuzz.py (`python tests/hostile_fuzz.py READER EXAMPLES`), so that its peak
memory is its own. Each mutated file must either load into finite nodes and in-range cells,
or be refused with one `ViewerError` line; anything else (another exception, a second line,
more than 10 s) fails. Prints `READER: N examples, K loaded, R refused, peak RSS M MiB`."""

from __future__ import annotations

import json
import re
import resource
import struct
import sys
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

HERE = Path(__file__).resolve().parent
MESHES = HERE / "data" / "meshes"


def _off(folder: Path) -> bytes:
    return (
        b"OFF\n# a tetrahedron\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
        b"3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n"
    )


def _ply_binary(folder: Path) -> bytes:
    from viewer.checking.exact import icosphere
    from viewer.checking.reference import write_ply

    return write_ply(folder / "seed.ply", *icosphere(1)).read_bytes()


def _gltf_embedded(folder: Path) -> bytes:
    import trimesh

    files = trimesh.creation.box().export(file_type="gltf", embed_buffers=True)
    return files["model.gltf"]


def _gltf_skinned(folder: Path) -> bytes:
    from test_poses import _skinned_figure  # a skinned figure, its buffer a data: URI

    return _skinned_figure(folder)[0].read_bytes()


def _glb_morph(folder: Path) -> bytes:
    from test_poses import _morph_file

    from viewer.geometry.gltf_pose import _join_glb

    path, _ = _morph_file(folder)  # morph targets, one sparse; one GLB, so that the
    # mutations reach its buffer too
    tree = json.loads(path.read_text())
    tree["buffers"] = [{"byteLength": (folder / "morph.bin").stat().st_size}]
    return _join_glb(tree, (folder / "morph.bin").read_bytes())


def _dae_skinned(folder: Path) -> bytes:
    from test_poses import _box, _controller, _dae, _instance_controller

    nodes, _, cells = _box((0, 0, 0), (1, 2, 3))
    path = _dae(
        folder / "s.dae",
        nodes,
        cells,
        "Z_UP",
        _instance_controller(np.eye(4)),
        _controller(np.eye(4)),
    )
    return path.read_bytes()


SEEDS = {  # reader -> (suffix, the bytes of a real file, made in a scratch folder if need be)
    "obj": (".obj", lambda folder: (MESHES / "wallhole.obj").read_bytes()),
    "obj-polygons": (".obj", lambda folder: (MESHES / "polygonfaces.obj").read_bytes()),
    "stl-binary": (".stl", lambda folder: (MESHES / "teapot.stl").read_bytes()),
    "stl-ascii": (".stl", lambda folder: (MESHES / "multibody.stl").read_bytes()),
    "ply-ascii": (".ply", lambda folder: (MESHES / "cube_blender_uv.ply").read_bytes()),
    "ply-binary": (".ply", _ply_binary),
    "off": (".off", _off),
    "glb": (".glb", lambda folder: (MESHES / "cubevc.glb").read_bytes()),
    "gltf": (".gltf", _gltf_embedded),
    "gltf-skinned": (".gltf", _gltf_skinned),
    "glb-morph": (".glb", _glb_morph),
    "dae-skinned": (".dae", _dae_skinned),
    "dae": (".dae", lambda folder: (MESHES / "blue_cube.dae").read_bytes()),
    "3mf": (".3mf", lambda folder: (MESHES / "pyramids.3mf").read_bytes()),
}
HUGE = [
    b"99999999999999999999999",
    b"-1",
    b"0",
    b"nan",
    b"1e309",
    b"-2147483649",
    b"4294967296",
    b"18446744073709551615",
    b"1e-320",
    b"\xff\xfe",
]


@st.composite
def mutated(draw: st.DrawFn, seed: bytes) -> bytes:
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "number", "count", "splice"]))
        if not data:
            break
        at = draw(st.integers(0, len(data) - 1))
        if op == "truncate":
            del data[at:]
        elif op == "flip":
            for _ in range(draw(st.integers(1, 8))):
                i = draw(st.integers(0, len(data) - 1))
                data[i] = draw(st.integers(0, 255))
        elif op == "number":  # a token replaced by a hostile number
            m = list(re.finditer(rb"-?\d+(\.\d+)?", bytes(data)))
            if m:
                t = m[draw(st.integers(0, len(m) - 1))]
                data[t.start() : t.end()] = draw(st.sampled_from(HUGE))
        elif op == "count":  # a binary count (STL's at 80, glb lengths) made huge
            if len(data) >= 84:
                pos = draw(st.sampled_from([80, 8, 12, 16]))
                data[pos : pos + 4] = struct.pack(
                    "<I", draw(st.sampled_from([0, 1, 2**31 - 1, 2**32 - 1, 10**9]))
                )
        else:  # a chunk repeated
            n = draw(st.integers(1, min(4096, len(data) - at)))
            data[at:at] = data[at : at + n] * draw(st.integers(1, 3))
    return bytes(data)


def _peak_mib() -> float:
    """This process's own peak RSS. Not getrusage: on Linux its ru_maxrss keeps the parent's
    peak across fork and exec, so a child of a large pytest process would report that."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(reader: str, examples: int) -> dict:
    from viewer.errors import ViewerError
    from viewer.geometry.mesh import load_geometry

    suffix, make = SEEDS[reader]
    folder = Path(tempfile.mkdtemp())
    seed = make(folder)
    counts = {"examples": 0, "loaded": 0, "refused": 0}

    @settings(
        max_examples=examples,
        deadline=10_000,
        database=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    @given(mutated(seed))
    def check(data: bytes) -> None:
        path = folder / f"m{suffix}"
        path.write_bytes(data)
        counts["examples"] += 1
        try:
            geo = load_geometry(path)
        except ViewerError as e:
            assert "\n" not in str(e) and str(e), repr(str(e))
            counts["refused"] += 1
            return
        assert np.isfinite(geo.nodes).all() and geo.nodes.ndim == 2
        if geo.kind == "points":  # nodes without cells: a point cloud, drawn as points
            assert len(geo.nodes) and not len(geo.cells)
        elif geo.kind == "lines":
            assert len(geo.segments) and geo.segments.max() < len(geo.nodes)
        else:
            assert len(geo.cells) and geo.cells.max() < len(geo.nodes) and geo.cells.min() >= 0
        counts["loaded"] += 1

    import logging

    logging.getLogger("viewer").handlers[:] = [logging.NullHandler()]  # warnings are expected
    check()
    counts["peak_mib"] = _peak_mib()
    return counts


if __name__ == "__main__":
    sys.path.insert(0, str(HERE.parent))
    out = run(sys.argv[1], int(sys.argv[2]))
    print(json.dumps(out))
