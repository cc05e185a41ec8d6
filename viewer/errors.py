"""One exception type for everything a user did wrong, so the CLI can print one line and exit 2;
and one way to warn: the `viewer` logger, which prints `viewer: warning: ...` on stderr."""

from __future__ import annotations

import logging
import os
import sys


class ViewerError(Exception):
    """A user-facing error: bad scene, bad mesh, no GL backend. Its message is one line."""

    exit_code = 2


class SceneError(ViewerError):
    """A scene file (or flag) that does not describe a valid scene."""


class MeshError(ViewerError):
    """A mesh file that cannot be loaded or has nothing to draw."""


class BackendError(ViewerError):
    """No OpenGL context could be created."""


def describe(path: str | os.PathLike) -> str:
    """A path or message as one printable line: control characters and undecodable bytes
    escaped (a file name with a newline or escape codes in it stays on its line)."""
    text = os.fsdecode(path) if isinstance(path, bytes) else str(path)
    text = text.encode("utf-8", "backslashreplace").decode("utf-8")  # lone surrogates
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class _OneLine(logging.Handler):
    """`viewer: warning: MESSAGE`, one line on the current stderr (so scripts can grep it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(
                f"viewer: {record.levelname.lower()}: {describe(record.getMessage())}\n"
            )
        except Exception:  # noqa: BLE001 (a broken stderr must not break a render)
            self.handleError(record)


log = logging.getLogger("viewer")
if not log.handlers:
    # Our own line by default; an application that wants the records elsewhere replaces this
    # handler (logging.getLogger("viewer").handlers[:] = [...]) or sets propagate back on.
    log.addHandler(_OneLine())
    log.propagate = False


def warn(message: str) -> None:
    """A warning: something was repaired or left out, and the render goes on."""
    log.warning(message)
