"""The real-file corpus (tests/data/meshes: trimesh's test models, see its README): every file
renders in every method without a non-finite pixel and with no covered pixel below the ambient
floor (every term of the model is >= 0, so I >= ka*Ca*Ia), printing warning lines only where
it is repaired or loses something; files with nothing to draw and unsupported formats are
refused with one line and exit 2. The optional extra corpus (datapaths.shared_meshes(), when
present) gets the same render-or-refuse check for files this copy does not have.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES, shared_meshes, shared_reason

from viewer.checking import model
from viewer.errors import MeshError
from viewer.geometry.mesh import load_geometry
from viewer.geometry.readers import SUPPORTED
from viewer.scene.spec import Material, MeshSpec, Render, Scene

METHODS = ("flat", "gouraud", "phong")
FILES = sorted(p.name for p in MESHES.iterdir() if p.is_file() and p.suffix.lower() in SUPPORTED)
REFUSED = {"empty.stl": "nothing to draw"}  # refused in one line
# Drawn through an optional reader package (the `formats` extra): without it, one line.
OPTIONAL = {".3mf": "networkx", ".dae": "collada"}
MARKS = {"points_ascii.ply", "points_cloudcompare.xyz", "obj_wireframe.obj"}  # no cells
# The warning lines each file must print, in order (repairs, and what is not drawn).
MISSING = "(not found beside the mesh file)"  # an MTL the OBJ names but the model lacks
WARNINGS = {
    "capsule.obj": ["dropped 200 of 10200 cells (200 fewer than 3 distinct nodes)"],
    "chair_model.obj": [f"side files not read: model.mtl {MISSING}"],
    "notenoughindices.obj": [f"side files not read: surface.mtl {MISSING}"],
    "polygonfaces.obj": [f"side files not read: surface.mtl {MISSING}"],
    "quadknot.obj": [f"side files not read: ./quadknot.obj.mtl {MISSING}"],
    "wallhole.obj": [f"side files not read: 00.mtl {MISSING}"],
    "nancolor.obj": ["colours contain NaN or inf; file colours dropped"],
}
KNOWN_WRONG: dict[str, str] = {}  # file -> why, for a strict xfail (none today)


def test_the_corpus_is_there():
    assert len(FILES) == 30, FILES
    assert set(REFUSED) | set(WARNINGS) | set(KNOWN_WRONG) | MARKS <= set(FILES)


def _scene(name: str) -> Scene:
    return Scene(
        meshes=(MeshSpec(path=MESHES / name),),
        render=Render(width=160, height=120, samples=0, debug_nonfinite=True),
    )


@pytest.mark.parametrize(
    "name",
    [
        pytest.param(f, marks=pytest.mark.xfail(strict=True, reason=KNOWN_WRONG[f]))
        if f in KNOWN_WRONG
        else f
        for f in FILES
        if f not in REFUSED
    ],
)
def test_every_corpus_file_renders_finite_in_every_method(renderer, capfd, name):
    renderer.geometry_cache.clear()  # load afresh: its warnings are printed again
    capfd.readouterr()
    sc = _scene(name)
    loaded = renderer.load(sc)
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    expected = WARNINGS.get(name, [])
    assert len(err) == len(expected), err
    for line, want in zip(err, expected, strict=True):
        assert line.startswith("viewer: warning: ") and name in line and want in line, err
    geo = loaded.geometries[0]
    floor = None
    assert (geo.kind != "cells") == (name in MARKS), geo.kind
    if geo.kind == "cells" and geo.node_colors is None and not geo.parts and sc.output == "linear":
        # The scene's own material everywhere (no file materials): I >= ka*Ca*Ia.
        m = Material()
        floor = model.to_pixels(m.ka * np.asarray(m.ambient_color) * np.asarray(sc.ambient))
    for method in METHODS:
        img = renderer.render(sc, shading=method)
        mag = (img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 255)
        assert not mag.any(), f"{name} {method}: {int(mag.sum())} non-finite pixels"
        cov = img.max(axis=2) > 0
        least = 0.0002 if name in MARKS else 0.005  # a few points of 3 px
        assert cov.mean() > least, f"{name} {method}: coverage {cov.mean():.4f}"
        if floor is not None:
            dark = (img[cov].astype(int) < floor.astype(int) - 1).any(axis=1)
            # Gouraud: one pixel may fall below. From teapot.stl's Z-up default view llvmpipe
            # gives one pixel (3 levels under) less than the three node values of the front
            # cell its centre lies in, at 160x120 only: none at 161x121, 320x240 or 800x600,
            # none in flat or Phong, none with no light (a rasterisation artefact, not the
            # model: every node's I is at least the floor).
            allowed = 1 if method == "gouraud" else 0
            assert dark.sum() <= allowed, f"{name} {method}: {int(dark.sum())} pixels below ambient"
    assert capfd.readouterr().err == ""  # rendering itself warns about nothing


def _refused_in_one_line(path, tmp_path, problem: str) -> None:
    out = tmp_path / "refused.png"
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(path), "-o", str(out), "--size", "64x48"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and path.name in lines[0] and problem in lines[0], r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


@pytest.mark.gpu
@pytest.mark.parametrize("name", sorted(REFUSED))
def test_files_with_nothing_to_draw_are_refused_with_one_line_and_exit_2(tmp_path, name):
    with pytest.raises(MeshError) as e:
        load_geometry(MESHES / name)
    assert "\n" not in str(e.value) and REFUSED[name] in str(e.value)
    _refused_in_one_line(MESHES / name, tmp_path, REFUSED[name])


@pytest.mark.gpu
@pytest.mark.parametrize("name", sorted(f for f in FILES if Path(f).suffix.lower() in OPTIONAL))
def test_a_missing_optional_reader_is_one_line_naming_the_extra(tmp_path, name):
    """Without the `formats` extra a 3MF or COLLADA file is one line saying what to install."""
    out = tmp_path / "refused.png"
    blocked = OPTIONAL[Path(name).suffix.lower()]
    code = (
        f"import sys; sys.modules[{blocked!r}] = None; from viewer.cli import main; "
        f"sys.exit(main(['shot', {str(MESHES / name)!r}, '-o', {str(out)!r}, '--size', '64x48']))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and name in lines[0] and "viewer[formats]" in lines[0], r.stderr
    assert "Traceback" not in r.stderr and not out.exists()


def _extra_corpus() -> list:
    folder = shared_meshes()
    if folder is None:
        return [pytest.param(None, marks=pytest.mark.skip(reason=shared_reason()))]
    ours = {p.name: p.stat().st_size for p in MESHES.iterdir()}
    extra = sorted(
        p
        for p in folder.iterdir()
        if p.is_file() and p.suffix.lower() in SUPPORTED and ours.get(p.name) != p.stat().st_size
    )  # new, or not our copy
    return extra or [
        pytest.param(
            None, marks=pytest.mark.skip(reason=f"{folder} holds no mesh this repository lacks")
        )
    ]


@pytest.mark.gpu
@pytest.mark.shared_corpus
@pytest.mark.parametrize("path", _extra_corpus(), ids=lambda p: getattr(p, "name", "none"))
def test_extra_corpus_files_render_or_are_refused_in_one_line(tmp_path, path):
    out = tmp_path / "extra.png"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "viewer",
            "shot",
            str(path),
            "-o",
            str(out),
            "--size",
            "96x72",
            "--samples",
            "0",
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert "Traceback" not in r.stderr, r.stderr
    if r.returncode == 0:
        assert out.exists() and np.asarray(__import__("PIL.Image").Image.open(out)).max() > 0
    else:
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert not out.exists()


@pytest.mark.parametrize(
    "name", ["bunny.ply", "chair_model.obj", "capsule.obj", "busted.STL", "teapot.stl"]
)
def test_node_normals_of_stiff_files_are_unit_and_finite(name):
    """These files give trimesh NaN or zero node normals (tests/data/meshes/README.md); ours
    are all unit."""
    geo = load_geometry(MESHES / name)
    geo = geo.with_node_normals()
    n = geo.normals()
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
