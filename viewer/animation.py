"""`viewer shot --turntable N -o spin.gif|.mp4`: a turntable written as an animation.

GIF through Pillow (the `animation` extra), MP4 through imageio-ffmpeg's ffmpeg (the `mp4`
extra). Frames are streamed to the writer as they are drawn: an MP4 holds one frame at a
time (ffmpeg reads them from a pipe); Pillow's GIF writer keeps each frame at one byte a pixel
until the end, so a GIF is bounded by its pixels over all frames (`GIF_PIXELS`). Written like
every output: to a temp name in the same folder, checked complete (ffmpeg's exit status is not
reported by imageio-ffmpeg, so the MP4's boxes are walked; a GIF must end with its trailer),
then renamed, so a failure (a full disk, a writer that gave up) leaves no file and is one line,
exit 2. Each missing extra is one line naming it. The limits are in docs/limits.md.
"""

from __future__ import annotations

import importlib.util
import math
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from viewer.errors import ViewerError
from viewer.surfaces.offscreen import atomic_file

SUFFIXES = (".gif", ".mp4")
DEFAULT_FPS = 12.0
MAX_FRAMES = 3600  # 5 minutes at the default 12 fps
MIN_FPS, MAX_FPS = 0.1, 100.0  # a GIF's frame delay is 1 to 65535 hundredths of a second
GIF_PIXELS = 512 << 20  # frames x width x height Pillow holds for a GIF (1 byte each)


def check_output(path: str | Path) -> Path:
    """Refuse before rendering: the suffix, the folder, the extra the suffix needs."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise ViewerError(f"{p}: --turntable: the output must be a .gif or .mp4 file")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise ViewerError(f"{p}: the output folder {folder} does not exist")
    if importlib.util.find_spec("imageio") is None:
        raise ViewerError(f"{p}: writing {suffix} needs imageio: pip install 'viewer[animation]'")
    if suffix == ".mp4" and importlib.util.find_spec("imageio_ffmpeg") is None:
        raise ViewerError(
            f"{p}: writing .mp4 needs imageio's ffmpeg plugin (imageio-ffmpeg): "
            "pip install 'viewer[mp4]'"
        )
    return p


def check_fps(fps: float) -> float:
    """A finite rate within [MIN_FPS, MAX_FPS], else one line."""
    if not (math.isfinite(fps) and MIN_FPS <= fps <= MAX_FPS):
        raise ViewerError(
            f"--fps: must be > 0, from {MIN_FPS:g} to {MAX_FPS:g} frames a second; got {fps:g}"
        )
    return float(fps)


def check_frames(n: int, path: str | Path, width: int, height: int) -> int:
    """1 to MAX_FRAMES frames; a GIF's frames within GIF_PIXELS (checked before drawing)."""
    if n < 1:
        raise ViewerError(f"--turntable: the number of frames must be >= 1, got {n}")
    if n > MAX_FRAMES:
        raise ViewerError(f"--turntable: {n} frames is over the limit of {MAX_FRAMES}")
    if Path(path).suffix.lower() == ".gif" and n * width * height > GIF_PIXELS:
        most = max(1, GIF_PIXELS // (width * height))
        raise ViewerError(
            f"--turntable: {n} frames of {width}x{height} is over a GIF's limit of "
            f"{GIF_PIXELS >> 20} Mi pixels over all frames (at most {most} at this size; "
            "an .mp4 streams its frames)"
        )
    return n


def write_animation(
    path: str | Path, frames: Iterable[np.ndarray], fps: float = DEFAULT_FPS
) -> Path:
    """Frames (H, W, 3|4) uint8 -> a looping GIF or an H.264 MP4 at `fps` frames a second,
    each frame handed to the writer as it comes (never a list of them all)."""
    path = check_output(path)
    fps = check_fps(fps)
    frames = iter(frames)
    with atomic_file(path, suffix=path.suffix) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(path, tmp, frames, fps)
        else:
            _write_mp4(path, tmp, frames, fps)
    return path


def _failed(path: Path, e: BaseException) -> ViewerError:
    why = e.strerror if isinstance(e, OSError) and e.strerror else str(e).split("\n")[0]
    return ViewerError(f"{path}: cannot write the animation: {why or type(e).__name__}")


def _write_gif(path: Path, tmp: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    from PIL import Image

    first = Image.fromarray(np.ascontiguousarray(next(frames)[:, :, :3]))
    rest = (Image.fromarray(np.ascontiguousarray(f[:, :, :3])) for f in frames)
    try:  # Pillow's GIF: duration in ms per frame, loop 0 = for ever
        first.save(
            tmp, format="GIF", save_all=True, append_images=rest, duration=1000.0 / fps, loop=0
        )
    except ViewerError:
        raise  # a frame's own refusal, raised inside the writer's loop
    except (OSError, ValueError, RuntimeError) as e:
        raise _failed(path, e) from None
    with open(tmp, "rb") as f:  # a GIF ends with its trailer byte
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 1))
        if size < 14 or f.read(1) != b"\x3b":
            raise ViewerError(f"{path}: cannot write the animation: the GIF came out incomplete")


def _write_mp4(path: Path, tmp: Path, frames: Iterator[np.ndarray], fps: float) -> None:
    import imageio_ffmpeg

    first = next(frames)
    h, w = first.shape[:2]

    def padded(f: np.ndarray) -> np.ndarray:
        # libx264 in yuv420p wants even sizes: an odd side gets its last row or column once
        # more (ffmpeg would otherwise rescale the whole frame).
        if f.shape[:2] != (h, w):
            raise ViewerError(f"{path}: the frames differ in size")
        return np.ascontiguousarray(np.pad(f[:, :, :3], ((0, h % 2), (0, w % 2), (0, 0)), "edge"))

    writer = imageio_ffmpeg.write_frames(
        str(tmp),
        (w + w % 2, h + h % 2),
        fps=fps,
        codec="libx264",
        macro_block_size=1,
        quality=5,
        ffmpeg_log_level="quiet",  # its own lines would not be one line; ours is below
    )
    try:
        writer.send(None)
        writer.send(padded(first))
        del first  # each frame is held until it is sent, no longer
        for frame in frames:
            writer.send(padded(frame))
    except (OSError, ValueError, RuntimeError) as e:
        writer.close()
        raise _failed(path, e) from None
    except BaseException:
        writer.close()
        raise
    try:
        writer.close()  # ffmpeg finishes the file; its exit status is not passed on
    except (OSError, RuntimeError) as e:
        raise _failed(path, e) from None
    why = mp4_incomplete(tmp)
    if why:
        raise ViewerError(f"{path}: cannot write the animation: ffmpeg's MP4 {why}")


def mp4_incomplete(path: str | Path) -> str | None:
    """Why an MP4 file is not complete (None when it is): its top-level boxes must tile the
    file exactly, with `ftyp`, `moov` and `mdat` among them (a full disk cuts it short; a
    failed encode leaves it empty)."""
    seen = set()
    with open(path, "rb") as f:
        end = os.fstat(f.fileno()).st_size
        if end == 0:
            return "is empty"
        pos = 0
        while pos < end:
            f.seek(pos)
            head = f.read(8)
            if len(head) < 8:
                return "is cut short"
            size, kind = int.from_bytes(head[:4], "big"), head[4:]
            if size == 1:
                big = f.read(8)
                if len(big) < 8:
                    return "is cut short"
                size = int.from_bytes(big, "big")
            elif size == 0:
                size = end - pos
            if size < 8 or pos + size > end:
                return "is cut short"
            seen.add(kind)
            pos += size
    missing = [k.decode() for k in (b"ftyp", b"moov", b"mdat") if k not in seen]
    return f"has no {', '.join(missing)} box" if missing else None
