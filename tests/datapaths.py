"""Where the tests' data lives, in one place.

Everything a test reads lies inside the repository: `tests/data/` (real meshes, with their
licence and sources in its README), `tests/golden/`, `examples/` and `assets/`. A user's clone
has nothing beside it, so the suite never needs `../shared`. That folder (or the one
`VIEWER_SHARED_MESHES` names) is an optional extra corpus, read only by tests marked
`shared_corpus`; `VIEWER_NO_SHARED=1` hides it, as CI does for one of its two runs.
conftest.py checks, on every test, that no data file outside these folders is opened.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
MESHES = DATA / "meshes"
GOLDEN = ROOT / "tests" / "golden"
EXAMPLES = ROOT / "examples"
ASSETS = ROOT / "assets"

# Suffixes of the files a test reads as data (meshes, their side files, images, scenes).
DATA_SUFFIXES = frozenset(
    {
        ".ply",
        ".stl",
        ".obj",
        ".off",
        ".glb",
        ".gltf",
        ".mtl",
        ".3mf",
        ".dae",
        ".xyz",
        ".png",
        ".jpg",
        ".jpeg",
        ".toml",
        ".npy",
    }
)


def shared_meshes() -> Path | None:
    """The optional extra corpus, or None (with the reason in `shared_reason`)."""
    if os.environ.get("VIEWER_NO_SHARED"):
        return None
    folder = Path(os.environ.get("VIEWER_SHARED_MESHES", ROOT.parent / "shared" / "meshes"))
    return folder if folder.is_dir() else None


def shared_reason() -> str:
    if os.environ.get("VIEWER_NO_SHARED"):
        return "the extra corpus is hidden (VIEWER_NO_SHARED is set)"
    folder = os.environ.get("VIEWER_SHARED_MESHES", str(ROOT.parent / "shared" / "meshes"))
    return f"the optional extra corpus {folder} is not there (a user's clone has none)"
