"""viewer.cli.reuse_freed_memory: after it, memory a process frees is handed out again
without fresh page faults (what `viewer shot` gains from it), where glibc's defaults fault a
freed-then-reallocated block in anew; and only `viewer shot` sets it. Each case runs in its
own interpreter (the setting is process-wide)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

# Allocate, touch, free a 16 MiB block; then the faults of touching a second one.
PROBE = """
import resource, sys
import numpy as np
from viewer.cli import reuse_freed_memory
took = reuse_freed_memory() if sys.argv[1] == "on" else None
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
a = np.ones(16 << 20, np.uint8); del a
before = faults()
b = np.ones(16 << 20, np.uint8)
print(took, faults() - before)
"""

glibc = pytest.mark.skipif(
    not (hasattr(os, "confstr") and (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc")),
    reason="mallopt's settings are glibc's",
)


def probe(mode: str) -> tuple[str, int]:
    env = dict(os.environ, NUMPY_MADVISE_HUGEPAGE="0")  # 4 KiB pages: faults count pages
    r = subprocess.run(
        [sys.executable, "-c", PROBE, mode], capture_output=True, text=True, timeout=60, env=env
    )
    assert r.returncode == 0, r.stderr
    took, faults = r.stdout.split()
    return took, int(faults)


@glibc
def test_freed_memory_is_reused_without_faults():
    pages = (16 << 20) // 4096
    took, faults_on = probe("on")
    _, faults_off = probe("off")
    assert took == "True"
    assert faults_off > pages // 2  # glibc's default: the block unmapped, faulted in anew
    assert faults_on < pages // 20  # reused: its pages are still there


def test_only_viewer_shot_sets_it(monkeypatch):
    import viewer.cli as cli

    calls = []
    monkeypatch.setattr(cli, "reuse_freed_memory", lambda: calls.append(1) or True)
    monkeypatch.setattr(cli, "main", lambda: 0)
    monkeypatch.setattr(cli, "leave", lambda code: None)
    for argv, expected in ((["viewer", "shot", "a.ply"], 1), (["viewer", "show", "a.ply"], 0)):
        calls.clear()
        monkeypatch.setattr(sys, "argv", argv)
        cli.entry()
        assert len(calls) == expected, argv
