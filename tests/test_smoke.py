"""The README's first command, end to end: the default scene renders to a non-black PNG."""

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.gpu  # every test here renders


def test_default_scene_renders(tmp_path):
    out = tmp_path / "default.png"
    r = subprocess.run(
        [sys.executable, "-m", "viewer", "shot", "-o", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    img = np.asarray(Image.open(out))
    assert img.shape == (600, 800, 3)
    covered = (img.max(axis=2) > 0).mean()
    assert 0.1 < covered < 0.9, covered
