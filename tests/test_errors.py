"""User errors are one exception type; warnings go through the `viewer` logger, which prints
one `viewer: warning:` line by default and can be routed elsewhere by an application."""

from __future__ import annotations

import logging

from viewer.errors import MeshError, SceneError, ViewerError, warn


def test_user_errors_are_viewer_errors_with_exit_code_2():
    for cls in (SceneError, MeshError):
        assert issubclass(cls, ViewerError) and cls("x").exit_code == 2


def test_warnings_go_through_the_viewer_logger(capfd):
    warn("first")
    assert capfd.readouterr().err == "viewer: warning: first\n"
    records: list[logging.LogRecord] = []
    handler = logging.Handler()
    handler.emit = records.append  # type: ignore[method-assign]
    log = logging.getLogger("viewer")
    saved = log.handlers[:]
    log.handlers[:] = [handler]
    try:
        warn("second")
    finally:
        log.handlers[:] = saved
    assert [(r.levelname, r.getMessage()) for r in records] == [("WARNING", "second")]
    assert capfd.readouterr().err == ""
