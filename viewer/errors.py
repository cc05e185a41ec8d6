"""One exception type for everything a user did wrong, so the CLI can print one line and exit 2."""

from __future__ import annotations


class ViewerError(Exception):
    """A user-facing error: bad scene, bad mesh, no GL backend. Its message is one line."""

    exit_code = 2


class SceneError(ViewerError):
    """A scene file (or flag) that does not describe a valid scene."""


class MeshError(ViewerError):
    """A mesh file that cannot be loaded or has nothing to draw."""


class BackendError(ViewerError):
    """No OpenGL context could be created."""


def warn(message: str) -> None:
    """Warnings are one line on stderr, prefixed so scripts can grep them."""
    import sys

    print(f"viewer: warning: {message}", file=sys.stderr)
