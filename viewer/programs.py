"""Shader programs: GLSL from shaders/, specialised by #defines chosen from the scene.

A program's key is its method plus its defines; each key is compiled at most once per
context. Includes are expanded here (each file once), defines go right after #version, and
a map from expanded lines back to (file, line) turns driver errors into true locations.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

from .errors import ViewerError

GLSL_VERSION = "#version 330 core"
STAGES = {"vertex_shader": "vert", "geometry_shader": "geom", "fragment_shader": "frag"}
PROGRAM_STAGES = {
    "flat": ("vertex_shader", "geometry_shader", "fragment_shader"),
    "gouraud": ("vertex_shader", "fragment_shader"),
    "phong": ("vertex_shader", "fragment_shader"),
    "lines": ("vertex_shader", "fragment_shader"),
}
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')


@lru_cache(maxsize=None)
def read_shader(name: str) -> str:
    try:
        return files("viewer.shaders").joinpath(name).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ViewerError(f"shaders/{name}: shader file missing from the installation") from None


@dataclass(frozen=True)
class Source:
    text: str
    line_map: tuple[tuple[str, int], ...]  # expanded line i (1-based: index i-1) -> (file, line)

    def locate(self, line: int) -> tuple[str, int]:
        if 1 <= line <= len(self.line_map):
            return self.line_map[line - 1]
        return ("?", line)


def expand(name: str, defines: tuple[tuple[str, str], ...]) -> Source:
    """#version, then the defines, then the file with its includes expanded (each once)."""
    lines: list[str] = [GLSL_VERSION]
    origin: list[tuple[str, int]] = [("<prefix>", 1)]
    for k, v in defines:
        lines.append(f"#define {k} {v}".rstrip())
        origin.append(("<defines>", len(origin)))
    seen: set[str] = set()

    def add(fname: str) -> None:
        if fname in seen:
            return
        seen.add(fname)
        for i, line in enumerate(read_shader(fname).splitlines(), start=1):
            m = _INCLUDE.match(line)
            if m:
                add(m.group(1))
            else:
                lines.append(line)
                origin.append((fname, i))

    add(name)
    return Source("\n".join(lines) + "\n", tuple(origin))


# Mesa prints "0:12(5): error: ..."; others "ERROR: 0:12: ..." or "0(12) : error".
_ERR_LINE = re.compile(r"(?:^|\s)0[:(](\d+)[)]?[:(]")


def _translate(log: str, src: Source) -> str:
    out = []
    for line in log.strip().splitlines():
        m = _ERR_LINE.search(line)
        if m:
            f, ln = src.locate(int(m.group(1)))
            line = f"shaders/{f}:{ln}: {line.strip()}"
        out.append(line)
    return "; ".join(out[:3])


@dataclass(frozen=True)
class ProgramKey:
    method: str  # flat | gouraud | phong | lines
    defines: tuple[tuple[str, str], ...]

    def sources(self) -> dict[str, Source]:
        return {stage: expand(f"{self.method}.{STAGES[stage]}", self.defines)
                for stage in PROGRAM_STAGES[self.method]}


class ProgramCache:
    """Compiles each (method, defines) once per context and counts compilations."""

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self._programs: dict[ProgramKey, object] = {}
        self.compiled: list[ProgramKey] = []

    def get(self, key: ProgramKey):
        prog = self._programs.get(key)
        if prog is None:
            srcs = key.sources()
            try:
                prog = self.ctx.program(**{k: s.text for k, s in srcs.items()})
            except Exception as e:  # moderngl raises a plain Error with the driver's log
                msg = str(e)
                stage = next((s for s in srcs if s.split("_")[0] in msg.lower()), None)
                detail = _translate(msg, srcs[stage]) if stage else msg.strip().splitlines()[-1]
                raise ViewerError(f"GLSL compile error in {key.method} program: {detail}") from None
            self._programs[key] = prog
            self.compiled.append(key)
        return prog

    def __len__(self) -> int:
        return len(self._programs)
