"""Programs: expanded GLSL text (no GPU), compile errors, and specialised == general pixels.

The text tests run the expanded source through a small C-preprocessor evaluator written
here, so they check the code the driver actually compiles, not the shader files.
"""

from __future__ import annotations

import dataclasses
import re
import uuid

import numpy as np
import pytest
from datapaths import MESHES

from viewer.errors import ViewerError
from viewer.rendering import programs
from viewer.rendering.frame import resolve_frame
from viewer.rendering.materials import part_material
from viewer.rendering.plan import MeshPlan, Terms, mesh_plan
from viewer.rendering.programs import PROGRAM_STAGES, ProgramCache, ProgramKey, read_shader
from viewer.rendering.renderer import DrawItem
from viewer.rendering.uniforms import uniform_values
from viewer.scene import spec as sc
from viewer.scene.spec import Light, Material

# --------------------------------------------------------------------------- a tiny preprocessor


def _eval(expr: str, defs: dict[str, str]) -> bool:
    expr = re.sub(r"defined\s*\(\s*(\w+)\s*\)", lambda m: "1" if m.group(1) in defs else "0", expr)
    expr = re.sub(r"\bdefined\s+(\w+)", lambda m: "1" if m.group(1) in defs else "0", expr)
    expr = re.sub(r"[A-Za-z_]\w*", lambda m: defs.get(m.group(0)) or "0", expr)
    expr = expr.replace("&&", " and ").replace("||", " or ")
    expr = re.sub(r"!(?!=)", " not ", expr)
    return bool(eval(expr, {"__builtins__": {}}))  # digits and operators only


def preprocess(text: str) -> tuple[str, dict[str, str]]:
    """#define / #if / #ifdef / #ifndef / #elif / #else / #endif, as GLSL's preprocessor does."""
    defs: dict[str, str] = {}
    out: list[str] = []
    stack: list[tuple[bool, bool]] = []  # (enclosing block active, a branch was taken)
    active = True
    for line in text.splitlines():
        s = line.split("//")[0].strip()
        if s.startswith("#"):
            d, _, rest = s[1:].strip().partition(" ")
            rest = rest.strip()
            if d in ("if", "ifdef", "ifndef"):
                cond = (
                    rest in defs
                    if d == "ifdef"
                    else rest not in defs
                    if d == "ifndef"
                    else active and _eval(rest, defs)
                )
                stack.append((active, cond))
                active = active and cond
                continue
            if d == "elif":
                parent, taken = stack[-1]
                cond = parent and not taken and _eval(rest, defs)
                stack[-1] = (parent, taken or cond)
                active = parent and cond
                continue
            if d == "else":
                parent, taken = stack[-1]
                active = parent and not taken
                stack[-1] = (parent, True)
                continue
            if d == "endif":
                active = stack.pop()[0]
                continue
            if d == "define":
                if active:
                    name, _, value = rest.partition(" ")
                    defs[name] = value.strip()
                continue
        if active:
            out.append(line.split("//")[0])
    assert not stack, "unbalanced #if/#endif"
    return "\n".join(out), defs


def test_preprocessor_itself():
    src = (
        "#define A\n#define N 2\n#if N > 1 && defined(A)\nyes\n#else\nno\n#endif\n"
        "#ifndef A\nbad\n#elif N == 2\nelif\n#endif\n#if 0\n#if 1\nnested\n#endif\n#endif\n"
    )
    text, defs = preprocess(src)
    assert text.split() == ["yes", "elif"] and defs == {"A": "", "N": "2"}


# --------------------------------------------------------------------------- text tests

# Identifiers that exist only where their feature is compiled in. Products of constants are
# uniforms formed on the CPU: u_base = Ie + ka*Ca*Ia, u_ka_Ia (times node colours),
# u_*_diffuse = Ii*kd*Cd, u_*_specular = Ii*ks*Cs.
FEATURES = {
    "base": {"u_base"},  # emission, or ambient without node colours
    "ambient_colors": {"u_ka_Ia"},
    "power": {"u_n"},  # absent where n = 2^k is done by SPECULAR_SQUARINGS
    "dir": {"u_dir_L"},
    "dir_diffuse": {"u_dir_diffuse"},
    "dir_specular": {"u_dir_specular"},
    "point": {"u_point_pos", "u_tiny2"},
    "point_diffuse": {"u_point_diffuse"},
    "point_specular": {"u_point_specular"},
    "eye": {"u_eye"},
    "to_viewer": {"u_to_viewer"},
    "normals": {"a_normal"},
    "colors": {"a_color"},
}
VOCAB = set().union(*FEATURES.values())
SPECULAR = {"u_dir_specular", "u_point_specular", "u_n"}

DIR = Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
POINT = Light("point", (2.0, 1.0, 3.0), (0.5, 0.5, 0.5))


def active_text(key: ProgramKey) -> dict[str, str]:
    return {stage: preprocess(src.text)[0] for stage, src in key.sources().items()}


def identifiers(key: ProgramKey) -> set[str]:
    words: set[str] = set()
    for text in active_text(key).values():
        words |= set(re.findall(r"[A-Za-z_]\w*", text))
    return words & VOCAB


CASES = [
    # (method, material, lights, node colours, orthographic, expected identifiers)
    ("flat", Material(ks=0.0), (DIR,), False, False, {"u_base", "u_dir_L", "u_dir_diffuse"}),
    (
        "phong",
        Material(),
        (DIR, POINT),
        False,
        False,  # n = 32: squarings, no u_n
        {
            "u_base",
            "u_dir_L",
            "u_dir_diffuse",
            "u_dir_specular",
            "u_point_pos",
            "u_tiny2",
            "u_point_diffuse",
            "u_point_specular",
            "u_eye",
            "a_normal",
        },
    ),
    (
        "phong",
        Material(n=20.0),
        (DIR,),
        False,
        True,  # orthographic: V is constant, no u_eye
        {"u_base", "u_n", "u_dir_L", "u_dir_diffuse", "u_dir_specular", "u_to_viewer", "a_normal"},
    ),
    (
        "gouraud",
        Material(ka=0.0, emission=(0.1, 0.1, 0.1)),
        (POINT,),
        False,
        False,
        {
            "u_base",
            "u_point_pos",
            "u_tiny2",
            "u_point_diffuse",
            "u_point_specular",
            "u_eye",
            "u_to_viewer",
            "a_normal",
        },
    ),
    (
        "gouraud",
        Material(ks=0.0),
        (DIR, DIR),
        True,
        False,
        {"u_ka_Ia", "u_dir_L", "u_dir_diffuse", "a_normal", "a_color"},
    ),
    (
        "flat",
        Material(kd=0.0, n=7.5),
        (POINT,),
        True,
        False,  # colours read by ambient only
        {
            "u_ka_Ia",
            "u_n",
            "u_point_pos",
            "u_tiny2",
            "u_point_specular",
            "u_eye",
            "u_to_viewer",
            "a_color",
        },
    ),
]


@pytest.mark.parametrize("method,material,lights,colors,ortho,expected", CASES)
def test_expanded_source_has_only_the_features_present(
    method, material, lights, colors, ortho, expected
):
    plan = mesh_plan(
        method, material, lights, (1.0, 1.0, 1.0), has_node_colors=colors, orthographic=ortho
    )
    assert identifiers(plan.key) == expected


def test_defines_follow_version_exactly():
    plan = mesh_plan(
        "flat", Material(ks=0.0), (DIR,), (1.0, 1.0, 1.0), has_node_colors=False, orthographic=False
    )
    for src in plan.key.sources().values():
        lines = src.text.splitlines()
        assert lines[0] == "#version 330 core"
        n = len(plan.key.defines)
        assert lines[1 : 1 + n] == [
            "#define SHADING_FLAT",
            "#define HAS_AMBIENT",
            "#define HAS_DIFFUSE",
            "#define NUM_DIR_LIGHTS 1",
            "#define NUM_POINT_LIGHTS 0",
        ]
        # no other #define anywhere: the shader files add none of their own
        assert sum(1 for ln in lines if ln.lstrip().startswith("#define")) == n
        _, defs = preprocess(src.text)
        assert defs == {
            "SHADING_FLAT": "",
            "HAS_AMBIENT": "",
            "HAS_DIFFUSE": "",
            "NUM_DIR_LIGHTS": "1",
            "NUM_POINT_LIGHTS": "0",
        }
        # loops are sized to the lights present: no point-light loop at all
        assert "NUM_POINT_LIGHTS; ++i" not in preprocess(src.text)[0]


def test_loops_sized_to_lights():
    plan = mesh_plan(
        "phong",
        Material(),
        (DIR, DIR, POINT),
        (1.0, 1.0, 1.0),
        has_node_colors=False,
        orthographic=False,
    )
    frag, defs = preprocess(plan.key.sources()["fragment_shader"].text)
    assert (defs["NUM_DIR_LIGHTS"], defs["NUM_POINT_LIGHTS"]) == ("2", "1")
    assert "u_dir_L[NUM_DIR_LIGHTS]" in frag and "u_point_pos[NUM_POINT_LIGHTS]" in frag


MODEL_STAGES = {
    ("flat", "geometry_shader"),
    ("gouraud", "vertex_shader"),
    ("phong", "fragment_shader"),
    ("marks", "vertex_shader"),  # points with normals: once per point (its #ifdef aside)
    ("flat_cells", "vertex_shader"),  # WebGL2's flat: once per cell, its corners agreeing
}


def test_line_map_names_the_true_file_and_line():
    for method in PROGRAM_STAGES:
        key = ProgramKey(method, (("NUM_DIR_LIGHTS", "1"), ("NUM_POINT_LIGHTS", "1")))
        for stage, src in key.sources().items():
            lines = src.text.splitlines()
            assert len(lines) == len(src.line_map)
            files_seen = set()
            for i, text in enumerate(lines, start=1):
                f, ln = src.locate(i)
                if f.startswith("<"):
                    continue
                files_seen.add(f)
                assert read_shader(f).splitlines()[ln - 1] == text, (f, ln)
            assert f"{method}.{programs.STAGE_SUFFIX[stage]}" in files_seen
            # the model is included exactly where each method evaluates it
            assert ("lighting.glsl" in files_seen) == ((method, stage) in MODEL_STAGES)


def test_driver_logs_of_three_vendors_are_translated():
    key = ProgramKey(
        "phong", (("HAS_DIFFUSE", ""), ("NUM_DIR_LIGHTS", "1"), ("NUM_POINT_LIGHTS", "0"))
    )
    srcs = key.sources()
    frag = srcs["fragment_shader"]
    i = next(
        n
        for n, (f, ln) in enumerate(frag.line_map, start=1)
        if f == "lighting.glsl"
        and read_shader(f).splitlines()[ln - 1].strip() == "vec3 I = vec3(0.0);"
    )
    want = f"shaders/lighting.glsl:{frag.locate(i)[1]}"
    for log in (
        f"GLSL Compiler failed\n\nfragment_shader\n===============\n0:{i}(7): error: x",
        f"GLSL Compiler failed\n\nfragment_shader\n===\n0({i}) : error C1008: x",
        f"GLSL Compiler failed\n\nfragment_shader\n===\nERROR: 0:{i}: 'x' : undeclared",
    ):
        lines = programs.translate_log(log, srcs)
        assert len(lines) == 1 and lines[0].startswith(want), lines
        assert lines[0].endswith("(fragment shader)")
    # a define line is named as the n-th added define, not as a line of a shader file
    assert programs.translate_log("fragment_shader\n0:2(1): error: y", srcs)[0].startswith(
        "<defines>:1: error: y"
    )


# --------------------------------------------------------------------------- GPU: compile errors


def test_compile_error_names_file_and_line(renderer, monkeypatch):
    original = read_shader("lighting.glsl").splitlines()
    at = next(i for i, ln in enumerate(original) if "vec3 lit = vec3(0.0);" in ln) + 1
    broken = "\n".join(original[:at] + ["    I += undefined_thing;"] + original[at:])
    real = programs.read_shader
    monkeypatch.setattr(
        programs, "read_shader", lambda name: broken if name == "lighting.glsl" else real(name)
    )
    key = mesh_plan(
        "phong", Material(), (DIR,), (1, 1, 1), has_node_colors=False, orthographic=False
    ).key
    with pytest.raises(ViewerError) as e:
        ProgramCache(renderer.ctx).get(key)
    msg = str(e.value)
    assert f"shaders/lighting.glsl:{at + 1}" in msg, msg  # the inserted line, 1-based
    assert "undefined_thing" in msg and "\n" not in msg


def test_link_or_compile_error_in_an_own_file(renderer, monkeypatch):
    real = programs.read_shader
    monkeypatch.setattr(
        programs,
        "read_shader",
        lambda name: real(name).replace(
            "void main() { write_pixel(f_I); }", "void main() { write_pixel(f_I) }"
        ),
    )
    key = ProgramKey("flat", (("NUM_DIR_LIGHTS", "0"), ("NUM_POINT_LIGHTS", "0")))
    with pytest.raises(ViewerError, match=r"shaders/flat\.frag:5"):
        ProgramCache(renderer.ctx).get(key)


# --------------------------------------------------------------------------- GPU: the driver agrees


def members(prog) -> set[str]:
    return set(prog)


@pytest.mark.parametrize("method,material,lights,colors,ortho,expected", CASES)
def test_driver_keeps_what_the_text_has(
    renderer, method, material, lights, colors, ortho, expected
):
    key = mesh_plan(
        method, material, lights, (1.0, 1.0, 1.0), has_node_colors=colors, orthographic=ortho
    ).key
    prog = ProgramCache(renderer.ctx).get(key)
    got = members(prog) & VOCAB
    # a declared name the compiler keeps is used; what the text lacks the driver cannot have
    assert got <= expected
    for absent in VOCAB - expected:
        assert absent not in got
    assert bool(got & SPECULAR) == (material.ks > 0)
    assert ("a_normal" in got) == (method != "flat")


def test_no_light_gouraud_reads_no_normal(renderer):
    key = mesh_plan(
        "gouraud",
        Material(kd=0.0, ks=0.0, emission=(0.2, 0, 0)),
        (DIR,),
        (1, 1, 1),
        has_node_colors=False,
        orthographic=False,
    ).key
    prog = ProgramCache(renderer.ctx).get(key)
    assert {"a_normal", "u_dir_L", "u_dir_diffuse", "u_dir_specular"}.isdisjoint(members(prog))
    assert {"u_base"} <= members(prog)


# --------------------------------------------------------------------------- GPU: same pixels

SIZE = (160, 120)


def base_scene(path=None, **material) -> sc.Scene:
    s = sc.load(None)
    spec = s.meshes[0]
    if path is not None:
        spec = dataclasses.replace(spec, path=path)
    spec = dataclasses.replace(spec, material=dataclasses.replace(spec.material, **material))
    r = dataclasses.replace(s.render, width=SIZE[0], height=SIZE[1], samples=0, output="linear")
    return dataclasses.replace(s, meshes=(spec,), render=r)


def general_key(method: str, n_dir: int, n_point: int, colors: bool, ortho: bool) -> ProgramKey:
    """Every term compiled in; light arrays sized to the scene's slots (at least one each)."""
    defines = [
        (f"SHADING_{method.upper()}", ""),
        ("HAS_EMISSION", ""),
        ("HAS_AMBIENT", ""),
        ("HAS_DIFFUSE", ""),
        ("HAS_SPECULAR", ""),
        ("NUM_DIR_LIGHTS", str(n_dir)),
        ("NUM_POINT_LIGHTS", str(n_point)),
    ]
    if ortho:
        defines.append(("ORTHOGRAPHIC", ""))
    if colors:
        defines.append(("HAS_NODE_COLOR", ""))
    return ProgramKey(method, tuple(defines))


def render_general(renderer, scene, frame, monkeypatch) -> np.ndarray:
    """The same draw path, with the general program and terms switched off as zero uniforms."""
    loaded = renderer.load(scene)
    t = frame.terms
    mats = []
    for spec in scene.meshes:
        m = spec.material
        mats.append(
            dataclasses.replace(
                m,
                ka=m.ka if t.ambient else 0.0,
                kd=m.kd if t.diffuse else 0.0,
                ks=m.ks if t.specular else 0.0,
                emission=m.emission if t.emission else (0, 0, 0),
            )
        )
    gframe = dataclasses.replace(frame, terms=Terms(), materials=tuple(mats))
    dirs = [light for light in frame.lights if light.type == "directional"]
    points = [light for light in frame.lights if light.type == "point"]
    n_dir, n_point = max(1, len(dirs)), max(1, len(points))
    dirs += [Light("directional", (0.0, 0.0, -1.0), (0.0, 0.0, 0.0))] * (n_dir - len(dirs))
    points += [Light("point", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))] * (n_point - len(points))
    ortho = frame.view.projection == "orthographic"
    plans = []
    for spec, geo in zip(scene.meshes, loaded.geometries, strict=True):
        colors = geo.node_colors is not None and spec.material.file_colors
        attrs = ("a_pos", "a_normal") + (("a_color",) if colors else ())
        key = general_key(frame.shading, n_dir, n_point, colors, ortho)
        plans.append(MeshPlan(key, attrs if frame.shading != "flat" else ("a_pos",) + attrs[2:]))

    def general_uniforms(plan, material, fr, ld):
        # every light slot, zero-intensity padding included, in the order of the arrays
        return uniform_values(
            plan.features,
            material,
            fr,
            ld.scene.ambient,
            ld.origin,
            ld.extent,
            lights=dirs + points,
        )

    with monkeypatch.context() as mp:
        # test-only program cache and buffers: nothing general stays in the renderer
        programs = ProgramCache(renderer.ctx)
        mp.setattr(renderer, "programs", programs)
        mp.setattr(renderer.draws, "programs", programs)
        mp.setattr(renderer.gpu, "meshes", {})
        mp.setattr(renderer.gpu, "uploaded", {})
        items = [
            DrawItem(i, 0, geo.draw_parts[0], part_material(geo, geo.draw_parts[0], m, True), plan)
            for i, (m, geo, plan) in enumerate(zip(mats, loaded.geometries, plans, strict=True))
        ]
        mp.setattr(renderer.draws, "items", lambda loaded, frame: items)
        mp.setattr(renderer.draws, "uniform_values", general_uniforms)
        mp.setattr(renderer.record, "memos", {})
        mp.setattr(renderer, "_seen", {})
        mp.setattr(renderer.draws, "looks", None)
        mp.setattr(renderer.draws, "streaks", {})
        mp.setattr(renderer.draws, "active", {})
        try:
            img = renderer.render(scene, frame=gframe)
            assert renderer.programs.compiled == [p.key for p in plans]
        finally:
            for g in renderer.gpu.meshes.values():
                g.release()
            for prog in renderer.programs._programs.values():
                prog.release()
    return img


EQUIVALENCE = [
    # (name, scene kwargs, method, lights or None (scene's), terms, projection)
    ("default-phong", {}, "phong", None, Terms(), "perspective"),
    ("flat-1dir-ks0", {"ks": 0.0}, "flat", (DIR,), Terms(), "perspective"),
    (
        "gouraud-point-emission-ka0",
        {"ka": 0.0, "emission": (0.15, 0.05, 0.0)},
        "gouraud",
        (POINT,),
        Terms(),
        "perspective",
    ),
    (
        "phong-spec-off-ambient-off",
        {},
        "phong",
        (DIR, POINT),
        Terms(specular=False, ambient=False),
        "perspective",
    ),
    (
        "phong-ortho-2dir",
        {"n": 8.0},
        "phong",
        (DIR, Light("directional", (1.0, -0.5, -1.0), (0.3, 0.6, 0.9))),
        Terms(),
        "orthographic",
    ),
    ("flat-colours", "cubevc", "flat", (DIR, POINT), Terms(), "perspective"),
    ("gouraud-colours-ks0", "cubevc-ks0", "gouraud", (POINT,), Terms(), "perspective"),
]


def equivalence_case(renderer, mat, method, lights, terms, projection):
    """(scene, frame) of an EQUIVALENCE row (test_freeze.py draws the same cases)."""
    if isinstance(mat, str):
        scene = base_scene(MESHES / "cubevc.glb", **({"ks": 0.0} if mat.endswith("ks0") else {}))
    else:
        scene = base_scene(**mat)
    scene = dataclasses.replace(
        scene, camera=dataclasses.replace(scene.camera, projection=projection)
    )
    loaded = renderer.load(scene)
    frame = dataclasses.replace(resolve_frame(scene, loaded, method), terms=terms)
    if lights is not None:
        frame = dataclasses.replace(frame, lights=lights)
    return scene, frame


@pytest.mark.parametrize(
    "name,mat,method,lights,terms,projection", EQUIVALENCE, ids=[c[0] for c in EQUIVALENCE]
)
def test_specialised_matches_general_within_one_level(
    renderer, monkeypatch, name, mat, method, lights, terms, projection
):
    scene, frame = equivalence_case(renderer, mat, method, lights, terms, projection)
    special = renderer.render(scene, frame=frame)
    spec_key = renderer.plans[0].key
    general = render_general(renderer, scene, frame, monkeypatch)
    assert spec_key != renderer.plans[0].key  # two different programs drew these
    diff = np.abs(special.astype(int) - general.astype(int))
    assert diff.max() <= 1, f"{name}: max difference {diff.max()} levels"
    lit = (special.max(axis=2) > 10).mean()
    assert lit > 0.05, f"{name}: only {lit:.1%} of pixels lit: the comparison would be empty"


# --------------------------------------------------------------------------- GPU: once per variant


def test_terms_sequence_compiles_each_variant_once(renderer):
    scene = base_scene()
    loaded = renderer.load(scene)
    frame0 = resolve_frame(scene, loaded, "phong")
    seq = [
        Terms(),
        Terms(specular=False),
        Terms(),
        Terms(ambient=False, specular=False),
        Terms(specular=False),
        Terms(),
        Terms(diffuse=False),
    ]
    before = list(renderer.programs.compiled)
    images, keys = [], []
    for t in seq:
        images.append(renderer.render(scene, frame=dataclasses.replace(frame0, terms=t)))
        keys.append(renderer.plans[0].key)
    new = renderer.programs.compiled[len(before) :]
    assert len(set(keys)) == 4
    assert sorted(new, key=repr) == sorted(set(keys) - set(before), key=repr)
    assert len(renderer.programs.compiled) == len(set(renderer.programs.compiled))
    # switching back finds the same program and draws the same pixels
    assert np.array_equal(images[0], images[2]) and np.array_equal(images[0], images[5])
    assert np.array_equal(images[1], images[4])
    assert not np.array_equal(images[0], images[1])  # specular really went away


# --------------------------------------------------------------------------- GPU: data left out


def fresh_mesh(tmp_path, colors: bool = False):
    """A new file, so no earlier test has computed or uploaded anything for it."""
    import trimesh

    m = trimesh.creation.icosphere(subdivisions=2)
    if colors:
        m.visual.vertex_colors = np.tile([200, 80, 40, 255], (len(m.vertices), 1))
    path = tmp_path / f"left_out_{uuid.uuid4().hex[:8]}.ply"
    m.export(path)
    return path


def uploads_for(renderer, path) -> dict[str, int]:
    return {
        k.split(":", 1)[1]: v
        for k, v in renderer.uploaded.items()
        if k.split(":", 1)[0] == path.name
    }


def test_flat_render_computes_and_uploads_no_node_normals(renderer, tmp_path):
    path = fresh_mesh(tmp_path)
    scene = base_scene(path, ks=0.0)
    scene = dataclasses.replace(scene, lights=(DIR,))
    renderer.render(scene, shading="flat")
    geo = renderer.load(scene).geometries[0]
    assert not geo.has_node_normals
    n, m = len(geo.nodes), len(geo.cells)
    assert uploads_for(renderer, path) == {"a_pos": 12 * n, "cells": 12 * m}
    renderer.render(scene, shading="phong")  # the same mesh drawn with Phong needs them
    assert geo.has_node_normals
    assert uploads_for(renderer, path) == {"a_pos": 12 * n, "cells": 12 * m, "a_normal": 12 * n}


def test_colour_attribute_only_when_read(renderer, tmp_path):
    path = fresh_mesh(tmp_path, colors=True)
    scene = base_scene(path, file_colors=False)
    renderer.render(scene, shading="gouraud")
    assert set(uploads_for(renderer, path)) == {"a_pos", "a_normal", "cells"}
    scene = base_scene(path)
    geo = renderer.load(scene).geometries[0]
    assert geo.node_colors is not None
    renderer.render(scene, shading="gouraud")
    assert uploads_for(renderer, path)["a_color"] == 12 * len(geo.nodes)


def test_no_buffer_for_an_attribute_the_driver_dropped(renderer, tmp_path):
    path = fresh_mesh(tmp_path)
    scene = base_scene(path, kd=0.0, ks=0.0, emission=(0.3, 0.3, 0.3))
    renderer.render(scene, shading="phong")
    assert set(uploads_for(renderer, path)) == {"a_pos", "cells"}
    assert renderer.load(scene).geometries[0]._node_normals is None


def test_the_es_target_is_the_same_files_with_its_version_and_precision():
    key = ProgramKey("phong", (("SHADING_PHONG", ""), ("NUM_DIR_LIGHTS", "1")))
    core, es = key.sources()["fragment_shader"], key.sources(es=True)["fragment_shader"]
    lines = es.text.splitlines()
    assert lines[0] == "#version 300 es"
    assert lines[3:6] == list(programs.ES_PRECISION)  # after the two defines
    body = [ln for ln in lines[1:] if not ln.startswith("precision ")]
    assert body == core.text.splitlines()[1:]  # nothing else differs
    assert es.locate(7) == core.locate(4)  # the line map counts the precision lines
