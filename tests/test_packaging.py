"""A wheel holds what the editable install imports: every package folder is declared, and
every shader, asset and yardstick file is package data. (CI also builds the wheel, installs
it outside the checkout and runs the commands from there: .ci/run.)"""

from __future__ import annotations

import fnmatch
from pathlib import Path

from datapaths import ROOT

from viewer.scene.spec import tomllib

CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_declared():
    on_disk = {
        ".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "viewer").rglob("__init__.py")
    }
    declared = set(CONFIG["packages"])
    assert on_disk | {"viewer.shaders", "viewer.assets"} == declared


def _covered(pkg: str, folder: Path) -> list[str]:
    globs = CONFIG["package-data"][pkg]
    return [
        f.relative_to(folder).as_posix()
        for f in sorted(folder.rglob("*"))
        if f.is_file()
        and f.suffix not in (".py", ".pyc")
        and "__pycache__" not in f.parts
        and not any(fnmatch.fnmatch(f.relative_to(folder).as_posix(), g) for g in globs)
    ]


def test_every_shader_and_asset_file_is_declared_package_data():
    for pkg, folder in (("viewer.shaders", "shaders"), ("viewer.assets", "assets")):
        assert CONFIG["package-dir"][pkg] == folder and pkg in CONFIG["packages"]
        assert _covered(pkg, ROOT / folder) == [], folder


def test_the_bench_yardsticks_ship_as_data():
    globs = CONFIG["package-data"]["viewer.checking"]
    for f in sorted((ROOT / "viewer" / "checking" / "yardsticks").glob("*.py")):
        assert any(fnmatch.fnmatch(f"yardsticks/{f.name}", g) for g in globs), f.name
