"""`viewer shot --turntable N -o spin.gif|.mp4`: a turntable written as an animation.

Through imageio (the `animation` extra): GIF with its Pillow plugin, MP4 with its ffmpeg
plugin (`imageio-ffmpeg`, the `mp4` extra, which ships an ffmpeg binary). Written like every
output: to a temp name in the same folder, renamed once complete, so a failure leaves no
partial file. Each missing extra is one line naming it.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from viewer.errors import ViewerError
from viewer.surfaces.offscreen import atomic_file

SUFFIXES = (".gif", ".mp4")
DEFAULT_FPS = 12.0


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


def write_animation(
    path: str | Path, frames: Iterable[np.ndarray], fps: float = DEFAULT_FPS
) -> Path:
    """Frames (H, W, 3|4) uint8 -> a looping GIF or an H.264 MP4 at `fps` frames a second."""
    path = check_output(path)
    if not fps > 0:
        raise ViewerError(f"--fps: must be > 0, got {fps:g}")
    import imageio.v3 as iio

    stack = [np.ascontiguousarray(f[:, :, :3]) for f in frames]
    with atomic_file(path, suffix=path.suffix) as tmp:  # imageio picks the format by name
        if path.suffix.lower() == ".gif":
            # Pillow's GIF writer: duration in ms per frame, loop 0 = for ever.
            iio.imwrite(tmp, np.stack(stack), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            # libx264 in yuv420p wants even sizes: an odd side gets its last row or column
            # once more (imageio would rescale the whole frame, and say so on stderr).
            h, w = stack[0].shape[:2]
            movie = np.pad(np.stack(stack), ((0, 0), (0, h % 2), (0, w % 2), (0, 0)), "edge")
            iio.imwrite(
                tmp,
                movie,
                extension=".mp4",
                plugin="FFMPEG",
                fps=fps,
                macro_block_size=1,
                codec="libx264",
            )
    return path
