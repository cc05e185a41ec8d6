"""Scalar fields through a colour map (issue #26, part 1), pixel for pixel against numpy.

A strip of large triangles in the plane z = 0 under an orthographic camera (a pixel centre's
barycentrics are linear in its position), samples 0, linear output. The expected colours are
computed here from the definitions, with the map's table taken from matplotlib directly
(not from viewer's tables): t = clip((s - lo) / (hi - lo), 0, 1); the table's K = 256
entries at t = k / (K - 1), linearly interpolated between. Flat maps the cell's value (the
mean of its nodes); Gouraud interpolates the mapped node colours; Phong maps the
interpolated scalar. Bands: entry floor(t * N) of an N-entry table.
"""

from __future__ import annotations

import dataclasses
import struct
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from test_textures import locate, pixel_centres

from viewer.geometry.memory import raw_from_data
from viewer.geometry.mesh import build, load_geometry
from viewer.scene.memory import Mesh
from viewer.scene.spec import Camera, Light, Material, MeshSpec, Render, Scene

SIZE = (96, 64)
VIEW_HEIGHT = 1.6
UNLIT = Material(ka=1.0, kd=0.0, ks=0.0)
# One pixel step of rounding plus what float32 interpolation and the texture unit's
# filtering add (measured on llvmpipe: at most 1 in 255; stated: 1.5 / 255 in all).
TOL = 1.5 / 255
# The strip: 4 triangles over x in -1.1..1.1, y in -0.7..0.7, node values not linear in
# position (so flat, Gouraud and Phong all differ).
NODES = np.array(
    [[-1.1, -0.7, 0], [-1.1, 0.7, 0], [0.0, -0.7, 0], [0.0, 0.7, 0], [1.1, -0.7, 0], [1.1, 0.7, 0]],
    float,
)
CELLS = np.array([[0, 2, 1], [1, 2, 3], [2, 4, 3], [3, 4, 5]])
VALUES = np.array([0.0, 3.0, 1.0, 4.0, 10.0, 2.0])


def table(name: str, k: int) -> np.ndarray:
    return np.asarray(matplotlib.colormaps[name](np.linspace(0, 1, k)))[:, :3]


def mapped(s, lo, hi, name="viridis", bands=0, log=False, nan=(0.5, 0.5, 0.5)):
    """The definition: the colour of each value (NaN -> `nan`)."""
    s = np.asarray(s, np.float64)
    with np.errstate(all="ignore"):
        if log:
            s, lo, hi = np.log(s), np.log(lo), np.log(hi)
        t = np.clip((s - lo) / (hi - lo), 0, 1)
    bad = np.isnan(t)
    t = np.where(bad, 0, t)
    if bands:
        out = table(name, bands)[np.minimum((t * bands).astype(int), bands - 1)]
    else:
        tab = table(name, 256)
        x = t * 255
        out = np.stack([np.interp(x, np.arange(256), tab[:, c]) for c in range(3)], -1)
    return np.where(bad[..., None], nan, out)


def expected(method, values, lo, hi, **kw):
    """(H, W, 3) expected colours and the mask of pixels well inside a cell."""
    cell, bary = locate(NODES, CELLS, pixel_centres(SIZE, VIEW_HEIGHT))
    inside = (cell >= 0) & (bary.min(axis=2) > 0.04)
    c = np.where(cell >= 0, cell, 0)
    vals = values[CELLS[c]]  # (H, W, 3) the cell's node values
    if method == "flat":
        out = mapped(vals.mean(axis=2), lo, hi, **kw)
    elif method == "gouraud":
        out = (mapped(vals, lo, hi, **kw) * bary[..., None]).sum(axis=2)
    else:
        out = mapped((vals * bary).sum(axis=2), lo, hi, **kw)
    return out, inside


def scene(mesh, method, output="linear", material=UNLIT, lights=(), ambient=(1.0, 1.0, 1.0), **f):
    spec = MeshSpec(Path("<strip>"), data=mesh, material=material, normals="node", **f)
    cam = Camera(
        eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), projection="orthographic", height=VIEW_HEIGHT
    )
    r = Render(shading=method, width=SIZE[0], height=SIZE[1], samples=0, output=output)
    return Scene(meshes=(spec,), camera=cam, lights=tuple(lights), ambient=ambient, render=r)


def strip(values=VALUES, **fields):
    return Mesh(NODES, CELLS, fields={"s": values, **fields})


def check(img, want, inside, tol=TOL):
    err = np.abs(img.astype(np.float64) / 255 - want)[inside].max()
    assert err <= tol, f"max error {err * 255:.2f}/255"
    return err


@pytest.mark.gpu
@pytest.mark.parametrize("method", ["flat", "gouraud", "phong"])
def test_methods_pixel_for_pixel(renderer, method):
    img = renderer.render(scene(strip(), method, scalars="s"))
    want, inside = expected(method, VALUES, 0.0, 10.0)
    assert inside.sum() > 2000
    check(img, want, inside)


@pytest.mark.gpu
def test_three_methods_differ(renderer):
    """The field is not linear across cells: the three definitions give three pictures."""
    w = {m: expected(m, VALUES, 0.0, 10.0)[0] for m in ("flat", "gouraud", "phong")}
    inside = expected("flat", VALUES, 0.0, 10.0)[1]
    for a, b in (("flat", "gouraud"), ("gouraud", "phong")):
        assert np.abs(w[a] - w[b])[inside].max() > 0.1


@pytest.mark.gpu
@pytest.mark.parametrize("method", ["flat", "gouraud", "phong"])
def test_lit(renderer, method):
    """Lit: the mapped colour is Cd and Ca. The light travels along -z (N.L = 1)."""
    mat = Material(ka=0.3, kd=0.6, ks=0.0)
    light = Light("directional", (0.0, 0.0, -1.0), (1.0, 1.0, 1.0))
    s = scene(strip(), method, material=mat, lights=(light,), ambient=(0.5, 0.5, 0.5), scalars="s")
    img = renderer.render(s)
    want, inside = expected(method, VALUES, 0.0, 10.0)
    check(img, (0.3 * 0.5 + 0.6) * want, inside)


@pytest.mark.gpu
def test_srgb_encodes_the_final_pixel(renderer):
    img = renderer.render(scene(strip(), "phong", output="srgb", scalars="s"))
    want, inside = expected("phong", VALUES, 0.0, 10.0)
    from test_output import encode  # IEC 61966-2-1, checked against its table there

    srgb = encode(want)
    check(img, srgb, inside, tol=2.5 / 255)  # the encoding's slope near 0 enlarges errors


@pytest.mark.gpu
@pytest.mark.parametrize("method", ["flat", "gouraud", "phong"])
def test_nan_color(renderer, method):
    v = VALUES.copy()
    v[5] = np.nan  # the last cell's corner
    s = scene(strip(v), method, scalars="s", nan_color=(1.0, 0.0, 1.0))
    img = renderer.render(s)
    want, inside = expected(method, v, 0.0, 10.0, nan=(1.0, 0.0, 1.0))  # NaN left out of clim
    check(img, want, inside)
    plain = expected(method, np.where(np.isnan(v), 2.0, v), 0.0, 10.0)[0]
    assert np.abs(want - plain)[inside].max() > 0.3  # the NaN colour shows


@pytest.mark.gpu
def test_clim_clips(renderer):
    img = renderer.render(scene(strip(), "phong", scalars="s", clim=(2.0, 5.0), cmap="plasma"))
    want, inside = expected("phong", VALUES, 2.0, 5.0, name="plasma")
    check(img, want, inside)


@pytest.mark.gpu
def test_log_scale(renderer):
    v = VALUES + 0.5
    img = renderer.render(scene(strip(v), "phong", scalars="s", log=True))
    want, inside = expected("phong", v, 0.5, 10.5, log=True)
    check(img, want, inside)


@pytest.mark.gpu
@pytest.mark.parametrize("method", ["gouraud", "phong"])
def test_bands(renderer, method):
    img = renderer.render(scene(strip(), method, scalars="s", bands=5))
    want, inside = expected(method, VALUES, 0.0, 10.0, bands=5)
    if method == "phong":  # away from band boundaries (the nearest entry flips there)
        cell, bary = locate(NODES, CELLS, pixel_centres(SIZE, VIEW_HEIGHT))
        s = (VALUES[CELLS[np.where(cell >= 0, cell, 0)]] * bary).sum(axis=2)
        inside &= np.abs(s / 10 * 5 - np.round(s / 10 * 5)) > 0.05
        assert len(np.unique(want[inside].round(6), axis=0)) == 5  # every band shows
    check(img, want, inside)


@pytest.mark.gpu
def test_vector_component_and_magnitude(renderer):
    vec = np.stack([VALUES, 2 * VALUES, np.zeros(6)], axis=1)
    m = strip(vel=vec)
    for name, v in (("vel:y", 2 * VALUES), ("vel", np.sqrt(5) * VALUES), ("vel:0", VALUES)):
        img = renderer.render(scene(m, "phong", scalars=name))
        want, inside = expected("phong", v, v.min(), v.max())
        check(img, want, inside)


@pytest.mark.gpu
def test_api_scalars_array_and_keywords():
    import viewer

    m = Mesh(NODES, CELLS)
    kw = dict(size=SIZE, samples=0, ka=1.0, kd=0.0, ks=0.0, ambient=(1, 1, 1), lights=[])
    cam = dict(eye=(0, 0, 5), target=(0, 0, 0), projection="orthographic", output="linear")
    img = viewer.render(
        m, shading="gouraud", scalars=VALUES, cmap="magma", clim=(1, 9), **kw, **cam
    )
    # the API's orthographic height is fitted: compare only where the numpy model agrees,
    # a cell's own colour under flat below instead.
    assert img.shape == (SIZE[1], SIZE[0], 3)
    flat = viewer.render(m, shading="flat", scalars=VALUES, cmap="magma", clim=(1, 9), **kw, **cam)
    means = VALUES[CELLS].mean(axis=1)
    colours = mapped(means, 1, 9, name="magma")
    got = np.unique(flat.reshape(-1, 3), axis=0) / 255
    for c in colours:  # each cell's mapped mean is in the picture
        assert np.abs(got - c).max(axis=1).min() <= TOL


# --------------------------------------------------------------------------- files


def write_ply(path: Path, binary: bool) -> Path:
    """The strip with a vertex property `temperature` and a face property `pressure`."""
    pressure = np.array([5.0, 1.0, 9.0, 3.0])
    head = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        f"element vertex {len(NODES)}",
        "property float x",
        "property float y",
        "property float z",
        "property double temperature",
        f"element face {len(CELLS)}",
        "property list uchar int vertex_indices",
        "property float pressure",
        "end_header",
    ]
    text = "\n".join(head) + "\n"
    if binary:
        body = b"".join(struct.pack("<fffd", *p, t) for p, t in zip(NODES, VALUES, strict=True))
        body += b"".join(
            struct.pack("<B3if", 3, *c, q) for c, q in zip(CELLS.tolist(), pressure, strict=True)
        )
        path.write_bytes(text.encode() + body)
    else:
        rows = [f"{x} {y} {z} {t}" for (x, y, z), t in zip(NODES, VALUES, strict=True)]
        rows += [f"3 {a} {b} {c} {q}" for (a, b, c), q in zip(CELLS, pressure, strict=True)]
        path.write_text(text + "\n".join(rows) + "\n")
    return path


def file_scene(path, method, **f):
    s = scene(None, method, **f)
    spec = dataclasses.replace(s.meshes[0], path=Path(path), data=None)
    return dataclasses.replace(s, meshes=(spec,))


@pytest.mark.gpu
@pytest.mark.parametrize("binary", [False, True])
def test_ply_node_and_cell_properties(renderer, tmp_path, binary):
    path = write_ply(tmp_path / "strip.ply", binary)
    img = renderer.render(file_scene(path, "phong", scalars="temperature"))
    want, inside = expected("phong", VALUES, 0.0, 10.0)
    check(img, want, inside)
    for method in ("flat", "phong"):  # a cell field: the cell's own value, every method
        img = renderer.render(file_scene(path, method, scalars="pressure", clim=(0.0, 10.0)))
        cell, bary = locate(NODES, CELLS, pixel_centres(SIZE, VIEW_HEIGHT))
        inside = (cell >= 0) & (bary.min(axis=2) > 0.04)
        pressure = np.array([5.0, 1.0, 9.0, 3.0])
        want = mapped(pressure[np.where(cell >= 0, cell, 0)], 0.0, 10.0)
        check(img, want, inside)


def write_gltf(path: Path) -> Path:
    """The strip as a glTF with POSITION and a custom `_TEMPERATURE` attribute."""
    import base64
    import json

    pos = NODES.astype("<f4").tobytes()
    temp = VALUES.astype("<f4").tobytes()
    idx = CELLS.astype("<u4").tobytes()
    blob = pos + temp + idx
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": len(pos)},
        {"buffer": 0, "byteOffset": len(pos), "byteLength": len(temp)},
        {"buffer": 0, "byteOffset": len(pos) + len(temp), "byteLength": len(idx)},
    ]
    lo, hi = NODES.min(axis=0).tolist(), NODES.max(axis=0).tolist()
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [
            {"primitives": [{"attributes": {"POSITION": 0, "_TEMPERATURE": 1}, "indices": 2}]}
        ],
        "buffers": [
            {
                "byteLength": len(blob),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode(),
            }
        ],
        "bufferViews": views,
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 6,
                "type": "VEC3",
                "min": lo,
                "max": hi,
            },
            {"bufferView": 1, "componentType": 5126, "count": 6, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5125, "count": 12, "type": "SCALAR"},
        ],
    }
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.gpu
def test_gltf_custom_attribute(renderer, tmp_path):
    path = write_gltf(tmp_path / "strip.gltf")
    img = renderer.render(file_scene(path, "gouraud", scalars="_TEMPERATURE", output="linear"))
    want, inside = expected("gouraud", VALUES, 0.0, 10.0)
    check(img, want, inside)


# --------------------------------------------------------------------------- repair


def test_fields_follow_the_mesh_through_repair():
    """Node values are a function of the node's position and cell values of the cell's
    centre, so after any repair each kept node and cell must still carry its own."""
    rng = np.random.default_rng(3)
    grid = np.array([[x, y, 0.3 * np.sin(3 * x)] for y in range(5) for x in range(6)], float)
    cells = []
    for y in range(4):
        for x in range(5):
            a = 6 * y + x
            cells += [[a, a + 1, a + 7], [a, a + 7, a + 6]]
    cells = np.array(cells)
    # a soup (every cell its own nodes: merged by repair), a duplicate cell, a degenerate
    # one and a cell with an out-of-range node (dropped), cells shuffled (canonical order)
    nodes = grid[cells.reshape(-1)]
    soup = np.arange(len(nodes)).reshape(-1, 3)
    soup = np.concatenate([soup, soup[:1][:, ::-1], [[0, 0, 1]], [[0, 1, 10**6]]])
    order = rng.permutation(len(soup))
    soup = soup[order]

    def f(p):
        return 2 * p[:, 0] + 5 * p[:, 1] + 7 * p[:, 2]

    safe = np.where(soup < len(nodes), soup, 0)
    centre = nodes[safe].mean(axis=1)
    m = Mesh(nodes, soup, fields={"n": f(nodes), "c": f(centre) + 100})
    for normals in ("node", "auto"):
        geo = build(raw_from_data(m, "<m>"), Path("<m>"), scalars="n", normals=normals)
        assert len(geo.cells) == len(cells)
        g = geo.with_node_normals()  # "auto": split at creases (sin ridge): nodes re-indexed
        np.testing.assert_allclose(g.field_values, f(g.nodes), rtol=1e-6, atol=1e-5)
        geo = build(raw_from_data(m, "<m>"), Path("<m>"), scalars="c", normals=normals)
        g = geo.with_node_normals()
        want = f(g.nodes[g.cells].mean(axis=1)) + 100
        np.testing.assert_allclose(g.field_values[g.cells], np.repeat(want[:, None], 3, 1), 1e-5)
        assert geo.field_cells


def test_picking_hook():
    from viewer.geometry.fields import field_value

    geo = build(raw_from_data(strip(), "<m>"), Path("<m>"), scalars="s")
    k = int(np.flatnonzero((geo.nodes == NODES[4]).all(axis=1))[0])
    assert field_value(geo, k) == 10.0
    assert field_value(build(raw_from_data(strip(), "<m>"), Path("<m>")), k) is None


def test_ply_fields_read(tmp_path):
    for binary in (False, True):
        path = write_ply(tmp_path / f"s{binary}.ply", binary)
        geo = load_geometry(path, scalars="temperature", normals="node")
        idx = [int(np.argmin(np.abs(geo.nodes - p).sum(axis=1))) for p in NODES]
        assert geo.field_values[idx].tolist() == VALUES.tolist()


# --------------------------------------------------------------------------- plan, scene


def test_plan_adds_only_the_field_defines():
    from viewer.rendering.plan import mesh_plan

    light = (Light("directional", (0.0, 0.0, -1.0)),)
    args = ("phong", Material(), light, (0.1, 0.1, 0.1))
    plain = mesh_plan(*args, has_node_colors=False, orthographic=False)
    field = mesh_plan(*args, has_node_colors=False, orthographic=False, field=(True, True))
    added = set(field.key.defines) - set(plain.key.defines)
    assert added == {
        ("HAS_NODE_COLOR", ""),
        ("HAS_FIELD", ""),
        ("FIELD_LOG", ""),
        ("FIELD_BANDS", ""),
    }
    assert set(field.attributes) - set(plain.attributes) == {"a_field"}
    assert not any("field" in k.lower() for k, _ in plain.key.defines)
    assert not any("field" in line for line in plain.left_out)


def test_scene_keys_round_trip(tmp_path):
    from viewer.scene.spec import load_scene, to_toml

    mesh = write_ply(tmp_path / "s.ply", False)
    text = (
        f'[[mesh]]\npath = "{mesh}"\nscalars = "temperature"\ncmap = "plasma"\n'
        'clim = [1.0, 8.0]\nlog = true\nbands = 6\nnan_color = "magenta"\n'
    )
    (tmp_path / "a.toml").write_text(text)
    s = load_scene(tmp_path / "a.toml")
    m = s.meshes[0]
    assert (m.scalars, m.cmap, m.clim, m.log, m.bands) == (
        "temperature",
        "plasma",
        (1.0, 8.0),
        True,
        6,
    )
    assert m.nan_color == (1.0, 0.0, 1.0)
    (tmp_path / "b.toml").write_text(to_toml(s))
    assert load_scene(tmp_path / "b.toml").meshes == s.meshes


def test_bad_keys_are_one_line(tmp_path):
    from viewer.errors import SceneError
    from viewer.scene.spec import load_scene

    mesh = write_ply(tmp_path / "s.ply", False)
    for extra, words in (
        ("log = true\nclim = [-1.0, 2.0]", "log scale needs positive limits"),
        ("clim = [3.0, 2.0]", "lo must be below hi"),
        ("bands = 999", "0..256"),
    ):
        (tmp_path / "a.toml").write_text(f'[[mesh]]\npath = "{mesh}"\n{extra}\n')
        with pytest.raises(SceneError, match=words) as e:
            load_scene(tmp_path / "a.toml")
        assert "\n" not in str(e.value)


def run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "viewer", *map(str, args)], cwd=cwd, capture_output=True, text=True
    )


@pytest.mark.gpu
@pytest.mark.parametrize(
    "flags, words",
    [
        (
            ["--scalars", "nope"],
            "no field 'nope' (the mesh's fields: temperature (node), pressure (cell))",
        ),
        (["--scalars", "temperature", "--cmap", "viridiss"], "did you mean viridis"),
        (["--scalars", "temperature", "--log", "--clim", "-1,2"], "log scale needs positive"),
        (["--scalars", "temperature:x"], "is a scalar; it has no component"),
    ],
)
def test_cli_bad_input(tmp_path, flags, words):
    mesh = write_ply(tmp_path / "s.ply", False)
    out = tmp_path / "out.png"
    r = run_cli("shot", mesh, "-o", out, "--size", "32x32", *flags, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert words in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not out.exists()


@pytest.mark.gpu
def test_cli_draws_the_field(tmp_path):
    from PIL import Image

    mesh = write_ply(tmp_path / "s.ply", True)
    out = tmp_path / "out.png"
    args = ["shot", mesh, "-o", out, "--size", "48x32", "--scalars", "pressure"]
    r = run_cli(*args, "--cmap", "gray", "--clim", "0,10", "--view", "front", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    # lit by the default light kit, grey map: every pixel of the mesh is grey (R = G = B)
    fg = img.sum(axis=2) > 0
    assert fg.sum() > 100 and (img[fg, 0] == img[fg, 1]).all()


@pytest.mark.gpu
def test_the_docs_picture_is_the_docs_command(tmp_path):
    """docs/fields.png is what the first command of docs/fields.md draws (run again here)."""
    from datapaths import ROOT
    from PIL import Image

    page = (ROOT / "docs" / "fields.md").read_text()
    line = next(x for x in page.splitlines() if "-o out/fields.png" in x)
    args = line.split()[1:]  # after `viewer`
    args[args.index("out/fields.png")] = str(tmp_path / "fields.png")
    r = run_cli(*args, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    new = np.asarray(Image.open(tmp_path / "fields.png").convert("RGB"), np.int16)
    kept = np.asarray(Image.open(ROOT / "docs" / "fields.png").convert("RGB"), np.int16)
    assert new.shape == kept.shape
    assert (np.abs(new - kept).max(axis=2) > 2).mean() < 1e-3


@pytest.mark.gpu
def test_explain_names_the_field_and_only_then(tmp_path):
    mesh = write_ply(tmp_path / "s.ply", True)
    with_field = run_cli("shot", mesh, "-o", tmp_path / "a.png", "--scalars", "temperature",
                         "--explain", "--size", "32x32", cwd=tmp_path)  # fmt: skip
    assert with_field.returncode == 0, with_field.stderr
    assert "field temperature (node field): viridis over 0 .. 10" in with_field.stdout
    assert "HAS_FIELD" in with_field.stdout and "a_field" in with_field.stdout
    plain = run_cli("shot", mesh, "-o", tmp_path / "b.png", "--explain", "--size", "32x32",
                    cwd=tmp_path)  # fmt: skip
    assert plain.returncode == 0, plain.stderr
    text = plain.stdout.replace(str(tmp_path), "DIR")  # the folder's name holds "field"
    left_out = "scalar field: left out (none asked): no field code, no a_field buffer"
    assert left_out in text and "scalar field: left out" not in with_field.stdout
    assert "field temperature" not in text and "HAS_FIELD" not in text
    assert "s.ply:a_color" not in plain.stdout and "cmap" not in plain.stdout


@pytest.mark.gpu
def test_frozen_programs_keep_the_field(renderer):
    """After a streak of equal frames the renderer compiles values in: the field stays."""
    s = scene(strip(), "phong", scalars="s")
    want, inside = expected("phong", VALUES, 0.0, 10.0)
    for _ in range(4):
        check(renderer.render(s), want, inside)


HOSTILE_CHILD = r"""
import json, sys, time
import numpy as np
import viewer

def rss_kib(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])

out = []
for p in sys.argv[1:]:
    before = rss_kib("VmRSS:")
    t = time.perf_counter()
    try:
        img = viewer.render(p, size=(32, 24), samples=0, scalars="temperature")
        got = "rendered %d lit pixels" % int((img.max(axis=2) > 0).sum())
    except viewer.ViewerError as e:
        got = "refused: " + str(e)
    out.append({"file": p, "result": got, "s": time.perf_counter() - t,
                "growth_mib": (rss_kib("VmHWM:") - before) / 1024})
print(json.dumps(out))
"""


@pytest.mark.gpu
@pytest.mark.hostile
def test_hostile_field_files(tmp_path):
    """Field properties that lie (counts beyond the bytes, polygons, NaN and inf values):
    each is drawn or refused in one line, within the hostile suite's limits (10 s, < 1 GiB
    of RSS growth), in a child process."""
    import json

    good = write_ply(tmp_path / "good.ply", True).read_bytes()
    head, body = good.split(b"end_header\n", 1)
    huge = tmp_path / "huge.ply"  # claims a billion vertices with a field
    huge.write_bytes(
        head.replace(b"element vertex 6", b"element vertex 1000000000") + b"end_header\n" + body
    )
    text = write_ply(tmp_path / "t.ply", False).read_text()
    short = tmp_path / "short.ply"  # the ASCII body ends early
    short.write_text(text.rsplit("\n", 4)[0] + "\n")
    poly = tmp_path / "poly.ply"  # a quad among the faces: cell fields need triangles
    poly.write_text(text.replace("3 0 2 1 5.0", "4 0 2 3 1 5.0"))
    nonfinite = tmp_path / "nonfinite.ply"
    nonfinite.write_text(text.replace(" 3.0\n", " nan\n", 1).replace(" 10.0\n", " inf\n", 1))
    r = subprocess.run(
        [sys.executable, "-c", HOSTILE_CHILD, *map(str, (huge, short, poly, nonfinite))],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    results = json.loads(r.stdout.strip().splitlines()[-1])
    for got in results:
        assert got["s"] < 10 and got["growth_mib"] < 1024, got
        assert "\n" not in got["result"]
        if got["result"].startswith("refused"):
            assert Path(got["file"]).name in got["result"], got
    assert results[-1]["result"].startswith("rendered"), results[-1]  # NaN, inf: drawn


@pytest.mark.gpu
def test_saved_scene_keeps_the_field(renderer, tmp_path):
    """save_scene writes an in-memory mesh as PLY with its drawn field: the same pixels."""
    import viewer
    from viewer.scene.spec import load_scene

    vec = np.stack([VALUES, 2 * VALUES, np.zeros(6)], axis=1)
    for name in ("s", "vel:y", "c"):
        m = strip(vel=vec, c=np.array([4.0, 8.0, 1.0, 6.0]))
        s = scene(m, "phong", scalars=name, cmap="plasma")
        path = viewer.save_scene(s, tmp_path / f"{name.replace(':', '-')}.toml")
        again = load_scene(path)
        assert again.meshes[0].scalars == name
        assert np.array_equal(renderer.render(again), renderer.render(s))


@pytest.mark.gpu
@pytest.mark.parametrize("extra", ["", "#define FIELD_LOG\n", "#define FIELD_BANDS\n"])
def test_field_glsl_compiles_as_glsl_es_300(renderer, extra):
    """shaders/field.glsl as GLSL ES 3.00 (Mesa takes `#version 300 es` in a desktop
    context: ARB_ES3_compatibility), in a vertex stage (Gouraud) and a fragment stage
    (Phong), so a browser surface can take it unchanged."""
    from datapaths import ROOT

    field = (ROOT / "shaders" / "field.glsl").read_text()
    head = "#version 300 es\n#define HAS_FIELD\n" + extra + "precision highp float;\n" + field
    vs = head + (
        "in vec2 a_pos; in float a_field; out vec3 v_c; out float v_s;\n"
        "void main() { v_c = field_color(a_field); v_s = a_field;"
        " gl_Position = vec4(a_pos, 0.0, 1.0); }\n"
    )
    fs = head + (
        "in vec3 v_c; in float v_s; out vec4 f_color;\n"
        "void main() { f_color = vec4(field_color(v_s) + v_c, 1.0); }\n"
    )
    prog = renderer.ctx.program(vertex_shader=vs, fragment_shader=fs)
    assert {"u_cmap", "u_field_map", "u_nan_color", "a_field"} <= set(prog)
    prog.release()


@pytest.mark.gpu
def test_log_scale_of_no_positive_value_is_one_line(renderer):
    from viewer.errors import ViewerError

    with pytest.raises(ViewerError, match="log scale needs positive values") as e:
        renderer.render(scene(strip(-VALUES - 1), "phong", scalars="s", log=True))
    assert "\n" not in str(e.value) and "<strip>" in str(e.value)


def test_keyword_values_are_checked_as_the_scene_keys():
    """Keywords are checked as the [[mesh]] keys are, one line naming the keyword."""
    import re

    from viewer.errors import ViewerError
    from viewer.scene.overrides import keyword_overrides

    s = scene(strip(), "phong")
    for kw, words in (
        ({"scalars": "s", "bands": -1}, "bands: must be in 0..256"),
        ({"scalars": "s", "clim": (1, "a")}, "clim: expected a number"),
        ({"scalars": "s", "cmap": "jett"}, "cmap: unknown colour map 'jett'; did you mean jet"),
        ({"scalars": "s", "nan_color": "nocolour"}, "nan_color"),
        ({"scalars": np.zeros(5)}, "has shape (5,)"),
    ):
        with pytest.raises(ViewerError, match=re.escape(words)) as e:
            keyword_overrides(s, kw)
        assert "\n" not in str(e.value)
    assert keyword_overrides(s, {"scalars": "s", "cmap": "jet"}).meshes[0].cmap == "jet"
    on_file = file_scene("mesh.ply", "phong")
    with pytest.raises(ViewerError, match="an array needs one mesh given in memory"):
        keyword_overrides(on_file, {"scalars": np.zeros(6)})


def test_level_of_detail_proxies_keep_the_field_and_its_range():
    """The window's proxies (rendering/lod.py) average the field with the nodes they merge
    and map it over the full mesh's range, so moving frames keep the still frame's colours."""
    import trimesh

    from viewer.rendering.legend import mesh_legend
    from viewer.rendering.lod import proxy

    sphere = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(sphere.vertices)
    m = Mesh(v, sphere.faces, fields={"h": v[:, 2] * 10})
    geo = build(raw_from_data(m, "<m>"), Path("<m>"), scalars="h", normals="node")
    small = proxy(geo, 200)
    assert 0 < len(small.cells) < len(geo.cells) / 4
    assert small.field_values is not None and len(small.field_values) == len(small.nodes)
    assert small.field_values.min() >= -10 - 1e-4 and small.field_values.max() <= 10 + 1e-4
    spec = MeshSpec(Path("<m>"), scalars="h")
    full, approx = mesh_legend(spec, geo), mesh_legend(spec, small)
    assert (approx.lo, approx.hi) == (full.lo, full.hi) == (-10.0, 10.0)


def test_viewer_show_takes_the_field_flags(tmp_path):
    """`viewer show` shares `viewer shot`'s field flags: the window's scene maps the field."""
    import argparse

    from viewer.surfaces.arguments import scene_from_args
    from viewer.surfaces.window import add_arguments

    mesh = write_ply(tmp_path / "s.ply", False)
    p = argparse.ArgumentParser()
    add_arguments(p)
    args = p.parse_args(
        [str(mesh), "--scalars", "temperature", "--cmap", "plasma", "--clim=-1,5", "--bands",
         "4", "--nan-color", "red"]
    )  # fmt: skip
    args.input = args.input[0]  # as viewer/show.py hands one input to the window
    m = scene_from_args(args).meshes[0]
    assert (m.scalars, m.cmap, m.clim, m.bands, m.nan_color) == (
        "temperature", "plasma", (-1.0, 5.0), 4, (1.0, 0.0, 0.0)
    )  # fmt: skip


@pytest.mark.gpu
def test_notebook_view_and_snapshot_draw_the_field(renderer, tmp_path):
    """The widget's View draws what viewer.render draws with the same keywords, and a
    snapshot saved as PNG holds a scene (the field keys, the mesh written beside it) that
    re-renders to its pixels."""
    from datapaths import ROOT

    import viewer
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import parse_scene, tomllib
    from viewer.surfaces.notebook import View
    from viewer.surfaces.offscreen import read_png_text

    bunny = str(ROOT / "examples" / "bunny.ply")
    kw = dict(size=(64, 48), samples=0, scalars="confidence", cmap="magma")
    v = View(bunny, renderer=Renderer(ctx=renderer.ctx, freeze_after=0), **kw)
    assert np.array_equal(v.frame(), viewer.render(bunny, **kw))
    mine = {**kw, "scalars": "s"}
    snap = viewer.snapshot(strip(), passes=False, shading="phong", **mine)
    png = tmp_path / "snap.png"
    snap.save(png)
    text = read_png_text(png)["viewer:scene"]
    assert 'scalars = "s"' in text and 'cmap = "magma"' in text
    again = parse_scene(tomllib.loads(text), "snap.png", tmp_path)
    assert np.array_equal(renderer.render(again), snap.array)


def test_ply_polygons_keep_node_fields_and_refuse_cell_fields(tmp_path):
    """A quad among the faces (ASCII: trimesh reads no binary PLY of mixed list lengths
    with a face property): the node field still draws; the cell field asked for is one
    line saying why."""
    from viewer.errors import MeshError

    text = write_ply(tmp_path / "t.ply", False).read_text()
    poly = tmp_path / "poly.ply"
    poly.write_text(text.replace("3 0 2 1 5.0", "4 0 2 3 1 5.0"))
    for path in (poly,):
        geo = load_geometry(path, scalars="temperature", normals="node")
        assert sorted(set(geo.field_values.tolist())) == sorted(set(VALUES.tolist()))
        with pytest.raises(MeshError, match="triangle faces") as e:
            load_geometry(path, scalars="pressure")
        assert path.name in str(e.value) and "\n" not in str(e.value)


def test_binary_ply_of_mixed_list_lengths(tmp_path):
    """fields.ply_fields itself on a binary quad: vertex fields read, the face's refused."""
    from viewer.errors import MeshError
    from viewer.geometry.fields import ply_fields

    head, body = write_ply(tmp_path / "b.ply", True).read_bytes().split(b"end_header\n", 1)
    quad = struct.pack("<B4if", 4, 0, 2, 3, 1, 5.0)  # 6 vertices of 20 bytes, faces of 17
    path = tmp_path / "bpoly.ply"
    path.write_bytes(head + b"end_header\n" + body[:120] + quad + body[137:])
    nodes, cells = ply_fields(path, "temperature")
    assert nodes["temperature"].tolist() == VALUES.tolist() and cells == {}
    with pytest.raises(MeshError, match="the face element: lists of varying length"):
        ply_fields(path, "pressure")


@pytest.mark.parametrize(
    "kw",
    [{}, {"bands": 7}, {"log": True}, {"cmap": "coolwarm", "clim": (2.0, 6.0)}],
)
def test_legend_colours_are_the_definition(kw):
    """The Legend the scalar bar reads maps values as the definition does (NaN included)."""
    from viewer.rendering.legend import make_legend

    v = np.array([0.5, 1.0, 2.5, 4.0, 7.75, 10.5, np.nan, 12.0])
    name = kw.get("cmap", "viridis")
    lo, hi = kw.get("clim", (0.5, 12.0))
    legend = make_legend(
        v, cmap=name, clim=kw.get("clim"), log=kw.get("log", False), bands=kw.get("bands", 0),
        title="t", nan_color=(1.0, 0.0, 1.0),
    )  # fmt: skip
    assert (legend.lo, legend.hi) == (lo, hi)
    want = mapped(v, lo, hi, name=name, bands=kw.get("bands", 0), log=kw.get("log", False),
                  nan=(1.0, 0.0, 1.0))  # fmt: skip
    np.testing.assert_allclose(legend.colors(v), want, atol=1e-6)
    assert legend.table.shape == (kw.get("bands") or 256, 3)


@pytest.mark.parametrize("bands", [0, 5])
def test_scalar_bar_shows_the_drawn_fields_map(renderer, bands):
    """--scalar-bar with a field: the bar's column holds the field's map (matplotlib's
    entries, or its `bands` entries) from bottom to top, and its range is the data's."""
    s = scene(strip(), "phong", scalars="s", bands=bands)
    s = dataclasses.replace(s, render=dataclasses.replace(s.render, width=240, height=160))
    img = renderer.render(
        dataclasses.replace(s, render=dataclasses.replace(s.render, scalar_bar=True))
    )
    bar = renderer.figure.bars[0]
    column = img[bar.y : bar.y + bar.height, bar.x + bar.width // 2].astype(int)
    want = np.round(255 * table("viridis", bands or 256)).astype(int)
    n = len(want)
    for row in range(bar.height):  # row 0 at the top: the table's last entry
        f = (bar.height - (row + 0.5)) / bar.height
        if abs(f * n - round(f * n)) > 1e-3:  # not on a boundary between two entries
            assert (column[row] == want[min(int(f * n), n - 1)]).all(), row
    if bands:
        assert len({tuple(c) for c in column}) == bands
    no_bar = renderer.render(s)  # scalar_bar off: no bar
    assert renderer.figure is None or not renderer.figure.bars
    region = (slice(bar.y, bar.y + bar.height), slice(bar.x, bar.x + bar.width))
    assert not np.array_equal(no_bar[region], img[region])  # the bar's pixels are gone
