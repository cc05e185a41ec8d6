"""`viewer compare` on hostile and unusual input: every PNG mode judged exactly (or refused in
one line), 16-bit samples, decompression bombs, bad thresholds, FIFOs, truncated files, and
bounded memory on a large pair (docs/compare.md, inputs and limits)."""

from __future__ import annotations

import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from datapaths import ROOT
from PIL import Image

from viewer.checking.compare import compare, report_against
from viewer.checking.images import FINER, MAX_SIDE, load_image
from viewer.errors import ViewerError

pytest_plugins = ["pytester"]

ADAM7 = [
    (0, 0, 8, 8),
    (4, 0, 8, 8),
    (0, 4, 4, 8),
    (2, 0, 4, 4),
    (0, 2, 2, 4),
    (1, 0, 2, 2),
    (0, 1, 1, 2),
]


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data) & 0xFFFFFFFF
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def _png(
    samples: np.ndarray,
    depth: int,
    ctype: int,
    *,
    interlace: bool = False,
    plte: np.ndarray | None = None,
    trns: bytes | None = None,
) -> bytes:
    """A PNG written by hand (pillow cannot write 16-bit colour, LA, 2/4-bit grey or Adam7):
    filter 0 on every row, so the bytes are exactly the samples given."""
    a = np.asarray(samples)
    if a.ndim == 2:
        a = a[:, :, None]
    h, w, _ = a.shape

    def rows(sub: np.ndarray) -> bytes:
        out = []
        for row in sub:
            if depth == 16:
                out.append(b"\0" + row.astype(">u2").tobytes())
            elif depth == 8:
                out.append(b"\0" + row.astype(np.uint8).tobytes())
            else:
                bits = np.unpackbits(row.astype(np.uint8).reshape(-1, 1), axis=1)[:, 8 - depth :]
                out.append(b"\0" + np.packbits(bits.reshape(-1)).tobytes())
        return b"".join(out)

    if interlace:
        parts = [a[y0::dy, x0::dx] for x0, y0, dx, dy in ADAM7]
        raw = b"".join(rows(p) for p in parts if p.size)
    else:
        raw = rows(a)
    ihdr = struct.pack(">IIBBBBB", w, h, depth, ctype, 0, 0, int(interlace))
    s = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr)
    if plte is not None:
        s += _chunk(b"PLTE", bytes(np.asarray(plte, np.uint8).reshape(-1)))
    if trns is not None:
        s += _chunk(b"tRNS", trns)
    return s + _chunk(b"IDAT", zlib.compress(raw)) + _chunk(b"IEND", b"")


def _file(tmp_path: Path, name: str, data: bytes) -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _viewer(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
        timeout=timeout,  # a hang guard only
    )


def _one_line_error(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and len(r.stderr.splitlines()) == 1, r.stderr
    for w in words:
        assert w in r.stderr, (w, r.stderr)


def _grey(h: int = 40, w: int = 48) -> np.ndarray:
    """A smooth grey disc on a gradient: an 8-bit picture with many levels."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    r2 = ((x - w / 2) ** 2 + (y - h / 2) ** 2) / (0.35 * h) ** 2
    g = np.where(r2 < 1, 60 + 190 * np.sqrt(np.clip(1 - r2, 0, 1)), 20 + 2 * x)
    return np.rint(g).astype(np.uint8)


def _rgb(h: int = 40, w: int = 48) -> np.ndarray:
    g = _grey(h, w).astype(np.int32)
    return np.stack([g, (g * 3) // 5, 255 - g], axis=2).astype(np.uint8)


def _alpha(h: int = 40, w: int = 48) -> np.ndarray:
    a = np.full((h, w), 255, np.uint8)
    a[5:15, 6:30] = 0
    a[20:30, 10:20] = 128
    return a


# --------------------------------------------------------------------------- modes


def test_grey_modes_are_rgb_with_equal_channels(tmp_path):
    g = _grey()
    rgb = np.repeat(g[:, :, None], 3, axis=2)
    paths = {
        "L": _file(tmp_path, "l.png", _png(g, 8, 0)),
        "I;16": _file(tmp_path, "i16.png", _png(g.astype(np.uint32) * 257, 16, 0)),
        "I;16 interlaced": _file(
            tmp_path, "i16i.png", _png(g.astype(np.uint32) * 257, 16, 0, interlace=True)
        ),
        "L interlaced": _file(tmp_path, "li.png", _png(g, 8, 0, interlace=True)),
    }
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    for name, p in paths.items():
        img = load_image(p)
        assert img.shape == (*g.shape, 3) and img.dtype == np.uint8, name
        assert np.array_equal(img, rgb), name
        r = compare(tmp_path / "rgb.png", p)
        assert r.passed and r.max_diff == 0, name


def test_low_bit_depths_are_scaled_exactly(tmp_path):
    for depth in (1, 2, 4):
        top = 2**depth - 1
        s = (np.arange(40 * 48).reshape(40, 48) // 7) % (top + 1)
        img = load_image(_file(tmp_path, f"g{depth}.png", _png(s, depth, 0)))
        assert np.array_equal(img[:, :, 0], (s * (255 // top)).astype(np.uint8)), depth
        assert np.array_equal(img[:, :, 0], img[:, :, 2])
        one = Image.fromarray((s * (255 // top)).astype(np.uint8))
        one.save(tmp_path / f"l{depth}.png")
        assert compare(tmp_path / f"l{depth}.png", tmp_path / f"g{depth}.png").max_diff == 0
    bits = Image.fromarray((np.arange(48)[None, :] + np.arange(40)[:, None]) % 3 == 0)
    bits.save(tmp_path / "mode1.png")  # pillow writes mode "1" as a 1-bit grey PNG
    assert set(np.unique(load_image(tmp_path / "mode1.png"))) == {0, 255}


def test_grey_and_colour_of_the_same_picture(tmp_path):
    g = _grey()
    Image.fromarray(g).save(tmp_path / "l.png")
    Image.fromarray(np.repeat(g[:, :, None], 3, axis=2)).save(tmp_path / "rgb.png")
    Image.fromarray(_rgb()).save(tmp_path / "colour.png")
    assert _viewer("compare", tmp_path / "l.png", tmp_path / "rgb.png").returncode == 0
    r = compare(tmp_path / "l.png", tmp_path / "colour.png")
    assert not r.passed and r.max_diff == int(np.abs(_rgb().astype(int) - g[:, :, None]).max())
    changed = g.copy()
    changed[12:28, 16:32] -= 10
    Image.fromarray(changed).save(tmp_path / "l2.png")
    assert _viewer("compare", tmp_path / "rgb.png", tmp_path / "l2.png").returncode == 1


def test_sixteen_bit_copies_of_8_bit_pictures_are_the_same(tmp_path):
    rgb, alpha, g = _rgb(), _alpha(), _grey()
    rgba = np.concatenate([rgb, alpha[:, :, None]], axis=2)
    Image.fromarray(rgb).save(tmp_path / "rgb8.png")
    Image.fromarray(rgba).save(tmp_path / "rgba8.png")
    Image.fromarray(np.stack([g, alpha], axis=2), "LA").save(tmp_path / "la8.png")
    wide = {
        "rgb16.png": (rgb, 2, "rgb8.png"),
        "rgba16.png": (rgba, 6, "rgba8.png"),
        "la16.png": (np.stack([g, alpha], axis=2), 4, "la8.png"),
    }
    for name, (samples, ctype, eight) in wide.items():
        for interlace in (False, True):
            p = _file(
                tmp_path,
                name,
                _png(samples.astype(np.uint32) * 257, 16, ctype, interlace=interlace),
            )
            assert np.array_equal(load_image(p), load_image(tmp_path / eight)), name
            r = _viewer("compare", tmp_path / eight, p)
            assert r.returncode == 0 and "max difference 0 levels" in r.stdout, (name, r.stderr)
    la = load_image(tmp_path / "la8.png")
    assert la.shape[2] == 4 and np.array_equal(la[:, :, 3], alpha)
    assert np.array_equal(la[:, :, 0], g) and np.array_equal(la[:, :, 1], g)


def test_sixteen_bit_values_finer_than_8_bits_are_refused(tmp_path):
    ramp = np.tile(np.linspace(0, 65535, 48).astype(np.uint32), (40, 1))
    one = _file(tmp_path, "ramp1.png", _png(ramp, 16, 0))
    two = _file(tmp_path, "ramp2.png", _png(np.clip(ramp + 100, 0, 65535), 16, 0))
    r = _viewer("compare", one, two)  # the tester's pair: once judged the same (exit 0)
    _one_line_error(r, "ramp1.png", FINER)
    exact = _file(tmp_path, "exact.png", _png((ramp // 257) * 257, 16, 0))
    _one_line_error(_viewer("compare", exact, two), "ramp2.png", FINER)
    rgb16 = _rgb().astype(np.uint32) * 257
    for ctype, samples in ((2, rgb16), (6, np.concatenate([rgb16, rgb16[:, :, :1]], axis=2))):
        samples = samples.copy()
        samples[3, 4, 1] += 1  # one low byte off: not an 8-bit value
        p = _file(tmp_path, f"fine{ctype}.png", _png(samples, 16, ctype))
        with pytest.raises(ViewerError, match="finer than 8 bits"):
            load_image(p)
    la = np.stack([_grey(), _alpha()], axis=2).astype(np.uint32) * 257
    la[0, 0, 1] -= 1  # the alpha sample alone
    with pytest.raises(ViewerError, match="finer than 8 bits"):
        load_image(_file(tmp_path, "finela.png", _png(la, 16, 4)))


def test_palette_with_and_without_transparency(tmp_path):
    rng = np.random.default_rng(3)
    plte = rng.integers(0, 256, (16, 3))
    index = (np.arange(40 * 48).reshape(40, 48) // 5) % 16
    for depth in (4, 8):
        p = _file(tmp_path, f"p{depth}.png", _png(index, depth, 3, plte=plte))
        img = load_image(p)
        assert img.shape == (40, 48, 3) and np.array_equal(img, plte[index].astype(np.uint8))
    alphas = np.arange(0, 240, 16, dtype=np.uint8)  # 15 entries: the 16th is opaque
    pt = _file(tmp_path, "pt.png", _png(index, 8, 3, plte=plte, trns=alphas.tobytes()))
    img = load_image(pt)
    want_a = np.append(alphas, 255)[index]
    assert img.shape == (40, 48, 4) and np.array_equal(img[:, :, 3], want_a)
    rgba = np.concatenate([plte[index], want_a[:, :, None]], axis=2).astype(np.uint8)
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    r = compare(tmp_path / "rgba.png", pt)
    assert r.passed and r.max_diff == 0
    r = compare(tmp_path / "p8.png", pt)  # transparency is compared: alpha 0 vs 255
    assert not r.passed and r.max_diff == 255


def test_transparency_key_on_grey_and_colour(tmp_path):
    g = _grey()
    key = int(g[20, 24])
    img = load_image(_file(tmp_path, "lt.png", _png(g, 8, 0, trns=struct.pack(">H", key))))
    assert img.shape[2] == 4 and np.array_equal(img[:, :, 3] == 0, g == key)
    img16 = load_image(
        _file(
            tmp_path,
            "lt16.png",
            _png(g.astype(np.uint32) * 257, 16, 0, trns=struct.pack(">H", key * 257)),
        )
    )
    assert np.array_equal(img16, img)
    rgb = _rgb()
    k = rgb[20, 24]
    trns = struct.pack(">HHH", *map(int, k))
    img = load_image(_file(tmp_path, "rgbt.png", _png(rgb, 8, 2, trns=trns)))
    hit = (rgb == k).all(axis=2)
    assert img.shape[2] == 4 and np.array_equal(img[:, :, 3] == 0, hit) and hit.sum() >= 1
    trns16 = struct.pack(">HHH", *(int(v) * 257 for v in k))
    img16 = load_image(
        _file(tmp_path, "rgbt16.png", _png(rgb.astype(np.uint32) * 257, 16, 2, trns=trns16))
    )
    assert np.array_equal(img16, img)
    miss = struct.pack(">HHH", 1, 2, 3)  # no 16-bit sample here is 1: every pixel opaque
    img16 = load_image(
        _file(tmp_path, "rgbm16.png", _png(rgb.astype(np.uint32) * 257, 16, 2, trns=miss))
    )
    assert (img16[:, :, 3] == 255).all()


def test_alpha_is_compared_as_a_fourth_channel(tmp_path):
    rgb, alpha = _rgb(), _alpha()
    rgba = np.concatenate([rgb, alpha[:, :, None]], axis=2)
    opaque = np.concatenate([rgb, np.full(alpha.shape + (1,), 255, np.uint8)], axis=2)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    Image.fromarray(rgba).save(tmp_path / "rgba.png")
    Image.fromarray(opaque).save(tmp_path / "opaque.png")
    assert _viewer("compare", tmp_path / "rgb.png", tmp_path / "opaque.png").returncode == 0
    r = _viewer("compare", tmp_path / "rgb.png", tmp_path / "rgba.png", "--json")
    assert r.returncode == 1 and '"max_diff": 255' in r.stdout
    hidden = rgba.copy()
    hidden[5:15, 6:30, :3] = 0  # colour under alpha 0 changed: still a difference
    assert compare(rgba, hidden).max_diff == int(rgb[5:15, 6:30].max())
    la = compare(np.stack([_grey(), alpha], axis=2), np.stack([_grey(), alpha], axis=2))
    assert la.passed and la.max_diff == 0  # (H, W, 2) arrays are grey + alpha


def test_animated_png_is_refused(tmp_path):
    frames = [Image.fromarray(_rgb()), Image.fromarray(255 - _rgb())]
    frames[0].save(tmp_path / "anim.png", save_all=True, append_images=frames[1:])
    Image.fromarray(_rgb()).save(tmp_path / "still.png")
    _one_line_error(
        _viewer("compare", tmp_path / "still.png", tmp_path / "anim.png"), "anim.png", "animated"
    )


# --------------------------------------------------------------------------- sizes


def test_decompression_bomb_is_refused_before_decoding(tmp_path):
    """30000 x 30000 1-bit grey: 112 MB of zeros in 110 KB; pillow would decode it (or raise)."""
    n = 30000
    row = b"\0" * (1 + n // 8 + 1)
    z = zlib.compressobj(9)
    idat = b"".join(z.compress(row) for _ in range(n)) + z.flush()
    ihdr = struct.pack(">IIBBBBB", n, n, 1, 0, 0, 0, 0)
    data = (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")
    )
    bomb = _file(tmp_path, "bomb.png", data)
    assert bomb.stat().st_size < 1 << 20
    Image.fromarray(_rgb()).save(tmp_path / "small.png")
    r = _viewer("compare", tmp_path / "small.png", bomb, timeout=60)
    _one_line_error(r, "bomb.png", "30000x30000", str(MAX_SIDE))
    with pytest.raises(ViewerError, match="over compare's limit"):
        report_against(bomb, _rgb())  # viewer shot --reference
    wide = struct.pack(">IIBBBBB", MAX_SIDE + 1, 1, 8, 0, 0, 0, 0)
    over = b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", wide) + _chunk(b"IEND", b"")
    with pytest.raises(ViewerError, match=f"{MAX_SIDE + 1}x1 px is over"):
        load_image(_file(tmp_path, "wide.png", over))
    line = _file(tmp_path, "line.png", _png(np.zeros((1, MAX_SIDE), np.uint8), 8, 0))
    assert load_image(line).shape == (1, MAX_SIDE, 3)  # the limit itself is allowed
    with pytest.raises(ViewerError, match="over compare's limit"):
        compare(np.zeros((1, MAX_SIDE + 1, 3), np.uint8), np.zeros((1, MAX_SIDE + 1, 3), np.uint8))


# --------------------------------------------------------------------------- thresholds


@pytest.mark.parametrize(
    ("flag", "value", "allowed"),
    [
        ("--shift", "-5", "0..64"),
        ("--shift", "100000", "0..64"),
        ("--shift", "1.5", "0..64"),
        ("--edge-level", "256", "0..255"),
        ("--edge-radius", "-1", "0..64"),
        ("--interior-level", "x", "0..255"),
        ("--outlier-share", "nan", "0..1"),
        ("--outlier-share", "-0.1", "0..1"),
        ("--area-level", "1e9", "0..255"),
        ("--area-pixels", "-1", "0..268435456"),
        ("--oneway-pixels", "inf", "0..268435456"),
        ("--oneway-share", "2", "0..1"),
        ("--line-pixels", "100000", "0..64"),
        ("--blob-level", "-3", "0..255"),
        ("--blob-pixels", "-16", "0..268435456"),
    ],
)
def test_threshold_flags_are_range_checked(tmp_path, flag, value, allowed):
    p = tmp_path / "a.png"
    Image.fromarray(_rgb()).save(p)
    r = _viewer("compare", p, p, f"{flag}={value}", timeout=30)
    _one_line_error(r, flag, allowed)


def test_shift_larger_than_the_image_is_an_error(tmp_path):
    p = tmp_path / "a.png"
    Image.fromarray(_rgb(8, 10)).save(p)
    _one_line_error(_viewer("compare", p, p, "--shift", "9"), "larger than the image", "10x8")
    assert _viewer("compare", p, p, "--shift", "8").returncode == 0
    with pytest.raises(ViewerError, match="shift must be an integer in 0..64"):
        compare(_rgb(), _rgb(), shift=-5)
    with pytest.raises(ViewerError, match="outlier_share must be a number in 0..1"):
        compare(_rgb(), _rgb(), outlier_share=float("nan"))


# --------------------------------------------------------------------------- files


@pytest.mark.hostile
def test_fifo_and_devices_are_refused_without_waiting(tmp_path):
    fifo = tmp_path / "pipe.png"
    os.mkfifo(fifo)  # nobody writes it: opening it blocking would hang forever
    Image.fromarray(_rgb()).save(tmp_path / "a.png")
    r = _viewer("compare", tmp_path / "a.png", fifo, timeout=20)
    _one_line_error(r, "pipe.png", "not a regular file")
    _one_line_error(_viewer("compare", "/dev/zero", tmp_path / "a.png", timeout=20), "/dev/zero")
    _one_line_error(_viewer("compare", tmp_path, tmp_path / "a.png", timeout=20), "directory")
    with pytest.raises(ViewerError, match="not a regular file"):
        report_against(fifo, _rgb())


def test_truncated_and_corrupt_pngs_are_one_line(tmp_path):
    rgb = _rgb()
    good = _png(rgb, 8, 2)
    Image.fromarray(rgb).save(tmp_path / "a.png")
    for cut in (4, 20, 40, 60, len(good) // 2, len(good) - 14, len(good) - 1):
        p = _file(tmp_path, f"cut{cut}.png", good[:cut])
        with pytest.raises(ViewerError, match=r"not an image: (truncated|not a PNG)") as err:
            load_image(p)
        assert f"cut{cut}.png" in str(err.value) and "\n" not in str(err.value)
    r = _viewer("compare", tmp_path / "a.png", tmp_path / f"cut{len(good) // 2}.png")
    _one_line_error(r, "truncated", "not an image")
    i = good.index(b"IDAT") + 40
    bad = good[:i] + bytes(b ^ 0x5A for b in good[i : i + 30]) + good[i + 30 :]
    r = _viewer("compare", tmp_path / "a.png", _file(tmp_path, "corrupt.png", bad))
    _one_line_error(r, "corrupt.png", "not an image")
    Image.fromarray(rgb).save(tmp_path / "a.jpg")
    r = _viewer("compare", tmp_path / "a.png", tmp_path / "a.jpg")
    _one_line_error(r, "a.jpg", "not a PNG image")
    bad_depth = b"\x89PNG\r\n\x1a\n" + _chunk(
        b"IHDR", struct.pack(">IIBBBBB", 4, 4, 16, 3, 0, 0, 0)
    )
    with pytest.raises(ViewerError, match="not in the PNG standard"):
        load_image(_file(tmp_path, "p16.png", bad_depth + _chunk(b"IEND", b"")))
    tail = _file(tmp_path, "tail.png", good + b"trailing bytes")  # after IEND: ignored
    assert np.array_equal(load_image(tail), rgb)


def test_a_corrupt_golden_fails_in_one_line(pytester, monkeypatch):
    """The golden plugin reads baselines with the same function: no traceback either."""
    np.save(pytester.path / "img.npy", _rgb())
    monkeypatch.setenv("GOLDEN_TEST_IMAGE", str(pytester.path / "img.npy"))
    (pytester.path / "test_picture.py").write_text(
        "import os\nimport numpy as np\n\n"
        "def test_picture(assert_matches_golden):\n"
        '    assert_matches_golden(np.load(os.environ["GOLDEN_TEST_IMAGE"]), "picture")\n'
    )
    (pytester.path / "golden").mkdir()
    (pytester.path / "golden" / "picture.png").write_bytes(_png(_rgb(), 8, 2)[:200])
    r = pytester.runpytest_inprocess("-q", "-p", "no:cacheprovider")
    out = r.stdout.str()
    assert r.ret == 1 and "truncated PNG" in out and "picture.png" in out, out
    assert "Traceback" not in out and "load_image" not in out


# --------------------------------------------------------------------------- memory


@pytest.mark.parametrize("seed", range(6))
def test_bands_give_the_numbers_of_the_whole_image(monkeypatch, seed):
    """Large images are judged band by band; forced onto tiny bands, small ones must give
    exactly the numbers and maps of one pass over the whole image."""
    import viewer.checking.masks as cmp

    rng = np.random.default_rng(seed)
    e = _rgb(int(rng.integers(20, 60)), int(rng.integers(20, 60)))
    a = e.astype(np.int32)
    h, w = e.shape[:2]
    a[h // 4 : h // 2, w // 4 : w // 2] -= 9  # an area
    a[rng.random((h, w)) < 0.05] += 40  # scattered pixels and small blobs
    a = np.roll(np.clip(a, 0, 255), seed % 2, axis=1).astype(np.uint8)
    th = {"shift": seed % 3, "line_pixels": (0, 3, 8)[seed % 3], "edge_radius": seed % 2}
    whole = compare(e, a, **th)
    for band, rows in ((w, 1), (3 * w, 2), (7 * w, 5)):
        monkeypatch.setattr(cmp, "BAND_PIXELS", band)
        monkeypatch.setattr(cmp, "BAND_HALOS", 0)
        monkeypatch.setattr(cmp, "LABEL_PIXELS", rows * w)
        banded = compare(e, a, **th)
        assert banded.to_dict() == whole.to_dict(), (band, rows)
        for m in ("diff", "edges", "failing", "blob"):
            assert np.array_equal(getattr(banded, m), getattr(whole, m)), (m, band, rows)


PAIR_SIDE = 8192
RSS_BOUND = 2 << 30  # measured: about 1.0 GiB for this pair (docs/compare.md)


@pytest.mark.slow
def test_large_pair_in_bounded_memory(tmp_path):
    n = PAIR_SIDE
    y, x = np.mgrid[0:n, 0:n].astype(np.float32)
    base = np.stack([x / n * 200 + 20, y / n * 200 + 20, (x + y) / (2 * n) * 150 + 50], 2)
    del y
    for name, cx in (("a.png", n / 2), ("b.png", n / 2 + n / 40)):
        img = base.copy()
        img[
            (x - cx) ** 2 + (np.arange(n, dtype=np.float32)[:, None] - n / 2) ** 2 < (n / 8) ** 2
        ] = (
            230,
            60,
            60,
        )
        Image.fromarray(np.rint(img).astype(np.uint8)).save(tmp_path / name, compress_level=1)
        del img
    del base, x
    probe = (
        "import resource, subprocess, sys\n"
        "r = subprocess.run([sys.executable, '-m', 'viewer', 'compare', sys.argv[1], sys.argv[2]],"
        " capture_output=True, text=True)\n"
        "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
        "print(r.stdout.splitlines()[0] if r.stdout else r.stderr)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", probe, str(tmp_path / "a.png"), str(tmp_path / "b.png")],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
        timeout=900,  # a hang guard only
    )
    status, rss_kib = map(int, r.stdout.split()[:2])
    assert status == 1 and "DIFFERENT" in r.stdout and "blob" in r.stdout, r.stdout
    assert rss_kib * 1024 < RSS_BOUND, f"peak RSS {rss_kib / 2**20:.2f} GiB"
