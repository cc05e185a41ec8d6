"""viewer.cli.leave: the program leaves without the interpreter's teardown, and still does
everything a normal exit does that anyone could see: streams flushed, atexit handlers run,
non-daemon threads waited for, a profiler's file written, Python's status for a stream that
cannot be flushed. Each case runs in its own interpreter."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image


def buffered() -> dict[str, str]:
    """This environment, with Python's own buffering (some shells set PYTHONUNBUFFERED)."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}


def python(code: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=buffered(),
    )


def test_exit_code_and_buffered_output_arrive():
    # 200 KB still in the buffer when leave() runs (stdout is a pipe: block-buffered)
    r = python(
        "import sys; from viewer.cli import leave\n"
        "sys.stdout.write('o' * 200_000); sys.stderr.write('e' * 1000); leave(3)"
    )
    assert r.returncode == 3
    assert r.stdout == "o" * 200_000
    assert r.stderr == "e" * 1000


def test_atexit_handlers_run_once(tmp_path):
    mark = tmp_path / "ran"
    r = python(
        "import atexit, sys; from viewer.cli import leave\n"
        "atexit.register(lambda: open(sys.argv[1], 'a').write('x'))\n"
        "atexit.register(print, 'printed at exit')\n"
        "leave(0)",
        str(mark),
    )
    assert r.returncode == 0, r.stderr
    assert mark.read_text() == "x"  # once: not again by a normal exit after it
    assert r.stdout == "printed at exit\n"  # a handler's output is flushed too


def test_a_running_thread_is_waited_for(tmp_path):
    mark = tmp_path / "done"
    r = python(
        "import sys, threading, time; from viewer.cli import leave\n"
        "def late(): time.sleep(0.5); open(sys.argv[1], 'w').write('done')\n"
        "threading.Thread(target=late).start()\n"
        "leave(4)",
        str(mark),
    )
    assert r.returncode == 4
    assert mark.read_text() == "done"


def test_a_profiled_run_writes_its_profile(tmp_path):
    prof = tmp_path / "run.prof"
    r = subprocess.run(
        [sys.executable, "-m", "cProfile", "-o", str(prof), "-m", "viewer", "compare", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    assert prof.stat().st_size > 0
    prof.unlink()
    codes = []
    for name, text in (("exit7.py", "import sys\nsys.exit(7)\n"), ("leave7.py", _LEAVE_7)):
        script = tmp_path / name
        script.write_text(text)
        r = subprocess.run(
            [sys.executable, "-m", "cProfile", "-o", str(prof), str(script)],
            capture_output=True,
            text=True,
            timeout=60,
        )
        codes.append(r.returncode)
        assert prof.stat().st_size > 0, r.stderr
        prof.unlink()
    assert codes[1] == codes[0]  # as sys.exit under cProfile (which catches SystemExit)


_LEAVE_7 = "from viewer.cli import leave\nleave(7)\n"


def closed_stdout(code: str) -> tuple[int, str]:
    p = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=buffered(),
    )
    p.stdout.close()  # before the child writes: its flush at exit meets a closed pipe
    err = p.stderr.read().decode()
    return p.wait(timeout=60), err


def test_a_closed_stdout_gets_pythons_status():
    plain, _ = closed_stdout("print('x')")
    ours, err = closed_stdout("from viewer.cli import leave; print('x'); leave(0)")
    assert plain == 120  # Python's status when its exit cannot flush stdout
    assert ours == plain
    assert "BrokenPipeError" in err


@pytest.mark.gpu
def test_a_shot_through_the_module_writes_its_png_and_line(tmp_path):
    out = tmp_path / "a.png"
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", "-o", str(out), "--size", "64x48", "--explain"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("plan for ")  # --explain's whole text, then the file's line
    assert r.stdout.rstrip().endswith(str(out))
    with Image.open(out) as im:
        assert im.size == (64, 48)
        assert im.getextrema() != ((0, 0), (0, 0), (0, 0))  # drawn, not a black image


def test_the_console_script_leaves_through_entry():
    import tomllib

    root = Path(__file__).resolve().parents[1]
    scripts = tomllib.loads((root / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["viewer"] == "viewer.cli:entry"
