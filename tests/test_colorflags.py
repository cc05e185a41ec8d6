"""--background and --color, CSS colour names, and --background none's alpha."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from viewer.errors import SceneError
from viewer.scene import spec as sc
from viewer.scene.colorflags import add_color_flags, color_overrides, color_text
from viewer.scene.colors import parse_color


@pytest.mark.parametrize(
    "text,want",
    [
        ("steelblue", (70, 130, 180)),  # CSS: #4682b4
        ("SteelBlue", (70, 130, 180)),
        ("orange", (255, 165, 0)),
        ("white", (255, 255, 255)),
        ("#4682b4", (70, 130, 180)),
    ],
)
def test_css_names_and_hex_are_bytes_over_255(text, want):
    assert parse_color(text, "k") == pytest.approx(tuple(c / 255 for c in want), abs=1e-15)


def test_hsv_and_rgb_still_read():
    assert parse_color("hsv(120, 1, 1)", "k") == pytest.approx((0.0, 1.0, 0.0))
    assert parse_color(color_text("0.25,0.5,1", "--color"), "k") == (0.25, 0.5, 1.0)
    assert color_text("hsv(0,0,1)", "--color") == "hsv(0,0,1)"


@pytest.mark.parametrize(
    "text,msg",
    [
        ("steelblu", "'steelblu' is not a CSS colour name"),
        ("1,2,0", "colour components must be in 0..1"),
        ("1,x,0", "expected R,G,B of three numbers"),
        ("#12345", "is not [r, g, b]"),
    ],
)
def test_bad_colours_are_one_line_naming_the_flag(text, msg):
    with pytest.raises(SceneError) as e:
        parse_color(color_text(text, "--color"), "--color")
    assert str(e.value).startswith("--color: ") and msg in str(e.value)


def test_names_work_in_scene_files_too(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[[mesh]]\npath = "m.obj"\n[render]\nbackground = "navy"\n')
    assert sc.load(p).render.background == (0.0, 0.0, 128 / 255)
    p.write_text('[[mesh]]\npath = "m.obj"\n[material]\ndiffuse_color = "nosuch"\n')
    with pytest.raises(SceneError, match=r"s.toml: material.diffuse_color: 'nosuch' is not a CSS"):
        sc.load(p)


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_color_flags(p)
    return p.parse_args(list(argv))


def test_color_sets_every_meshs_cd_and_ca(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[[mesh]]\npath = "a.obj"\n[[mesh]]\npath = "b.obj"\n')
    s = color_overrides(sc.load(p), _args("--color", "gold", "--background", "0,0.5,1"))
    gold = (1.0, 215 / 255, 0.0)
    for m in s.meshes:
        assert m.material.diffuse_color == gold and m.material.ambient_color == gold
    assert s.render.background == (0.0, 0.5, 1.0)
    assert color_overrides(sc.load(p), _args("--background", "none")).render.background is None


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", "shot", *args], capture_output=True, text=True, timeout=120
    )


@pytest.mark.gpu
def test_background_flag_fills_the_corners(tmp_path):
    out = tmp_path / "a.png"
    r = _run("--size", "48x36", "--samples", "0", "--background", "steelblue", "-o", str(out))
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out).convert("RGB"))
    for y, x in [(0, 0), (0, -1), (-1, 0), (-1, -1)]:
        assert tuple(img[y, x]) == (70, 130, 180)
    r = _run("--background", "steelblu", "-o", str(tmp_path / "b.png"))
    assert r.returncode == 2 and "--background: 'steelblu' is not a CSS colour name" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "b.png").exists()


def _unlit_square(tmp_path: Path) -> Path:
    """A 2x2 square at z = 0 seen from (0, 0, 5) at fov 30: unlit (ka 1, kd 0, ks 0, Ia 1)."""
    (tmp_path / "sq.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nf 1 2 3\nf 1 3 4\n")
    scene = tmp_path / "sq.toml"
    scene.write_text(
        '[[mesh]]\npath = "sq.obj"\n[material]\nka = 1.0\nkd = 0.0\nks = 0.0\n'
        "[ambient]\nintensity = 1.0\n"
        "[camera]\neye = [0, 0, 5]\ntarget = [0, 0, 0]\nfov = 30.0\n"
    )
    return scene


@pytest.mark.gpu
def test_background_none_alpha_is_the_coverage(tmp_path):
    scene, out = _unlit_square(tmp_path), tmp_path / "t.png"
    r = _run(str(scene), "--size", "64x64", "--samples", "0", "--background", "none",
             "--color", "white", "-o", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    im = Image.open(out)
    assert im.mode == "RGBA"
    a = np.asarray(im)
    # numpy: the square's half side in pixels, and which pixel centres it covers
    half = 32 / (5 * np.tan(np.radians(15)))
    centres = np.arange(64) + 0.5
    inside = np.abs(centres - 32) < half
    want = np.outer(inside, inside)
    assert want.sum() == 48 * 48
    assert np.array_equal(a[..., 3] == 255, want) and np.array_equal(a[..., 3] == 0, ~want)
    assert np.array_equal(a[..., 0] == 255, want)  # white where covered, black elsewhere
    # MSAA: partly covered pixels are premultiplied (colour times coverage, over transparent
    # black): RGB equals alpha for white, and the alpha sums to the area. The square turned 45
    # degrees (its edges cross the samples: partly covered pixels)
    (tmp_path / "sq.obj").write_text("v 0 -1 0\nv 1 0 0\nv 0 1 0\nv -1 0 0\nf 1 2 3\nf 1 3 4\n")
    r = _run(str(scene), "--size", "64x64", "--samples", "4", "--background", "none",
             "--color", "white", "-o", str(out))  # fmt: skip
    assert r.returncode == 0, r.stderr
    a = np.asarray(Image.open(out)).astype(int)
    edge = (a[..., 3] > 0) & (a[..., 3] < 255)
    assert edge.sum() > 60  # 4 edges of ~34 pixels each
    assert np.abs(a[..., 0] - a[..., 3]).max() <= 1
    area = 2 * half**2  # the diamond's area, 2, in pixels
    assert abs(a[..., 3].sum() / 255 - area) < 0.01 * area
