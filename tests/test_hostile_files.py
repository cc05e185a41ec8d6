"""Hostile files, class by class: a mesh reads side files only from its own folder (or the one
the user allows), a user-named file is a regular file of bounded size, and every refusal is
one line. What the child process opens is watched twice: by an audit hook inside it (every
Python-level open, trimesh's and Pillow's included) and, where strace is installed (CI installs
it), by `strace -f -e trace=open,openat`, which also sees C-level opens."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.gpu

WATCH = r"""
import os, sys
opened = []
def hook(event, args):
    if event == "open" and args and isinstance(args[0], (str, bytes, os.PathLike)):
        opened.append(os.fsdecode(args[0]))
sys.addaudithook(hook)
from viewer.cli import main
try:
    rc = main(sys.argv[1:])
finally:
    log = opened[:]
    with open(os.environ["OPENED_LOG"], "w") as f:
        f.write("\n".join(log))
sys.exit(rc)
"""
SECRET_MTL = "newmtl m\nKd 0.0 1.0 0.0\nmap_Kd ../outside/secret.png\n"  # as the mesh sees it
CUBE_OBJ = (
    "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n"
    "usemtl m\n"
    "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n"
    "f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n"
)


@pytest.fixture()
def world(tmp_path: Path) -> dict[str, Path]:
    """mesh/ holds the meshes; outside/ is what no mesh in mesh/ may read."""
    outside, mesh = tmp_path / "outside", tmp_path / "mesh"
    outside.mkdir()
    mesh.mkdir()
    (outside / "secret.mtl").write_text(SECRET_MTL)
    Image.new("RGB", (4, 4), (0, 255, 0)).save(outside / "secret.png")
    (outside / "secret.bin").write_bytes(b"\0" * 256)
    (mesh / "ok.mtl").write_text("newmtl m\nKd 0.0 0.0 1.0\n")
    return {"outside": outside, "mesh": mesh, "root": tmp_path}


def _obj(world: dict[str, Path], name: str, mtllib: str) -> Path:
    p = world["mesh"] / name
    p.write_text(f"mtllib {mtllib}\n{CUBE_OBJ}")
    return p


def shot(world: dict[str, Path], *args: str, timeout: float = 30) -> tuple:
    """Run `viewer shot` watched; (returncode, stderr lines, opened paths, output path)."""
    out = world["root"] / "out.png"
    out.unlink(missing_ok=True)
    log = world["root"] / "opened.txt"
    cmd = [
        sys.executable,
        "-c",
        WATCH,
        "shot",
        *args,
        "-o",
        str(out),
        "--size",
        "64x48",
        "--samples",
        "0",
    ]
    trace = world["root"] / "strace.txt"
    if shutil.which("strace"):
        cmd = ["strace", "-f", "-qq", "-e", "trace=open,openat", "-o", str(trace), *cmd]
    r = subprocess.run(
        cmd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env=dict(os.environ, OPENED_LOG=str(log)),
    )
    opened = log.read_text().splitlines() if log.exists() else []
    if trace.exists():
        for line in trace.read_text().splitlines():
            if '"' in line and "ENOENT" not in line:
                opened.append(line.split('"')[1])
    return r.returncode, [x for x in r.stderr.splitlines() if x.strip()], opened, out


def _mean_colour(png: Path) -> np.ndarray:
    img = np.asarray(Image.open(png)).astype(float)[..., :3]
    return img[img.max(axis=2) > 0].mean(axis=0)


def _assert_nothing_outside(world: dict[str, Path], opened: list[str]) -> None:
    """Nothing under outside/ was opened, nor a FIFO or folder the mesh named. (System paths
    such as /etc/passwd are opened by the C libraries themselves, so the honeypot is ours.)"""
    bad = [
        p
        for p in opened
        if str(world["outside"]) in os.path.realpath(p)
        or os.path.basename(p) in ("fifo.mtl", "fifo.png", "fifo.bin", "dir.mtl")
    ]
    assert bad == []


@pytest.mark.parametrize(
    "mtllib,why",
    [
        ("{outside}/secret.mtl", "an absolute path"),
        ("../outside/secret.mtl", "outside the mesh file's folder"),
        ("..\\outside\\secret.mtl", "outside the mesh file's folder"),
        ("link.mtl", "outside the mesh file's folder"),  # a symlink out of the folder
        ("/dev/zero", "an absolute path"),
        ("/etc/passwd", "an absolute path"),
        ("file:///etc/passwd", "a URL"),
        ("http://127.0.0.1:9/x.mtl", "a URL"),
        ("fifo.mtl", "not a regular file"),
        ("dir.mtl", "not a regular file"),
    ],
)
def test_obj_materials_outside_the_folder_are_not_read(world, mtllib, why):
    (world["mesh"] / "link.mtl").symlink_to(world["outside"] / "secret.mtl")
    os.mkfifo(world["mesh"] / "fifo.mtl")
    (world["mesh"] / "dir.mtl").mkdir()
    obj = _obj(world, "cube.obj", mtllib.format(outside=world["outside"]))
    rc, err, opened, out = shot(world, str(obj))
    assert rc == 0 and out.exists(), err
    assert len(err) == 1 and "side files not read" in err[0] and why in err[0], err
    _assert_nothing_outside(world, opened)
    r, g, _ = _mean_colour(out)
    assert r > g  # the default red material: the secret green never reaches the picture


def test_materials_beside_the_mesh_are_read_and_windows_paths_fall_back_to_the_name(world):
    (world["mesh"] / "textures").mkdir()
    for mtllib in ("ok.mtl", "./ok.mtl", "C:\\models\\ok.mtl", "..\\elsewhere\\ok.mtl"):
        obj = _obj(world, "cube.obj", mtllib)
        rc, err, opened, out = shot(world, str(obj))
        assert rc == 0 and err == [], (mtllib, err)
        img = np.asarray(Image.open(out)).astype(int)
        covered = img.max(axis=2) > 0
        assert (img[covered][:, 2] >= img[covered][:, 0]).all()  # the blue Kd is used
        _assert_nothing_outside(world, opened)


def test_an_oversized_side_file_is_refused_without_reading_it(world):
    big = world["mesh"] / "big.mtl"
    with open(big, "wb") as f:
        f.truncate(300 << 20)  # sparse: 300 MiB that take no disk
    obj = _obj(world, "cube.obj", "big.mtl")
    rc, err, _, out = shot(world, str(obj))
    assert rc == 0 and out.exists()
    assert len(err) == 1 and "big.mtl" in err[0] and "limit" in err[0], err


def test_the_user_may_allow_a_folder_on_purpose(world):
    _obj(world, "cube.obj", "../outside/secret.mtl")
    scene = world["mesh"] / "scene.toml"
    scene.write_text('[mesh]\npath = "cube.obj"\nside_files = "../outside"\n')
    rc, err, opened, out = shot(world, str(scene))
    # Its map_Kd is read from the allowed folder too, but the cube has no UVs: one true line,
    # and the material's green Kd is what is drawn.
    assert rc == 0 and len(err) == 1 and "no texture coordinates" in err[0], err
    r, g, _ = _mean_colour(out)
    assert g > 2 * r  # the allowed folder's green Kd
    assert any(str(world["outside"]) in os.path.realpath(p) for p in opened)


@pytest.mark.parametrize("texture", ["../outside/secret.png", "/etc/passwd", "fifo.png"])
def test_ply_texture_files_follow_the_same_rule(world, texture):
    os.mkfifo(world["mesh"] / "fifo.png")
    ply = world["mesh"] / "tex.ply"
    ply.write_text(
        f"ply\nformat ascii 1.0\ncomment TextureFile {texture}\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nproperty float s\n"
        "property float t\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"
    )
    rc, err, opened, out = shot(world, str(ply))
    assert rc == 0 and out.exists(), err
    assert len(err) == 1 and "side files not read" in err[0], err
    _assert_nothing_outside(world, opened)


def _gltf(world: dict[str, Path], uri: str) -> Path:
    import trimesh

    files = trimesh.creation.box().export(file_type="gltf")
    doc = json.loads(files["model.gltf"])
    for i, b in enumerate(doc["buffers"]):
        (world["mesh"] / f"gltf_buffer_{i}.bin").write_bytes(files[b["uri"]])
    doc["buffers"][0]["uri"] = uri
    p = world["mesh"] / "model.gltf"
    p.write_text(json.dumps(doc))
    return p


def test_a_gltf_with_its_buffers_beside_it_renders(world):
    rc, err, _, out = shot(world, str(_gltf(world, "gltf_buffer_0.bin")))
    assert rc == 0 and err == [] and np.asarray(Image.open(out)).max() > 0, err


@pytest.mark.parametrize(
    "uri",
    [
        "../outside/secret.bin",
        "{outside}/secret.bin",
        "file:///etc/passwd",
        "/dev/zero",
        "fifo.bin",
    ],
)
def test_a_gltf_whose_geometry_is_outside_is_refused_in_one_line(world, uri):
    os.mkfifo(world["mesh"] / "fifo.bin")
    rc, err, opened, out = shot(world, str(_gltf(world, uri.format(outside=world["outside"]))))
    assert rc == 2 and not out.exists(), err
    assert len(err) == 1 and "needs side files that were not read" in err[0], err
    _assert_nothing_outside(world, opened)


@pytest.mark.hostile  # opens /dev/zero on purpose
@pytest.mark.parametrize("special", ["/dev/zero", "fifo"])
def test_a_scene_that_is_not_a_regular_file_is_one_line(world, special):
    path = special
    if special == "fifo":
        path = str(world["root"] / "scene.toml")
        os.mkfifo(path)
    rc, err, _, out = shot(world, path if special == "fifo" else "/dev/zero.toml", timeout=20)
    assert rc == 2 and len(err) == 1 and not out.exists(), err


# --------------------------------------------------------------------------- never a traceback


def _run(*args: str, cwd: Path | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        cwd=cwd,
    )


def _one_line(r: subprocess.CompletedProcess, code: int, *fragments: str) -> None:
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert r.returncode == code and len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr and all(f in lines[0] for f in fragments), r.stderr


def test_an_internal_error_is_one_line_that_says_bug_and_debug_shows_the_traceback(tmp_path):
    bug = (
        "import sys, viewer.shot as s; s.run = lambda a: 1 / 0; from viewer.cli import main;"
        " sys.exit(main(sys.argv[1:]))"
    )
    for debug in ([], ["--debug"]):
        r = subprocess.run(
            [sys.executable, "-c", bug, "shot", "-o", str(tmp_path / "x.png"), *debug],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        if debug:
            assert r.returncode == 1 and "Traceback" in r.stderr and "ZeroDivisionError" in r.stderr
        else:
            _one_line(r, 3, "internal error (ZeroDivisionError", "this is a bug", "--debug")


def test_obj_indices_beyond_int64_are_dropped_with_one_warning(tmp_path):
    obj = tmp_path / "big.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 99999999999999999999999\n")
    r = _run("shot", str(obj), "-o", str(tmp_path / "o.png"), "--size", "32x24")
    assert r.returncode == 0, r.stderr
    _one_line(r, 0, "dropped 1 of 2 cells")


@pytest.mark.parametrize("name", ["te\npot\x1b[31m.stl", "\udcff\udcfe.stl", "a" * 300 + ".stl"])
def test_awkward_file_names_are_printed_on_one_line(tmp_path, name):
    raw = os.fsencode(name)
    src = Path(__file__).resolve().parents[1] / "examples" / "teapot.stl"
    made = True
    try:
        with open(os.path.join(os.fsencode(tmp_path), raw), "wb") as f:
            f.write(src.read_bytes())
    except OSError:  # longer than NAME_MAX: cannot exist; still one line when named
        made = False
    r = _run("shot", os.fsdecode(raw), "-o", "out.png", "--size", "32x24", cwd=tmp_path)
    if made:
        assert r.returncode == 0, r.stderr
        assert len(r.stdout.splitlines()) == 1 and r.stderr == ""
    else:
        _one_line(r, 2, "too long")
    missing = _run("shot", "missing-" + os.fsdecode(raw), "-o", "o.png", cwd=tmp_path)
    _one_line(missing, 2)
    long_out = _run("shot", str(src), "-o", "b" * 300 + ".png", "--size", "8x6", cwd=tmp_path)
    _one_line(long_out, 2, "too long")


def test_numpy_warnings_never_reach_stderr(tmp_path):
    r = _run("shot", "-o", str(tmp_path / "o.png"), "--size", "32x24", "--eye", "1e308,1e308,1e308")
    assert "RuntimeWarning" not in r.stderr and "overflow" not in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) <= 1, r.stderr


def test_a_missing_texture_is_one_line_not_trimesh_tracebacks(tmp_path):
    ply = tmp_path / "tex.ply"
    ply.write_text(
        "ply\nformat ascii 1.0\ncomment TextureFile missing.png\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nproperty float s\n"
        "property float t\nelement face 1\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0 0 0\n1 0 0 1 0\n0 1 0 0 1\n3 0 1 2\n"
    )
    r = _run("shot", str(ply), "-o", str(tmp_path / "o.png"), "--size", "32x24")
    _one_line(r, 0, "missing.png", "not found beside the mesh file")


def test_deeply_nested_toml_is_one_line(tmp_path):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    _one_line(_run("shot", str(deep), "-o", str(tmp_path / "o.png")), 2, "nested 100000 deep")
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(32 << 20)
    _one_line(_run("shot", str(big), "-o", str(tmp_path / "o.png")), 2, "limit")


LATIN1 = "caf\xe9 \xa9 mod\xe8le".encode("latin-1")
TETRA = b"0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
LATIN1_FILES = {
    "off": b"OFF\n# " + LATIN1 + b"\n4 4 0\n" + TETRA + b"3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n",
    "ply": b"ply\nformat ascii 1.0\ncomment " + LATIN1 + b"\nelement vertex 4\nproperty float x\n"
    b"property float y\nproperty float z\nelement face 4\nproperty list uchar int "
    b"vertex_indices\nend_header\n" + TETRA + b"3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n",
    "obj": b"# " + LATIN1 + b"\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\n"
    b"f 2 3 4\n",
    "stl": b"solid "
    + LATIN1
    + b"\n"
    + b"".join(
        b"facet normal 0 0 0\nouter loop\n"
        + b"".join(b"vertex " + v + b"\n" for v in tri)
        + b"endloop\nendfacet\n"
        for tri in (
            (b"0 0 0", b"1 0 0", b"0 1 0"),
            (b"0 0 0", b"1 0 0", b"0 0 1"),
            (b"0 0 0", b"0 1 0", b"0 0 1"),
            (b"1 0 0", b"0 1 0", b"0 0 1"),
        )
    )
    + b"endsolid\n",
}


@pytest.mark.parametrize("kind", sorted(LATIN1_FILES))
def test_comments_in_another_encoding_are_read_leniently(tmp_path, kind):
    mesh = tmp_path / f"latin.{kind}"
    mesh.write_bytes(LATIN1_FILES[kind])
    r = _run("shot", str(mesh), "-o", str(tmp_path / "o.png"), "--size", "48x36")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert (np.asarray(Image.open(tmp_path / "o.png")).max(axis=2) > 0).mean() > 0.05


def test_a_binary_ply_with_a_latin1_header_comment(tmp_path):
    body = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "<f4").tobytes()
    face = bytes([3]) + np.array([0, 1, 2], "<i4").tobytes()
    mesh = tmp_path / "latin.ply"
    mesh.write_bytes(
        b"ply\nformat binary_little_endian 1.0\ncomment "
        + LATIN1
        + b"\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
        b"element face 1\nproperty list uchar int vertex_indices\nend_header\n" + body + face
    )
    r = _run("shot", str(mesh), "-o", str(tmp_path / "o.png"), "--size", "48x36")
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_a_target_the_context_cannot_allocate_is_one_line(tmp_path, renderer):
    if "llvmpipe" not in renderer.ctx.info.get("GL_RENDERER", ""):
        pytest.skip("the size that cannot be allocated is llvmpipe's (16384x8192 at 4x fits)")
    out = tmp_path / "big.png"
    r = _run("shot", "-o", str(out), "--size", "12000x12000", "--samples", "4")
    _one_line(r, 2, "12000x12000 at 4 sample(s)", "smaller size or fewer samples")
    assert not out.exists()


@pytest.mark.hostile  # opens /dev/zero on purpose
@pytest.mark.parametrize("kind", ["fifo", "dir", "dev", "loop"])
def test_a_mesh_path_that_is_not_a_regular_file_is_one_line(tmp_path, kind):
    mesh = tmp_path / "m.ply"
    if kind == "fifo":
        os.mkfifo(mesh)
    elif kind == "dir":
        mesh.mkdir()
    elif kind == "dev":
        mesh.symlink_to("/dev/zero")
    else:
        mesh.symlink_to(tmp_path / "m2.ply")
        (tmp_path / "m2.ply").symlink_to(mesh)
    r = _run("shot", str(mesh), "-o", str(tmp_path / "o.png"), timeout=20)
    why = {
        "fifo": "not a regular file",
        "dir": "is a directory",
        "dev": "not a regular file",
        "loop": "symbolic links",
    }[kind]
    _one_line(r, 2, "m.ply", why)
    assert not (tmp_path / "o.png").exists()


def test_the_side_files_flag_and_keyword_allow_a_folder_too(world):
    import viewer

    obj = _obj(world, "cube.obj", "../outside/secret.mtl")
    rc, err, _, out = shot(world, str(obj), "--side-files", str(world["outside"]))
    assert rc == 0 and not any("not read" in line for line in err), err
    r, g, _ = _mean_colour(out)
    assert g > 2 * r
    img = viewer.render(obj, side_files=world["outside"], size=(64, 48), samples=0)
    covered = img.max(axis=2) > 0
    assert img[covered][:, 1].mean() > 2 * img[covered][:, 0].mean()
    rc, err, _, _ = shot(world, str(obj), "--side-files", str(world["root"] / "nowhere"))
    assert rc == 2 and len(err) == 1 and "not a folder" in err[0], err


def test_a_rewritten_side_file_is_read_again_by_a_kept_renderer(world, renderer):
    obj = _obj(world, "cube.obj", "ok.mtl")
    small = {"size": (48, 36), "samples": 0}
    before = renderer.render(obj, **small).astype(float)
    mtl = world["mesh"] / "ok.mtl"
    stat = mtl.stat()
    mtl.write_text("newmtl m\nKd 0.0 1.0 0.0\n")  # blue -> green, a new stamp
    os.utime(mtl, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    after = renderer.render(obj, **small).astype(float)
    cov = after.max(axis=2) > 0
    assert before[cov][:, 2].mean() > before[cov][:, 1].mean()  # blue first
    assert after[cov][:, 1].mean() > after[cov][:, 2].mean()  # then green, not the cached blue
