"""Textures a reader would drop without a word, each said in one warning line.

trimesh opens every texture with Pillow and, where Pillow cannot (not an image, or a header
declaring more pixels than Pillow's decompression-bomb limit), keeps a placeholder or nothing
and logs it at debug level: the mesh was drawn untextured and nobody was told. Here the
bytes a texture was read from are opened the same way first (only the header is read), and
what would fail is one line naming the file, the texture and why.
"""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

from viewer.errors import warn
from viewer.files import describe
from viewer.geometry.materials import MAX_TEXTURE_PIXELS

if TYPE_CHECKING:
    from viewer.geometry.sidefiles import SideFiles


def problem(data: bytes) -> str | None:
    """Why Pillow cannot open `data` as an image (the end of a warning line), or None."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            Image.open(io.BytesIO(data)).close()
    except Image.DecompressionBombError as e:
        pixels = re.search(r"\((\d+) pixels\)", str(e))
        size = f" of {pixels.group(1)} pixels" if pixels else ""
        return (
            f"{size} is larger than {MAX_TEXTURE_PIXELS} pixels; drawn without it (scale it down)"
        )
    except Exception as e:  # noqa: BLE001 (Pillow raises many kinds for non-images)
        why = str(e).splitlines()[0] if str(e) else type(e).__name__
        why = re.sub(r"\s*<_io\.\w+ object at 0x[0-9a-fA-F]+>", "", why)  # not the file's name
        return f" is not an image Pillow can read ({why}); drawn without it"
    return None


def warn_unreadable_side_textures(path: Path, side: SideFiles) -> None:
    """One line per texture side file read for an OBJ, PLY or COLLADA file that Pillow cannot
    open (an OBJ's MTL files are not textures; a glTF's images are gltfcheck.py's)."""
    ext = path.suffix.lower()
    if ext not in (".obj", ".ply", ".dae"):
        return
    for name, data in side.read.items():
        if ext == ".obj" and name.lower().endswith(".mtl"):
            continue
        why = problem(data)
        if why is not None:
            warn(f"{describe(path)}: texture {describe(name)}{why}")
