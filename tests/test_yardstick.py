"""The naive floor stays naive (#28): yardsticks/bare_cold.py may only do what the plainest
correct script does. It loads with `trimesh.load(path, process=False)` and uses what that
gives (no `force=`, no scene conversion), merges an STL with trimesh's own
`merge_vertices()` and nothing else, and makes no copy beyond the ones listed here; a new
step (a force, a conversion, a repair, an extra copy) fails a test here, as does a light the
viewer's side does not get.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
import trimesh
from PIL import Image

from viewer.checking import bench as B

SOURCE = (B.BENCH_DIR / "bare_cold.py").read_text()
TREE = ast.parse(SOURCE)
CALLS = [n for n in ast.walk(TREE) if isinstance(n, ast.Call)]


def dotted(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{dotted(node.value)}.{node.attr}"
    return "?"


def test_the_load_is_trimesh_load_with_process_false_and_no_force():
    loads = [c for c in CALLS if dotted(c.func).startswith("trimesh.")]
    assert [dotted(c.func) for c in loads] == ["trimesh.load"]
    (load,) = loads
    kw = {k.arg: k.value for k in load.keywords}
    assert set(kw) == {"process"} and isinstance(kw["process"], ast.Constant)
    assert kw["process"].value is False
    assert not any(k.arg == "force" for c in CALLS for k in c.keywords)


def test_the_mesh_is_used_as_it_comes():
    """What the floor calls on trimesh's object: merge_vertices for an STL, nothing else;
    what it reads: vertices and faces."""
    methods = {dotted(c.func) for c in CALLS if dotted(c.func).startswith("mesh.")}
    assert methods == {"mesh.merge_vertices"}
    reads = {
        n.attr
        for n in ast.walk(TREE)
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "mesh"
    }
    assert reads == {"vertices", "faces", "merge_vertices"}
    for word in ("dump", "to_geometry", "to_mesh", "concatenate", "Scene", "geometry", "process"):
        assert not any(isinstance(n, ast.Attribute) and n.attr == word for n in ast.walk(TREE))
    merge = next(c for c in CALLS if dotted(c.func) == "mesh.merge_vertices")
    assert not merge.args and not merge.keywords  # trimesh's defaults
    guard = next(n for n in ast.walk(TREE) if isinstance(n, ast.If) and merge in ast.walk(n)).test
    assert ".stl" in ast.unparse(guard)  # only an STL, whose corners are separate nodes


def test_no_copy_beyond_the_listed_ones():
    """Each copy a naive script needs, once: the nodes to float32 for the GPU (the loader's
    float64), columns for the bincounts, the indices to uint32 for the GPU; the 4x4 matrix
    and the centre are 16 and 3 numbers."""
    copies = Counter(
        ast.unparse(c)
        for c in CALLS
        if dotted(c.func).split(".")[-1]
        in ("astype", "asarray", "ascontiguousarray", "copy", "array", "stack", "concatenate")
    )
    assert copies == Counter(
        {
            "np.asarray(mesh.vertices, np.float32)": 1,
            "np.ascontiguousarray(v[:, k])": 1,
            "np.ascontiguousarray(f[:, k])": 1,
            "((lo + hi) / 2).astype(np.float32)": 1,
            "np.array([X.min(), Y.min(), Z.min()])": 1,
            "np.array([X.max(), Y.max(), Z.max()])": 1,
            "np.array([[t * h / w, 0, 0, 0], [0, t, 0, 0], [0, 0, (far + near) / (near - far), "
            "2 * far * near / (near - far)], [0, 0, -1, 0]])": 1,
            "mvp.T.astype('f4')": 1,
            "f.astype('u4')": 1,
        }
    ), copies
    # one draw, one resolve at most, one read-back
    names = Counter(dotted(c.func) for c in CALLS)
    assert names["vao.render"] == 1 and names["fbo.read"] == 1
    assert names["ctx.copy_framebuffer"] == 1


def test_the_bench_gives_ours_the_floors_light_and_every_default_its_msaa_floor(tmp_path):
    mesh = tmp_path / "m.ply"
    mesh.write_bytes(b"")
    cmds = B.cold_commands(mesh, (64, 48), tmp_path, [], sys.executable, defaults=True)
    scene = (tmp_path / "m.frames.toml").read_text()
    assert cmds["ours"][4] == str(tmp_path / "m.frames.toml")
    assert "direction = [-1.0, -1.0, -1.0]" in scene and scene.count("[[light]]") == 1
    assert "vec3(0.57735027)" in SOURCE  # the floor's key: towards (1, 1, 1), the same light
    assert cmds["floor4"][-1] == "4" and len(cmds["floor"]) == len(cmds["floor4"]) - 1
    assert cmds["defaults"][4] == str(mesh)  # every default: the bare mesh path
    assert "floor4" not in B.cold_commands(mesh, (64, 48), tmp_path, [], "", defaults=False)


def test_the_cold_order_alternates_and_each_runs_before_each_other_equally():
    names = ["ours", "floor", "defaults", "floor4", "f3d"]
    before = Counter()
    for i in range(4 * len(names)):
        order = B.cold_order(names, i)
        assert sorted(order) == sorted(names)
        if i % 2:
            assert order == B.cold_order(names, i - 1)[::-1]
        for x in range(len(order)):
            for y in range(x + 1, len(order)):
                before[(order[x], order[y])] += 1
    assert all(before[(a, b)] == before[(b, a)] for a in names for b in names if a != b)


@pytest.mark.gpu
@pytest.mark.parametrize("ext", ["ply", "stl"])
def test_the_floor_calls_trimesh_once_and_merges_only_an_stl(tmp_path, ext):
    """Counted where it runs: trimesh's load and every Trimesh method it reaches."""
    mesh = tmp_path / f"m.{ext}"
    trimesh.creation.icosphere(subdivisions=2).export(mesh)
    code = (
        "import runpy, sys, collections, trimesh\n"
        "calls = collections.Counter()\n"
        "def counted(name, fn):\n"
        "    def wrap(*a, **k):\n"
        "        calls[name] += 1\n"
        "        return fn(*a, **k)\n"
        "    return wrap\n"
        "trimesh.load = counted('load', trimesh.load)\n"
        "for name in ('process', 'remove_unreferenced_vertices', "
        "'fix_normals', 'copy', 'update_faces', 'unique_faces', 'merge_vertices'):\n"
        "    setattr(trimesh.Trimesh, name, counted(name, getattr(trimesh.Trimesh, name)))\n"
        "sys.argv = sys.argv[1:]\n"
        "runpy.run_path(sys.argv[0], run_name='__main__')\n"
        "print(dict(calls))\n"
    )
    png = tmp_path / "floor.png"
    floor = str(B.BENCH_DIR / "bare_cold.py")
    got = subprocess.run(
        [sys.executable, "-c", code, floor, str(mesh), str(png), "64", "48"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert got.returncode == 0, got.stderr[-2000:]
    calls = eval(got.stdout.strip().splitlines()[-1])  # noqa: S307 (our own child's dict)
    assert calls == ({"load": 1, "merge_vertices": 1} if ext == "stl" else {"load": 1}), calls


@pytest.mark.gpu
def test_the_msaa_floor_adds_the_fill_light_from_the_lower_left(tmp_path):
    """The 4x MSAA variant draws the default kit: the fill light travels (2, 1, -1), so the
    sphere's lower left (lit by it, hardly by the key) is brighter than in the one-light
    picture, and its upper right (the key's side, which the fill does not reach) is not."""
    mesh = B.icosphere_file(tmp_path, 1280)
    floor = str(B.BENCH_DIR / "bare_cold.py")
    imgs = {}
    for samples in ("0", "4"):
        png = tmp_path / f"floor{samples}.png"
        got = subprocess.run(
            [sys.executable, floor, str(mesh), str(png), "96", "96", samples],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert got.returncode == 0, got.stderr[-2000:]
        imgs[samples] = np.asarray(Image.open(png), np.float64)[..., 0]
    one, kit = imgs["0"], imgs["4"]
    lower_left, upper_right = (slice(58, 70), slice(26, 38)), (slice(20, 30), slice(66, 76))
    assert kit[lower_left].mean() > one[lower_left].mean() + 20
    assert abs(kit[upper_right].mean() - one[upper_right].mean()) < 3
