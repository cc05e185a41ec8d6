"""Text for the figures: strings rasterised by Pillow from the one shipped font
(assets/DejaVuSans.ttf) into coverage images, one image (one texture) per string and size.

No GL here: `glyphs` gives the coverage (0..255, row 0 at the top) that the overlay
program (overlay2d.py) draws as a screen-space quad, the text's colour times the coverage.
Pillow's rasteriser is deterministic, so a string is the same pixels every frame.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from PIL import ImageFont

TEXT_PX = 14  # the figures' text height in pixels (the font's em size)


@functools.cache
def font(px: int) -> ImageFont.FreeTypeFont:
    """The shipped font at `px` pixels (loaded once per size)."""
    from PIL import ImageFont

    from viewer.files import installed

    return ImageFont.truetype(str(installed("viewer.assets", "DejaVuSans.ttf")), px)


@functools.lru_cache(maxsize=4096)  # a scene's labels (at most 1000) and tick values
def glyphs(text: str, px: int = TEXT_PX) -> np.ndarray:
    """`text` as an (h, w) uint8 coverage image: its ink's box from the font's ascent line
    down to its descent, so strings of one size share a baseline when their tops align."""
    from PIL import Image, ImageDraw

    f = font(px)
    ascent, descent = f.getmetrics()
    width = max(1, int(np.ceil(f.getlength(text))) + 2) if text else 1
    img = Image.new("L", (width, ascent + descent), 0)
    ImageDraw.Draw(img).text((1, 0), text, fill=255, font=f)
    out = np.asarray(img, dtype=np.uint8)
    out.setflags(write=False)  # cached: shared by every caller
    return out


def text_size(text: str, px: int = TEXT_PX) -> tuple[int, int]:
    """(width, height) in pixels of `glyphs(text, px)`."""
    h, w = glyphs(text, px).shape
    return w, h
