"""Shader programs: GLSL from shaders/, specialised by #defines chosen from the scene.

A program's key is its method plus its defines; each key is compiled at most once per
context. Includes are expanded here (each file once), defines go right after #version, and
a map from expanded lines back to (file, line) turns driver errors into true locations.

Values (material, lights) are uniforms, so changing one never recompiles. A key may also
carry `constants`: the same program with the scene's values compiled in, which the renderer
uses once a program has been drawn again with unchanged values (see Renderer.freeze_after).
llvmpipe folds them: a Phong frame at 1,280 cells and 1920x1080 drops from about 20 to 15 ms.
"""

from __future__ import annotations

import math
import re
from collections import OrderedDict
from collections.abc import Callable, Collection
from dataclasses import dataclass, replace
from functools import cache
from typing import TYPE_CHECKING, cast

import numpy as np

from viewer.errors import ViewerError
from viewer.files import installed

if TYPE_CHECKING:
    import moderngl

GLSL_VERSION = "#version 330 core"
# The browser's target (WebGL2): GLSL ES 3.00 with every type at high precision, the same
# files and defines (viewer/surfaces/webpage.py); its flat route has no geometry stage.
GLSL_ES_VERSION = "#version 300 es"
ES_PRECISION = ("precision highp float;", "precision highp int;", "precision highp sampler2D;")
STAGE_SUFFIX = {"vertex_shader": "vert", "geometry_shader": "geom", "fragment_shader": "frag"}
PROGRAM_STAGES = {
    "flat": ("vertex_shader", "geometry_shader", "fragment_shader"),
    # flat without a geometry stage (WebGL2): per-cell attributes, `flat` interpolation
    "flat_cells": ("vertex_shader", "fragment_shader"),
    "gouraud": ("vertex_shader", "fragment_shader"),
    "phong": ("vertex_shader", "fragment_shader"),
    "lines": ("vertex_shader", "fragment_shader"),
    "marks": ("vertex_shader", "fragment_shader"),  # point clouds and polylines
    "passes": ("vertex_shader", "geometry_shader", "fragment_shader"),  # depth, normals, mask
    "text": ("vertex_shader", "fragment_shader"),  # figures: text, lines, the scalar bar
    "peel": ("vertex_shader", "fragment_shader"),  # depth peeling's full-screen passes
}
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$')
# The uniforms that carry the scene's values (material, lights, the scene's extent), not the
# camera's: these may be compiled in as constants. Each is declared on a line of its own.
VALUE_UNIFORMS = (
    "u_base",
    "u_ka_Ia",
    "u_n",
    "u_dir_L",
    "u_dir_diffuse",
    "u_dir_specular",
    "u_point_pos",
    "u_point_diffuse",
    "u_point_specular",
    "u_tiny2",
)
FROZEN_LIMIT = 8  # programs with compiled-in values kept per context (least recently used go)


@cache
def read_shader(name: str) -> str:
    try:
        return installed("viewer.shaders", name).read_text(encoding="utf-8")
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


def expand(name: str, defines: tuple[tuple[str, str], ...], es: bool = False) -> Source:
    """#version, then the defines, then the file with its includes expanded (each once).
    `es`: for GLSL ES 3.00 (WebGL2): its version line, the precision statements after the
    defines."""
    lines: list[str] = [GLSL_ES_VERSION if es else GLSL_VERSION]
    origin: list[tuple[str, int]] = [("<prefix>", 1)]
    for k, v in defines:
        lines.append(f"#define {k} {v}".rstrip())
        origin.append(("<defines>", len(origin)))
    if es:
        lines.extend(ES_PRECISION)
        origin.extend(("<prefix>", len(origin) + i) for i in range(len(ES_PRECISION)))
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
_ERR_LINE = (
    re.compile(r"^0:(\d+)\((\d+)\):\s*(.*)$"),
    re.compile(r"^0\((\d+)\)()\s*:\s*(.*)$"),
    re.compile(r"^(?:ERROR|WARNING):\s*0:(\d+)():\s*(.*)$"),
)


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


def glsl_float(x: float) -> str:
    """The float32 nearest `x` as a GLSL literal that the compiler reads back exactly.

    It is the float32's exact value as a 17-significant-digit double, so the driver's
    decimal-to-double and double-to-float steps are both exact (no double rounding)."""
    v = float(np.float32(x))
    if not math.isfinite(v):
        raise ValueError(f"not a finite float32: {x!r}")
    return repr(v)


UniformValue = float | tuple[float, ...] | bytes  # a value uniform's value, as written


def glsl_value(v: UniformValue) -> str:
    """A uniform's value (float, 3-tuple, or float32 bytes of vec3s) as GLSL constructors:
    'vec3(a, b, c)', or for arrays the comma list of the elements' constructors."""
    if isinstance(v, bytes):
        a = np.frombuffer(v, np.float32).reshape(-1, 3)
        return ", ".join("vec3(" + ", ".join(glsl_float(x) for x in row) + ")" for row in a)
    if isinstance(v, tuple):
        return "vec3(" + ", ".join(glsl_float(x) for x in v) + ")"
    return glsl_float(v)


def _declaration(name: str) -> re.Pattern:
    return re.compile(
        rf"^(\s*)uniform\s+(\w+)\s+{name}\s*(\[\s*(\w+)\s*\])?\s*;(.*)$", re.MULTILINE
    )


def freeze(text: str, constants: tuple[tuple[str, str], ...]) -> tuple[str, set[str]]:
    """Replace each named uniform's declaration by a constant of the same name and value
    (one line for one: the line map stays right). Returns the text and the names found."""
    found = set()
    for name, value in constants:

        def const(m: re.Match, name: str = name, value: str = value) -> str:
            indent, typ, array, size, rest = m.groups()
            init = f"{typ}[{size}]({value})" if array else value
            return f"{indent}const {typ} {name}{array or ''} = {init};{rest}"

        text, n = _declaration(name).subn(const, text)
        if n:
            found.add(name)
    return text, found


@dataclass(frozen=True)
class ProgramKey:
    method: str  # flat | gouraud | phong | lines
    defines: tuple[tuple[str, str], ...]
    # (uniform, GLSL value) compiled in as constants; () for the program with uniforms only
    constants: tuple[tuple[str, str], ...] = ()

    def sources(self, es: bool = False) -> dict[str, Source]:
        out: dict[str, Source] = {}
        found: set[str] = set()
        for stage in PROGRAM_STAGES[self.method]:
            src = expand(f"{self.method}.{STAGE_SUFFIX[stage]}", self.defines, es)
            if self.constants:
                text, names = freeze(src.text, self.constants)
                src, found = Source(text, src.line_map), found | names
            out[stage] = src
        missing = {name for name, _ in self.constants} - found
        if missing:
            raise ValueError(f"no uniform declaration to freeze: {', '.join(sorted(missing))}")
        return out

    def frozen(self, items: tuple[tuple[str, object], ...]) -> ProgramKey:
        """This key with the given (uniform, value) pairs (from value_items) compiled in."""
        # items hold VALUE_UNIFORMS only: floats, vec3 tuples or float32 vec3 bytes
        glsl = tuple((name, glsl_value(cast(UniformValue, v))) for name, v in items)
        return replace(self, constants=glsl)


def value_items(
    values: dict[str, object], active: Collection[str]
) -> tuple[tuple[str, object], ...]:
    """The (name, value) pairs of the value uniforms a program keeps (`active`), in a fixed
    order: what freezing compiles in, and what must stay unchanged for it to."""
    return tuple(
        (name, values[name]) for name in VALUE_UNIFORMS if name in values and name in active
    )


class ProgramCache:
    """Compiles each (method, defines) once per context and counts compilations.

    `compiled` lists the keys in the order they were compiled: a key appears at most once,
    which is what the tests and `--explain` check. Keys with compiled-in values are listed
    in `frozen_compiled` instead, and only the FROZEN_LIMIT most recently used are kept:
    each set of values is one more program, so they must not accumulate.
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._programs: dict[ProgramKey, moderngl.Program] = {}
        self._frozen: OrderedDict[ProgramKey, moderngl.Program] = OrderedDict()
        self.compiled: list[ProgramKey] = []
        self.frozen_compiled: list[ProgramKey] = []
        # called with a frozen key whose program was released
        self.on_evict: Callable[[ProgramKey], object] | None = None

    def __contains__(self, key: ProgramKey) -> bool:
        return key in self._programs or key in self._frozen

    def peek(self, key: ProgramKey) -> moderngl.Program | None:
        """The compiled program for `key`, or None (never compiles)."""
        return self._frozen.get(key) if key.constants else self._programs.get(key)

    def get(self, key: ProgramKey) -> moderngl.Program:
        if key.constants:
            prog = self._frozen.get(key)
            if prog is not None:
                self._frozen.move_to_end(key)
                return prog
        else:
            prog = self._programs.get(key)
            if prog is not None:
                return prog
        srcs = key.sources()
        try:
            # moderngl's stub types each stage keyword apart; srcs holds only stage names
            prog = self.ctx.program(**{k: s.text for k, s in srcs.items()})  # type: ignore[arg-type]
        except Exception as e:  # moderngl raises a plain Error with the driver's log
            lines = translate_log(str(e), srcs) or [str(e).strip() or type(e).__name__]
            head = "link" if "Linker" in str(e) else "compile"
            raise ViewerError(
                f"GLSL {head} error in the {key.method} program: " + "; ".join(lines[:3])
            ) from None
        if key.constants:
            self._frozen[key] = prog
            self.frozen_compiled.append(key)
            while len(self._frozen) > FROZEN_LIMIT:
                old, old_prog = self._frozen.popitem(last=False)
                if self.on_evict is not None:
                    self.on_evict(old)
                old_prog.release()
        else:
            self._programs[key] = prog
            self.compiled.append(key)
        return prog

    def warm(self, vao: moderngl.VertexArray, kind: str = "cells") -> bool:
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
            mode, n = {"points": (moderngl.POINTS, 1), "lines": (moderngl.LINES, 2)}.get(
                kind, (moderngl.TRIANGLES, 3)
            )
            vao.render(mode, vertices=n)
            ctx.finish()
        finally:
            ctx.scissor = old
        vao.extra = "warm"
        return True

    def __len__(self) -> int:
        return len(self._programs)
