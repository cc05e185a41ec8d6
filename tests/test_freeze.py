"""Values compiled in as constants for repeated draws (Renderer.freeze_after).

The frozen program must draw the pixels of the program with uniforms, be used only from the
second unchanged draw, never recompile while the values stay, and never accumulate.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from test_programs import EQUIVALENCE, base_scene, equivalence_case

from viewer.rendering import programs
from viewer.rendering.frame import resolve_frame
from viewer.rendering.programs import ProgramKey, freeze, glsl_float, glsl_value, value_items
from viewer.rendering.renderer import Renderer

pytestmark = pytest.mark.gpu  # every test here renders

# --------------------------------------------------------------------------- text (no GPU)


def test_glsl_float_reads_back_to_the_same_float32():
    rng = np.random.default_rng(5)
    xs = np.concatenate(
        [
            rng.normal(size=2000) * 10.0 ** rng.integers(-30, 30, 2000),
            [0.0, -0.0, 1.0, 0.1, 1 / 3, 1e-38, 3.4e38, 0.30196],
        ]
    )
    for x in xs:
        text = glsl_float(x)
        assert re.fullmatch(r"-?\d+\.\d+(e[+-]?\d+)?|-?\d+(\.\d+)?e[+-]?\d+", text), text
        # A driver parses the decimal to the nearest double, then to float: both exact here.
        assert np.float32(float(text)) == np.float32(x)
        assert float(text) == float(np.float32(x))
    with pytest.raises(ValueError):
        glsl_float(float("nan"))


def test_frozen_source_declares_constants_line_for_line():
    defines = (
        ("SHADING_PHONG", ""),
        ("HAS_AMBIENT", ""),
        ("HAS_DIFFUSE", ""),
        ("HAS_SPECULAR", ""),
        ("NUM_DIR_LIGHTS", "2"),
        ("NUM_POINT_LIGHTS", "1"),
    )
    key = ProgramKey("phong", defines)
    L = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]], np.float32).tobytes()
    values = {
        "u_base": (0.1, 0.2, 0.3),
        "u_n": 20.0,
        "u_dir_L": L,
        "u_eye": (0.0, 0.0, 5.0),
        "u_tiny2": 1e-14,
    }
    frozen = key.frozen(value_items(values, {"u_base", "u_n", "u_dir_L", "u_eye", "u_tiny2"}))
    assert [n for n, _ in frozen.constants] == ["u_base", "u_n", "u_dir_L", "u_tiny2"]  # no eye
    plain, cold = key.sources(), frozen.sources()
    for stage in plain:
        assert len(cold[stage].text.splitlines()) == len(plain[stage].text.splitlines())
        assert cold[stage].line_map == plain[stage].line_map
    frag = cold["fragment_shader"].text
    assert (
        "const vec3 u_dir_L[NUM_DIR_LIGHTS] = vec3[NUM_DIR_LIGHTS](vec3(0.0, 0.0, 1.0), "
        f"vec3({glsl_float(0.6)}, 0.0, {glsl_float(0.8)}));" in frag
    )
    assert "const float u_n = 20.0;" in frag
    assert not re.search(r"uniform\s+\w+\s+(u_base|u_n|u_dir_L|u_tiny2)\b", frag)
    assert re.search(r"uniform\s+vec3\s+u_dir_diffuse\[", frag)  # not frozen: still a uniform
    assert frozen != key and hash(frozen) != hash(key)
    with pytest.raises(ValueError, match="u_nothing"):
        ProgramKey("phong", defines, (("u_nothing", "1.0"),)).sources()
    assert (
        freeze("uniform vec3 u_base;  // c\n", (("u_base", glsl_value((1, 2, 3))),))[0]
        == "const vec3 u_base = vec3(1.0, 2.0, 3.0);  // c\n"
    )


# --------------------------------------------------------------------------- GPU


@pytest.fixture(scope="module")
def fresh():
    r = Renderer(backend="egl")
    yield r
    r.release()


@pytest.mark.parametrize(
    "name,mat,method,lights,terms,projection", EQUIVALENCE, ids=[c[0] for c in EQUIVALENCE]
)
def test_frozen_program_draws_the_same_pixels(fresh, name, mat, method, lights, terms, projection):
    r = fresh
    scene, frame = equivalence_case(r, mat, method, lights, terms, projection)
    n_frozen = len(r.programs.frozen_compiled)
    first = r.render(scene, frame=frame)
    assert len(r.programs.frozen_compiled) == n_frozen  # one draw: values stay uniforms
    second = r.render(scene, frame=frame)
    assert len(r.programs.frozen_compiled) == n_frozen + 1  # drawn again: compiled in
    frozen = r.programs.frozen_compiled[-1]
    assert frozen.constants and frozen.defines == r.plans[0].key.defines
    third = r.render(scene, frame=frame)
    assert len(r.programs.frozen_compiled) == n_frozen + 1  # and reused, not recompiled
    d = np.abs(first.astype(int) - second.astype(int))
    assert d.max() <= 1, f"{name}: frozen differs by {d.max()} levels"
    assert np.array_equal(second, third)
    assert (first.max(axis=2) > 10).mean() > 0.05  # the comparison is not of empty images


def test_values_change_back_to_uniforms_and_the_camera_stays_a_uniform(fresh):
    r = fresh
    scene = base_scene()
    loaded = r.load(scene)
    frame = resolve_frame(scene, loaded, "phong")
    r.render(scene, frame=frame)
    r.render(scene, frame=frame)
    compiled, frozen = len(r.programs.compiled), len(r.programs.frozen_compiled)
    # An orbit: new camera each frame, same material: stays on the frozen program.
    plain = Renderer(r.ctx, freeze_after=0)  # the reference: values always uniforms
    for deg in (5.0, 10.0, 15.0):
        c = np.cos(np.radians(deg))
        s = np.sin(np.radians(deg))
        eye = frame.view.eye
        view = dataclasses.replace(
            frame.view, eye=np.array([c * eye[0] + s * eye[2], eye[1], -s * eye[0] + c * eye[2]])
        )
        moved = dataclasses.replace(frame, view=view)
        img = r.render(scene, frame=moved)
        ref = plain.render(scene, frame=moved)
        assert np.abs(img.astype(int) - ref).max() <= 1  # the camera uniform is honoured
    plain.release()  # its uploads and programs; the shared context stays
    r.make_current()
    assert len(r.programs.frozen_compiled) == frozen
    # A material change: back to the uniform program at once (no compile), frozen again
    # only when the new values are drawn a second time.
    m = dataclasses.replace(scene.meshes[0].material, kd=0.5)
    other = dataclasses.replace(frame, materials=(m,))
    r.render(scene, frame=other)
    assert (len(r.programs.compiled), len(r.programs.frozen_compiled)) == (compiled, frozen)
    r.render(scene, frame=other)
    assert len(r.programs.frozen_compiled) == frozen + 1
    r.render(scene, frame=frame)
    r.render(scene, frame=frame)  # the first values again: their program is still cached
    assert len(r.programs.frozen_compiled) == frozen + 1
    assert len(r.programs.compiled) == compiled


def test_frozen_programs_do_not_accumulate(fresh):
    r = fresh
    scene = base_scene()
    loaded = r.load(scene)
    frame = resolve_frame(scene, loaded, "phong")
    expected = {}
    for k in range(programs.FROZEN_LIMIT + 4):
        m = dataclasses.replace(scene.meshes[0].material, kd=0.3 + 0.05 * k)
        f = dataclasses.replace(frame, materials=(m,))
        r.render(scene, frame=f)
        expected[k] = r.render(scene, frame=f)
    assert len(r.programs._frozen) == programs.FROZEN_LIMIT
    # The first values' program was released; drawing them again rebuilds it correctly.
    m = dataclasses.replace(scene.meshes[0].material, kd=0.3)
    f = dataclasses.replace(frame, materials=(m,))
    r.render(scene, frame=f)
    again = r.render(scene, frame=f)
    assert np.array_equal(again, expected[0])


def test_freeze_after_zero_never_freezes():
    with Renderer(backend="egl", freeze_after=0) as r:
        scene = base_scene()
        for _ in range(4):
            r.render(scene)
        assert r.programs.frozen_compiled == []
