"""The screenshot's TOML, the compare report and the inputs it copies are written through
offscreen.atomic_file: a write that fails half-way (a full disk, simulated here) leaves
neither the target nor a temp file beside it, and an old target stays as it was."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from viewer.checking.report import copy_input, write_report
from viewer.errors import ViewerError
from viewer.surfaces.screenshots import write_text

PNG = b"\x89PNG\r\n\x1a\n" + bytes(range(64))


def _disk_full_after(n: int):
    """Path.write_text / write_bytes that writes `n` characters and then fails (ENOSPC)."""

    def write(self: Path, data, *args, **kwargs) -> int:
        with open(self, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data[:n])
        raise OSError(errno.ENOSPC, "No space left on device")

    return write


def _entries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_a_screenshot_toml_is_all_or_nothing(tmp_path, monkeypatch):
    target = tmp_path / "viewer-0001.toml"
    write_text(target, "old = 1\n")
    assert target.read_text(encoding="utf-8") == "old = 1\n"
    monkeypatch.setattr(Path, "write_text", _disk_full_after(3))
    with pytest.raises(ViewerError, match=r"viewer-0001\.toml: cannot write: No space left"):
        write_text(target, "new = 2\n" * 100)
    monkeypatch.undo()
    assert _entries(tmp_path) == ["viewer-0001.toml"]
    assert target.read_text(encoding="utf-8") == "old = 1\n"


def test_a_report_is_all_or_nothing(tmp_path, monkeypatch):
    out = tmp_path / "report.html"
    monkeypatch.setattr(Path, "write_text", _disk_full_after(10))
    with pytest.raises(ViewerError, match=r"report\.html: cannot write: No space left"):
        write_report(out, [], {"expected": "a", "actual": "b"}, 0.5)
    monkeypatch.undo()
    assert not out.exists()
    assert [n for n in _entries(tmp_path) if n.startswith(".")] == []


def test_a_copied_input_is_all_or_nothing(tmp_path, monkeypatch):
    root = tmp_path / "expected"
    root.mkdir()
    (root / "a.png").write_bytes(PNG)
    target = tmp_path / "report_files" / "expected" / "a.png"
    assert copy_input(root / "a.png", target, root) is None  # the plain copy works
    assert target.read_bytes() == PNG
    target.unlink()
    monkeypatch.setattr(Path, "write_bytes", _disk_full_after(5))
    why = copy_input(root / "a.png", target, root)
    monkeypatch.undo()
    assert why is not None and "a.png: cannot write: No space left" in why
    assert _entries(target.parent) == []
