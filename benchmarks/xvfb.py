"""A virtual display for the window benchmarks (window_idle.py, soak.py): Xvfb on a display
number it picks itself (-displayfd), and xdotool run against it."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def display() -> Iterator[tuple[dict[str, str], Callable[..., str]]]:
    """(env with DISPLAY set, xdo(*args) -> xdotool's stdout); Xvfb ends on exit."""
    r, wfd = os.pipe()
    xvfb = subprocess.Popen(
        ["Xvfb", "-displayfd", str(wfd), "-screen", "0", "1920x1200x24", "-nolisten", "tcp"],
        pass_fds=(wfd,),
        stderr=subprocess.DEVNULL,
    )
    os.close(wfd)
    env = {**os.environ, "DISPLAY": ":" + os.fdopen(r).readline().strip()}
    env.pop("WAYLAND_DISPLAY", None)

    def xdo(*args: str) -> str:
        return subprocess.run(
            ["xdotool", *args], env=env, capture_output=True, text=True, timeout=120
        ).stdout

    try:
        yield env, xdo
    finally:
        xvfb.terminate()
        xvfb.wait(10)
