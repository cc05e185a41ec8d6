"""The suite carries its own data: every data path lies inside the repository, only
datapaths.py names the optional extra corpus, and the guard in conftest.py catches a test
that reads a data file from anywhere else."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import conftest
import datapaths
from datapaths import MESHES, ROOT


def test_every_data_folder_is_inside_the_repository():
    for name in ("DATA", "MESHES", "GOLDEN", "EXAMPLES", "ASSETS"):
        folder = getattr(datapaths, name)
        assert folder.is_dir() and folder.resolve().is_relative_to(ROOT), (name, folder)
    meshes = {p.name for p in MESHES.iterdir()}
    assert {"README.md", "LICENSE-trimesh.md"} <= meshes and len(meshes) > 30


def test_only_datapaths_names_the_extra_corpus():
    for f in sorted((ROOT / "tests").glob("*.py")):
        if f.name not in ("datapaths.py", "test_datapaths.py"):
            text = f.read_text(encoding="utf-8")
            assert '"shared"' not in text and "../shared" not in text, f.name


def test_the_mesh_readme_lists_every_mesh():
    readme = (MESHES / "README.md").read_text(encoding="utf-8")
    for p in MESHES.iterdir():
        if p.name not in ("README.md", "LICENSE-trimesh.md"):
            assert f"`{p.name}`" in readme, p.name


def test_a_data_file_read_outside_the_repository_is_caught():
    with tempfile.TemporaryDirectory() as d:  # outside the repository and pytest's tmp_path
        outside = Path(os.path.realpath(d)) / "outside.ply"
        outside.write_bytes(b"ply\n")
        conftest._OUTSIDE.clear()
        outside.read_bytes()
        assert conftest._OUTSIDE == [str(outside)]
        conftest._OUTSIDE.clear()
        subprocess.run([sys.executable, "-c", "pass", str(outside)], check=True)
        assert conftest._OUTSIDE == [str(outside)]  # handed to a child process: a read too
        conftest._OUTSIDE.clear()
        (MESHES / "soup.stl").read_bytes()  # inside: fine
        assert conftest._OUTSIDE == []
