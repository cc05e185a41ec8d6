"""The window's `S` key: the back buffer as viewer-NNNN.png and the state as viewer-NNNN.toml.

The TOML is the state's snapshot scene (viewer/surfaces/state.py), which `viewer shot`
renders to the same pixels; the PNG carries it in its `viewer:scene` chunk too. Both are
written atomically, the TOML first, under the first number free for both names.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from viewer.errors import ViewerError
from viewer.surfaces import state as st

if TYPE_CHECKING:
    from viewer.rendering.camera import View
    from viewer.scene.spec import Scene


def free_name(folder: Path) -> tuple[Path, Path]:
    """The first viewer-NNNN.png and .toml of `folder` that are both free."""
    for i in range(1, 100000):
        png, toml = folder / f"viewer-{i:04d}.png", folder / f"viewer-{i:04d}.toml"
        if not png.exists() and not toml.exists():
            return png, toml
    raise ViewerError(f"{folder}: no free viewer-NNNN.png name")


def write_text(path: Path, text: str) -> None:
    """`text` as `path`, atomically (offscreen.atomic_file: no partial file, none left)."""
    from viewer.surfaces.offscreen import atomic_file

    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def save(
    image: np.ndarray, state: st.State, scene: Scene, view: View, size: tuple[int, int]
) -> tuple[Path, Path]:
    """Write `image` (what the window shows) and its scene into the working folder, and
    print both names (the window's output)."""
    from viewer.scene.spec import to_toml
    from viewer.surfaces.offscreen import write_png

    text = to_toml(st.snapshot(state, scene, view, size))
    png, toml = free_name(Path.cwd())
    write_text(toml, text)
    write_png(png, image, {"viewer:scene": text, "Software": "viewer show"})
    print(f"{png}\n{toml}", flush=True)
    return png, toml
