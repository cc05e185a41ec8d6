"""Ctrl-C and hanging items in a batch, as a user meets them: `viewer shot DIR -o OUT` in its
own process group, SIGINT sent to the whole group as a terminal does. The first Ctrl-C lets
the items in flight finish and prints one line with the counts (--json still prints its
summary); the second stops at once, workers killed, no process left, no partial file. An item
whose reader never returns is stopped by --timeout and the batch goes on. Slow and hanging
readers come from a sitecustomize the test writes (every worker process imports it)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from datapaths import ROOT
from PIL import Image

pytestmark = pytest.mark.gpu

SITE = """
import importlib.abc, os, sys, time
def _patch():
    import viewer.geometry.readers as R
    real = R.read_mesh
    def read_mesh(path, *a, **k):
        name = os.path.basename(str(path))
        if name.startswith("stuck"):
            import ctypes, signal
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            while True:  # a native call that never returns to Python: no SIGALRM helps
                ctypes.CDLL(None).pause()
        if name.startswith("hang"):
            while True:  # a reader that never returns
                time.sleep(0.05)
        if name.startswith("slow"):
            time.sleep(float(os.environ["SLOW"]))
        return real(path, *a, **k)
    R.read_mesh = read_mesh
class _Hook(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "viewer.geometry.mesh":  # before it binds readers.read_mesh
            sys.meta_path.remove(self)
            _patch()
        return None
sys.meta_path.insert(0, _Hook())
"""


@pytest.fixture()
def batch(tmp_path: Path) -> Path:
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "sitecustomize.py").write_text(SITE)
    (tmp_path / "in").mkdir()
    for i in range(6):
        shutil.copy(ROOT / "examples" / "xyz-cube.stl", tmp_path / "in" / f"slow{i}.stl")
    return tmp_path


def start(
    root: Path, *flags: str, slow: float = 1.2, stderr: Any = subprocess.PIPE
) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(root / "site"), SLOW=str(slow))
    code = "import sys; from viewer.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen(
        [sys.executable, "-c", code, "shot", "in", "-o", "out", "--size", "32x24", *flags],
        cwd=root,
        env=env,
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        start_new_session=True,  # its own group: killpg is the terminal's Ctrl-C
    )


def wait_for_first_png(root: Path, p: subprocess.Popen, limit: float = 60) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit:
        if list((root / "out").glob("*.png")) or p.poll() is not None:
            return
        time.sleep(0.05)
    raise AssertionError("no output within the limit")


def live_in_group(pgid: int) -> list[str]:
    ps = subprocess.run(
        ["ps", "-o", "pid=,stat=", "-g", str(pgid)], capture_output=True, text=True
    ).stdout
    return [line for line in ps.splitlines() if line.split()[1:2] and "Z" not in line.split()[1]]


def no_partial_files(out: Path) -> list[str]:
    names = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    assert [n for n in names if n.startswith(".")] == [], names
    for n in names:  # every file there is a whole PNG of the cube
        img = np.asarray(Image.open(out / n))
        assert img.shape[:2] == (24, 32)
    return names


@pytest.mark.parametrize("flags", [["--workers", "2"], []], ids=["pool", "inline"])
def test_first_ctrl_c_finishes_what_is_in_flight_and_prints_the_summary(batch, flags):
    p = start(batch, *flags, "--json")
    wait_for_first_png(batch, p)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    said = [line for line in err.splitlines() if "interrupted" in line]
    assert len(said) == 1 and " failed, " in said[0] and " left" in said[0], err
    assert "Traceback" not in err
    doc = json.loads(out)
    c = doc["counts"]
    assert c["ok"] + c["skipped"] == 6 and c["skipped"] >= 1 and c["error"] == 0, c
    written = no_partial_files(batch / "out")
    ok = sorted(Path(i["output"]).name for i in doc["items"] if i["status"] == "ok")
    assert written == ok  # what is ok was written whole; nothing else was
    assert live_in_group(p.pid) == []


def test_second_ctrl_c_stops_at_once(batch):
    errfile = batch / "stderr.txt"
    with errfile.open("w") as errs:  # a file, not a pipe: read while it runs
        p = start(batch, "--workers", "2", slow=3.0, stderr=errs)
        wait_for_first_png(batch, p)
        os.killpg(p.pid, signal.SIGINT)
        t0 = time.monotonic()  # the second press comes once the first is acknowledged
        while "interrupted" not in errfile.read_text() and time.monotonic() - t0 < 10:
            time.sleep(0.05)
        assert "interrupted" in errfile.read_text(), "the first Ctrl-C was not acknowledged"
        t0 = time.monotonic()
        os.killpg(p.pid, signal.SIGINT)
        p.communicate(timeout=20)
    err = errfile.read_text()
    assert time.monotonic() - t0 < 5, "the second Ctrl-C did not stop at once"
    assert p.returncode == 130, err
    assert "stopped at once: workers killed" in err and "Traceback" not in err, err
    time.sleep(0.3)
    assert live_in_group(p.pid) == []
    no_partial_files(batch / "out")


def test_a_ctrl_c_while_workers_start_is_not_lost():
    """The first Ctrl-C can land while the pool starts a worker (SIGINT is held from the
    children then): it is held (or taken by a thread that does not block it), never discarded."""
    from viewer.jobs.interrupts import RUN, children_block_sigint, interrupts

    RUN.clear()
    try:
        with interrupts(lambda: "pressed"):
            with children_block_sigint():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)  # held, or taken by another thread: not discarded
            time.sleep(0.05)
            assert RUN.get("interrupted")
    finally:
        RUN.clear()


def test_ctrl_c_under_dask_local_is_quiet(batch):
    pytest.importorskip("distributed")
    p = start(batch, "--dask", "local", "--json", slow=2.0)
    wait_for_first_png(batch, p, limit=90)
    os.killpg(p.pid, signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 3, err
    c = json.loads(out)["counts"]
    assert c["ok"] + c["skipped"] == 6, c
    time.sleep(0.5)
    assert live_in_group(p.pid) == []


@pytest.mark.parametrize("flags", [["--workers", "2"], []], ids=["pool", "inline"])
def test_a_hanging_item_is_stopped_by_the_time_limit(batch, flags):
    shutil.copy(ROOT / "examples" / "xyz-cube.stl", batch / "in" / "hang.stl")
    for n in ("slow2", "slow3", "slow4", "slow5"):
        (batch / "in" / f"{n}.stl").unlink()
    p = start(batch, *flags, "--timeout", "3", "--json", slow=0.0)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1, err
    items = {Path(i["input"]).name: i for i in json.loads(out)["items"]}
    assert items["hang.stl"]["status"] == "error"
    assert items["hang.stl"]["error"] == (
        "in/hang.stl: stopped after 3 s, the per-item time limit (--timeout)"
    )
    assert 3 <= items["hang.stl"]["seconds"] < 10
    assert [items[n]["status"] for n in ("slow0.stl", "slow1.stl")] == ["ok", "ok"]
    assert no_partial_files(batch / "out") == ["slow0.png", "slow1.png"]


def test_a_native_hang_in_the_pool_is_stopped_by_the_watchdog(batch):
    """SIGALRM cannot reach it; the parent kills the pool once the chunk is past its limit,
    runs the rest again, and the stuck item alone is reported."""
    shutil.copy(ROOT / "examples" / "xyz-cube.stl", batch / "in" / "stuck.stl")
    for n in ("slow2", "slow3", "slow4", "slow5"):
        (batch / "in" / f"{n}.stl").unlink()
    t0 = time.monotonic()
    # 3 s: the real items' worker start and draw stay well inside it on a loaded machine
    p = start(batch, "--workers", "2", "--timeout", "3", "--json", slow=0.0)
    out, err = p.communicate(timeout=90)
    assert p.returncode == 1, err
    assert time.monotonic() - t0 < 60
    items = {Path(i["input"]).name: i for i in json.loads(out)["items"]}
    assert items["stuck.stl"]["error"] == (
        "in/stuck.stl: stopped after 3 s, the per-item time limit (--timeout)"
    )
    assert [items[n]["status"] for n in ("slow0.stl", "slow1.stl")] == ["ok", "ok"], items
    assert no_partial_files(batch / "out") == ["slow0.png", "slow1.png"]
    assert live_in_group(p.pid) == []


def test_timeout_flag_is_checked():
    code = "import sys; from viewer.cli import main; sys.exit(main(sys.argv[1:]))"
    for bad in ("-1", "inf", "soon"):
        r = subprocess.run(
            [sys.executable, "-c", code, "shot", "a", "b", "-o", "out", "--timeout", bad],
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode == 2 and "--timeout" in r.stderr, r.stderr
