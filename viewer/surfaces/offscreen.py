"""Raster display, headless: pixels -> PNG (atomic write, scene and command in text chunks),
and the "shading summarized" side-by-side image with labels in the font shipped in assets/.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

import numpy as np

from viewer.errors import ViewerError
from viewer.scene.figureflags import LABEL_HEIGHT  # the strip under each labelled panel


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class _Terminated(BaseException):
    """SIGTERM or SIGHUP arrived during a write: unwind (removing the temp file), then the
    signal is delivered again to whatever handled it before."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


CLEANUP_SIGNALS = tuple(
    getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n)
)  # SIGINT already unwinds as KeyboardInterrupt


@contextmanager
def _cleanup_on_signals() -> Iterator[None]:
    """For the duration: SIGTERM and SIGHUP raise `_Terminated` (so `finally` and `except`
    blocks run); afterwards the previous handlers are back, and a signal that arrived is
    raised again under them (the default: the process ends by that signal). Only in the
    main thread (Python delivers signals there); a signal that is ignored stays ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    active = [True]

    def handler(signum: int, _frame: object) -> None:
        got.append(signum)
        if active[0] and len(got) == 1:  # once, and not while the handlers are restored
            raise _Terminated(signum)

    previous = {}
    for sig in CLEANUP_SIGNALS:
        old = signal.getsignal(sig)
        if old is signal.SIG_IGN or old is None:  # ignored, or set outside Python: leave it
            continue
        previous[sig] = old
        signal.signal(sig, handler)
    try:
        yield
    except _Terminated:
        pass  # re-raised below, once the old handlers are back
    finally:
        active[0] = False
        for sig, old in previous.items():
            signal.signal(sig, old)
    if got:
        signal.raise_signal(got[0])
        # The previous handler returned. The write may or may not have finished (the signal
        # can land after the rename); no temp file is left either way.
        raise ViewerError(f"interrupted by {signal.Signals(got[0]).name} during the PNG write")


def write_png(
    path: str | Path, image: np.ndarray, text: dict[str, str] | None = None, compress_level: int = 6
) -> Path:
    """Write atomically: a temp file in the same folder, renamed over the target on success.

    `compress_level` is zlib's (lossless either way): `viewer shot` uses 1, about 2.5x faster
    to encode than the default 6 for some 1.6x the bytes.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise ViewerError(f"{path}: the output folder {folder} does not exist")
    mode = "RGBA" if image.shape[2] == 4 else "RGB"
    with _cleanup_on_signals():
        _write_atomic(path, folder, image, mode, dict(text or {}), compress_level)
    return path


def _chunk(kind: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(f: BinaryIO, image: np.ndarray, text: dict[str, str], compress_level: int) -> None:
    """8-bit RGB or RGBA -> PNG into `f` (iTXt text chunks, no filter, zlib at `compress_level`).

    Why not Pillow: its import is 25 ms of a cold shot, and at level 1 its encoder took
    36 ms and 113 KiB for an 800x600 render against 8 ms and 97 KiB here (filter "none"
    compresses renders' flat backgrounds as well as the adaptive filters at level 1; see
    docs/benchmarks.md). Lossless either way: the same pixels.
    """
    import struct

    h, w, channels = image.shape
    rows = np.empty((h, 1 + w * channels), np.uint8)
    rows[:, 0] = 0  # filter type none, every row
    rows[:, 1:] = image.reshape(h, w * channels)
    head = struct.pack(">IIBBBBB", w, h, 8, 6 if channels == 4 else 2, 0, 0, 0)
    f.write(png_bytes(head, rows, text, compress_level))


def png_bytes(head: bytes, rows: np.ndarray, text: dict[str, str], compress_level: int) -> bytes:
    """A PNG from its IHDR fields and its filtered rows (a 0 filter byte leading each), with
    iTXt text chunks as Pillow's add_itxt writes them (uncompressed, no language)."""
    parts = [b"\x89PNG\r\n\x1a\n", _chunk(b"IHDR", head)]
    for key, value in text.items():
        parts.append(_chunk(b"iTXt", key.encode("latin-1") + b"\0\0\0\0\0" + value.encode()))
    flat = np.ascontiguousarray(rows).reshape(-1).view(np.uint8)  # the bytes, never converted
    parts.append(_chunk(b"IDAT", deflate(flat.data, compress_level)))
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)


SPLIT_BYTES = 1 << 18  # below this a second thread costs more than it saves


def deflate(data: memoryview, level: int) -> bytes:
    """zlib.compress(data, level), in slices on up to 4 cores: each slice a raw deflate
    stream ended by a sync flush (a byte-aligned empty block), the last by the final block;
    joined under one zlib header and the whole data's Adler-32 they make one valid stream,
    decoded by any inflater to the same bytes. zlib lets go of the GIL while it works. An
    800x600 shot: 5.4-5.8 ms in one call, 3.3-3.4 ms in two (0.8% more bytes: each slice
    starts with an empty dictionary)."""
    import os
    import threading
    import zlib

    n = len(data)
    k = max(1, min(4, os.cpu_count() or 1, n // SPLIT_BYTES))
    if k == 1:
        return zlib.compress(data, level)
    cuts = [n * i // k for i in range(k + 1)]
    out: list[bytes] = [b""] * k
    errors: list[BaseException] = []

    def part(i: int) -> None:
        try:
            c = zlib.compressobj(level, zlib.DEFLATED, -15)
            last = i == k - 1
            out[i] = c.compress(data[cuts[i] : cuts[i + 1]]) + c.flush(
                zlib.Z_FINISH if last else zlib.Z_SYNC_FLUSH
            )
        except BaseException as e:  # noqa: BLE001 (raised in the caller's thread below)
            errors.append(e)

    threads = [threading.Thread(target=part, args=(i,)) for i in range(k - 1)]
    for t in threads:
        t.start()
    part(k - 1)
    for t in threads:
        t.join()
    if errors:  # a slice that failed (out of memory) must fail the write, not corrupt it
        raise errors[0]
    header = zlib.compress(b"", level)[:2]  # CMF and FLG for this level
    return header + b"".join(out) + zlib.adler32(data).to_bytes(4, "big")


@contextmanager
def atomic_file(path: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temp file beside `path` to write, renamed over `path` when the block completes and
    removed when it does not, so a reader never sees a partial file; OSError -> one line."""
    folder = path.parent if str(path.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=folder)
        os.close(fd)
    except OSError as e:
        raise ViewerError(f"{path}: cannot write: {e.strerror or e}") from None
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; as readable as any file
        os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise ViewerError(f"{path}: cannot write: {e.strerror or e}") from None
        raise


def write_all_or_none(outputs: list[tuple[Path, Callable[[Path], object]]]) -> None:
    """Each `write(staged)` into a temp name beside its path (same suffix, so the writers'
    checks hold), then every one renamed into place: a failure of any (a full disk at the
    third pass) removes the staged files and leaves every target as it was."""
    staged: list[tuple[str, Path]] = []
    try:
        for path, write in outputs:
            folder = path.parent if str(path.parent) else Path(".")
            try:
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{path.name}.", suffix=f".part{path.suffix}", dir=folder
                )
                os.close(fd)
            except OSError as e:
                raise ViewerError(f"{path}: cannot write: {e.strerror or e}") from None
            staged.append((tmp, path))
            try:
                write(Path(tmp))
            except ViewerError as e:  # the line names the file asked for, not the temp
                line = str(e).replace(tmp, str(path)).replace(str(Path(tmp)), str(path))
                raise type(e)(line) from None
        for tmp, path in staged:
            try:
                os.replace(tmp, path)
            except OSError as e:
                raise ViewerError(f"{path}: cannot write: {e.strerror or e}") from None
    except BaseException:
        for tmp, _ in staged:
            try:
                os.unlink(tmp)
            except OSError:
                pass  # renamed already, or never made
        raise


def _write_atomic(
    path: Path, folder: Path, image: np.ndarray, mode: str, text: dict, compress_level: int
) -> None:
    with atomic_file(path) as tmp, open(tmp, "wb") as f:
        if image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] in (3, 4):
            encode_png(f, image, text, compress_level)
        else:
            from PIL import Image, PngImagePlugin

            info = PngImagePlugin.PngInfo()
            for k, v in text.items():
                info.add_itxt(k, v)
            Image.fromarray(np.ascontiguousarray(image), mode).save(
                f, format="PNG", pnginfo=info, compress_level=compress_level
            )


def side_by_side(images: list[np.ndarray], labels: list[str]) -> np.ndarray:
    """Panels left to right, each with its label centred in a strip below it: the grid's
    one row (`grid_image`)."""
    return grid_image(images, len(images), 1, labels)


def grid_image(
    images: list[np.ndarray], cols: int, rows: int, labels: list[str] | None = None
) -> np.ndarray:
    """Equal-sized panels laid out `cols` x `rows`, row by row from the top left, each with
    its label centred in a LABEL_HEIGHT strip below it when `labels` is given. Cells without
    a panel are black; RGB panels beside RGBA ones get alpha 255, as the strips do."""
    from PIL import Image, ImageDraw

    h, w = images[0].shape[:2]
    c = max(img.shape[2] for img in images)
    strip = LABEL_HEIGHT if labels is not None else 0
    out = np.zeros((rows * (h + strip), cols * w, c), np.uint8)
    if c == 4:
        out[..., 3] = 255
    for i, img in enumerate(images):
        y, x = (i // cols) * (h + strip), (i % cols) * w
        out[y : y + h, x : x + w, : img.shape[2]] = img
        if c == 4 and img.shape[2] == 3:
            out[y : y + h, x : x + w, 3] = 255
    if labels is None:
        return out
    from viewer.rendering.text import font as text_font  # the figures' one font loader

    font = text_font(16)
    for r in range(rows):
        y = r * (h + strip) + h
        band = Image.fromarray(out[y : y + strip, :, :3].copy(), "RGB")
        draw = ImageDraw.Draw(band)
        for i in range(r * cols, min((r + 1) * cols, len(labels))):
            label = labels[i]
            x0, y0, x1, y1 = draw.textbbox((0, 0), label, font=font)
            draw.text(
                ((i % cols) * w + (w - (x1 - x0)) / 2 - x0, (strip - (y1 - y0)) / 2 - y0),
                label,
                font=font,
                fill=(255, 255, 255),
            )
        out[y : y + strip, :, :3] = np.asarray(band)
    return out


def read_png_text(path: str | Path) -> dict[str, str]:
    from PIL import Image

    with Image.open(path) as im:
        return dict(getattr(im, "text", {}) or {})
