"""Two folders of synthetic PNGs with known verdicts, for tests/test_folders.py and
tests/test_report.py: identical, a sub-pixel shift (benign), a 9-level darker patch and a
bright blob (regressions), files on one side only, different sizes, a file that is no PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

# relative path -> the status viewer compare must give it
EXPECTED = {
    "same.png": "ok",
    "sub/shifted.png": "ok",
    "sub/deep/darker.png": "differ",
    "blob.png": "differ",
    "gone.png": "error",  # only in A
    "sub/new.png": "error",  # only in B
    "sizes.png": "error",
    "broken.png": "error",
}


def disc(h: int = 60, w: int = 80, dx: float = 0.0, dy: float = 0.0) -> np.ndarray:
    """A smooth shaded disc on black, sampled at pixel centres offset by (dx, dy)."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    x, y = x + 0.5 - dx, y + 0.5 - dy
    r2 = ((x - w / 2) ** 2 + (y - h / 2) ** 2) / (0.4 * h) ** 2
    shade = np.where(r2 < 1, 40 + 200 * np.sqrt(np.clip(1 - r2, 0, 1)) ** 3, 0)
    return np.rint(np.stack([shade, 0.6 * shade, 0.3 * shade], axis=2)).astype(np.uint8)


def _save(path: Path, img: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(path)


def make(root: Path) -> tuple[Path, Path]:
    a, b = root / "A", root / "B"
    base = disc()
    darker = base.copy()
    darker[20:32, 30:42] = np.clip(darker[20:32, 30:42].astype(int) - 9, 0, 255)
    blob = base.copy()
    blob[24:32, 36:44] = 255
    for rel, (e, x) in {
        "same.png": (base, base),
        "sub/shifted.png": (base, disc(dx=0.3, dy=0.2)),
        "sub/deep/darker.png": (base, darker),
        "blob.png": (base, blob),
        "sizes.png": (base, disc(50, 70)),
    }.items():
        _save(a / rel, e)
        _save(b / rel, x)
    _save(a / "gone.png", base)
    _save(b / "sub/new.png", base)
    _save(a / "broken.png", base)
    (b / "broken.png").write_bytes(b"not a png")
    (a / ".hidden.png").write_bytes(b"ignored")
    (a / "notes.txt").write_text("not an image: not compared")
    return a, b
