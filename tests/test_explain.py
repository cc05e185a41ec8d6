"""`viewer shot --explain`, and what each command leaves out (subprocesses, like a user)."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
from datapaths import ASSETS, ROOT

pytestmark = pytest.mark.gpu  # every test here renders

STAGES = ("load", "normals", "upload", "compile", "draw", "read-back", "encode")


def run(*args: str, importtime: bool = False) -> subprocess.CompletedProcess:
    cmd = [sys.executable, *(["-X", "importtime"] if importtime else []), "-m", "viewer", *args]
    return subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=120, cwd=ROOT)


def explain(tmp_path, *args: str) -> str:
    p = run(
        "shot",
        *args,
        "-o",
        str(tmp_path / "out.png"),
        "--size",
        "200x150",
        "--explain",
        "--backend",
        "egl",
    )
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "out.png").stat().st_size > 0
    return p.stdout


def timings(text: str) -> dict[str, float]:
    return {
        m.group(1): float(m.group(2))
        for m in re.finditer(r"^\s{4}([a-z-]+)\s+(-?\d+\.\d+)(?:\s|$)", text, re.MULTILINE)
    }


def buffers(text: str) -> dict[str, int]:
    return {
        m.group(1): int(m.group(2).replace(",", ""))
        for m in re.finditer(r"^\s{4}\S+?:(a_\w+|cells)\s+([\d,]+)$", text, re.MULTILINE)
    }


@pytest.fixture(scope="module")
def default_counts() -> tuple[int, int]:
    from viewer.geometry.mesh import load_geometry

    g = load_geometry(ASSETS / "default.ply")
    return len(g.nodes), len(g.cells)


def test_explain_default_scene(tmp_path, default_counts):
    out = explain(tmp_path)
    n, m = default_counts
    assert (
        "program phong (mesh 0): SHADING_PHONG HAS_AMBIENT HAS_DIFFUSE HAS_SPECULAR "
        "SPECULAR_SQUARINGS=5 NUM_DIR_LIGHTS=1 NUM_POINT_LIGHTS=1\n"
    ) in out
    assert "    attributes: a_pos, a_normal\n" in out
    assert "left out:   emission: Ie is zero" in out
    assert "left out:   colour attribute: the mesh has no colours" in out
    assert buffers(out) == {"a_pos": 12 * n, "a_normal": 12 * n, "cells": 12 * m}
    assert (
        f"total {24 * n + 12 * m:>13,}".split()
        == re.search(r"^\s+total\s+[\d,]+$", out, re.MULTILINE).group(0).split()
    )
    uniforms = re.search(r"uniforms:\s+(.*)", out).group(1).split(", ")
    assert {
        "u_base",
        "u_dir_specular[1]",
        "u_point_specular[1]",
        "u_point_pos[1]",
        "u_dir_L[1]",
        "u_eye",
    } <= set(uniforms)
    assert "u_n" not in uniforms  # n = 32 = 2^5: squarings
    t = timings(out)
    assert set(STAGES) <= set(t), t
    assert all(t[s] >= 0 for s in STAGES) and t["compile"] > 0 and t["draw"] > 0
    assert sum(t[s] for s in (*STAGES, "parse")) <= t["total"] + 0.05
    assert "programs compiled: 1 (1 distinct)" in out
    assert "values compiled in: 0 program(s)" in out  # one draw: values stay uniforms


def test_explain_flat_single_light_ks0(tmp_path, default_counts):
    out = explain(tmp_path, str(ASSETS / "flat_single_light.toml"))
    n, m = default_counts
    assert (
        "program flat (mesh 0): SHADING_FLAT HAS_AMBIENT HAS_DIFFUSE NUM_DIR_LIGHTS=1 "
        "NUM_POINT_LIGHTS=0\n"
    ) in out
    assert "    attributes: a_pos\n" in out
    assert "left out:   specular: ks = 0" in out
    assert "left out:   point-light code: no point lights" in out
    assert "data left out: mesh 0: node normals never computed" in out
    assert buffers(out) == {"a_pos": 12 * n, "cells": 12 * m}  # no a_normal
    uniforms = re.search(r"uniforms:\s+(.*)", out).group(1).split(", ")
    assert not {u for u in uniforms if u.startswith(("u_dir_specular", "u_n", "u_point", "u_eye"))}
    assert {"u_base", "u_dir_L[1]", "u_dir_diffuse[1]"} <= set(uniforms)
    t = timings(out)
    assert "normals" not in t  # never computed, so never timed
    assert set(STAGES) - {"normals"} <= set(t)


def test_explain_all_methods_lists_three_programs(tmp_path):
    out = explain(tmp_path, "--shading", "all")
    programs = re.findall(r"^  program (\w+) \(mesh 0\)", out, re.MULTILINE)
    assert programs == ["flat", "gouraud", "phong"]
    assert "programs compiled: 3 (3 distinct)" in out


def imported(stderr: str) -> set[str]:
    """Top-level module names from `python -X importtime` output."""
    names = set()
    for line in stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+\d+ \|\s*(\S+)", line)
        if m:
            names.add(m.group(1).split(".")[0])
    return names


def test_shot_never_imports_glfw(tmp_path):
    p = run(
        "shot",
        "-o",
        str(tmp_path / "a.png"),
        "--size",
        "64x48",
        "--backend",
        "egl",
        importtime=True,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    mods = imported(p.stderr)
    assert {"moderngl", "numpy"} <= mods  # the check sees real imports
    assert "glfw" not in mods
    # the built-in mesh is a plain file: read without trimesh, written without Pillow (#17)
    assert "trimesh" not in mods and "PIL" not in mods


def test_compare_imports_neither_moderngl_nor_trimesh(tmp_path):
    from PIL import Image

    a = np.zeros((16, 16, 3), np.uint8)
    Image.fromarray(a).save(tmp_path / "a.png")
    Image.fromarray(a).save(tmp_path / "b.png")
    p = run("compare", str(tmp_path / "a.png"), str(tmp_path / "b.png"), importtime=True)
    assert p.returncode == 0, p.stderr[-2000:]
    mods = imported(p.stderr)
    assert {"numpy", "PIL"} <= mods
    assert not {"moderngl", "trimesh", "glfw"} & mods
