"""The PNG encoder `viewer shot` writes with: its deflate in slices on several threads must be
one valid zlib stream (zlib's own inflater, which checks the Adler-32) and a PNG that Pillow
decodes to the very pixels, at sizes below and above the split, at every level it is used."""

from __future__ import annotations

import io
import zlib

import numpy as np
import pytest
from PIL import Image

from viewer.surfaces.offscreen import SPLIT_BYTES, deflate, encode_png


def _data(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    if kind == "noise":
        return rng.integers(0, 256, n, dtype=np.uint8)
    if kind == "flat":
        return np.zeros(n, np.uint8)
    return ((np.arange(n) % 7 == 0) * 200).astype(np.uint8)  # a render's runs and edges


@pytest.mark.parametrize("kind", ["noise", "flat", "runs"])
@pytest.mark.parametrize(
    "n", [0, 1, 999, SPLIT_BYTES - 1, SPLIT_BYTES, 2 * SPLIT_BYTES + 1, 5 * SPLIT_BYTES + 3]
)
@pytest.mark.parametrize("level", [1, 6, 9])
def test_split_deflate_is_one_zlib_stream_of_the_same_bytes(kind, n, level):
    data = _data(kind, n, np.random.default_rng(n + level))
    packed = deflate(memoryview(data).cast("B"), level)
    assert zlib.decompress(packed) == data.tobytes()
    assert packed[:2] == zlib.compress(b"", level)[:2]  # the header zlib writes at this level


def test_it_splits_where_it_says(monkeypatch):
    """The large case really goes through the slices (threads started), the small one
    through one zlib.compress call."""
    import os
    import threading

    started = []

    class Counting(threading.Thread):
        def start(self) -> None:
            started.append(1)
            super().start()

    monkeypatch.setattr(threading, "Thread", Counting)
    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    data = _data("runs", 4 * SPLIT_BYTES, np.random.default_rng(0))
    assert zlib.decompress(deflate(memoryview(data).cast("B"), 1)) == data.tobytes()
    assert len(started) == 3  # four slices: three threads and the caller's
    started.clear()
    small = data[: SPLIT_BYTES - 1]
    assert zlib.decompress(deflate(memoryview(small).cast("B"), 1)) == small.tobytes()
    assert started == []


@pytest.mark.parametrize("failing", [0, 3])
def test_a_slice_that_fails_fails_the_whole_deflate(monkeypatch, failing):
    """An error in any slice (out of memory: the first or the last compressor made, in
    whichever thread makes it) is raised, never a stream with a hole in it."""
    import os

    real = zlib.compressobj
    calls = []

    def flaky(*args):
        calls.append(1)
        if len(calls) == 1 + failing:
            raise MemoryError("slice")
        return real(*args)

    monkeypatch.setattr(os, "cpu_count", lambda: 4)
    monkeypatch.setattr(zlib, "compressobj", flaky)
    data = _data("runs", 4 * SPLIT_BYTES, np.random.default_rng(1))
    with pytest.raises(MemoryError, match="slice"):
        deflate(memoryview(data).cast("B"), 1)


@pytest.mark.parametrize("shape", [(1, 1, 3), (37, 53, 4), (600, 800, 3), (1080, 1920, 4)])
def test_png_decodes_to_the_same_pixels(shape):
    rng = np.random.default_rng(shape[0])
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    image[: shape[0] // 2] = 17  # a flat half, as renders have
    f = io.BytesIO()
    encode_png(f, image, {"Software": "viewer"}, 1)
    with Image.open(io.BytesIO(f.getvalue())) as im:
        im.load()
        assert im.mode == ("RGBA" if shape[2] == 4 else "RGB")
        assert im.info.get("Software") == "viewer"
        np.testing.assert_array_equal(np.asarray(im), image)
