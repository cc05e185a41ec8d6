"""The package's folders are the pipeline's layers, and imports flow one way: a module
imports from its own layer and those below it, never above (docs/layout.md). Every import
is read from the source, those inside functions and under TYPE_CHECKING included.

Beside the layers, the sizes a reader can hold in mind (no module over MAX_MODULE_LINES, no
class over MAX_CLASS_LINES), no import cycle between modules (imports inside functions count,
those under `if TYPE_CHECKING:` run nothing and do not), and a file's stamp read in one module
(viewer/files.py). Each check is a function over a folder, run on the package and on a small
package the test writes, so a check that cannot fail is seen failing."""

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

# Issue 25: what a newcomer can read in a sitting.
MAX_MODULE_LINES = 700
MAX_CLASS_LINES = 450
# os.stat's fields that make a file's stamp; viewer.files.stamp is their one reader.
STAMP_FIELDS = frozenset({"st_mtime_ns", "st_ino"})
STAMP_HOME = "viewer.files"


def layer(module: str) -> int | None:
    best, where = -1, None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, where = len(p), i
    return where


def modules(root: Path = ROOT, package: str = "viewer") -> dict[str, Path]:
    """Every module of the package under root, by dotted name."""
    out = {}
    for f in sorted((root / package).rglob("*.py")):
        parts = f.relative_to(root).with_suffix("").parts
        if "yardsticks" in parts:  # scripts the bench runs as files, not modules
            continue
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def _is_type_checking(test: ast.expr) -> bool:
    """`if TYPE_CHECKING:` or `if typing.TYPE_CHECKING:`: a block that runs nothing."""
    if isinstance(test, ast.Name):
        return test.id == "TYPE_CHECKING"
    return isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"


def _import_nodes(tree: ast.AST, type_checking: bool) -> list[ast.Import | ast.ImportFrom]:
    """Every import statement, in functions too; without type_checking, none under
    `if TYPE_CHECKING:` (its else branch still runs, so it still counts)."""
    found: list[ast.Import | ast.ImportFrom] = []
    todo = [tree]
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        if not type_checking and isinstance(node, ast.If) and _is_type_checking(node.test):
            todo.extend(node.orelse)
            continue
        todo.extend(ast.iter_child_nodes(node))
    return sorted(found, key=lambda n: (n.lineno, n.col_offset))


def imports(
    module: str,
    path: Path,
    known: dict[str, Path] | None = None,
    type_checking: bool = True,
    package_name: str = "viewer",
) -> list[tuple[int, str]]:
    """(line, module imported) for every import of the package, relative ones resolved.
    known: the package's modules (a `from pkg import name` names a submodule when one is
    called so); type_checking=False leaves out the imports under `if TYPE_CHECKING:`."""
    known = MODULES if known is None else known
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in _import_nodes(ast.parse(path.read_text(encoding="utf-8")), type_checking):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        else:
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:  # `from viewer import scene` names a submodule
                sub = f"{base}.{a.name}"
                found.append((node.lineno, sub if sub in known else base))
    return [(n, m) for n, m in found if m == package_name or m.startswith(package_name + ".")]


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


# --- sizes ------------------------------------------------------------------------------


def long_modules(found: dict[str, Path], root: Path, limit: int) -> list[str]:
    """'path: N lines (over limit)' for each module longer than limit, longest first."""
    sizes = [(len(p.read_text(encoding="utf-8").splitlines()), m, p) for m, p in found.items()]
    return [
        f"{p.relative_to(root)}: {n} lines (over {limit})"
        for n, m, p in sorted(sizes, key=lambda s: (-s[0], s[1]))
        if n > limit
    ]


def long_classes(found: dict[str, Path], root: Path, limit: int) -> list[str]:
    """'path:line: class Name: N lines (over limit)' for each class (nested ones too) whose
    statement, decorators included, spans more than limit lines."""
    out = []
    for _, p in sorted(found.items()):
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef):
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                n = node.end_lineno - first + 1
                if n > limit:
                    out.append(
                        f"{p.relative_to(root)}:{node.lineno}: class {node.name}: "
                        f"{n} lines (over {limit})"
                    )
    return out


def none_left(found: list[str], what: str) -> None:
    """Fail naming every offender, one a line (pytest's diff would show only the first)."""
    assert not found, f"{len(found)} {what}:\n" + "\n".join(found)


def test_no_module_is_over_the_line_limit():
    none_left(long_modules(MODULES, ROOT, MAX_MODULE_LINES), "modules too long")


def test_no_class_is_over_the_line_limit():
    none_left(long_classes(MODULES, ROOT, MAX_CLASS_LINES), "classes too long")


def test_the_size_checks_see_a_long_module_and_class(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "short.py").write_text("class A:\n    x = 1\n")
    body = "".join(f"    x{i} = {i}\n" for i in range(8))
    (pkg / "long.py").write_text(f"@decorate\nclass Big:\n{body}\n\nclass Small:\n    y = 1\n")
    found = modules(tmp_path, "pkg")
    assert long_modules(found, tmp_path, 10) == ["pkg/long.py: 14 lines (over 10)"]
    assert long_modules(found, tmp_path, 14) == []
    assert long_classes(found, tmp_path, 8) == ["pkg/long.py:2: class Big: 10 lines (over 8)"]
    assert long_classes(found, tmp_path, 10) == []


# --- import cycles ----------------------------------------------------------------------


def import_graph(found: dict[str, Path], package_name: str = "viewer") -> dict[str, dict[str, int]]:
    """module -> {module it imports at run time: first line}, between the package's modules
    only (an import of a package's name is an edge to its __init__)."""
    graph: dict[str, dict[str, int]] = {m: {} for m in found}
    for m, p in found.items():
        for line, target in imports(m, p, found, type_checking=False, package_name=package_name):
            if target in found and target != m:
                graph[m].setdefault(target, line)
    return graph


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm,
    iterative), each sorted, the list sorted: every set of modules that import each other."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return sorted(out)


def describe_cycle(
    component: list[str], graph: dict[str, dict[str, int]], found: dict[str, Path], root: Path
) -> str:
    """One line: the modules of the cycle and each import that closes it, path:line."""
    inside = set(component)
    edges = [
        f"{found[m].relative_to(root)}:{line} imports {t}"
        for m in component
        for t, line in sorted(graph[m].items())
        if t in inside
    ]
    return " <-> ".join(component) + " (" + "; ".join(edges) + ")"


def import_cycles(found: dict[str, Path], root: Path, package_name: str = "viewer") -> list[str]:
    graph = import_graph(found, package_name)
    return [describe_cycle(c, graph, found, root) for c in cycles(graph)]


def test_no_import_cycle_between_modules():
    none_left(import_cycles(MODULES, ROOT), "import cycles")


def test_the_cycle_check_sees_a_cycle(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    files = {
        "__init__.py": "",
        "a.py": "from pkg import b\n",
        "b.py": "def f():\n    from pkg.sub import c\n",  # in a function: counts
        "sub/__init__.py": "",
        "sub/c.py": "from .. import a\n",  # relative, closes a -> b -> c -> a
        "d.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import e\n",
        "e.py": "import pkg.d\n",  # d imports e only for the type checker: no cycle
        "f.py": "import typing\nif typing.TYPE_CHECKING:\n    pass\nelse:\n    import pkg.g\n",
        "g.py": "from pkg.f import x\n",  # the else branch runs: a cycle
        "h.py": "from pkg import h\n",  # a module naming itself is no cycle between modules
    }
    for name, text in files.items():
        (pkg / name).write_text(text)
    found = modules(tmp_path, "pkg")
    assert import_cycles(found, tmp_path, "pkg") == [
        "pkg.a <-> pkg.b <-> pkg.sub.c (pkg/a.py:1 imports pkg.b; "
        "pkg/b.py:2 imports pkg.sub.c; pkg/sub/c.py:1 imports pkg.a)",
        "pkg.f <-> pkg.g (pkg/f.py:5 imports pkg.g; pkg/g.py:1 imports pkg.f)",
    ]
    (pkg / "b.py").write_text("")
    (pkg / "g.py").write_text("")
    assert import_cycles(found, tmp_path, "pkg") == []


# --- file stamps ------------------------------------------------------------------------


def stamp_reads(found: dict[str, Path], root: Path, home: str) -> list[str]:
    """'path:line: reads st_x' for each read of a stamp field (an attribute, or a string
    as getattr takes it) outside the home module."""
    out = []
    for m, p in sorted(found.items()):
        if m == home:
            continue
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            name = None
            if isinstance(node, ast.Attribute) and node.attr in STAMP_FIELDS:
                name = node.attr
            elif isinstance(node, ast.Constant) and node.value in STAMP_FIELDS:
                name = node.value
            if name:
                out.append(f"{p.relative_to(root)}:{node.lineno}: reads {name}")
    return sorted(set(out), key=lambda s: (s.split(":")[0], int(s.split(":")[1])))


def test_file_stamps_are_read_only_in_files():
    none_left(stamp_reads(MODULES, ROOT, STAMP_HOME), f"stamp reads outside {STAMP_HOME}")


def test_the_stamp_check_sees_a_stamp_read(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "files.py").write_text("import os\nst = os.stat('x')\nk = st.st_mtime_ns, st.st_ino\n")
    (pkg / "other.py").write_text(
        "import os\nsize = os.stat('x').st_size\nk = os.stat('x').st_mtime_ns\n"
        "i = getattr(os.stat('x'), 'st_ino')\n"
    )
    found = modules(tmp_path, "pkg")
    assert stamp_reads(found, tmp_path, "pkg.files") == [
        "pkg/other.py:3: reads st_mtime_ns",
        "pkg/other.py:4: reads st_ino",
    ]
    (pkg / "other.py").write_text("import os\nsize = os.stat('x').st_size\n")
    assert stamp_reads(found, tmp_path, "pkg.files") == []
