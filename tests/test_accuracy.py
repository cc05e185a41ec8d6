"""`viewer accuracy` and its exact surfaces: ray casts checked against the surfaces' own
equations and independent root finders, the report's JSON against its contract, and Phong's
error falling as cells are added. Tiny levels and sizes keep this fast."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from datapaths import MESHES, ROOT

from viewer.checking import accuracy, exact
from viewer.rendering import camera
from viewer.scene.spec import Camera, Material

pytestmark = pytest.mark.gpu  # runs viewer commands that make GL contexts


def _view(surface, w=65, h=49):
    c, r = surface.bounds
    return camera.frame(Camera(), c, r, w / h)


# --------------------------------------------------------------------------- exact surfaces


def test_sphere_cast_hits_the_sphere_on_the_near_side():
    s = exact.Sphere(centre=(0.5, -0.25, 2.0), radius=1.5)
    v = _view(s, 80, 60)
    o, d = exact.pixel_rays(v, 80, 60)
    hits = s.cast(o, d)
    P, N = hits.P[hits.mask], hits.N[hits.mask]
    assert 0.2 < hits.mask.mean() < 0.9
    np.testing.assert_allclose(np.linalg.norm(P - s.centre, axis=1), 1.5, atol=1e-12)
    np.testing.assert_allclose(N, (P - s.centre) / 1.5, atol=1e-12)
    # The near root: the hit is in front of the eye and faces it.
    assert (np.einsum("ij,ij->i", N, v.eye - P) > 0).all()
    # Rays that miss pass farther than r from the centre.
    dm = d[~hits.mask]
    oc = np.asarray(s.centre) - v.eye
    dist = np.linalg.norm(oc - np.einsum("ij,j->i", dm, oc)[:, None] * dm, axis=1)
    assert (dist >= 1.5 - 1e-12).all()


def test_torus_cast_matches_its_equation_and_numpy_roots():
    t = exact.Torus()
    v = _view(t, 96, 72)
    o, d = exact.pixel_rays(v, 96, 72)
    hits = t.cast(o, d)
    P = hits.P[hits.mask]
    # Distance from the core circle equals the minor radius: |(rho - R, z)| = r.
    q = (P - np.asarray(t.centre)) @ t.frame.T
    rho = np.hypot(q[:, 0], q[:, 1])
    tube = np.hypot(rho - t.major, q[:, 2])
    assert np.median(np.abs(tube - t.minor)) < 1e-12
    assert np.abs(tube - t.minor).max() < 1e-6  # grazing rays: a double root
    # Analytic normal: from the core circle's nearest point to P.
    core = q * np.array([1.0, 1.0, 0.0]) * (t.major / rho[:, None])
    n_local = (q - core) / t.minor
    np.testing.assert_allclose(hits.N[hits.mask] @ t.frame.T, n_local, atol=1e-6)
    # The first positive real root of the quartic, found independently by np.roots.
    rng = np.random.default_rng(1)
    eye = np.broadcast_to(o, d.shape)
    for i, j in np.argwhere(np.ones(hits.mask.shape, bool))[rng.choice(hits.mask.size, 60)]:
        c = t.quartic(eye[i, j][None], d[i, j][None])[0]
        roots = np.roots(c)
        real = roots[(np.abs(roots.imag) < 1e-7) & (roots.real > 0)].real
        if hits.mask[i, j]:
            assert len(real) and abs(real.min() - np.linalg.norm(hits.P[i, j] - eye[i, j])) < 1e-7
        else:
            assert len(real) == 0


def test_tessellations_have_80_times_4_to_the_k_cells_with_nodes_on_the_surface():
    s, t = exact.Sphere(), exact.Torus()
    for k in range(3):
        sn, sc = s.tessellate(k + 1)
        tn, tc = t.tessellate(k)
        assert len(sc) == len(tc) == 80 * 4**k
        np.testing.assert_allclose(np.linalg.norm(sn, axis=1), 1.0, atol=1e-14)
        np.testing.assert_allclose(t.sdf(tn), 0.0, atol=1e-14)
        # Closed surfaces: every edge is shared by exactly two cells (Euler: V - E + F).
        assert len(sn) - len(sc) * 3 // 2 + len(sc) == 2
        assert len(tn) - len(tc) * 3 // 2 + len(tc) == 0


def test_exact_image_centre_pixel_is_the_model_by_hand():
    """Centre pixel of the sphere: N = V = +z, L = (1,1,1)/sqrt(3) (accuracy's one light: the
    default kit's key)."""
    s = exact.Sphere()
    scene = accuracy._scene(65, 49)
    view, lights, _ = accuracy._frames(scene, *s.bounds)
    img, mask = accuracy.exact_image(s, view, lights, scene, 65, 49)
    m = Material()
    ndl = 1 / math.sqrt(3)
    rv = ndl  # R = 2(N.L)N - L = (-1, -1, 1)/sqrt(3); R.V = 1/sqrt(3)
    want = [
        m.ka * ca + m.kd * cd * ndl + m.ks * rv**m.n
        for ca, cd in zip(m.ambient_color, m.diffuse_color, strict=True)
    ]
    assert mask[24, 32]
    np.testing.assert_array_equal(img[24, 32], np.rint(255 * np.clip(want, 0, 1)))
    assert not mask[0, 0] and (img[0, 0] == 0).all()


def test_compare_counts_interior_and_silhouette():
    ref = np.zeros((9, 9, 3), np.uint8)
    cov = np.zeros((9, 9), bool)
    cov[2:7, 2:7] = True
    ref[cov] = 100
    img = ref.copy()
    img[4, 4] = 110  # interior: the 3x3 centre of the 5x5 square survives erosion
    img[2, 2] = 0  # a silhouette pixel: not counted in the interior error
    res = accuracy.error_against_exact(img, cov, ref, cov)
    assert res["pixels"] == 9
    assert res["max"] == 10
    assert res["mean"] == pytest.approx(10 / 9)
    assert res["rmse"] == pytest.approx(math.sqrt(100 / 9))
    assert res["silhouette_pixels"] == 25 - 9


# --------------------------------------------------------------------------- the command


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", "accuracy", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def report():
    r = _run("--json", "--levels", "3", "--size", "96x72", "--repeats", "1")
    assert r.returncode == 0, r.stderr
    return r


def test_json_holds_only_records_with_typed_keys(report):
    records = json.loads(report.stdout)  # nothing else on stdout
    assert isinstance(records, list) and len(records) == 2 * 3 * 3
    for x in records:
        for k in ("method", "surface", "reference", "evaluated_per"):
            assert isinstance(x[k], str)
        for k in ("cells", "nodes", "evaluations", "pixels", "silhouette_pixels"):
            assert isinstance(x[k], int) and x[k] >= 0
        for k in ("rmse", "mean", "max", "gpu_ms", "wall_ms", "silhouette_rmse"):
            assert isinstance(x[k], float) and math.isfinite(x[k])
        assert x["wall_ms"] > 0 and x["pixels"] > 100
        assert 0 <= x["mean"] <= x["rmse"] <= x["max"] <= 255
    assert {x["method"] for x in records} == {"flat", "gouraud", "phong"}
    assert sorted({x["cells"] for x in records}) == [80, 320, 1280]


def test_evaluations_follow_each_method_definition(report):
    for x in json.loads(report.stdout):
        if x["method"] == "flat":
            assert x["evaluations"] == x["cells"]
        elif x["method"] == "gouraud":
            assert x["evaluations"] == x["nodes"]
        else:  # fragments passing the depth test: at least the covered interior
            assert x["evaluations"] >= x["pixels"]


def test_phong_error_falls_with_cells(report):
    records = json.loads(report.stdout)
    for surface in ("sphere", "torus"):
        e = [x["rmse"] for x in records if x["surface"] == surface and x["method"] == "phong"]
        assert len(e) == 3 and e[0] > e[1] > e[2], e
        assert e[2] < 2.0
        flat = [x["rmse"] for x in records if x["surface"] == surface and x["method"] == "flat"]
        assert flat[-1] > e[-1]  # at equal cells Phong beats flat


def test_progress_goes_to_stderr_not_stdout(report):
    assert "sphere: exact image" in report.stderr and "torus" in report.stderr
    assert "exact image" not in report.stdout


def test_table_csv_and_plot(tmp_path):
    csv_path, png = tmp_path / "a.csv", tmp_path / "a.png"
    r = _run(
        "--levels",
        "1",
        "--size",
        "48x36",
        "--repeats",
        "1",
        "--surfaces",
        "sphere",
        "--csv",
        str(csv_path),
        "--plot",
        str(png),
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("reference: exact")
    assert "rasterisation" in r.stdout  # the gpu_ms caveat is printed
    rows = csv_path.read_text().splitlines()
    assert rows[0].startswith("surface,method,cells") and len(rows) == 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_user_mesh_is_compared_with_its_subdivision():
    r = _run(str(MESHES / "teapot.stl"), "--json", "--size", "64x48", "--repeats", "1")
    assert r.returncode == 0, r.stderr
    records = json.loads(r.stdout)
    assert [x["method"] for x in records] == ["flat", "gouraud", "phong"]
    assert all("subdivided once (4x cells)" in x["reference"] for x in records)
    assert "reference = Phong" in r.stderr


def test_bad_input_is_one_line_exit_2(tmp_path):
    r = _run(str(tmp_path / "missing.ply"))
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0 and "no such mesh file" in r.stderr
    r = _run("--surfaces", "cube")
    assert r.returncode == 2 and "--surfaces" in r.stderr
