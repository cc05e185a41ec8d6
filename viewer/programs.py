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


# Driver log lines that name a line of the source string: Mesa "0:84(15): error: ...",
# NVIDIA "0(84) : error C1008: ...", AMD and others "ERROR: 0:84: ...".
_ERR_LINE = (re.compile(r"^0:(\d+)\((\d+)\):\s*(.*)$"),
             re.compile(r"^0\((\d+)\)()\s*:\s*(.*)$"),
             re.compile(r"^(?:ERROR|WARNING):\s*0:(\d+)():\s*(.*)$"))


def translate_log(log: str, sources: dict[str, Source]) -> list[str]:
    """The driver's log with each expanded line number replaced by shaders/FILE:LINE.

    moderngl prints a headline, then per failing stage its name underlined with '=', then the
    driver's lines; a line that names no source line is kept as it is.
    """
    out: list[str] = []
    stage = None
    for raw in log.splitlines():
        line = raw.strip()
        if line in sources:
            stage = line
            continue
        if not line or set(line) == {"="} or line.startswith(("GLSL Compiler", "GLSL Linker")):
            continue
        for pattern in _ERR_LINE:
            m = pattern.match(line)
            if m and stage is not None:
                f, ln = sources[stage].locate(int(m.group(1)))
                col = f":{m.group(2)}" if m.group(2) else ""
                where = f"shaders/{f}:{ln}{col}" if not f.startswith("<") else f"{f}:{ln}"
                line = f"{where}: {m.group(3)} ({stage.replace('_', ' ')})"
                break
        out.append(line)
    return out


@dataclass(frozen=True)
class ProgramKey:
    method: str  # flat | gouraud | phong | lines
    defines: tuple[tuple[str, str], ...]

    def sources(self) -> dict[str, Source]:
        return {stage: expand(f"{self.method}.{STAGES[stage]}", self.defines)
                for stage in PROGRAM_STAGES[self.method]}


class ProgramCache:
    """Compiles each (method, defines) once per context and counts compilations.

    `compiled` lists the keys in the order they were compiled: a key appears at most once,
    which is what the tests and `--explain` check.
    """

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self._programs: dict[ProgramKey, object] = {}
        self.compiled: list[ProgramKey] = []

    def __contains__(self, key: ProgramKey) -> bool:
        return key in self._programs

    def peek(self, key: ProgramKey):
        """The compiled program for `key`, or None (never compiles)."""
        return self._programs.get(key)

    def get(self, key: ProgramKey):
        prog = self._programs.get(key)
        if prog is None:
            srcs = key.sources()
            try:
                prog = self.ctx.program(**{k: s.text for k, s in srcs.items()})
            except Exception as e:  # moderngl raises a plain Error with the driver's log
                lines = translate_log(str(e), srcs) or [str(e).strip() or type(e).__name__]
                head = "link" if "Linker" in str(e) else "compile"
                raise ViewerError(f"GLSL {head} error in the {key.method} program: "
                                  + "; ".join(lines[:3])) from None
            self._programs[key] = prog
            self.compiled.append(key)
        return prog

    def warm(self, vao) -> bool:
        """Make the driver finish compiling `vao`'s program now, not during the first frame.

        Mesa's llvmpipe (and other drivers) generate machine code at the first draw with a
        program; one draw of one cell under an empty scissor box pays that cost here, so the
        compile timing is the whole compile and the draw timing is drawing only. It touches
        no pixel. Returns False when this vertex array was warmed already.
        """
        if getattr(vao, "extra", None) == "warm":
            return False
        import moderngl

        ctx = self.ctx
        old = ctx.scissor
        ctx.scissor = (0, 0, 0, 0)
        try:
            vao.render(moderngl.TRIANGLES, vertices=3)
            ctx.finish()
        finally:
            ctx.scissor = old
        vao.extra = "warm"
        return True

    def __len__(self) -> int:
        return len(self._programs)
