"""Shared fixtures and guards.

- `renderer`: one headless GL context for the GPU tests of a session; a GPU test must leave
  no GL error behind (like moderngl's own suite).
- Markers (see pyproject.toml): tests that use the `renderer` fixture are marked `gpu`
  here, so `pytest -m "not gpu and not window"` runs the fast pure-Python tests alone. The
  marker stays true: a test that makes a GL context, or starts a rendering `viewer` command,
  without the `gpu` marker fails.
- Test data stays inside the repository: an audit hook sees every file a test opens, and a
  test that opens a data file (mesh, image, scene; datapaths.DATA_SUFFIXES) outside the
  repository and its temporary folders fails, unless it is marked `shared_corpus` (the
  optional extra corpus) or `hostile` (special paths opened on purpose).
"""

from __future__ import annotations

import os
import sys

import pytest
from datapaths import DATA_SUFFIXES, ROOT

_OUTSIDE: list[str] = []  # data files opened outside the allowed folders, by the current test
_GL: list[str] = []  # what made a GL context (or started a command that does), this test
RENDERING = {"shot", "show", "accuracy", "bench"}  # the commands that make a context
_ALLOWED: list[str] = [str(ROOT) + os.sep]


def _audit(event: str, args: tuple) -> None:
    if event != "open" or not args or not isinstance(args[0], (str, os.PathLike)):
        return
    path = os.fspath(args[0])
    if not isinstance(path, str) or os.path.splitext(path)[1].lower() not in DATA_SUFFIXES:
        return
    full = os.path.realpath(path)
    if not any(full.startswith(a) for a in _ALLOWED):
        _OUTSIDE.append(full)


def _subprocess_audit(event: str, args: tuple) -> None:
    """A path handed to a child process (viewer shot MESH ...) is a data read too."""
    if event == "subprocess.Popen" and len(args) > 1 and isinstance(args[1], (list, tuple)):
        argv = [os.fspath(a) for a in args[1] if isinstance(a, (str, os.PathLike))]
        for a in argv:
            _audit("open", (a,))
        words = [w for a in argv for w in str(a).split()]
        if any(w in RENDERING for w in words) and any("viewer" in w for w in words):
            _GL.append(" ".join(map(str, argv))[:120])


def pytest_configure(config: pytest.Config) -> None:
    real = [os.path.realpath(p) + os.sep for p in (ROOT, sys.prefix, sys.base_prefix)]
    _ALLOWED[:] = real
    sys.addaudithook(_audit)
    sys.addaudithook(_subprocess_audit)
    from viewer.rendering import contexts

    for name in ("egl", "osmesa"):  # every headless context goes through one of these two
        made = getattr(contexts, name)

        def recording(*a, _made=made, _name=name, **k):
            _GL.append(f"contexts.{_name}()")
            return _made(*a, **k)

        setattr(contexts, name, recording)


@pytest.fixture(scope="session", autouse=True)
def _temporary_folders(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Files a test writes and reads back live under pytest's temporary folder."""
    _ALLOWED.append(os.path.realpath(tmp_path_factory.getbasetemp()) + os.sep)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "renderer" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.gpu)


@pytest.fixture(autouse=True)
def _gpu_marker_is_true(request: pytest.FixtureRequest):
    _GL.clear()
    yield
    used, _GL[:] = list(_GL), []
    if used and not request.node.get_closest_marker("gpu"):
        pytest.fail(f"uses OpenGL but is not marked gpu: {used[0]}")


@pytest.fixture(autouse=True)
def _data_inside_the_repository(request: pytest.FixtureRequest):
    _OUTSIDE.clear()
    yield
    exempt = any(request.node.get_closest_marker(m) for m in ("shared_corpus", "hostile"))
    outside, _OUTSIDE[:] = sorted(set(_OUTSIDE)), []
    if outside and not exempt:
        pytest.fail(f"test data outside the repository (copy it into tests/data/): {outside}")


@pytest.fixture(scope="session")
def renderer():
    from viewer.rendering.renderer import Renderer

    r = Renderer(backend="egl")
    yield r
    r.release()


@pytest.fixture(autouse=True)
def _no_gl_errors(request: pytest.FixtureRequest):
    yield
    if "renderer" in request.fixturenames:
        r = request.getfixturevalue("renderer")
        err = r.ctx.error
        assert err == "GL_NO_ERROR", f"GL error after test: {err}"
