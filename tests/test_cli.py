"""`viewer` on the command line, in subprocesses (one GL context per process): every flag of
`viewer shot`, the reproducible PNG (scene and command in its text chunks), and the user
errors: one line on stderr naming the file, exit 2, no PNG and no temp file, no traceback."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES, ROOT
from PIL import Image

import viewer
from viewer.scene.spec import tomllib  # tomllib or, before 3.11, tomli
from viewer.surfaces.offscreen import LABEL_HEIGHT

pytestmark = pytest.mark.gpu  # runs viewer commands that make GL contexts

VIEWER = Path(sys.executable).with_name("viewer")  # the console script of this environment
SMALL = ["--size", "96x72", "--samples", "0"]


def run(*args: str, cwd: Path | None = None, script: bool = False) -> subprocess.CompletedProcess:
    cmd = [str(VIEWER)] if script else [sys.executable, "-m", "viewer"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, cwd=cwd, timeout=120)


def shot(tmp_path: Path, *args: str, name: str = "out.png") -> tuple[np.ndarray, dict]:
    out = tmp_path / name
    r = run("shot", *args, "-o", str(out))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == str(out)
    with Image.open(out) as im:
        return np.asarray(im), dict(im.text)


def assert_user_error(r: subprocess.CompletedProcess, *fragments: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


def tall_box_obj(path: Path) -> Path:
    """A 0.2 x 0.2 x 2 box standing along z (CAD files are often Z-up)."""
    v = [(x, y, z) for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (-1.0, 1.0)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    lines = [f"v {x} {y} {z}" for x, y, z in v]
    lines += [f"f {a + 1} {b + 1} {c + 1}\nf {a + 1} {c + 1} {d + 1}" for a, b, c, d in quads]
    path.write_text("\n".join(lines) + "\n")
    return path


def covered_bbox(img: np.ndarray) -> tuple[int, int]:
    ys, xs = np.nonzero(img[..., :3].max(axis=2) > 0)
    return ys.max() - ys.min() + 1, xs.max() - xs.min() + 1


# --------------------------------------------------------------------------- entry points


def test_version_from_script_and_module():
    want = f"viewer {viewer.__version__}"
    for r in (run("--version", script=True), run("--version")):
        assert r.returncode == 0 and r.stdout.strip() == want, r
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert pyproject["project"]["version"] == viewer.__version__


def test_no_command_prints_help_and_unknown_command_is_one_line():
    r = run()
    assert r.returncode == 2 and "shot" in r.stdout and "render a scene" in r.stdout
    assert_user_error(run("paint"), "invalid choice", "paint")


# --------------------------------------------------------------------------- viewer shot


def test_default_scene_png_carries_scene_and_command(tmp_path):
    img, text = shot(tmp_path, *SMALL)
    assert img.shape == (72, 96, 3) and img.dtype == np.uint8
    assert 0.1 < (img.max(axis=2) > 0).mean() < 0.9
    assert text["viewer:command"] == shlex.join(
        ["viewer", "shot", *SMALL, "-o", str(tmp_path / "out.png")]
    )
    scene = tomllib.loads(text["viewer:scene"])
    assert scene["render"]["width"] == 96 and scene["render"]["samples"] == 0
    assert len(scene["camera"]["eye"]) == 3 and len(scene["light"]) == 2  # made explicit


@pytest.mark.parametrize(
    "flags",
    [
        ["--shading", "gouraud"],
        ["--shading", "flat", "--eye", "1.5,2,3.5", "--up", "0.2,1,0"],
        ["--samples", "4", "--fov", "22"],
        # the camera helpers, made concrete in the saved camera
        [
            "--view",
            "front",
            "--azimuth",
            "40",
            "--elevation",
            "-15",
            "--roll",
            "25",
            "--zoom",
            "1.5",
        ],
        ["--azimuth", "-30", "--elevation", "50", "--zoom", "0.7"],
    ],
)
def test_rerendering_the_embedded_scene_gives_identical_pixels(tmp_path, flags):
    a, text = shot(tmp_path, "--size", "96x72", *flags, name="a.png")
    scene = tmp_path / "embedded.toml"
    scene.write_text(text["viewer:scene"])
    b, _ = shot(tmp_path, str(scene), name="b.png")
    assert a.shape == b.shape
    assert int(np.abs(a.astype(int) - b).max()) == 0
    assert (a.max(axis=2) > 0).mean() > 0.1


def test_shading_all_is_three_labelled_panels(tmp_path, renderer):
    # --size is the whole figure's, as for every figure: 3 panels of 96x72 over their labels
    img, text = shot(
        tmp_path, "--size", f"288x{72 + LABEL_HEIGHT}", "--samples", "0", "--shading", "all"
    )
    h, w = 72, 96
    assert img.shape == (h + LABEL_HEIGHT, 3 * w, 3)
    panels = [img[:h, i * w : (i + 1) * w] for i in range(3)]
    # Each panel is the one-method render of the same scene (same pixels as the library).
    for panel, method in zip(panels, ("flat", "gouraud", "phong"), strict=True):
        alone = renderer.render(None, shading=method, size=(w, h), samples=0)
        assert int(np.abs(panel.astype(int) - alone).max()) == 0, method
    assert np.abs(panels[0].astype(int) - panels[2]).max() > 10  # flat is not Phong
    # Each label is drawn (white text) in the strip below its own panel, centred.
    strip = img[h:, :, :].max(axis=2)
    for i in range(3):
        cols = np.nonzero((strip[:, i * w : (i + 1) * w] > 128).any(axis=0))[0]
        assert len(cols) > 5, i
        centre = (cols.min() + cols.max()) / 2
        assert abs(centre - w / 2) < 3, (i, centre)
    assert "--shading all" in text["viewer:command"]


def test_flags_override_the_scene(tmp_path):
    (tmp_path / "s.toml").write_text(
        f'[mesh]\npath = "{MESHES / "torus.STL"}"\n[camera]\neye = [0, 0, 9]\nfov = 50\n'
        '[render]\nshading = "flat"\nwidth = 200\nheight = 100\nsamples = 0\n'
    )
    img, text = shot(
        tmp_path,
        str(tmp_path / "s.toml"),
        "--size",
        "80x60",
        "--shading",
        "gouraud",
        "--samples",
        "2",
        "--eye",
        "0,-300,50",
        "--target",
        "0,0,1",
        "--up",
        "z",
        "--fov",
        "20",
    )
    assert img.shape == (60, 80, 3)
    s = tomllib.loads(text["viewer:scene"])
    assert (s["render"]["width"], s["render"]["height"]) == (80, 60)
    assert (s["render"]["shading"], s["render"]["samples"]) == ("gouraud", 2)
    assert s["camera"]["eye"] == [0.0, -300.0, 50.0] and s["camera"]["target"] == [0.0, 0.0, 1.0]
    assert s["camera"]["fov"] == 20.0
    up = np.array(s["camera"]["up"])  # z made perpendicular to the view direction
    assert up[2] > 0.98 and abs(up[0]) < 1e-12


def test_up_z_frames_a_z_up_mesh_upright(tmp_path, renderer):
    box = tall_box_obj(tmp_path / "box.obj")
    # The front view, stated (the default view is turned and raised about the up axis).
    upright, text = shot(tmp_path, str(box), *SMALL, "--up", "z", "--view", "front", name="z.png")
    hz, wz = covered_bbox(upright)
    assert hz > 3 * wz, (hz, wz)  # the 2-long axis is vertical in the image
    assert "--up z" in text["viewer:command"]
    same, _ = shot(tmp_path, str(box), *SMALL, "--up", "0,0,1", "--view", "front", name="z2.png")
    assert int(np.abs(upright.astype(int) - same).max()) == 0
    # Y-up, from the front: the eye looks down the z axis and sees the box's 0.2 x 0.2 end.
    end_on = renderer.render(box, size=(96, 72), samples=0, view="front")
    he, we = covered_bbox(end_on)
    assert abs(he - we) <= 2, (he, we)


def test_fov_flag_narrows_the_view(tmp_path):
    wide, _ = shot(tmp_path, *SMALL, "--eye", "0,0,6", "--fov", "40", name="w.png")
    narrow, _ = shot(tmp_path, *SMALL, "--eye", "0,0,6", "--fov", "20", name="n.png")
    cw, cn = ((img.max(axis=2) > 0).mean() for img in (wide, narrow))
    assert cn > 2.5 * cw, (cw, cn)  # half the fov: about four times the covered area


def test_backends_egl_and_osmesa_both_work(tmp_path):
    egl, t1 = shot(tmp_path, *SMALL, "--backend", "egl", name="egl.png")
    osm, t2 = shot(tmp_path, *SMALL, "--backend", "osmesa", name="osmesa.png")
    assert int(np.abs(egl.astype(int) - osm).max()) <= 1
    assert "--backend osmesa" in t2["viewer:command"]


def test_background_none_writes_transparent_rgba(tmp_path):
    (tmp_path / "s.toml").write_text(
        '[render]\nbackground = "none"\nwidth = 64\nheight = 48\nsamples = 0\n'
    )
    img, _ = shot(tmp_path, str(tmp_path / "s.toml"))
    assert img.shape == (48, 64, 4)
    assert img[0, 0, 3] == 0 and img[-1, -1, 3] == 0  # background: transparent
    covered = img[..., 3] == 255
    assert 0.1 < covered.mean() < 0.9
    assert (img[..., 3][~covered] == 0).mean() > 0.95  # edges may be partial, nothing else


# --------------------------------------------------------------------------- user errors


def bad_scenes(tmp_path: Path) -> dict[str, tuple[str, list[str]]]:
    """name -> (scene text, fragments the one-line error must contain)."""
    return {
        "syntax": ("[render\nwidth = 3\n", ["invalid TOML", "line 1"]),
        "unknown": ("[render]\nmsaa = 4\n", ["render.msaa", "unknown key"]),
        "type": ('[camera]\nfov = "wide"\n', ["camera.fov", "expected a number"]),
        "range": ("[material]\nka = -0.5\n", ["material.ka", ">= 0"]),
        "size0": ("[render]\nwidth = 0\n", ["render.width"]),
        "samples8": (
            "[render]\nsamples = 8\n",
            ["render.samples", "8 is not supported", "up to 4"],
        ),
        "missing_mesh": (
            '[mesh]\npath = "nope.ply"\n',
            ["mesh.path", "nope.ply", "no such mesh file"],
        ),
        "missing_mesh2": (
            f'[[mesh]]\npath = "{MESHES / "soup.stl"}"\n[[mesh]]\npath = "x.obj"\n',
            ["mesh[1].path", "x.obj", "no such mesh file"],
        ),
        "dir_mesh": (f'[mesh]\npath = "{tmp_path}"\n', ["mesh.path", "is a directory"]),
        "empty_mesh": (f'[mesh]\npath = "{MESHES / "empty.stl"}"\n', ["empty.stl", "nothing"]),
        "garbage_mesh": ('[mesh]\npath = "garbage.ply"\n', ["garbage.ply"]),
        "eye_target": ("[camera]\neye = [1, 1, 1]\ntarget = [1, 1, 1]\n", ["camera.eye"]),
    }


@pytest.mark.parametrize("name", list(bad_scenes(Path("."))))
def test_bad_scene_one_line_exit_2_no_png(tmp_path, name):
    text, fragments = bad_scenes(tmp_path)[name]
    (tmp_path / "garbage.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01")
    scene = tmp_path / f"{name}.toml"
    scene.write_text(text)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    r = run("shot", str(scene), "--size", "96x72", "-o", str(out_dir / "x.png"))
    line = assert_user_error(r, *fragments)
    assert line.startswith("viewer shot: error: ")
    if name not in ("empty_mesh", "garbage_mesh"):  # these name the mesh file itself
        assert str(scene) in line, line
    assert list(out_dir.iterdir()) == []  # no PNG, no temp file


@pytest.mark.parametrize(
    "mesh, fragment",
    [
        ("missing.ply", "no such mesh file"),
        (str(MESHES / "empty.stl"), "nothing to draw"),
    ],
)
def test_bad_bare_mesh(tmp_path, mesh, fragment):
    out = tmp_path / "x.png"
    out.write_bytes(b"old")  # an earlier result stays as it was
    r = run("shot", mesh, "-o", str(out), cwd=tmp_path)
    assert_user_error(r, Path(mesh).name, fragment)
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.png"]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--size", "0x10"], "--size"),
        (["--size", "big"], "--size"),
        (["--eye", "1,2"], "--eye"),
        (["--up", "0,0,0"], "up"),
        (["--fov", "0"], "fov"),
        (["--fov", "180"], "fov"),
        (["--samples", "-1"], "samples"),
        (["--samples", "8"], "--samples: 8 is not supported"),
        (["--samples", "3"], "--samples: 3 is not supported"),
        (["--shading", "smooth"], "--shading"),
        (["--backend", "vulkan"], "--backend"),
        (["--eye", "1,1,1", "--target", "1,1,1"], "eye equals target"),
    ],
)
def test_bad_flags_one_line_exit_2(tmp_path, args, fragment):
    r = run("shot", *args, "-o", str(tmp_path / "x.png"))
    assert_user_error(r, fragment)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.hostile  # writes to /proc and other special paths on purpose
def test_bad_outputs(tmp_path):
    assert_user_error(run("shot"), "-o")
    assert_user_error(run("shot", "-o", str(tmp_path / "x.jpg")), "x.jpg", ".png")
    assert_user_error(run("shot", "-o", str(tmp_path / "no" / "x.png")), "does not exist")
    assert_user_error(run("shot", "-o", "/proc/x.png"), "/proc/x.png", "cannot write")


NO_BACKEND = """
import ctypes, ctypes.util, sys
import moderngl

def no_egl(*a, **k):
    raise Exception("eglInitialize failed (simulated)")

real_cdll, real_find = ctypes.CDLL, ctypes.util.find_library

def cdll(name, *a, **k):
    if name and "osmesa" in str(name).lower():
        raise OSError(f"{name}: cannot open shared object file (simulated)")
    return real_cdll(name, *a, **k)

moderngl.create_context = no_egl
ctypes.CDLL = cdll
ctypes.util.find_library = lambda n: None if "osmesa" in n.lower() else real_find(n)
from viewer.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize(
    "backend, fragments",
    [
        ("auto", ["no headless OpenGL", "libegl1", "libosmesa6"]),
        ("egl", ["EGL", "libegl1"]),
        ("osmesa", ["OSMesa", "libosmesa6"]),
    ],
)
def test_no_backend_names_what_to_install(tmp_path, backend, fragments):
    out = tmp_path / "x.png"
    r = subprocess.run(
        [sys.executable, "-c", NO_BACKEND, "shot", "--backend", backend, "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert_user_error(r, *fragments)
    assert list(tmp_path.iterdir()) == []


def test_cli_page_examples_parse_and_every_flag_is_documented():
    import argparse

    from viewer import shot as shot_cmd

    page = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    section = page[page.index("<!-- BEGIN usage -->") : page.index("<!-- END usage -->")]
    blocks = re.findall(r"```sh\n(.*?)```", section, re.S)  # the examples, not the synopsis
    examples = [
        line.split("  #")[0].strip()
        for b in blocks
        for line in b.splitlines()
        if line.strip().startswith("viewer shot ")
    ]
    assert len(examples) >= 7
    parser = argparse.ArgumentParser(exit_on_error=False)
    shot_cmd.add_arguments(parser)
    for line in examples:
        parser.parse_args(shlex.split(line)[2:])  # raises on a flag or value that drifted
    flags = {o for a in parser._actions for o in a.option_strings if o.startswith("--")}
    undocumented = sorted(
        f for f in flags - {"--help", "--output", "--debug-nonfinite"} if f not in section
    )
    assert undocumented == []
