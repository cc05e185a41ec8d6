"""The real-file corpus (../shared/meshes, trimesh's test models): every file renders in every
method without a non-finite pixel and with no covered pixel below the ambient floor (every
term of the model is >= 0, so I >= ka*Ca*Ia), printing a warning line only where it is
repaired; empty.stl is refused with one line and exit 2.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import MESHES

from viewer.checking import model
from viewer.errors import MeshError
from viewer.geometry.mesh import load_geometry
from viewer.scene.spec import Material, MeshSpec, Render, Scene

METHODS = ("flat", "gouraud", "phong")
FILES = sorted(p.name for p in MESHES.iterdir()
               if p.is_file() and p.suffix.lower() in {".obj", ".stl", ".ply", ".glb"})
REFUSED = {"empty.stl"}
# What each repaired file must say on its one warning line (from the corpus README).
WARNINGS = {
    "capsule.obj": "dropped 200 of 10200 cells (200 fewer than 3 distinct nodes)",
    "nancolor.obj": "colours contain NaN or inf; file colours dropped",
}


def test_the_corpus_is_there():
    assert len(FILES) == 20, FILES


def _scene(name: str) -> Scene:
    return Scene(meshes=(MeshSpec(path=MESHES / name),),
                 render=Render(width=160, height=120, samples=0, debug_nonfinite=True))


@pytest.mark.parametrize("name", [f for f in FILES if f not in REFUSED])
def test_every_corpus_file_renders_finite_in_every_method(renderer, capfd, name):
    renderer.geometry_cache.clear()  # load afresh: its warnings are printed again
    capfd.readouterr()
    sc = _scene(name)
    loaded = renderer.load(sc)
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    if name in WARNINGS:
        assert len(err) == 1 and name in err[0] and WARNINGS[name] in err[0], err
    else:
        assert err == [], err
    geo = loaded.geometries[0]
    floor = None
    if geo.node_colors is None:
        m = Material()
        floor = model.to_pixels(m.ka * np.asarray(m.ambient_color) * np.asarray(sc.ambient))
    for method in METHODS:
        img = renderer.render(sc, shading=method)
        mag = (img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 255)
        assert not mag.any(), f"{name} {method}: {int(mag.sum())} non-finite pixels"
        cov = img.max(axis=2) > 0
        assert cov.mean() > 0.005, f"{name} {method}: coverage {cov.mean():.4f}"
        if floor is not None:
            dark = (img[cov].astype(int) < floor.astype(int) - 1).any(axis=1)
            assert not dark.any(), f"{name} {method}: {int(dark.sum())} pixels below ambient"
    assert capfd.readouterr().err == ""  # rendering itself warns about nothing


def test_empty_stl_is_refused_with_one_line_and_exit_2(tmp_path):
    with pytest.raises(MeshError) as e:
        load_geometry(MESHES / "empty.stl")
    assert "\n" not in str(e.value) and "nothing to draw" in str(e.value)
    out = tmp_path / "empty.png"
    r = subprocess.run([sys.executable, "-m", "viewer", "shot", str(MESHES / "empty.stl"), "-o",
                        str(out)], capture_output=True, text=True, check=False)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "empty.stl" in lines[0] and "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["bunny.ply", "chair_model.obj", "capsule.obj", "busted.STL",
                                  "teapot.stl"])
def test_node_normals_of_stiff_files_are_unit_and_finite(name):
    """These files give trimesh NaN or zero node normals (README): ours are all unit."""
    geo = load_geometry(MESHES / name)
    n = geo.node_normals()
    assert np.isfinite(n).all()
    assert np.abs(np.linalg.norm(n, axis=1) - 1.0).max() < 1e-9
    used = np.unique(geo.cells)
    cn = geo.cell_normals()
    assert np.isfinite(cn).all()
    # every used node's normal agrees in orientation with at least one adjacent cell
    c = geo.cells.astype(np.int64)
    dots = np.einsum("ij,ij->i", np.repeat(cn, 3, axis=0), n[c.reshape(-1)])
    best = np.full(len(geo.nodes), -2.0)
    np.maximum.at(best, c.reshape(-1), dots)
    assert (best[used] > 0).all()
