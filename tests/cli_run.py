"""`python -m viewer ...` in a subprocess, for the tests that drive the command line as a user
does (tests/test_batch.py, tests/test_traps.py): one GL context per process, none in pytest's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

# The smallest picture the checks need, without MSAA: quick, and the pixels stay exact.
SMALL = ["--size", "64x48", "--samples", "0"]


def viewer(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """The command's outcome (stdout and stderr as text); a hang fails after `timeout` s."""
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
    )
