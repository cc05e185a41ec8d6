"""Reading what the user named, and only as much as is needed.

Every file the viewer reads on the user's behalf (a scene TOML, a PNG given to `compare`, a
mesh's side file) goes through `read_regular`: opened non-blocking, so a FIFO or a device
never hangs the process; refused unless it is a regular file; and read to at most a limit
that the error names, so `/dev/zero` or a 2 GiB file is one line, not a memory blow-up.
"""

from __future__ import annotations

import errno
import importlib
import os
import stat
from functools import cache
from pathlib import Path
from typing import NamedTuple

from viewer.errors import ViewerError, describe

__all__ = ["LIMITS", "MiB", "Stamp", "describe", "read_regular", "stamp"]

MiB = 1 << 20
# The limits, by what is read (docs/cli.md lists them).
LIMITS = {
    "scene": 16 * MiB,  # a scene TOML: a few KiB in practice
    "image": 1024 * MiB,  # a PNG: the largest `viewer shot` writes is 16384 x 16384 RGBA
    "side file": 256 * MiB,  # a material, texture or buffer a mesh file names
}


class Stamp(NamedTuple):
    """A file's identity for caches and up-to-date checks: a file rewritten (mtime, size) or
    replaced (inode, device) is another file. The one place a file's stamp is read."""

    path: str
    ino: int
    dev: int
    mtime_ns: int
    size: int

    @property
    def exists(self) -> bool:
        return self.size >= 0


def stamp(path: str | os.PathLike) -> Stamp:
    """The file's stamp, following links; every number -1 where it cannot be read (missing,
    not allowed): a cache then misses, it never fails."""
    name = os.fspath(path)
    try:
        st = os.stat(name)
    except (OSError, ValueError):
        return Stamp(str(name), -1, -1, -1, -1)
    return Stamp(str(name), st.st_ino, st.st_dev, st.st_mtime_ns, st.st_size)


def _size(n: int) -> str:
    return f"{n / MiB:.0f} MiB" if n >= MiB else f"{n} bytes"


def read_regular(path: str | os.PathLike, what: str, limit: int | None = None) -> bytes:
    """The bytes of a regular file of at most `limit` bytes (default: LIMITS[what])."""
    limit = LIMITS[what] if limit is None else limit
    name = describe(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ViewerError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise ViewerError(f"{name}: is a directory, not a file") from None
    except PermissionError:
        raise ViewerError(f"{name}: cannot read the file (permission denied)") from None
    except OSError as e:
        why = "the name is too long" if e.errno == errno.ENAMETOOLONG else e.strerror
        raise ViewerError(f"{name}: cannot open: {why}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ViewerError(f"{name}: is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise ViewerError(f"{name}: not a regular file (a pipe, socket or device); name a file")
        if st.st_size > limit:
            raise ViewerError(
                f"{name}: {_size(st.st_size)} is over the {_size(limit)} limit for a {what}"
            )
        chunks, total = [], 0
        while True:  # a file that grows while it is read stops at the limit too
            chunk = os.read(fd, min(limit + 1 - total, 16 * MiB))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise ViewerError(f"{name}: over the {_size(limit)} limit for a {what}")
        return b"".join(chunks)
    except OSError as e:
        raise ViewerError(f"{name}: cannot read: {e.strerror}") from None
    finally:
        os.close(fd)


@cache
def _package_folder(package: str) -> Path:
    return Path(importlib.import_module(package).__file__ or "").parent


def installed(package: str, name: str) -> Path:
    """A data file of one of viewer's packages (`viewer.assets`, `viewer.shaders`), by the
    package's own folder (the repository's assets/ or shaders/ in an editable install).
    Not importlib.resources: its import (with tempfile and random) was 9 ms of a 0.2 s cold
    shot, and viewer installs as files, never as a zip."""
    return _package_folder(package) / name
