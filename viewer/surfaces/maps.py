"""The extra passes as files: depth (16-bit PNG or float32 .npy), normals (8-bit RGB PNG),
mask (8-bit grey PNG). Written like the colour PNG: to a temp name in the same folder,
renamed over the target on success, so a failure leaves no partial file.

Why our own grey encoder: `write_png` encodes 8-bit RGB(A); Pillow's 16-bit grey path goes
through mode strings that its recent releases deprecate, and a grey PNG is a few lines.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from viewer.errors import ViewerError
from viewer.rendering.passes import DEPTH_LEVELS, Passes
from viewer.surfaces.offscreen import atomic_file, encode_png, png_bytes

PASS_SUFFIXES = {"depth": (".png", ".npy"), "normal": (".png",), "mask": (".png",)}


def check_pass_path(kind: str, path: str | Path, flag: str | None = None) -> Path:
    """Refuse a pass output before anything is rendered: its suffix and its folder."""
    p = Path(path)
    what = flag or kind
    suffixes = PASS_SUFFIXES[kind]
    if p.suffix.lower() not in suffixes:
        raise ViewerError(f"{p}: {what}: the output must be a {' or '.join(suffixes)} file")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise ViewerError(f"{p}: the output folder {folder} does not exist")
    return p


def encode_grey(f: BinaryIO, image: np.ndarray, text: dict[str, str], compress_level: int) -> None:
    """(H, W) uint8 or uint16 -> a greyscale PNG (8 or 16 bits, big-endian samples)."""
    h, w = image.shape
    bits = 16 if image.dtype == np.uint16 else 8
    samples = image.astype(">u2" if bits == 16 else np.uint8).view(np.uint8).reshape(h, -1)
    rows = np.zeros((h, 1 + samples.shape[1]), np.uint8)  # filter type none, every row
    rows[:, 1:] = samples
    f.write(png_bytes(struct.pack(">IIBBBBB", w, h, bits, 0, 0, 0, 0), rows, text, compress_level))


def write_atomic(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """`write(f)` into a temp file beside `path`, renamed over it once complete."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ViewerError(f"{path}: the output folder {folder} does not exist")
    with atomic_file(path) as tmp, open(tmp, "wb") as f:
        write(f)
    return path


def depth_text(p: Passes) -> dict[str, str]:
    """What a reader needs to turn the 16-bit values back into distances."""
    return {
        "viewer:near": repr(p.near),
        "viewer:far": repr(p.far),
        "viewer:depth": (
            f"distance along the view axis d = near + v / {DEPTH_LEVELS} * (far - near); "
            f"v = {DEPTH_LEVELS} where no cell covers the pixel"
        ),
        "viewer:projection": p.projection,
    }


def write_depth(path: str | Path, p: Passes, text: dict[str, str] | None = None) -> Path:
    """.npy: float32 distances (inf: nothing); .png: 16-bit linear between near and far."""
    path = check_pass_path("depth", path)
    if path.suffix.lower() == ".npy":
        return write_atomic(path, lambda f: np.save(f, p.depth, allow_pickle=False))
    chunks = {**(text or {}), **depth_text(p)}
    return write_atomic(path, lambda f: encode_grey(f, p.depth16(), chunks, 1))


def write_normal(path: str | Path, p: Passes, text: dict[str, str] | None = None) -> Path:
    """8-bit RGB of (n + 1) / 2, n the view-space shading normal (black: nothing)."""
    path = check_pass_path("normal", path)
    chunks = {
        **(text or {}),
        "viewer:normal": f"view space (x right, y up, z towards the eye), {p.normals} normal; "
        "n = 2 v / 255 - 1",
    }
    return write_atomic(path, lambda f: encode_png(f, p.normal8(), chunks, 1))


def write_mask(path: str | Path, p: Passes, text: dict[str, str] | None = None) -> Path:
    """8-bit grey: 255 where a cell covers the pixel, 0 elsewhere."""
    path = check_pass_path("mask", path)
    return write_atomic(path, lambda f: encode_grey(f, p.mask8(), dict(text or {}), 1))


WRITERS = {"depth": write_depth, "normal": write_normal, "mask": write_mask}
