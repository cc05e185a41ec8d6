"""The HTML report reads its inputs by the rules of every input: a one-sided file is copied
only when it is a regular PNG within the image limit and inside its folder after resolving
symlinks; a name that is not UTF-8 is shown escaped and linked by its own bytes. Runs as
`viewer compare` in a child process, as a user would (no GL context: compare needs none)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

RED = np.zeros((8, 8, 3), np.uint8)
RED[2:5, 2:5] = (200, 0, 0)


# The hostile suite's limits: each run within 10 s and 1 GiB of peak RSS (measured by a probe
# process around it: ru_maxrss of its only child).
PROBE = (
    "import resource, subprocess, sys\n"
    "r = subprocess.run([sys.executable, '-m', 'viewer', 'compare', *sys.argv[1:]])\n"
    "sys.stderr.buffer.write(b'RSS_KIB %d\\n' % "
    "resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    "sys.exit(r.returncode)\n"
)


def compare(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    r = subprocess.run(
        [sys.executable, "-c", PROBE, *args], capture_output=True, timeout=10, cwd=cwd
    )
    err = r.stderr.splitlines()
    assert err and err[-1].startswith(b"RSS_KIB "), r.stderr
    assert int(err[-1].split()[1]) * 1024 < 1 << 30, "over 1 GiB"
    r.stderr = b"\n".join(err[:-1])
    return r


@pytest.fixture()
def folders(tmp_path: Path) -> Path:
    for d in ("a", "b", "out", "outside"):
        (tmp_path / d).mkdir()
    for d in ("a", "b"):
        Image.fromarray(RED).save(tmp_path / d / "same.png")
    return tmp_path


def test_a_link_to_outside_is_not_copied(folders):
    secret = folders / "outside" / "secret.png"
    secret.write_bytes(b"\x89PNG\r\n\x1a\n" + b"SECRET" * 10)  # a PNG by name and signature
    os.symlink(secret, folders / "a" / "link.png")
    os.symlink(secret, folders / "b" / "link2.png")
    Image.fromarray(RED).save(folders / "a" / "inside.png")
    os.symlink(folders / "a" / "inside.png", folders / "a" / "alias.png")  # inside: fine
    r = compare(folders, "a", "b", "--html", "out/r.html")
    assert r.returncode == 1, r.stderr
    files = sorted(p.relative_to(folders / "out").as_posix() for p in folders.rglob("out/**/*"))
    assert "r_files/expected/link.png" not in files
    assert "r_files/actual/link2.png" not in files
    assert "r_files/expected/alias.png" in files
    assert (folders / "out/r_files/expected/alias.png").read_bytes() == (
        folders / "a/inside.png"
    ).read_bytes()
    for p in (folders / "out").rglob("*"):
        assert b"SECRET" not in (p.read_bytes() if p.is_file() else b"")
    page = (folders / "out" / "r.html").read_text()
    assert "a/link.png is a link to outside a" in page


def test_a_big_sparse_file_is_refused_by_its_size(folders):
    big = folders / "b" / "big.png"
    with open(big, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.truncate(3 << 30)  # 3 GiB, sparse: no disk used
    if os.stat(big).st_blocks * 512 > 1 << 20:
        pytest.skip("this filesystem has no sparse files")
    r = compare(folders, "a", "b", "--html", "out/r.html")
    assert r.returncode == 1, r.stderr
    assert not (folders / "out/r_files/actual/big.png").exists()
    used = sum(p.stat().st_size for p in (folders / "out").rglob("*") if p.is_file())
    assert used < 1 << 20
    page = (folders / "out" / "r.html").read_text()
    assert "3072 MiB is over the 1024 MiB limit" in page


def test_a_fifo_one_sided_is_not_waited_on(folders):
    os.mkfifo(folders / "a" / "pipe.png")
    r = compare(folders, "a", "b", "--html", "out/r.html")
    assert r.returncode == 1, r.stderr
    assert "not a regular file" in (folders / "out" / "r.html").read_text()


def test_a_name_that_is_not_utf8_gets_its_report(folders):
    name = os.fsencode(folders / "a") + b"/caf\xe9.png"
    Image.fromarray(RED).save(name)
    Image.fromarray(RED).save(os.fsencode(folders / "b") + b"/caf\xe9.png")
    Image.fromarray(RED).save(os.fsencode(folders / "a") + b"/only\xff.png")
    r = compare(folders, "a", "b", "--html", "out/r.html")
    assert r.returncode == 1, r.stderr.decode()  # only\xff.png is on one side only
    assert b"Traceback" not in r.stderr and b"internal error" not in r.stderr
    page = (folders / "out" / "r.html").read_text(encoding="utf-8")
    assert "caf\\udce9.png" in page and "only\\udcff.png" in page
    assert 'src="r_files/expected/caf%E9.png"' in page
    assert 'src="r_files/expected/only%FF.png"' in page
    copied = os.fsencode(folders / "out/r_files/expected") + b"/only\xff.png"
    assert np.array_equal(np.asarray(Image.open(copied)), RED)
