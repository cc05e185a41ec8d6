"""Every GLSL file issue #26 added or extended compiles as GLSL ES 3.00 (WebGL2's language)
in Mesa's GLES 3 context: the scalar field (field.glsl, in the Gouraud and Phong programs
with HAS_FIELD, its log scale and bands, opaque and as a transparent layer, and flat's
vertex stage), the figures' program (text.vert, text.frag) and depth peeling's passes
(peel.vert, peel.frag), and glTF BLEND's COLOR_0 alpha (NODE_ALPHA: Gouraud and Phong
layers with node colours, with and without the texel's alpha, their MASK programs, and
flat's vertex stage). The
sources are the programs' own: plan.py's defines for each case,
expanded by programs.py with es=True, the route viewer/surfaces/webpage.py takes. The
compile runs in a child process (tests/gles_compile.py): a GLES context made current in
pytest's process would take the thread from the renderer's. Flat's geometry stage is not
ES and not new (its field lines sit in an existing stage): only its vertex stage is checked.
"""

from __future__ import annotations

import ctypes.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from viewer.rendering.plan import figures_key, mesh_plan, transparent_plan
from viewer.rendering.programs import PROGRAM_STAGES, STAGE_SUFFIX, ProgramKey, expand
from viewer.scene.spec import Light, Material

LIGHTS = (Light("directional", (0.0, 0.0, -1.0)), Light("point", (1.0, 2.0, 3.0)))


def _needs_gles() -> None:
    if ctypes.util.find_library("GLESv2") is None:
        msg = "the GLSL ES check needs libGLESv2 (apt-get install libgles2)"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(msg)
        pytest.skip(msg)


def _compile(items: list[list[str]]) -> dict[str, list]:
    script = Path(__file__).with_name("gles_compile.py")
    r = subprocess.run(
        [sys.executable, str(script)], input=json.dumps(items), capture_output=True,
        text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout)


def _stages(label: str, key: ProgramKey, skip: tuple[str, ...] = ()) -> list[list[str]]:
    """[name, stage, ES source] for each of `key`'s stages (as programs.py expands them)."""
    out = []
    for stage, src in key.sources(es=True).items():
        if stage in skip:
            continue
        assert src.text.startswith("#version 300 es\n")
        out.append([f"{label} {STAGE_SUFFIX[stage]}", STAGE_SUFFIX[stage], src.text])
    return out


def _field_keys() -> list[tuple[str, ProgramKey]]:
    keys = []
    for method in ("gouraud", "phong"):
        for log, bands in ((False, False), (True, False), (False, True), (True, True)):
            for srgb in (False, True):
                p = mesh_plan(
                    method, Material(), LIGHTS, (0.1, 0.1, 0.1), has_node_colors=False,
                    orthographic=False, srgb=srgb, field=(log, bands),
                )  # fmt: skip
                assert ("HAS_FIELD", "") in p.key.defines
                name = f"{method} field log={log} bands={bands} srgb={srgb}"
                keys.append((name, p.key))
                if srgb:  # a transparent layer drops the encoding (composited after)
                    keys.append((name + " transparent", transparent_plan(p, False).key))
    return keys


def _node_alpha_keys() -> list[tuple[str, ProgramKey]]:
    """NODE_ALPHA's layers (a_alpha, v_alpha into output_frag.glsl), alone and beside
    ALPHA_TEXTURE, and its MASK programs (opaque, the cutoff test on it)."""
    keys = []
    for method in ("gouraud", "phong"):
        for textured in (False, True):
            p = mesh_plan(
                method, Material(), LIGHTS, (0.1, 0.1, 0.1), has_node_colors=True,
                orthographic=False, srgb=True, has_texture=textured,
            )  # fmt: skip
            t = transparent_plan(p, textured, True)
            assert ("NODE_ALPHA", "") in t.key.defines and "a_alpha" in t.attributes
            assert (("ALPHA_TEXTURE", "") in t.key.defines) == textured
            keys.append((f"{method} node alpha textured={textured}", t.key))
            m = mesh_plan(
                method, Material(), LIGHTS, (0.1, 0.1, 0.1), has_node_colors=True,
                orthographic=False, srgb=True, has_texture=textured, alpha_mask=textured,
                node_mask=True,
            )  # fmt: skip
            assert {("NODE_ALPHA", ""), ("ALPHA_MASK", "")} <= set(m.key.defines)
            keys.append((f"{method} node mask textured={textured}", m.key))
    return keys


@pytest.mark.gpu
def test_every_new_glsl_of_issue_26_compiles_as_glsl_es_300():
    """Each program compiles (its log shown where not); a sampler1D and a geometry stage's
    source do not, so the check can fail."""
    _needs_gles()
    items: list[list[str]] = []
    for name, key in _field_keys():
        items += _stages(name, key)
    flat = mesh_plan(
        "flat", Material(), LIGHTS, (0.1, 0.1, 0.1), has_node_colors=False,
        orthographic=False, field=(False, False),
    )  # fmt: skip
    assert PROGRAM_STAGES["flat"][1] == "geometry_shader"
    items += _stages("flat field", flat.key, skip=("geometry_shader", "fragment_shader"))
    for name, key in _node_alpha_keys():
        items += _stages(name, key)
    flat_alpha = mesh_plan(
        "flat", Material(), LIGHTS, (0.1, 0.1, 0.1), has_node_colors=True, orthographic=False,
    )  # fmt: skip
    flat_alpha = transparent_plan(flat_alpha, False, True)
    items += _stages("flat node alpha", flat_alpha.key, skip=("geometry_shader", "fragment_shader"))
    for srgb in (False, True):
        items += _stages(f"figures srgb={srgb}", figures_key(srgb))
    for label, defines in (
        ("peel composite", (("PEEL_COMPOSITE", ""),)),
        ("peel final", ()),
        ("peel final srgb", (("OUTPUT_SRGB", ""),)),
    ):
        items += _stages(label, ProgramKey("peel", defines))
    n_good = len(items)
    assert n_good == 16 * 2 + 8 * 2 + 1 + 8 * 2 + 1 + 2 * 2 + 3 * 2  # every case, each stage
    geom = expand("flat.geom", flat.key.defines, es=True).text
    items += [
        ["sampler1D", "frag", "#version 300 es\nuniform sampler1D s;\nvoid main() {}\n"],
        ["flat geom as a fragment stage", "frag", geom],
    ]
    got = _compile(items)
    bad = {name: got[name][1] for name, _, _ in items[:n_good] if not got[name][0]}
    assert not bad, bad
    assert not got["sampler1D"][0]
    assert not got["flat geom as a fragment stage"][0]
