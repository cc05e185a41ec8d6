"""Each side reader gets what the one read of a file gave (review finding 2, 3): a glTF's JSON
is parsed once by the viewer's code, whatever reads it (layout check, poses, materials), and a
3MF is unzipped and checked once (trimesh's archive and the colours both from that)."""

from __future__ import annotations

import json
import sys

import numpy as np
from test_file_colors import GROUP, SQUARE, quad_glb, write_3mf
from test_poses import _skinned_figure

from viewer.geometry.readers import read_mesh


def _viewer_json_parses(monkeypatch, path) -> int:
    """How many json.loads calls made by modules of the viewer package the load takes."""
    calls = []
    loads = json.loads

    def counting(*args, **kwargs):
        caller = sys._getframe(1).f_globals.get("__name__", "")
        calls.append(caller)
        return loads(*args, **kwargs)

    monkeypatch.setattr(json, "loads", counting)
    read_mesh(path)
    monkeypatch.setattr(json, "loads", loads)
    return sum(c.split(".")[0] == "viewer" for c in calls)


def test_gltf_json_parsed_once_per_load(tmp_path, monkeypatch):
    """A material's GLB, a skinned .gltf and .glb (posed): one parse each (were 2 to 4)."""
    mat = {"name": "m", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 0.125, 1.0]}}
    glb = quad_glb(tmp_path / "q.glb", mat)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    gltf, _ = _skinned_figure(tmp_path / "a")
    skinned_glb, _ = _skinned_figure(tmp_path / "b", ".glb")
    for path in (glb, gltf, skinned_glb):
        assert _viewer_json_parses(monkeypatch, path) == 1, path.name


def test_factors_exact_found_by_name_or_by_content(tmp_path):
    """baseColorFactor 0.002 (trimesh keeps 1/255) read as the JSON writes it, the material
    found by its unique name or, unnamed, by what it holds: one matching for both."""
    factor = [0.002, 0.5, 0.25, 1.0]
    for k, name in enumerate(("lone", None)):
        mat: dict = {"pbrMetallicRoughness": {"baseColorFactor": factor}}
        if name is not None:
            mat["name"] = name
        raw = read_mesh(quad_glb(tmp_path / f"q{k}.glb", mat))
        (fm,) = raw.part_materials
        assert fm.diffuse == (0.002, 0.5, 0.25), name


def test_3mf_unzipped_once_and_coloured(tmp_path, monkeypatch):
    """One read of the archive's members; the colour reader gets the checked model part
    (the triangles' colours as written: #FF0000 and #2040C0)."""
    from viewer.geometry import archives

    reads = []
    read_members = archives.read_members

    def counting(*args, **kwargs):
        reads.append(args[0])
        return read_members(*args, **kwargs)

    monkeypatch.setattr(archives, "read_members", counting)
    path = write_3mf(
        tmp_path / "g.3mf", GROUP, [("", SQUARE, ['pid="1" p1="0"', 'pid="1" p1="2"'])]
    )
    raw = read_mesh(path)
    assert len(reads) == 1
    colors = np.asarray(raw.cell_colors, np.float64)
    assert np.allclose(colors[:, :3], [[1.0, 0.0, 0.0], [32 / 255, 64 / 255, 192 / 255]])
