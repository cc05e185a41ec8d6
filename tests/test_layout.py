"""The package's folders are the pipeline's layers, and imports flow one way: a module
imports from its own layer and those below it, never above (docs/layout.md). Every import
is read from the source, those inside functions and under TYPE_CHECKING included."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from datapaths import ROOT

# Lowest first. A module of viewer/ outside every entry is an error: place it in a layer.
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("errors, files, jobs", ("viewer.errors", "viewer.files", "viewer.jobs")),
    ("scene", ("viewer.scene",)),
    ("geometry", ("viewer.geometry",)),
    ("rendering", ("viewer.rendering",)),
    ("surfaces", ("viewer.surfaces",)),
    ("checking", ("viewer.checking",)),
    (
        "front door",
        (
            "viewer",
            "viewer.api",
            "viewer.cli",
            "viewer.shot",
            "viewer.batch",
            "viewer.__main__",
            "viewer.snapshots",
            "viewer.animation",
        ),
    ),
]
DATA = ("viewer.shaders", "viewer.assets")  # data packages: any layer may read them


def layer(module: str) -> int | None:
    best, where = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, where = len(p), i
    return where


def modules() -> dict[str, Path]:
    out = {}
    for f in sorted((ROOT / "viewer").rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        if "yardsticks" in parts:  # scripts the bench runs as files, not modules
            continue
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def imports(module: str, path: Path) -> list[tuple[int, str]]:
    """(line, module imported) for every viewer import, relative ones resolved."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:  # `from viewer import scene` names a submodule
                sub = f"{base}.{a.name}"
                found.append((node.lineno, sub if sub in MODULES else base))
    return [(n, m) for n, m in found if m == "viewer" or m.startswith("viewer.")]


MODULES = modules()


def test_every_module_has_a_layer():
    assert [
        m for m in MODULES if m not in DATA and not m.startswith(DATA) and layer(m) is None
    ] == []


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_flow_down(module):
    if module.startswith(DATA):
        return
    mine = layer(module)
    up = [
        f"{MODULES[module].relative_to(ROOT)}:{line}: {module} ({LAYERS[mine][0]}) imports "
        f"{target} ({LAYERS[layer(target)][0]})"
        for line, target in imports(module, MODULES[module])
        if not target.startswith(DATA) and layer(target) is not None and layer(target) > mine
    ]
    assert up == []


def test_the_checker_sees_an_upward_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from viewer.surfaces import window\n")
    assert imports("viewer.geometry.bad", bad) == [(2, "viewer.surfaces.window")]
    assert layer("viewer.surfaces.window") > layer("viewer.geometry.bad")
