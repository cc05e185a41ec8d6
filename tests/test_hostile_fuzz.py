"""Mutated real files for every reader (truncation, byte flips, hostile numbers, huge binary
counts, repeated chunks): hypothesis makes 200 per reader (VIEWER_FUZZ_EXAMPLES to change),
each loads into a finite mesh or is refused with one line, within 10 s; the child process that
runs them stays under 1 GiB. A deterministic handful per reader also goes through `viewer shot`
end to end: exit 0 with a picture, or exit 2 with one line and no PNG, never a traceback."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from datapaths import ROOT
from PIL import Image

sys.path.insert(0, str(ROOT / "tests"))
import hostile_fuzz  # noqa: E402 (the runner beside this file)

EXAMPLES = int(os.environ.get("VIEWER_FUZZ_EXAMPLES", "200"))


@pytest.mark.slow
@pytest.mark.parametrize("reader", sorted(hostile_fuzz.SEEDS))
def test_mutated_files_load_or_are_refused_in_one_line(reader):
    r = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "hostile_fuzz.py"), reader, str(EXAMPLES)],
        capture_output=True,
        text=True,
        timeout=900,
        check=False,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["examples"] >= EXAMPLES and got["loaded"] + got["refused"] == got["examples"]
    assert got["peak_mib"] < 1024, got


def _handful(seed: bytes, n: int = 6) -> list[bytes]:
    rng = np.random.default_rng(len(seed))
    out = [seed[: int(len(seed) * f)] for f in (0.1, 0.5, 0.9)]
    for _ in range(n - len(out)):
        b = bytearray(seed)
        for i in rng.integers(0, len(b), 16):
            b[i] = int(rng.integers(0, 256))
        out.append(bytes(b))
    return out


@pytest.mark.gpu
@pytest.mark.slow
@pytest.mark.parametrize("reader", sorted(hostile_fuzz.SEEDS))
def test_mutated_files_through_viewer_shot(reader, tmp_path):
    suffix, make = hostile_fuzz.SEEDS[reader]
    for i, data in enumerate(_handful(make(tmp_path))):
        mesh, out = tmp_path / f"m{i}{suffix}", tmp_path / f"m{i}.png"
        mesh.write_bytes(data)
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "viewer",
                "shot",
                str(mesh),
                "-o",
                str(out),
                "--size",
                "48x36",
                "--samples",
                "0",
            ],
            capture_output=True,
            text=True,
            timeout=30,
            check=False,
        )
        assert "Traceback" not in r.stderr, r.stderr
        if r.returncode == 0:
            assert out.exists() and np.asarray(Image.open(out)).shape == (36, 48, 3)
        else:
            errors = [x for x in r.stderr.splitlines() if "error:" in x]
            assert r.returncode == 2 and len(errors) == 1 and not out.exists(), r.stderr
