"""Reading the images `viewer compare` judges: PNG only, exactly, within fixed limits.

`load_image` (docs/compare.md "Inputs and limits"): at most MAX_SIDE px a side (checked in
the IHDR header before a pixel is decoded), every PNG mode taken exactly at 8 bits a channel
(grey expanded to RGB, tRNS as alpha, 16-bit only when v = 257 k), anything else a one-line
ViewerError. `_as_image` takes arrays or paths; `_matched` pairs two images for the rule.
"""

from __future__ import annotations

import io
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from viewer.errors import ViewerError
from viewer.scene.spec import MAX_SIZE

MAX_SIDE = MAX_SIZE  # px a side: the largest image `viewer shot` writes
MAX_PIXELS = MAX_SIDE * MAX_SIDE
FINER = "16-bit image with values finer than 8 bits: compare needs 8-bit PNGs"
_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"
# (bit depth, colour type) -> what it is; every combination the PNG standard allows.
_KINDS = {
    (1, 0): "grey",
    (2, 0): "grey",
    (4, 0): "grey",
    (8, 0): "grey",
    (16, 0): "grey",
    (8, 2): "rgb",
    (16, 2): "rgb",
    (1, 3): "palette",
    (2, 3): "palette",
    (4, 3): "palette",
    (8, 3): "palette",
    (8, 4): "grey+alpha",
    (16, 4): "grey+alpha",
    (8, 6): "rgba",
    (16, 6): "rgba",
}


def _check_size(name: str, w: int, h: int) -> None:
    if w == 0 or h == 0:
        raise ViewerError(f"{name}: not an image: it is empty ({w}x{h})")
    if w > MAX_SIDE or h > MAX_SIDE:
        raise ViewerError(
            f"{name}: {w}x{h} px is over compare's limit of {MAX_SIDE} px a side "
            f"({MAX_SIDE}x{MAX_SIDE} = {MAX_PIXELS} px)"
        )


def _header(data: bytes, name: str) -> tuple[int, int, int, int]:
    """(width, height, bit depth, colour type) from the IHDR chunk, before anything is decoded."""
    if not data.startswith(_SIGNATURE):
        raise ViewerError(f"{name}: not an image: not a PNG image (compare reads PNG only)")
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise ViewerError(f"{name}: not an image: truncated PNG (no complete IHDR chunk)")
    w, h, depth, ctype = struct.unpack(">IIBB", data[16:26])
    if (depth, ctype) not in _KINDS:
        raise ViewerError(
            f"{name}: not an image: not a PNG image (bit depth {depth} with colour type "
            f"{ctype} is not in the PNG standard)"
        )
    _check_size(name, w, h)
    if not data.endswith(_IEND):  # the usual end; otherwise walk the chunks to find it
        pos, n = 8, 0
        while True:
            if pos + 12 > len(data) or n > 1_000_000:
                raise ViewerError(f"{name}: not an image: truncated PNG (no IEND chunk)")
            length = int.from_bytes(data[pos : pos + 4], "big")
            kind, pos, n = data[pos + 4 : pos + 8], pos + 12 + length, n + 1
            if pos > len(data):
                raise ViewerError(f"{name}: not an image: truncated PNG (a chunk is cut short)")
            if kind == b"IEND":
                break
    return w, h, depth, ctype


def _exact_8bit(hi: np.ndarray, lo: np.ndarray, name: str) -> np.ndarray:
    """A 16-bit sample v = 256 hi + lo is an 8-bit value exactly when v = 257 hi (lo == hi)."""
    if not np.array_equal(hi, lo):
        raise ViewerError(f"{name}: {FINER}")
    return hi


def _decode(data: bytes, name: str, depth: int, ctype: int) -> np.ndarray:
    """The PNG's samples as (H, W, 3|4) uint8, exactly (see docs/compare.md, inputs)."""
    from PIL import PngImagePlugin

    def open_png(rawmode: str | None = None) -> PngImagePlugin.PngImageFile:
        im = PngImagePlugin.PngImageFile(io.BytesIO(data))  # no Image.open: the size is checked
        if getattr(im, "n_frames", 1) > 1:
            raise ViewerError(f"{name}: not an image: an animated PNG ({im.n_frames} frames)")
        if rawmode:  # the same zlib stream and filters, other bytes of each 16-bit sample
            im.tile = [t._replace(args=rawmode) for t in im.tile]
        return im

    kind = _KINDS[(depth, ctype)]
    im = open_png()
    key = im.info.get("transparency")
    alpha = None
    if kind == "palette":
        return np.asarray(im.convert("RGBA" if key is not None else "RGB"))
    if kind == "grey":
        if depth == 16:
            v = np.asarray(im)  # I;16: the whole sample
            hi = (v >> 8).astype(np.uint8)
            grey = _exact_8bit(hi, (v & 255).astype(np.uint8), name)
            if key is not None:
                alpha = np.where(v == key, 0, 255).astype(np.uint8)
            del v
        else:
            grey = np.asarray(im.convert("L") if im.mode == "1" else im)  # 1, 2, 4 bits: scaled
            if key is not None:  # the key is in the file's scale: 0 .. 2^depth - 1
                if key < 2**depth:
                    scaled = key * (255 // (2**depth - 1))
                    alpha = np.where(grey == scaled, 0, 255).astype(np.uint8)
        planes = [grey, grey, grey] + ([alpha] if alpha is not None else [])
        return np.ascontiguousarray(np.stack(planes, axis=2))
    if kind == "grey+alpha":
        if depth == 8:
            la = np.asarray(im)  # (H, W, 2)
        else:
            raw = np.asarray(open_png("RGBA"))  # 4 bytes a pixel: L hi, L lo, A hi, A lo
            la = _exact_8bit(raw[:, :, 0::2], raw[:, :, 1::2], name)
            del raw
        g, a = la[:, :, 0], la[:, :, 1]
        return np.ascontiguousarray(np.stack([g, g, g, a], axis=2))
    # rgb, rgba
    rgb = np.asarray(im)
    if depth == 16:  # pillow keeps the high byte; decode again for the low one
        rawmode = "RGB;16L" if kind == "rgb" else "RGBA;16L"
        rgb = _exact_8bit(rgb, np.asarray(open_png(rawmode)), name)
    if kind == "rgb" and key is not None:
        k = np.asarray(key, np.int64)
        if depth == 16:  # every sample is 257 x an 8-bit value here
            hit = (k % 257 == 0).all() and (k // 257 <= 255).all()
            k = k // 257
        else:
            hit = (k <= 255).all()
        alpha = (
            np.where((rgb == k.astype(np.uint8)).all(axis=2), 0, 255).astype(np.uint8)
            if hit
            else np.full(rgb.shape[:2], 255, np.uint8)
        )
        rgb = np.concatenate([rgb, alpha[:, :, None]], axis=2)
    return np.ascontiguousarray(rgb)


def load_image(path: str | Path) -> np.ndarray:
    """A PNG file -> (H, W, 3|4) uint8, exactly; anything else is a one-line ViewerError.

    Read through `viewer.files.read_regular` (a FIFO or device is refused, never waited on;
    at most files.LIMITS["image"] bytes); the IHDR size is checked against MAX_SIDE before
    a pixel is decoded. Grey is expanded to RGB; a tRNS chunk becomes an alpha channel;
    16-bit samples are taken only when they are exactly 8-bit values (v = 257 k).
    """
    from viewer.files import describe, read_regular

    name = describe(path)
    if not os.path.lexists(path):
        raise ViewerError(f"{name}: missing: no such file")
    data = read_regular(path, "image")
    _, _, depth, ctype = _header(data, name)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pillow's own bomb warning: the size is checked
            return _decode(data, name, depth, ctype)
    except ViewerError:
        raise
    except MemoryError:
        raise ViewerError(f"{name}: not enough memory to decode it") from None
    except Exception as e:  # noqa: BLE001 - pillow raises many kinds on a corrupt file
        text = " ".join(str(e).split())[:120]
        what = "truncated PNG" if "truncat" in text.lower() else "not a PNG image"
        why = text or type(e).__name__
        raise ViewerError(f"{name}: not an image: {what} (pillow: {why})") from None


def _as_image(x: np.ndarray | str | Path, what: str) -> np.ndarray:
    if isinstance(x, (str, Path)):
        return load_image(x)
    a = np.asarray(x)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim == 3 and a.shape[2] in (1, 2) and a.dtype == np.uint8:  # grey, grey + alpha
        a = a[:, :, [0, 0, 0] + ([1] if a.shape[2] == 2 else [])]
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.dtype != np.uint8:
        raise ViewerError(
            f"{what}: not an image: expected (H, W, 3|4) uint8, got {a.dtype} {a.shape}"
        )
    _check_size(what, a.shape[1], a.shape[0])
    return a


def _matched(e: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if e.shape[:2] != a.shape[:2]:
        raise ViewerError(
            f"different sizes: expected is {e.shape[1]}x{e.shape[0]}, "
            f"actual is {a.shape[1]}x{a.shape[0]}"
        )
    if e.shape[2] != a.shape[2]:  # RGB equals RGBA with opaque alpha

        def opaque(x: np.ndarray) -> np.ndarray:
            return np.concatenate([x, np.full(x.shape[:2] + (1,), 255, np.uint8)], 2)

        e, a = (opaque(e) if e.shape[2] == 3 else e), (opaque(a) if a.shape[2] == 3 else a)
    return e, a  # uint8: every stage widens what it needs, band by band
