"""Shared fixtures: one headless GL context for the GPU tests of a session."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MESHES = ROOT.parent / "shared" / "meshes"


@pytest.fixture(scope="session")
def renderer():
    from viewer.rendering.renderer import Renderer

    r = Renderer(backend="egl")
    yield r
    r.release()


@pytest.fixture(autouse=True)
def _no_gl_errors(request):
    """Like moderngl's own suite: a GPU test must leave no GL error behind."""
    yield
    if "renderer" in request.fixturenames:
        r = request.getfixturevalue("renderer")
        err = r.ctx.error
        assert err == "GL_NO_ERROR", f"GL error after test: {err}"
