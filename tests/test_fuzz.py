"""Fuzzing the two doors user input comes through: the scene parser and the mesh path.

Either the input is refused with one ViewerError line (the CLI prints it and exits 2), or it
loads into something the renderer can draw: finite float64 nodes, uint32 cells in range,
unit finite normals. Bounded (few examples, no deadline) so the file stays under ~30 s.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from viewer.errors import MeshError, SceneError, ViewerError
from viewer.geometry.mesh import load_geometry
from viewer.scene.spec import parse_scene

# VIEWER_FUZZ=2000 explores further (randomised); CI runs the fixed, bounded default.
_DEEP = int(os.environ.get("VIEWER_FUZZ", "0"))
FUZZ = settings(
    max_examples=_DEEP or 60,
    deadline=None,
    derandomize=not _DEEP,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _check_geometry(geo) -> None:
    assert geo.nodes.dtype == np.float64 and np.isfinite(geo.nodes).all()
    if geo.kind != "cells":  # a point cloud or polylines (a file of nodes, or 'l' records)
        assert len(geo.nodes) > 0 and len(geo.cells) == 0
        if geo.kind == "lines":
            assert len(geo.segments) and int(geo.segments.max()) < len(geo.nodes)
        return
    assert geo.cells.dtype == np.uint32 and len(geo.cells) > 0
    assert int(geo.cells.max()) < len(geo.nodes)
    c = geo.cells.astype(np.int64)
    assert ((c[:, 0] != c[:, 1]) & (c[:, 1] != c[:, 2]) & (c[:, 0] != c[:, 2])).all()
    geo = geo.with_node_normals()
    n = geo.normals()
    assert np.isfinite(n).all()
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    assert np.isfinite(geo.cell_normals()).all()


def _load_or_refuse(path: Path) -> None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            geo = load_geometry(path)
    except MeshError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith(str(path)), msg
        return
    _check_geometry(geo)


# --------------------------------------------------------------------------- mesh path

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(-5, 5).map(float),
    st.sampled_from([0.0, 1e-320, -1e-40, 1e38, 1e308, 1e7, 1e-6]),
)


def _num(x: float) -> str:
    return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)


@st.composite
def obj_text(draw) -> str:
    n = draw(st.integers(0, 8))
    lines = []
    for _ in range(n):
        coords = [draw(numbers) for _ in range(draw(st.sampled_from([3, 3, 3, 6, 2])))]
        lines.append("v " + " ".join(_num(c) for c in coords))
    for _ in range(draw(st.integers(0, 8))):
        k = draw(st.integers(1, 6))
        idx = [draw(st.integers(-n - 2, n + 2)) for _ in range(k)]
        lines.append("f " + " ".join(str(i) for i in idx))
    lines += draw(
        st.lists(
            st.sampled_from(
                ["vn 0 0 0", "vt 0.5", "s 1", "o body", "# c", "usemtl x", "g", "f", "v", "l 1 2"]
            ),
            max_size=3,
        )
    )
    order = draw(st.permutations(range(len(lines))))
    return "\n".join(lines[i] for i in order) + "\n"


@given(text=obj_text())
@FUZZ
def test_random_obj_loads_finite_or_refuses(tmp_path, text):
    p = tmp_path / "fuzz.obj"
    p.write_text(text)
    _load_or_refuse(p)


@st.composite
def stl_bytes(draw) -> bytes:
    """Binary STL with random (often non-finite) coordinates, a lying count or a cut tail."""
    n = draw(st.integers(0, 6))
    tri = np.array(
        [draw(st.floats(width=32, allow_nan=True, allow_infinity=True)) for _ in range(n * 9)],
        np.float32,
    ).reshape(n, 3, 3)
    rec = np.zeros(n, dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    rec["v"] = tri
    header = draw(st.sampled_from([b"solid x", b"", b"COLOR=\xff\x00\x00\xff"])).ljust(80, b" ")
    count = draw(st.sampled_from([n, n, n + 1, max(n - 1, 0), 2**31]))
    data = header + np.uint32(count).tobytes() + rec.tobytes()
    cut = draw(st.integers(0, 3))
    return data[: len(data) - cut * 7] if cut else data


@given(data=stl_bytes())
@FUZZ
def test_random_binary_stl_loads_finite_or_refuses(tmp_path, data):
    p = tmp_path / "fuzz.stl"
    p.write_bytes(data)
    _load_or_refuse(p)


@st.composite
def ply_bytes(draw) -> bytes:
    fmt = draw(st.sampled_from(["ascii", "binary_little_endian", "binary_big_endian"]))
    n = draw(st.integers(0, 6))
    m = draw(st.integers(0, 6))
    strips = draw(st.booleans())
    nodes = np.array([draw(numbers) for _ in range(3 * n)], np.float64).reshape(n, 3)
    lists = [
        [draw(st.integers(-2, n + 1)) for _ in range(draw(st.integers(0, 7)))] for _ in range(m)
    ]
    elem = "tristrips" if strips else "face"
    head = (
        f"ply\nformat {fmt} 1.0\nelement vertex {n}\nproperty double x\nproperty double y\n"
        f"property double z\nelement {elem} {m}\nproperty list uchar int vertex_indices\n"
        "end_header\n"
    ).encode()
    if fmt == "ascii":
        body = "".join(" ".join(_num(c) for c in row) + "\n" for row in nodes.tolist())
        body += "".join(f"{len(r)} " + " ".join(map(str, r)) + "\n" for r in lists)
        data = head + body.encode()
    else:
        o = "<" if fmt.endswith("little_endian") else ">"
        data = head + nodes.astype(o + "f8").tobytes()
        for r in lists:
            data += np.uint8(len(r)).tobytes() + np.asarray(r, o + "i4").tobytes()
    cut = draw(st.integers(0, 2))
    return data[: len(data) - cut * 5] if cut else data


@given(data=ply_bytes())
@FUZZ
def test_random_ply_loads_finite_or_refuses(tmp_path, data):
    p = tmp_path / "fuzz.ply"
    p.write_bytes(data)
    _load_or_refuse(p)


@given(
    data=st.binary(max_size=400),
    ext=st.sampled_from([".obj", ".stl", ".ply", ".off", ".glb", ".gltf"]),
)
@FUZZ
def test_random_bytes_load_finite_or_refuse(tmp_path, data, ext):
    p = tmp_path / f"fuzz{ext}"
    p.write_bytes(data)
    _load_or_refuse(p)


# --------------------------------------------------------------------------- scene parser

toml_value = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(10**6), 10**6),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=8),
        st.sampled_from(["phong", "flat", "none", "#ff0000", "hsv(1,1,1)", "point"]),
    ),
    lambda children: st.one_of(
        st.lists(children, max_size=4), st.dictionaries(st.text(max_size=6), children, max_size=3)
    ),
    max_leaves=8,
)
KEYS = {
    "camera": ["eye", "target", "up", "fov", "projection", "near", "far", "height"],
    "render": [
        "shading",
        "width",
        "height",
        "background",
        "samples",
        "wireframe",
        "node_normals",
        "cull_back",
        "debug_nonfinite",
    ],
    "material": [
        "ka",
        "kd",
        "ks",
        "n",
        "ambient_color",
        "diffuse_color",
        "specular_color",
        "emission",
        "file_colors",
    ],
    "light": ["type", "direction", "position", "intensity"],
    "ambient": ["intensity"],
}


@st.composite
def scene_dict(draw) -> dict:
    d: dict = {"mesh": {"path": "m.obj"}}
    for table, keys in KEYS.items():
        if draw(st.booleans()):
            t = {k: draw(toml_value) for k in draw(st.lists(st.sampled_from(keys), max_size=4))}
            d[table] = [t] if table == "light" and draw(st.booleans()) else t
    if draw(st.booleans()):
        d["mesh"]["transform"] = {"scale": draw(toml_value), "translate": draw(toml_value)}
    if draw(st.booleans()):
        d[draw(st.text(max_size=5))] = draw(toml_value)
    return d


def _finite_tuple(v) -> bool:
    return v is None or all(math.isfinite(x) for x in v)


@given(data=scene_dict())
@FUZZ
@example(data={"mesh": {"path": "m.obj"}, "\n": 1})  # found by a deeper run: a newline key
def test_scene_parser_accepts_valid_or_refuses_with_one_line(data):
    try:
        s = parse_scene(data, "fuzz.toml", Path("/tmp"))
    except SceneError as e:
        msg = str(e)
        assert "\n" not in msg and msg.startswith("fuzz.toml"), msg
        return
    cam = s.camera
    assert _finite_tuple(cam.eye) and _finite_tuple(cam.target) and _finite_tuple(cam.up)
    assert any(cam.up) and 0.0 < cam.fov < 180.0
    assert 1 <= s.render.width <= 16384 and 1 <= s.render.height <= 16384
    for light in s.lights or ():
        assert _finite_tuple(light.vector) and _finite_tuple(light.intensity)
        assert light.type == "point" or any(light.vector)
    m = s.meshes[0].material
    assert all(math.isfinite(x) and x >= 0 for x in (m.ka, m.kd, m.ks, m.n))
    assert all(x != 0 and math.isfinite(x) for x in s.meshes[0].transform.scale)


@given(data=scene_dict())
@settings(max_examples=25, deadline=None, derandomize=True)
def test_parsed_scenes_resolve_to_finite_matrices(data):
    """Whatever parses also frames: finite view and projection, or one SceneError line."""
    from viewer.rendering import camera as cam

    try:
        s = parse_scene(data, "fuzz.toml", Path("/tmp"))
        v = cam.frame(s.camera, np.zeros(3), 1.0, s.render.width / s.render.height)
    except ViewerError as e:
        assert "\n" not in str(e)
        return
    assert np.isfinite(v.view_matrix()).all() and np.isfinite(v.projection_matrix()).all()


@pytest.mark.parametrize("ext", [".obj", ".stl", ".ply"])
def test_fuzz_harness_sees_a_valid_mesh(tmp_path, ext):
    """The harness itself: a valid triangle in each format loads (the fuzz can fail)."""
    p = tmp_path / f"ok{ext}"
    import trimesh

    trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False).export(p)
    geo = load_geometry(p)
    _check_geometry(geo)
    assert len(geo.cells) == 1
