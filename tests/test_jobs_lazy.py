"""viewer.jobs imports its modules on first use: a single `viewer shot` reads only the
flags, yet every public name is importable from viewer.jobs and is its module's object."""

from __future__ import annotations

import importlib
import subprocess
import sys


def test_a_single_shot_imports_only_the_flags():
    code = (
        "import argparse, sys\n"
        "import viewer.shot, viewer.batch\n"
        "viewer.shot.add_arguments(argparse.ArgumentParser())\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('viewer.jobs'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["viewer.jobs", "viewer.jobs.flags"]


def test_every_public_name_is_its_modules_object():
    code = (
        "import importlib, viewer.jobs as j\n"
        "j.exit_status\n"  # imports viewer.jobs.summary, which sets j.summary to the module
        "assert callable(j.summary), j.summary\n"
        "for name, where in j._WHERE.items():\n"
        "    m = importlib.import_module('viewer.jobs.' + where)\n"
        "    assert getattr(j, name) is getattr(m, name), name\n"
        "from viewer.jobs import run_all, Outcome, summary\n"
        "assert callable(summary)\n"
        "print(sorted(j._WHERE) == sorted(j.__all__))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
    jobs = importlib.import_module("viewer.jobs")
    assert set(dir(jobs)) >= set(jobs.__all__)
