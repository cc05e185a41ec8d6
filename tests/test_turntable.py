"""`viewer.turntable` and `viewer shot --turntable N -o spin.gif|.mp4`: each frame is the
render of the eye turned about the up axis by k 360/N degrees (the eye computed here with a
rotation matrix about +Y, not the library's Rodrigues), the files hold those frames."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from datapaths import ROOT

import viewer

pytestmark = pytest.mark.gpu

BUNNY = str(ROOT / "examples" / "bunny.ply")
SMALL = dict(size=(64, 48), samples=0)


def turned_about_y(v: np.ndarray, degrees: float) -> np.ndarray:
    a = np.radians(degrees)
    m = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    return m @ v


def test_frames_are_renders_of_the_turned_eye():
    frames = list(viewer.turntable(BUNNY, 8, **SMALL))
    assert len(frames) == 8
    first, scene = viewer.render(BUNNY, return_scene=True, **SMALL)
    assert np.array_equal(frames[0], first)
    eye, target = np.array(scene.camera.eye), np.array(scene.camera.target)
    assert scene.camera.up[1] > 0.9  # the view's up, tilted: the turn is about +Y itself
    for k in (1, 2, 5):
        e = target + turned_about_y(eye - target, 45.0 * k)
        want = viewer.render(BUNNY, eye=tuple(e), target=tuple(target), up=(0, 1, 0), **SMALL)
        assert np.array_equal(frames[k], want), k
    assert len({f.tobytes() for f in frames}) == 8  # no two alike: the model turns
    # the other way round is another picture; half a turn shows the back
    back = viewer.render(
        BUNNY,
        eye=tuple(target + turned_about_y(eye - target, -45.0)),
        target=tuple(target),
        **SMALL,
    )
    assert not np.array_equal(frames[1], back)


def test_degrees_and_one_renderer_for_all_frames():
    with viewer.Renderer() as r:
        frames = list(viewer.turntable(BUNNY, 3, degrees=90.0, renderer=r, **SMALL))
        assert len(r.programs.compiled) >= 1
        compiled = len(r.programs.compiled)
        list(viewer.turntable(BUNNY, 2, renderer=r, **SMALL))
        assert len(r.programs.compiled) == compiled  # the same context, nothing recompiled
    _, scene = viewer.render(BUNNY, return_scene=True, **SMALL)
    eye, target = np.array(scene.camera.eye), np.array(scene.camera.target)
    e = target + turned_about_y(eye - target, 60.0)
    assert np.array_equal(
        frames[2], viewer.render(BUNNY, eye=tuple(e), target=tuple(target), up=(0, 1, 0), **SMALL)
    )


def test_bad_frame_count_is_a_viewer_error():
    with pytest.raises(viewer.ViewerError, match="frames must be an integer >= 1"):
        next(viewer.turntable(BUNNY, 0))


def shot(*args: str, cwd: Path, pre: str = "pass") -> subprocess.CompletedProcess:
    code = f"import sys; {pre}; from viewer.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, "shot", *args],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=cwd,
    )


def test_gif_holds_the_frames(tmp_path):
    import imageio.v3 as iio

    r = shot(BUNNY, "-o", "spin.gif", "--turntable", "6", "--size", "64x48", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "spin.gif"
    got = iio.imread(tmp_path / "spin.gif", index=None)
    assert got.shape[:3] == (6, 48, 64)
    want = list(viewer.turntable(BUNNY, 6, size=(64, 48)))
    for g, w in zip(got, want, strict=True):
        # GIF keeps 256 colours per frame: close to the render, not equal to it
        assert np.abs(g[:, :, :3].astype(int) - w.astype(int)).mean() < 3.0
    assert np.abs(got[1, :, :, :3].astype(int) - want[0].astype(int)).mean() > 3.0


def test_mp4_holds_the_frames(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    import imageio.v3 as iio

    r = shot(
        BUNNY, "-o", "spin.mp4", "--turntable", "5", "--size", "65x49", "--fps", "10", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # no resize warning: odd sizes are padded by one row and column
    got = iio.imread(tmp_path / "spin.mp4", plugin="FFMPEG")
    assert got.shape == (5, 50, 66, 3)
    want = list(viewer.turntable(BUNNY, 5, size=(65, 49)))
    for g, w in zip(got, want, strict=True):
        assert np.abs(g[:49, :65].astype(int) - w.astype(int)).mean() < 6.0  # H.264 is lossy


@pytest.mark.parametrize(
    "args, pre, fragment",
    [
        (
            ["-o", "spin.mp4", "--turntable", "3"],
            "sys.modules['imageio_ffmpeg'] = None",
            "pip install 'viewer[mp4]'",
        ),
        (
            ["-o", "spin.gif", "--turntable", "3"],
            "sys.modules['imageio'] = None",
            "pip install 'viewer[animation]'",
        ),
        (["-o", "spin.png", "--turntable", "3"], "", "must be a .gif or .mp4 file"),
        (["-o", "spin.gif"], "", "a .gif or .mp4 needs --turntable N"),
        (["-o", "spin.gif", "--turntable", "0"], "", "--turntable: the number of frames"),
        (["-o", "spin.gif", "--turntable", "2", "--depth", "d.png"], "", "not with --turntable"),
        (["-o", "spin.gif", "--turntable", "2", "--fps", "0"], "", "--fps: must be > 0"),
        (["-o", "spin.gif", "--turntable", "2", "--shading", "all"], "", "--shading all"),
        (["-o", "still.png", "--fps", "10"], "", "--fps: only with --turntable N"),
    ],
)
def test_refusals_are_one_line_and_write_nothing(tmp_path, args, pre, fragment):
    r = shot(BUNNY, *args, cwd=tmp_path, pre=pre or "pass")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []
