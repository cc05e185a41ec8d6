"""mesh_plan: which defines and attributes a scene needs (pure Python, no GL)."""

from __future__ import annotations

import dataclasses

from viewer.rendering.plan import Terms, mesh_plan
from viewer.rendering.programs import ProgramKey
from viewer.scene.spec import Light, Material

DIR = Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
POINT = Light("point", (2.0, 1.0, 3.0), (0.5, 0.5, 0.5))
DARK = Light("point", (0.0, 5.0, 0.0), (0.0, 0.0, 0.0))
WHITE = (1.0, 1.0, 1.0)


DEFAULT_MATERIAL, ALL_TERMS = Material(), Terms()


def plan(
    method="phong",
    material=DEFAULT_MATERIAL,
    lights=(DIR, POINT),
    ambient=WHITE,
    *,
    colors=False,
    ortho=False,
    terms=ALL_TERMS,
    debug=False,
):
    return mesh_plan(
        method,
        material,
        lights,
        ambient,
        has_node_colors=colors,
        orthographic=ortho,
        terms=terms,
        debug_nonfinite=debug,
    )


def test_default_scene_exact_defines():
    p = plan()
    assert p.key == ProgramKey(
        "phong",
        (
            ("SHADING_PHONG", ""),
            ("HAS_AMBIENT", ""),
            ("HAS_DIFFUSE", ""),
            ("HAS_SPECULAR", ""),
            ("SPECULAR_SQUARINGS", "5"),
            ("NUM_DIR_LIGHTS", "1"),
            ("NUM_POINT_LIGHTS", "1"),
        ),
    )
    assert p.attributes == ("a_pos", "a_normal")
    assert "emission: Ie is zero" in p.left_out
    assert "colour attribute: the mesh has no colours" in p.left_out


def test_flat_single_light_ks0_leaves_out_specular_points_and_normals():
    p = plan("flat", Material(ks=0.0), (DIR,))
    assert p.key.defines == (
        ("SHADING_FLAT", ""),
        ("HAS_AMBIENT", ""),
        ("HAS_DIFFUSE", ""),
        ("NUM_DIR_LIGHTS", "1"),
        ("NUM_POINT_LIGHTS", "0"),
    )
    assert p.attributes == ("a_pos",)
    assert not p.needs_node_normals
    assert "specular: ks = 0" in p.left_out
    assert "point-light code: no point lights" in p.left_out
    assert any(w.startswith("node normals: flat") for w in p.left_out)


def names(p) -> set[str]:
    return {k for k, _ in p.key.defines}


def test_each_zero_factor_removes_its_term():
    assert "HAS_SPECULAR" not in names(plan(material=Material(specular_color=(0, 0, 0))))
    assert "HAS_AMBIENT" not in names(plan(material=Material(ka=0.0)))
    assert "HAS_AMBIENT" not in names(plan(material=Material(ambient_color=(0, 0, 0))))
    assert "HAS_AMBIENT" not in names(plan(ambient=(0.0, 0.0, 0.0)))
    assert "HAS_DIFFUSE" not in names(plan(material=Material(kd=0.0)))
    assert "HAS_EMISSION" in names(plan(material=Material(emission=(0.1, 0.0, 0.0))))
    # and the reason names the factor that is zero
    assert "specular: Cs is zero" in plan(material=Material(specular_color=(0, 0, 0))).left_out
    assert "ambient: Ia is zero" in plan(ambient=(0.0, 0.0, 0.0)).left_out
    assert "diffuse: kd = 0" in plan(material=Material(kd=0.0)).left_out


def test_light_kinds_and_counts_only_those_present():
    d = dict(plan(lights=(DIR, DIR, DIR)).key.defines)
    assert (d["NUM_DIR_LIGHTS"], d["NUM_POINT_LIGHTS"]) == ("3", "0")
    d = dict(plan(lights=(POINT, POINT)).key.defines)
    assert (d["NUM_DIR_LIGHTS"], d["NUM_POINT_LIGHTS"]) == ("0", "2")
    p = plan(lights=(DIR, DARK))  # a light of zero intensity is not compiled in
    assert dict(p.key.defines)["NUM_POINT_LIGHTS"] == "0"
    assert "1 light(s) of zero intensity: not compiled in" in p.left_out


def test_no_light_terms_means_no_lights_and_no_normals():
    m = Material(kd=0.0, ks=0.0, emission=(0.2, 0.2, 0.2))
    for method in ("gouraud", "phong"):
        p = plan(method, m)
        d = dict(p.key.defines)
        assert (d["NUM_DIR_LIGHTS"], d["NUM_POINT_LIGHTS"]) == ("0", "0")
        assert p.attributes == ("a_pos",)
        assert {"HAS_EMISSION", "HAS_AMBIENT"} <= names(p)
    # lights of zero intensity only: diffuse and specular have nothing to do either
    p = plan("phong", Material(), (DARK,))
    assert not {"HAS_DIFFUSE", "HAS_SPECULAR"} & names(p)
    assert p.attributes == ("a_pos",)


def test_colour_attribute_only_when_a_term_reads_it():
    assert plan(colors=True).attributes == ("a_pos", "a_normal", "a_color")
    assert "HAS_NODE_COLOR" in names(plan(colors=True))
    assert plan(colors=False).attributes == ("a_pos", "a_normal")
    p = plan(material=Material(file_colors=False), colors=True)
    assert "a_color" not in p.attributes and "HAS_NODE_COLOR" not in names(p)
    only_specular = Material(ka=0.0, kd=0.0)
    p = plan(material=only_specular, colors=True)
    assert "a_color" not in p.attributes
    assert "node colours: no ambient or diffuse term reads them" in p.left_out
    # node colours stand in for Ca/Cd: a zero material colour does not remove the term
    p = plan(material=Material(diffuse_color=(0, 0, 0)), colors=True)
    assert "HAS_DIFFUSE" in names(p)


def test_terms_switch_variants_and_back():
    on = plan()
    off = plan(terms=Terms(specular=False))
    assert off.key != on.key and "HAS_SPECULAR" not in names(off)
    assert "specular: switched off" in off.left_out
    assert plan(terms=Terms()).key == on.key  # same key: the cache finds the same program
    assert hash(plan(terms=Terms()).key) == hash(on.key)
    dark = plan(terms=Terms(ambient=False, diffuse=False, specular=False, emission=False))
    assert dark.key.defines == (
        ("SHADING_PHONG", ""),
        ("NUM_DIR_LIGHTS", "0"),
        ("NUM_POINT_LIGHTS", "0"),
    )


def test_structure_not_coefficients_in_the_key():
    a = plan(material=Material(ka=0.1, kd=0.7, ks=0.5, n=20.0))
    b = plan(material=Material(ka=0.3, kd=0.2, ks=0.9, n=5.0, diffuse_color=(0.1, 0.9, 0.1)))
    assert a.key == b.key  # coefficients are uniforms: changing ka, kd, ks, n compiles nothing


def test_power_of_two_exponent_is_squarings():
    """n = 2^k is the one coefficient that enters the key (as k): the power is then k
    squarings instead of exp2(n*log2(x)) per pixel. The window's +/- keys keep n = 2^k."""
    for n, k in ((1.0, "0"), (2.0, "1"), (32.0, "5"), (64.0, "6"), (1024.0, "10")):
        assert dict(plan(material=Material(n=n)).key.defines)["SPECULAR_SQUARINGS"] == k
    for n in (0.0, 0.5, 3.0, 20.0, 32.5, 2048.0, 1e4):
        assert "SPECULAR_SQUARINGS" not in names(plan(material=Material(n=n)))
    assert "SPECULAR_SQUARINGS" not in names(plan(material=Material(ks=0.0, n=32.0)))


def test_projection_and_debug_defines():
    assert "ORTHOGRAPHIC" in names(plan(ortho=True))
    assert "ORTHOGRAPHIC" not in names(plan(ortho=False))
    assert "DEBUG_NONFINITE" in names(plan(debug=True))
    assert plan(ortho=True).key != plan().key


def test_method_in_key():
    keys = {plan(m).key for m in ("flat", "gouraud", "phong")}
    assert len(keys) == 3
    assert dataclasses.replace(plan("flat").key, method="phong") != plan("phong").key


def test_features_are_the_defines_read_back():
    """plan.features (what uniforms.py and the renderer read) says exactly what the
    defines say, for a textured, masked, node-coloured, emissive part and a plain one."""
    lit = mesh_plan(
        "phong",
        Material(emission=(0.2, 0.0, 0.0)),
        (DIR, POINT, POINT),
        WHITE,
        has_node_colors=True,
        orthographic=False,
        has_texture=True,
        alpha_mask=True,
        has_emissive_texture=True,
        transforms=(True, False),
    )
    d = dict(lit.key.defines)
    f = lit.features
    assert {"HAS_TEXTURE", "ALPHA_MASK", "HAS_EMISSIVE_TEXTURE", "TEXTURE_TRANSFORM"} <= d.keys()
    assert f.textured and f.alpha_mask and f.emissive_textured and f.texture_transform
    assert not f.emissive_transform and "EMISSIVE_TRANSFORM" not in d
    assert f.node_colored and "HAS_NODE_COLOR" in d and f.emission and f.ambient
    assert (f.dir_lights, f.point_lights) == (1, 2)
    plain = plan(material=Material(ka=0.0), lights=(DIR,))
    g = plain.features
    assert not (g.textured or g.alpha_mask or g.emissive_textured or g.ambient)
    assert (g.dir_lights, g.point_lights) == (1, 0)
    assert lit != plain and lit == dataclasses.replace(lit)  # features: not the plan's identity
