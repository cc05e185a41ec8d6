"""The fast readers (viewer/geometry/fastread.py) give exactly the trimesh path's RawMesh
wherever they accept a file, and hand every other file to it (return None)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import EXAMPLES, MESHES

import viewer.geometry.fastread as fastread
from viewer.errors import MeshError
from viewer.geometry.readers import RawMesh, read_mesh


def _trimesh_path(path: Path, monkeypatch: pytest.MonkeyPatch) -> RawMesh:
    with monkeypatch.context() as m:
        m.setattr(fastread, "read_fast", lambda p: None)
        return read_mesh(path)


def _assert_same(fast: RawMesh, slow: RawMesh, name: str) -> None:
    for f in dataclasses.fields(RawMesh):
        a, b = getattr(fast, f.name), getattr(slow, f.name)
        if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
            assert a is not None and b is not None, (name, f.name, a is None, b is None)
            assert a.dtype == b.dtype and a.shape == b.shape, (name, f.name, a.dtype, b.dtype)
            assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (name, f.name)
        else:
            assert a == b, (name, f.name, a, b)


def _check(path: Path, monkeypatch: pytest.MonkeyPatch) -> bool:
    """True if the fast reader took the file (and gave the trimesh path's result)."""
    fast = fastread.read_fast(path)
    if fast is None:
        return False
    _assert_same(fast, _trimesh_path(path, monkeypatch), path.name)
    # read_mesh takes the fast path for it
    _assert_same(read_mesh(path), fast, path.name)
    return True


REPO_FILES = sorted(
    p
    for folder in (MESHES, EXAMPLES)
    for p in folder.iterdir()
    if p.suffix.lower() in (".ply", ".stl", ".obj")
)


@pytest.mark.parametrize("path", REPO_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_repo_files_read_as_trimesh_reads_them(path, monkeypatch):
    _check(path, monkeypatch)


def test_the_repo_files_it_should_take_it_takes(monkeypatch):
    took = {p.name for p in REPO_FILES if fastread.read_fast(p) is not None}
    # binary STLs and MeshLab's coloured PLY (node and cell colours)
    assert {"20mm-xyz-cube.stl", "teapot.stl", "torus.STL", "cycloidal.ply"} <= took
    assert "ADIS16480.STL" not in took  # ASCII
    assert "bunny.ply" in took  # ASCII PLY as the scanner wrote it (plyascii.py)


# --------------------------------------------------------------------------- PLY variants


def _ply(
    path: Path,
    vprops: list[tuple[str, str]],
    vdata: dict[str, np.ndarray],
    faces: np.ndarray,
    order: str = "<",
    count: str = "uchar",
    index: str = "int",
    fprops: list[tuple[str, str]] = (),
    fdata: dict | None = None,
    name: str = "vertex_indices",
    comments: tuple[str, ...] = ("VCGLIB generated",),
    extra: bytes = b"",
) -> Path:
    np_t = {"float": "f4", "double": "f8", "uchar": "u1", "int": "i4", "uint": "u4", "short": "i2"}
    head = ["ply", f"format binary_{'little' if order == '<' else 'big'}_endian 1.0"]
    head += [f"comment {c}" for c in comments]
    head += [f"element vertex {len(vdata['x'])}"]
    head += [f"property {t} {n}" for n, t in vprops]
    head += [f"element face {len(faces)}", f"property list {count} {index} {name}"]
    head += [f"property {t} {n}" for n, t in fprops]
    head += ["end_header"]
    vd = np.dtype([(n, order + np_t[t]) for n, t in vprops])
    v = np.empty(len(vdata["x"]), vd)
    for n, _ in vprops:
        v[n] = vdata[n]
    fd = np.dtype(
        [("n", order + np_t[count]), ("i", order + np_t[index], 3)]
        + [(n, order + np_t[t]) for n, t in fprops]
    )
    f = np.empty(len(faces), fd)
    f["n"] = 3
    f["i"] = faces
    for n, _ in fprops:
        f[n] = fdata[n]
    path.write_bytes(("\n".join(head) + "\n").encode() + v.tobytes() + f.tobytes() + extra)
    return path


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    from viewer.checking.exact import icosphere

    nodes, cells = icosphere(1)
    return np.asarray(nodes, np.float64), np.asarray(cells, np.int64)


XYZ = [("x", "float"), ("y", "float"), ("z", "float")]
NXYZ = [("nx", "float"), ("ny", "float"), ("nz", "float")]
RGBA = [("red", "uchar"), ("green", "uchar"), ("blue", "uchar"), ("alpha", "uchar")]


def _vdata(nodes: np.ndarray, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    n = len(nodes)
    d = dict(zip("xyz", nodes.T, strict=True))
    unit = nodes / np.linalg.norm(nodes, axis=1, keepdims=True)
    d.update(zip(("nx", "ny", "nz"), unit.T, strict=True))
    d.update({k: rng.integers(0, 256, n) for k in ("red", "green", "blue", "alpha")})
    return d


PLY_CASES = {
    "meshlab normals+colours": {"vprops": XYZ + NXYZ + RGBA},
    "positions only": {"vprops": XYZ},
    "rgb without alpha": {"vprops": XYZ + RGBA[:3]},
    "double positions": {"vprops": [("x", "double"), ("y", "double"), ("z", "double")]},
    "big endian": {"vprops": XYZ + NXYZ, "order": ">"},
    "uint indices, int counts": {"vprops": XYZ, "count": "int", "index": "uint"},
    "vertex_index name": {"vprops": XYZ, "name": "vertex_index"},
    "normals before positions": {"vprops": NXYZ + XYZ},
    "cell colours": {"vprops": XYZ, "fprops": RGBA},
    "node and cell colours": {"vprops": XYZ + RGBA, "fprops": RGBA[:3]},
}


@pytest.mark.parametrize("case", PLY_CASES, ids=str)
def test_ply_variants_read_as_trimesh_reads_them(case, tmp_path, monkeypatch):
    nodes, cells = _icosahedron()
    kw = dict(PLY_CASES[case])
    if "fprops" in kw:
        rng = np.random.default_rng(1)
        kw["fdata"] = {k: rng.integers(0, 256, len(cells)) for k, _ in RGBA}
    path = _ply(tmp_path / "m.ply", vdata=_vdata(nodes), faces=cells, **kw)
    assert _check(path, monkeypatch), case


@pytest.mark.parametrize(
    "damage", ["out-of-range index", "negative index", "nan node", "zero normals", "one colour"]
)
def test_damaged_plys_read_as_trimesh_reads_them(damage, tmp_path, monkeypatch):
    """build() repairs what the reader passes on; both readers must pass on the same."""
    nodes, cells = _icosahedron()
    d = _vdata(nodes)
    if damage == "out-of-range index":
        cells[3, 1] = 10_000
    elif damage == "negative index":
        cells[5, 2] = -7
    elif damage == "nan node":
        d["y"][4] = np.nan
    elif damage == "zero normals":
        for k in ("nx", "ny", "nz"):
            d[k][:] = 0.0
    else:
        for k in ("red", "green", "blue", "alpha"):
            d[k][:] = 200
    path = _ply(tmp_path / "m.ply", XYZ + NXYZ + RGBA, d, cells)
    assert _check(path, monkeypatch), damage


def test_trimesh_written_plys(tmp_path, monkeypatch):
    import trimesh

    nodes, cells = _icosahedron()
    rng = np.random.default_rng(2)
    plain = trimesh.Trimesh(nodes, cells, process=False)
    colored = trimesh.Trimesh(
        nodes, cells, vertex_colors=rng.integers(0, 256, (len(nodes), 4)), process=False
    )
    faced = trimesh.Trimesh(
        nodes, cells, face_colors=rng.integers(0, 256, (len(cells), 4)), process=False
    )
    for name, mesh in (("plain", plain), ("colored", colored), ("faced", faced)):
        path = tmp_path / f"{name}.ply"
        mesh.export(path)
        assert _check(path, monkeypatch), name
    normals = tmp_path / "normals.ply"
    plain.export(normals, vertex_normal=True)
    assert _check(normals, monkeypatch)


FALLBACKS = {
    "uv": lambda p, n, c: _ply(p, XYZ + [("s", "float"), ("t", "float")], _uv(n), c),
    # signed colours (float, uchar and ushort ones are read: tests/test_file_colors.py)
    "short colours": lambda p, n, c: _ply(
        p, XYZ + [("red", "short"), ("green", "short"), ("blue", "short")], _vdata(n), c
    ),
    "extra vertex property": lambda p, n, c: _ply(p, XYZ + [("quality", "float")], _q(n), c),
    "texture comment": lambda p, n, c: _ply(p, XYZ, _vdata(n), c, comments=("TextureFile a.png",)),
    "trailing bytes": lambda p, n, c: _ply(p, XYZ, _vdata(n), c, extra=b"\0" * 13),
    "short indices": lambda p, n, c: _ply(p, XYZ, _vdata(n), c, index="short"),
}


def _uv(nodes: np.ndarray) -> dict:
    d = _vdata(nodes)
    d["s"], d["t"] = nodes[:, 0], nodes[:, 1]
    return d


def _q(nodes: np.ndarray) -> dict:
    d = _vdata(nodes)
    d["quality"] = nodes[:, 2]
    return d


@pytest.mark.parametrize("case", FALLBACKS, ids=str)
def test_other_plys_go_to_trimesh(case, tmp_path):
    nodes, cells = _icosahedron()
    path = tmp_path / "m.ply"
    FALLBACKS[case](path, nodes, cells)
    if case == "short indices":  # handled: any integer type; the check is that it reads
        assert fastread.read_fast(path) is not None
        return
    assert fastread.read_fast(path) is None


def test_polygon_and_truncated_plys_go_to_trimesh(tmp_path):
    nodes, cells = _icosahedron()
    path = _ply(tmp_path / "m.ply", XYZ, _vdata(nodes), cells)
    data = path.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-5])
    assert fastread.read_fast(tmp_path / "cut.ply") is None
    end = data.index(b"end_header\n") + 11 + len(nodes) * 12
    quad = bytearray(data)
    quad[end] = 4  # the first face claims four corners: sizes no longer add up
    (tmp_path / "quad.ply").write_bytes(bytes(quad))
    assert fastread.read_fast(tmp_path / "quad.ply") is None
    edges = data.replace(b"end_header", b"element edge 0\nproperty int vertex1\nend_header")
    (tmp_path / "edge.ply").write_bytes(edges)
    assert fastread.read_fast(tmp_path / "edge.ply") is None


# --------------------------------------------------------------------------- ASCII PLY

ASCII_HEAD = (
    "ply\nformat ascii 1.0\ncomment zipper output\nelement vertex {n}\n{vprops}"
    "element face {m}\nproperty list uchar int vertex_indices\nend_header\n"
)
SCAN = [("x", "float"), ("y", "float"), ("z", "float"), ("confidence", "float")]
SCAN += [("intensity", "float")]


def _ascii(
    path: Path,
    nodes: np.ndarray,
    cells: np.ndarray,
    vprops: list[tuple[str, str]] = SCAN,
    node_fmt: str = "{:.6g}",
    end: str = " \n",
    sep: str = " ",
) -> Path:
    """An ASCII PLY as the Stanford zipper writes one (a trailing space on each node line)."""
    rng = np.random.default_rng(len(nodes))
    extra = rng.uniform(0, 1, (len(nodes), len(vprops) - 3))
    rows = np.column_stack([nodes, extra])
    head = ASCII_HEAD.format(
        n=len(nodes), m=len(cells), vprops="".join(f"property {t} {k}\n" for k, t in vprops)
    )
    body = "".join(sep.join(node_fmt.format(v) for v in r) + end for r in rows)
    body += "".join("3 " + " ".join(map(str, c)) + "\n" for c in cells.tolist())
    path.write_text(head + body)
    return path


def test_ascii_plys_read_as_trimesh_reads_them(tmp_path, monkeypatch):
    import trimesh

    nodes, cells = _icosahedron()
    nodes = nodes * 0.0731 + 0.0123  # decimals that float32 rounds (trimesh's cast)
    took = [
        _ascii(tmp_path / "scan.ply", nodes, cells),
        _ascii(tmp_path / "long.ply", nodes, cells, node_fmt="{:.17g}"),  # float64 digits
        _ascii(tmp_path / "xyz.ply", nodes, cells, vprops=SCAN[:3], end="\n"),
        _ascii(tmp_path / "tabs.ply", nodes, cells, sep="\t"),
        _ascii(tmp_path / "exp.ply", nodes * 1e-7, cells, node_fmt="{:.5e}"),
        _ascii(
            tmp_path / "double.ply",
            nodes,
            cells,
            [("x", "double"), ("y", "double"), ("z", "double")],
        ),
        _ascii(tmp_path / "int-quality.ply", nodes, cells, SCAN[:3] + [("quality", "uchar")]),
    ]
    unterminated = tmp_path / "no-final-newline.ply"
    unterminated.write_bytes(took[0].read_bytes().rstrip(b"\n"))
    took.append(unterminated)
    exported = tmp_path / "trimesh.ply"
    trimesh.Trimesh(nodes, cells, process=False).export(exported, encoding="ascii")
    took.append(exported)
    bad = cells.copy()
    bad[2, 1], bad[4, 0] = 10_000, -3  # passed on for build() to drop, by both readers
    took.append(_ascii(tmp_path / "bad-index.ply", nodes, bad))
    for path in took:
        assert _check(path, monkeypatch), path.name


def test_other_ascii_plys_go_to_trimesh(tmp_path):
    nodes, cells = _icosahedron()
    good = _ascii(tmp_path / "good.ply", nodes, cells).read_bytes()
    head, body = good.split(b"end_header\n")
    head += b"end_header\n"
    first_face = body.index(b"\n3 ") + 1
    cases = {
        "crlf": good.replace(b"\n", b"\r\n"),
        "blank line": head + body.replace(b"\n", b"\n\n", 1),
        "nan": head + b"nan" + body[body.index(b" ") :],
        "quad": head + body[:first_face] + b"4 0 1 2 3" + body[body.index(b"\n", first_face) :],
        "missing number": head + body[body.index(b" ") + 1 :],
        "1-2": head + b"1-2" + body[body.index(b" ") :],
        "fraction index": head
        + body[:first_face]
        + b"3 0 1 2.5"
        + body[body.index(b"\n", first_face) :],
        "colours": _ascii(
            tmp_path / "c.ply", nodes, cells, SCAN[:3] + [("red", "uchar")]
        ).read_bytes(),
        "normals": _ascii(
            tmp_path / "n.ply", nodes, cells, SCAN[:3] + [("nx", "float")]
        ).read_bytes(),
        "lines beyond": good + b"1 2 3\n",
    }
    for case, data in cases.items():
        path = tmp_path / "m.ply"
        path.write_bytes(data)
        assert fastread.read_fast(path) is None, case


# --------------------------------------------------------------------------- STL, OBJ


def test_binary_stls(tmp_path, monkeypatch):
    nodes, cells = _icosahedron()
    rec = np.zeros(len(cells), [("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["v"] = nodes[cells]
    rec["a"] = np.arange(len(cells))  # attribute bytes: ignored by both
    for head in (b"binary" + b" " * 74, b"solid but binary" + b" " * 64):
        path = tmp_path / "m.stl"
        path.write_bytes(head + np.uint32(len(cells)).tobytes() + rec.tobytes())
        assert _check(path, monkeypatch)


def _write(path: Path, text: str) -> Path:
    path.write_bytes(text.encode())
    return path


TETRA_V = "v 0 0 0\nv 1.5e0 0 0\nv 0 1.25E+2 0\nv 0 0 -1e-3\n"
OBJ_TAKEN = {
    "plain": TETRA_V + "f 1 2 3\nf 1 3 4\n",
    "crlf, comments, blank lines": ("# a\n" + TETRA_V + "\n# b\nf 1 2 3\nf 1 3 4\n").replace(
        "\n", "\r\n"
    ),
    "unreferenced nodes": TETRA_V + "v 5 5 5\nf 2 3 4\n",
}
OBJ_REFUSED = {
    "quad": TETRA_V + "f 1 2 3 4\n",
    "normals": TETRA_V + "vn 0 0 1\nf 1 2 3\n",
    "slashes": TETRA_V + "f 1/1 2/2 3/3\n",
    "negative": TETRA_V + "f -1 -2 -3\n",
    "colours": "v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n",
    "material": "mtllib a.mtl\n" + TETRA_V + "usemtl m\nf 1 2 3\n",
    "object": "o a\n" + TETRA_V + "f 1 2 3\n",
    "indented": TETRA_V + " f 1 2 3\n",
    "inline comment": TETRA_V + "f 1 2 3 # x\n",
    "interleaved": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 0 0 1\nf 1 3 4\n",
    "index 0": TETRA_V + "f 0 1 2\n",
    "out of range": TETRA_V + "f 1 2 9\n",
    "nan": TETRA_V.replace("1.5e0", "nan") + "f 1 2 3\n",
    "tab": TETRA_V + "f 1\t2 3\n",
    "bad number": TETRA_V.replace("1.5e0", "1.5.0") + "f 1 2 3\n",
}


@pytest.mark.parametrize("case", OBJ_TAKEN, ids=str)
def test_plain_objs_read_as_trimesh_reads_them(case, tmp_path, monkeypatch):
    assert _check(_write(tmp_path / "m.obj", OBJ_TAKEN[case]), monkeypatch), case


@pytest.mark.parametrize("case", OBJ_REFUSED, ids=str)
def test_other_objs_go_to_trimesh(case, tmp_path):
    assert fastread.read_fast(_write(tmp_path / "m.obj", OBJ_REFUSED[case])) is None


def test_a_larger_obj_as_trimesh_writes_it(tmp_path, monkeypatch):
    import trimesh

    from viewer.checking.exact import icosphere

    nodes, cells = icosphere(4)
    path = tmp_path / "ico.obj"
    trimesh.Trimesh(nodes, cells, process=False).export(path)
    assert _check(path, monkeypatch)


def test_the_fast_path_imports_no_trimesh(tmp_path):
    """What it is for: a plain binary file is read without trimesh's 0.2 s import."""
    nodes, cells = _icosahedron()
    path = _ply(tmp_path / "m.ply", XYZ + NXYZ + RGBA, _vdata(nodes), cells)
    code = (
        "import sys; from viewer.geometry.mesh import load_geometry; "
        f"g = load_geometry({str(path)!r}); g = g.with_node_normals(); "
        "print(len(g.cells), 'trimesh' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == [str(len(cells)), "False"]


def test_a_read_error_is_read_mesh_s_one_line(tmp_path, monkeypatch):
    nodes, cells = _icosahedron()
    path = _ply(tmp_path / "m.ply", XYZ, _vdata(nodes), cells)

    def denied(*args, **kwargs):  # readable when checked, not when read
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(fastread.np, "fromfile", denied)
    with pytest.raises(MeshError, match=r"m\.ply: cannot read the file \(Permission denied\)"):
        read_mesh(path)
