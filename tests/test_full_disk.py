"""Turntable bounds and full disks: `--turntable N` and `--fps F` are bounded before a frame is
drawn, frames stream to the writer, and a writer that fails (a full disk, simulated in a child
process by RLIMIT_FSIZE with SIGXFSZ ignored, so a write past the limit fails with EFBIG as one
past a full disk fails with ENOSPC) is one line, exit 2, and leaves no file: neither the
animation nor, for a shot with passes, any of its outputs."""

from __future__ import annotations

import subprocess
import sys
import weakref
from pathlib import Path

import numpy as np
import pytest
from datapaths import ROOT

pytestmark = pytest.mark.gpu

BUNNY = str(ROOT / "examples" / "bunny.ply")
FULL = (
    "import resource, signal, sys; signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
    "resource.setrlimit(resource.RLIMIT_FSIZE, ({0}, {0})); "
)


def shot(
    *args: str, cwd: Path, limit: int | None = None, pre: str = ""
) -> subprocess.CompletedProcess:
    code = (FULL.format(limit) if limit else "import sys; ") + pre
    code += "from viewer.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, "shot", *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
    )


def one_line(r: subprocess.CompletedProcess, fragment: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], r.stderr


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--turntable", "1000000000", "-o", "m.mp4"], "over the limit of 3600"),
        (["--turntable", "3601", "-o", "m.gif"], "over the limit of 3600"),
        (["--turntable", "3000", "--size", "800x600", "-o", "m.gif"], "over a GIF's limit"),
        (["--turntable", "3", "--fps", "1e10", "-o", "m.mp4"], "--fps: must be > 0, from 0.1"),
        (["--turntable", "3", "--fps", "0.001", "-o", "a.gif"], "--fps: must be > 0, from 0.1"),
        (["--turntable", "3", "--fps", "inf", "-o", "a.gif"], "--fps: must be > 0, from 0.1"),
        (["--turntable", "3", "--fps", "nan", "-o", "a.mp4"], "--fps: must be > 0, from 0.1"),
    ],
)
def test_frames_and_fps_are_bounded_before_drawing(tmp_path, args, fragment):
    pytest.importorskip("imageio_ffmpeg")
    # No GL context may be made for a refusal: a Renderer would fail the test here.
    pre = (
        "import viewer.rendering.renderer as R; "
        "R.Renderer.__init__ = lambda *a, **k: sys.exit('a renderer was made'); "
    )
    r = shot(BUNNY, *args, cwd=tmp_path, pre=pre)
    one_line(r, fragment)
    assert list(tmp_path.iterdir()) == []


def test_frames_stream_to_the_mp4_writer(tmp_path):
    """At most two frames alive at once while 40 are written (a list of them would hold 40)."""
    pytest.importorskip("imageio_ffmpeg")
    from viewer.animation import mp4_incomplete, write_animation

    alive: list[weakref.ref] = []
    most = [0]

    def frames():
        for k in range(40):
            f = np.full((24, 32, 3), k * 6, np.uint8)
            alive.append(weakref.ref(f))
            most[0] = max(most[0], sum(a() is not None for a in alive))
            yield f
            del f

    out = write_animation(tmp_path / "s.mp4", frames(), 12)
    assert most[0] <= 2, most[0]
    assert mp4_incomplete(out) is None
    import imageio.v3 as iio

    got = iio.imread(out, plugin="FFMPEG")
    assert got.shape == (40, 24, 32, 3)
    assert abs(float(got[20].mean()) - 120) < 4  # frame 20 was all 120


def test_mp4_check_reads_the_boxes(tmp_path):
    from viewer.animation import mp4_incomplete

    def box(kind: bytes, body: bytes) -> bytes:
        return (8 + len(body)).to_bytes(4, "big") + kind + body

    whole = box(b"ftyp", b"isom" * 3) + box(b"mdat", b"\1" * 100) + box(b"moov", b"\0" * 40)
    p = tmp_path / "a.mp4"
    p.write_bytes(whole)
    assert mp4_incomplete(p) is None
    p.write_bytes(whole[:-5])
    assert mp4_incomplete(p) == "is cut short"
    p.write_bytes(whole[: len(whole) - 48])  # moov gone entirely
    assert mp4_incomplete(p) == "has no moov box"
    p.write_bytes(b"")
    assert mp4_incomplete(p) == "is empty"


def test_a_writer_that_writes_nothing_is_refused(tmp_path):
    """ffmpeg that gives up (the 0-byte MP4 of --fps 1e10) is one line, no file, not exit 0."""
    pytest.importorskip("imageio_ffmpeg")
    from viewer.animation import write_animation
    from viewer.errors import ViewerError

    def silent(path, size, **kw):  # imageio_ffmpeg.write_frames with nothing written
        while True:
            yield

    import imageio_ffmpeg

    keep = imageio_ffmpeg.write_frames
    imageio_ffmpeg.write_frames = silent
    try:
        frames = (np.zeros((8, 8, 3), np.uint8) for _ in range(3))
        with pytest.raises(ViewerError, match=r"m\.mp4: cannot write the animation: .*is empty"):
            write_animation(tmp_path / "m.mp4", frames, 12)
    finally:
        imageio_ffmpeg.write_frames = keep
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, limit", [("m.mp4", 5000), ("a.gif", 20000)])
def test_animation_on_a_full_disk_is_one_line_and_no_file(tmp_path, name, limit):
    pytest.importorskip("imageio_ffmpeg")
    args = (BUNNY, "--turntable", "30", "--size", "160x120", "-o", name)
    r = shot(*args, cwd=tmp_path, limit=limit)
    one_line(r, f"{name}: cannot write the animation")
    assert list(tmp_path.iterdir()) == []
    r = shot(*args, cwd=tmp_path)  # the same with room: written whole
    assert r.returncode == 0, r.stderr
    assert (tmp_path / name).stat().st_size > limit


@pytest.mark.parametrize("limit, fragment", [(3000, "ok.png"), (60000, "d.npy")])
def test_a_shot_writes_all_of_its_outputs_or_none(tmp_path, limit, fragment):
    """160x120: the colour PNG is some 10-20 KB, the float32 depth 76,928 bytes; a limit
    between them fails the depth after the PNG was complete."""
    (tmp_path / "m.png").write_bytes(b"old mask")  # an existing target stays as it was
    args = (BUNNY, "--size", "160x120", "-o", "ok.png", "--depth", "d.npy", "--mask", "m.png")
    r = shot(*args, cwd=tmp_path, limit=limit)
    one_line(r, f"{fragment}: cannot write")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.png"]
    assert (tmp_path / "m.png").read_bytes() == b"old mask"
    r = shot(*args, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    depth = np.load(tmp_path / "d.npy")
    assert depth.shape == (120, 160) and np.isfinite(depth).any()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npy", "m.png", "ok.png"]
