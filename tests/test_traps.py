"""Issue 29 section 2: the traps a newcomer and a script writer fell into, each written from
the issue's description. The command line runs in subprocesses (one GL context each)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_run import SMALL, viewer
from PIL import Image

from viewer.scene.spec import tomllib


def one_line_error(r: subprocess.CompletedProcess, *fragments: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def box_obj(path: Path, size: tuple[float, float, float] = (0.4, 0.2, 2.0)) -> Path:
    """An axis-aligned box with its centre at the origin, written here (no data file)."""
    sx, sy, sz = (s / 2 for s in size)
    v = [(x, y, z) for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = [f"v {x} {y} {z}" for x, y, z in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}\nf {a + 1} {c + 1} {d + 1}" for a, b, c, d in quads]
    path.write_text("\n".join(lines) + "\n")
    return path


def png(path: Path) -> tuple[np.ndarray, dict]:
    with Image.open(path) as im:
        return np.asarray(im), dict(im.text)


# --------------------------------------------------------------------------- [mesh] path


@pytest.mark.gpu  # `viewer shot` (refused before a context is made)
def test_mesh_table_without_path_is_refused_by_the_cli(tmp_path):
    box = box_obj(tmp_path / "box.obj")
    scene = tmp_path / "s.toml"
    scene.write_text(f'[[mesh]]\npath = "{box}"\n[[mesh]]\nnormals = "node"\n')
    r = viewer("shot", str(scene), "-o", str(tmp_path / "o.png"), *SMALL)
    one_line_error(r, "s.toml", "mesh[1].path", "missing")
    assert not (tmp_path / "o.png").exists()


# --------------------------------------------------------------------------- vector flags


@pytest.mark.gpu
def test_vector_flags_take_a_leading_minus_without_equals(tmp_path):
    box = str(box_obj(tmp_path / "box.obj"))
    out = tmp_path / "neg.png"
    r = viewer("shot", box, "-o", str(out), *SMALL, "--eye", "-3,0.2,0.5", "--up", "-z")
    assert r.returncode == 0, r.stderr
    cam = tomllib.loads(png(out)[1]["viewer:scene"])["camera"]
    assert cam["eye"] == [-3.0, 0.2, 0.5]
    assert cam["up"][2] < -0.98  # -z, made perpendicular to the view (the scene drawn)
    r = viewer("shot", box, "-o", str(tmp_path / "t.png"), *SMALL, "--target", "-0.1,0,0")
    assert r.returncode == 0, r.stderr
    assert tomllib.loads(png(tmp_path / "t.png")[1]["viewer:scene"])["camera"]["target"] == [
        -0.1,
        0.0,
        0.0,
    ]


@pytest.mark.gpu
def test_up_plus_and_minus_z_are_a_half_turn_apart(tmp_path):
    """f3d's `--up +z` is `--up z`; `--up -z` turns the picture half a turn about the view
    axis: the same pixels rotated by 180 degrees (but for a few edge pixels)."""
    box = str(box_obj(tmp_path / "box.obj", (0.4, 1.0, 2.0)))
    view = [*SMALL, "--eye", "4,0,0.7", "--target", "0,0,0.3"]
    imgs = {}
    for up in ("+z", "0,0,1", "-z"):
        out = tmp_path / f"{up}.png"
        r = viewer("shot", box, "-o", str(out), *view, "--up", up)
        assert r.returncode == 0, r.stderr
        imgs[up] = png(out)[0].astype(int)
    assert np.array_equal(imgs["+z"], imgs["0,0,1"])
    lit_up = imgs["+z"].sum(2) > 0
    lit_down = imgs["-z"].sum(2) > 0
    assert lit_up.sum() > 200  # the box covers a good part of the frame
    assert lit_up[:24].sum() != lit_up[24:].sum()  # not symmetric about the middle row
    differ = lit_down != lit_up[::-1, ::-1]
    assert differ.sum() <= 0.03 * lit_up.sum(), differ.sum()


# --------------------------------------------------------------------------- missing names


@pytest.mark.gpu
@pytest.mark.parametrize("name", ["part[1].ply", "a*.stl", "scene[2].toml"])
def test_missing_file_with_pattern_characters_says_it_does_not_exist(tmp_path, name):
    r = viewer("shot", name, "-o", "out.png", *SMALL, cwd=tmp_path)
    line = one_line_error(r, name, "no such")
    assert "-o names a folder" not in line
    r = viewer("shot", name, "-o", "outdir/", *SMALL, cwd=tmp_path)  # a folder: a batch
    one_line_error(r, name, "no such file")
    assert not (tmp_path / "out.png").exists() and not (tmp_path / "outdir").exists()


# --------------------------------------------------------------------------- fov


@pytest.mark.gpu
@pytest.mark.parametrize("fov", ["1e-300", "1e-7", "179.9999", "5e-324"])
def test_fov_out_of_its_range_is_one_line(tmp_path, fov):
    box = box_obj(tmp_path / "box.obj")
    scene = tmp_path / "s.toml"
    scene.write_text(f'[mesh]\npath = "{box}"\n[camera]\nfov = {fov}\n')
    r = viewer("shot", str(scene), "-o", str(tmp_path / "o.png"), *SMALL)
    one_line_error(r, "camera.fov", "must be")
    r = viewer("shot", str(box), "-o", str(tmp_path / "o.png"), *SMALL, "--fov", fov)
    one_line_error(r, "fov", "1e-06..179.999")
    assert not (tmp_path / "o.png").exists()


@pytest.mark.gpu
def test_fov_at_the_ends_of_its_range_renders(tmp_path):
    box = str(box_obj(tmp_path / "box.obj"))
    for fov in ("1e-6", "179.999"):
        r = viewer("shot", box, "-o", str(tmp_path / "o.png"), *SMALL, "--fov", fov)
        assert r.returncode == 0, r.stderr


# --------------------------------------------------------------------------- Snapshot.save


@pytest.mark.gpu
def test_snapshot_of_an_in_memory_mesh_saves_and_re_renders(tmp_path, renderer):
    import trimesh

    import viewer

    nodes = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.1], [0.2, 0.9, 0.0], [0.7, 0.8, -0.3]])
    cells = np.array([[0, 1, 2], [1, 3, 2]])
    snap = viewer.snapshot((nodes, cells), size=(40, 30), samples=0, renderer=renderer)
    out = tmp_path / "tri.png"
    snap.save(out, mask=tmp_path / "tri-mask.png")
    ply = tmp_path / "tri-mesh-0.ply"
    back = trimesh.load(ply, process=False)
    assert np.array_equal(np.asarray(back.vertices), nodes)  # float64: the same nodes
    assert np.array_equal(np.asarray(back.faces), cells)
    img, text = png(out)
    assert np.array_equal(img, snap.array)
    scene = tomllib.loads(text["viewer:scene"])
    assert [Path(m["path"]) for m in scene["mesh"]] == [ply.resolve()]
    toml = tmp_path / "again.toml"
    toml.write_text(text["viewer:scene"])
    again = renderer.render(str(toml))
    assert np.array_equal(again, snap.array)  # the PNG's scene draws the same pixels
    covered = png(tmp_path / "tri-mask.png")[0] > 0
    assert 50 < covered.sum() < 40 * 30  # the two cells, not the whole frame


# --------------------------------------------------------------------------- keywords

TRIANGLES = (
    np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.1], [0.2, 0.9, 0.0], [0.7, 0.8, -0.3]]),
    np.array([[0, 1, 2], [1, 3, 2]]),
)


@pytest.mark.gpu
@pytest.mark.parametrize(
    "keywords, fragment",
    [
        ({"size": 64}, "size: expected (width, height)"),
        ({"size": (32, 24, 3)}, "size: expected (width, height)"),
        ({"size": (32.5, 24)}, "got (32.5, 24)"),  # never truncated to 32
        ({"size": (True, 24)}, "size: expected"),
        ({"size": (10**400, 24)}, "size: a number beyond 64 bits, got (1000"),
        ({"size": (2**62, 24)}, "size: width and height must be in 1..16384"),
        ({"samples": 2**62}, "samples: must be an integer in 0..64, got 4611"),
        ({"fov": 10**400}, "fov: a number beyond 64 bits"),
        ({"ka": -(10**400)}, "ka: a number beyond 64 bits"),
        ({"lights": [{"direction": [10**400, 0, 0]}]}, "lights: a number beyond 64 bits"),
        ({"size": "64by48"}, "size: expected WxH"),
        ({"size": "0x48"}, "size: width and height must be in 1..16384"),
        ({"samples": "4"}, "samples: must be an integer"),
        ({"samples": float("nan")}, "samples: must be an integer"),
        ({"samples": [4]}, "samples: must be an integer"),
        ({"side_files": 3}, "side_files: expected a folder path"),
        ({"lights": 3}, "lights: expected a Light"),
        ({"debug_nonfinite": "yes"}, "debug_nonfinite: expected True or False"),
        ({"up": "0,0,1"}, "up: expected 3 numbers, got '0,0,1'"),
        ({"sise": (32, 24)}, "unknown keyword 'sise' (did you mean 'size'?"),
        ({"shadng": "flat"}, "did you mean 'shading'?"),
        ({"qqqq": 1}, "unknown keyword 'qqqq' (allowed: "),
    ],
)
def test_bad_keywords_are_one_viewer_error(renderer, keywords, fragment):
    import viewer

    with pytest.raises(viewer.ViewerError) as e:
        renderer.render(TRIANGLES, **{"samples": 0, "size": (16, 12), **keywords})
    assert "\n" not in str(e.value) and fragment in str(e.value), str(e.value)


@pytest.mark.gpu
def test_a_moved_camera_with_a_huge_int_is_one_line(renderer):
    import viewer

    scene = viewer.load_scene(str(Path(__file__).resolve().parents[1] / "examples/scene.toml"))
    with pytest.raises(
        viewer.ViewerError, match=r"scene.toml: eye: expected 3 finite numbers, got \(1000"
    ):
        renderer.render(scene, eye=(10**400, 0, 1))  # the orbit's path: only the camera moves


@pytest.mark.gpu
def test_size_keyword_takes_the_flags_forms(renderer):
    shapes = [
        renderer.render(TRIANGLES, samples=0, size=s).shape
        for s in ("64x48", "64X48", (64.0, 48), [64, 48], np.array([64, 48]))
    ]
    assert shapes == [(48, 64, 3)] * 5


def test_widget_keywords_are_checked_with_a_near_miss_named():
    pytest.importorskip("jupyter_rfb")
    import viewer

    with pytest.raises(viewer.ViewerError, match=r"widget\(\): unknown keyword 'sise' \(did you"):
        viewer.widget(TRIANGLES, sise=(32, 24))  # refused before a context is made


@pytest.mark.gpu
def test_trimesh_scene_with_a_cycle_is_one_line(renderer):
    import trimesh

    import viewer

    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), node_name="a", geom_name="g")
    scene.graph.update(frame_from="x", frame_to="y", matrix=np.eye(4), geometry="g")
    scene.graph.update(frame_from="y", frame_to="x", matrix=np.eye(4), geometry="g")
    with pytest.raises(viewer.ViewerError) as e:
        renderer.render(scene, size=(16, 12), samples=0)
    assert "\n" not in str(e.value)
    assert "<mesh>: scene graph: no path from 'world' to node" in str(e.value)


# --------------------------------------------------------------------------- accuracy, bench


def test_accuracy_plot_without_matplotlib_is_refused_before_the_sweep(tmp_path):
    """matplotlib hidden (an import hook): one line at once, no context made, no sweep run."""
    code = (
        "import sys\n"
        "class Hide:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'matplotlib':\n"
        "            raise ImportError('hidden')\n"
        "sys.meta_path.insert(0, Hide())\n"
        "from viewer.cli import main\n"
        "rc = main(['accuracy', '--levels', '9', '--plot', sys.argv[1]])\n"
        "assert 'moderngl' not in sys.modules, 'a context was made'\n"
        "sys.exit(rc)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "a.png")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    one_line_error(r, "--plot needs matplotlib")
    assert not (tmp_path / "a.png").exists()


@pytest.mark.gpu
def test_bench_on_a_terminal_prints_each_line_once(tmp_path):
    import os
    import pty

    main, child = pty.openpty()
    cmd = [sys.executable, "-m", "viewer", "bench", "--only", "normals", "--cells", "1280"]
    cmd += ["--rounds", "1", "--repeats", "1", "--peers-python", str(tmp_path / "no-python")]
    p = subprocess.Popen(cmd, stdin=child, stdout=child, stderr=child, close_fds=True)
    os.close(child)
    said = b""
    while True:
        try:
            chunk = os.read(main, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        said += chunk
    assert p.wait(timeout=120) == 0, said[-2000:]
    os.close(main)
    lines = said.decode().splitlines()
    assert sum(line.startswith("normals ") for line in lines) == 1, said.decode()
    assert sum("targets met:" in line for line in lines) == 1, said.decode()
    # redirected, stdout still holds every line (the report), stderr the progress
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert sum(x.startswith("normals ") for x in r.stdout.splitlines()) == 1, r.stdout
    assert sum(x.startswith("normals ") for x in r.stderr.splitlines()) == 1, r.stderr


# --------------------------------------------------------------------------- flags named


@pytest.mark.gpu
@pytest.mark.parametrize(
    "flags, start",
    [
        (["--crease-angle", "200"], "--crease-angle: must be in 0..180 degrees, got 200"),
        (["--side-files", "no-such-folder"], "--side-files: no-such-folder: not a folder"),
        (["--up", "0,0,0"], "--up: must not be the zero vector"),
        (["--fov", "1e-300"], "--fov: must be in 1e-06..179.999 degrees"),
    ],
)
def test_a_flag_error_names_the_flag_not_the_scene_key(tmp_path, flags, start):
    box = str(box_obj(tmp_path / "box.obj"))
    r = viewer("shot", box, "-o", "o.png", *SMALL, *flags, cwd=tmp_path)
    line = one_line_error(r)
    assert line.startswith(f"viewer shot: error: {start}"), line


@pytest.mark.gpu  # conftest counts any `viewer show` as one that may make a context
def test_viewer_show_names_the_flag_too(tmp_path):
    box = str(box_obj(tmp_path / "box.obj"))
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "show", box, "--up", "-z", "--crease-angle", "200"],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )  # refused before a display is looked for; `--up -z` parses
    line = one_line_error(r)
    assert line.startswith("viewer show: error: --crease-angle: must be in 0..180"), line


@pytest.mark.gpu
def test_a_scene_file_error_still_names_the_scene_key(tmp_path):
    box = box_obj(tmp_path / "box.obj")
    scene = tmp_path / "s.toml"
    scene.write_text(f'[mesh]\npath = "{box}"\ncrease_angle = 200\n')
    r = viewer("shot", str(scene), "-o", "o.png", *SMALL, cwd=tmp_path)
    one_line_error(r, "s.toml: mesh.crease_angle: must be <= 180")


@pytest.mark.gpu
def test_a_reference_of_another_size_is_named(tmp_path):
    box = str(box_obj(tmp_path / "box.obj"))
    ref = tmp_path / "refs" / "the-ref.png"
    ref.parent.mkdir()
    Image.fromarray(np.zeros((24, 32, 3), np.uint8)).save(ref)  # 32x24, written here
    r = viewer("shot", box, "-o", "o.png", *SMALL, "--reference", str(ref), cwd=tmp_path)
    one_line_error(r, f"--reference {ref}", "32x24", "64x48", "--size 32x24")
    assert not (tmp_path / "o.png").exists()


# --------------------------------------------------------------------------- help texts


def test_compare_help_gives_the_folder_form():
    r = viewer("compare", "--help")
    assert r.returncode == 0
    usage = r.stdout.split("\n\n")[0]
    assert "EXPECTED.png ACTUAL.png" in usage and "DIR_A DIR_B [--html REPORT.html]" in usage
    assert "same relative path" in r.stdout


@pytest.mark.gpu  # conftest counts any `viewer show` as one that may make a context
def test_show_help_says_what_shading_does_and_that_it_takes_one_file():
    r = viewer("show", "--help")
    assert r.returncode == 0
    text = " ".join(r.stdout.split())
    assert "--shading {flat,gouraud,phong} shading method" in text
    assert "for a folder, a glob or a manifest, 'viewer shot ... -o DIR'" in text


# --------------------------------------------------------------------------- --resume


def _ply_sphere(path: Path, level: int = 1) -> Path:
    from viewer.checking.exact import icosphere
    from viewer.checking.reference import write_ply

    nodes, cells = icosphere(level)
    write_ply(path, nodes, cells)
    return path


@pytest.mark.gpu
def test_resume_draws_again_what_another_size_or_flag_would_change(tmp_path):
    import json

    src = tmp_path / "in"
    src.mkdir()
    for name in ("a.ply", "b.ply"):
        _ply_sphere(src / name)
    out = tmp_path / "out"

    def run(*flags: str) -> dict:
        r = viewer("shot", str(src), "-o", str(out), "--samples", "0", "--json", *flags)
        assert r.returncode == 0, r.stderr
        return json.loads(r.stdout)["counts"]

    def sizes() -> set:
        return {Image.open(out / n).size for n in ("a.png", "b.png")}

    assert run("--size", "32x24")["ok"] == 2 and sizes() == {(32, 24)}
    assert run("--size", "32x24", "--resume")["skipped"] == 2  # nothing changed
    # another size: both drawn again at it (it used to skip both and keep 32x24)
    assert run("--size", "40x30", "--resume")["ok"] == 2 and sizes() == {(40, 30)}
    assert run("--size", "40x30", "--resume")["skipped"] == 2
    flat = run("--size", "40x30", "--resume", "--shading", "flat")
    assert flat["ok"] == 2 and flat["skipped"] == 0
    assert (
        run("--size", "40x30", "--resume", "--shading", "flat", "--workers", "2")["skipped"] == 2
    )  # how the run goes is no pixel flag
    # an output without the record (an older version's, or another tool's): drawn again
    Image.fromarray(np.zeros((30, 40, 3), np.uint8)).save(out / "a.png")
    again = run("--size", "40x30", "--resume", "--shading", "flat")
    assert again["ok"] == 1 and again["skipped"] == 1
    assert np.asarray(Image.open(out / "a.png")).max() > 0  # the sphere, not the black PNG
    # an input rewritten with other contents (size differs, any time stamp): drawn again
    _ply_sphere(src / "b.ply", level=2)
    later = os.stat(out / "b.png").st_mtime - 100
    os.utime(src / "b.ply", (later, later))  # older than the output: times alone would skip
    again = run("--size", "40x30", "--resume", "--shading", "flat")
    assert again["ok"] == 1 and again["skipped"] == 1


def test_the_record_is_read_back_from_the_png_chunks(tmp_path):
    from viewer import resume
    from viewer.surfaces.offscreen import write_png

    mesh = tmp_path / "m.ply"
    mesh.write_bytes(b"ply")
    import argparse

    opts = argparse.Namespace(size=(32, 24), shading="flat", workers=2, output="o")
    record = resume.made_from(opts, (str(mesh),))
    doc = json.loads(record)
    assert doc["flags"] == {"shading": "flat", "size": [32, 24]}  # workers, output left out
    assert doc["files"] == [[str(mesh), 3, os.stat(mesh).st_mtime_ns]]
    png = tmp_path / "o.png"
    write_png(png, np.zeros((2, 2, 3), np.uint8), {"viewer:scene": "x", resume.KEY: record})
    assert resume.recorded(str(png)) == record
    with Image.open(png) as im:  # Pillow reads the same text
        assert im.text[resume.KEY] == record
    assert resume.up_to_date(str(png), opts, (str(mesh),))
    opts.size = (40, 30)
    assert not resume.up_to_date(str(png), opts, (str(mesh),))
    (tmp_path / "junk.png").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xff")
    assert resume.recorded(str(tmp_path / "junk.png")) is None


# --------------------------------------------------------------------------- the widget's PNG

BUNNY = str(Path(__file__).resolve().parents[1] / "examples" / "bunny.ply")


def _decoded(b64_or_bytes: str | bytes) -> np.ndarray:
    import base64
    import io

    raw = base64.b64decode(b64_or_bytes) if isinstance(b64_or_bytes, str) else b64_or_bytes
    with Image.open(io.BytesIO(raw)) as im:
        return np.asarray(im)


@pytest.mark.gpu
def test_the_widget_displays_a_png_of_its_last_view():
    pytest.importorskip("jupyter_rfb")
    from IPython.core.interactiveshell import InteractiveShell

    import viewer

    small = dict(size=(64, 48), samples=0)
    w = viewer.widget(BUNNY, **small)
    try:
        fmt = InteractiveShell.instance().display_formatter
        data, _ = fmt.format(w)
        assert "application/vnd.jupyter.widget-view+json" in data  # still the live widget
        assert np.array_equal(_decoded(data["image/png"]), viewer.render(BUNNY, **small))
        w._rfb_handle_msg(w, {"type": "key_down", "key": "f", "modifiers": []}, [])
        w.get_frame()  # the browser asks for the frame
        data, _ = fmt.format(w)
        flat = viewer.render(BUNNY, shading="flat", **small)
        assert np.array_equal(_decoded(data["image/png"]), flat)  # the last view, not the first
    finally:
        w.close()


@pytest.mark.gpu
@pytest.mark.slow
def test_a_saved_notebook_keeps_the_widgets_picture(tmp_path):
    pytest.importorskip("jupyter_rfb")
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    import viewer

    code = f"import viewer\nw = viewer.widget({BUNNY!r}, size=(80, 60), samples=0)\nw"
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3").execute(cwd=str(tmp_path))
    nbformat.write(nb, tmp_path / "saved.ipynb")
    saved = nbformat.read(tmp_path / "saved.ipynb", as_version=4)
    shown = [o for o in saved.cells[0].outputs if "image/png" in o.get("data", {})]
    assert len(shown) == 1, saved.cells[0].outputs
    picture = _decoded(shown[0]["data"]["image/png"])
    assert np.array_equal(picture, viewer.render(BUNNY, size=(80, 60), samples=0))
