"""The figures' numbers and scene keys, without GL: 1-2-5 ticks against an independent
brute-force choice, the [render] keys and [[label]] tables with the scene file's checks,
the flags, and the scalar bar's checks. Pixels are in tests/test_figures_pixels.py."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from viewer.errors import SceneError
from viewer.rendering import figures
from viewer.scene import spec
from viewer.scene.overlayflags import add_overlay_flags, figure_overrides


def brute_step(span: float) -> float:
    """The smallest of {1, 2, 5} x 10^k (k in -12..12) that is at least span / 6."""
    cands = sorted(m * 10.0**k for k in range(-12, 13) for m in (1, 2, 5))
    return next(c for c in cands if c >= span / 6 * (1 - 1e-9))


@pytest.mark.parametrize(
    ("lo", "hi", "ticks"),
    [
        (-1.0, 1.0, [-1.0, -0.5, 0.0, 0.5, 1.0]),
        (-0.3, 1.7, [0.0, 0.5, 1.0, 1.5]),
        (0.1, 1.3, [0.2, 0.4, 0.6, 0.8, 1.0, 1.2]),
        (0.0, 1.0, [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
        (3.0, 97.0, [20.0, 40.0, 60.0, 80.0]),
        (1234.0, 1290.0, [1240.0, 1250.0, 1260.0, 1270.0, 1280.0, 1290.0]),
    ],
)
def test_nice_ticks_written_out(lo, hi, ticks):
    got, _ = figures.nice_ticks(lo, hi)
    assert np.allclose(got, ticks, rtol=0, atol=1e-12), got


def test_nice_steps_match_a_brute_force_choice():
    rng = np.random.default_rng(26)
    for span in 10.0 ** rng.uniform(-6, 6, 300):
        step = figures.nice_step(float(span))
        assert math.isclose(step, brute_step(float(span)), rel_tol=1e-12), span
        mantissa = step / 10.0 ** math.floor(math.log10(step) + 1e-12)
        assert min(abs(mantissa - m) for m in (1, 2, 5)) < 1e-9


def test_ticks_lie_in_the_range_on_multiples_of_the_step():
    rng = np.random.default_rng(3)
    for _ in range(200):
        lo = float(rng.uniform(-100, 100))
        hi = lo + float(10.0 ** rng.uniform(-3, 3))
        ticks, step = figures.nice_ticks(lo, hi)
        assert 2 <= len(ticks) <= 11
        assert (ticks >= lo - 1e-9 * (hi - lo)).all() and (ticks <= hi + 1e-9 * (hi - lo)).all()
        assert np.allclose(ticks / step, np.round(ticks / step), atol=1e-6)
        # no multiple of the step in the range is left out
        assert ticks[0] - step < lo and ticks[-1] + step > hi


def test_tick_text():
    assert figures.tick_text(0.5, 0.5) == "0.5"
    assert figures.tick_text(1.0, 0.5) == "1.0"
    assert figures.tick_text(-1e-17, 0.2) == "0.0"
    assert figures.tick_text(40.0, 20.0) == "40"
    assert figures.tick_text(0.015, 0.005) == "0.015"


def test_log_ticks():
    assert figures.log_ticks(0.5, 2000.0).tolist() == [1.0, 10.0, 100.0, 1000.0]
    assert figures.log_ticks(1.5, 30.0).tolist() == [2.0, 5.0, 10.0, 20.0]


def test_render_keys_and_labels_parse_and_round_trip(tmp_path):
    text = """
[render]
axes = true
bounds = true
title = "A knot"
scalar_bar = true

[[label]]
text = "tip"
position = [0.5, 1, -2]
color = "orange"

[[label]]
text = "base"
position = [0, 0, 0]
"""
    p = tmp_path / "s.toml"
    p.write_text(text)
    s = spec.load_scene(p)
    r = s.render
    assert (r.axes, r.bounds, r.title, r.scalar_bar) == (True, True, "A knot", True)
    assert [lb.text for lb in s.labels] == ["tip", "base"]
    assert s.labels[0].position == (0.5, 1.0, -2.0)
    assert s.labels[0].color == pytest.approx((1.0, 165 / 255, 0.0))
    assert s.labels[1].color == (1.0, 1.0, 1.0)
    q = tmp_path / "back.toml"
    q.write_text(spec.to_toml(s))
    back = spec.load_scene(q)
    assert back.render == s.render and back.labels == s.labels


@pytest.mark.parametrize(
    ("body", "says"),
    [
        ("[[label]]\nposition = [0, 0, 0]\n", "label[0].text: missing"),
        ('[[label]]\ntext = "a"\n', "label[0].position: missing"),
        ('[[label]]\ntext = "a"\nposition = [0, 0]\n', "label[0].position: expected [x, y, z]"),
        ("[[label]]\ntext = 3\nposition = [0, 0, 0]\n", "label[0].text: expected a string"),
        ('[[label]]\ntext = "a"\nposition = [0,0,0]\nsize = 3\n', "label[0]"),
        ('[render]\ntitle = "a\\nb"\n', "render.title: expected one line"),
        ("[render]\ntitle = '" + "x" * 201 + "'\n", "at most 200 characters"),
        ("[render]\naxes = 1\n", "render.axes"),
        ('[[label]]\ntext = "a"\nposition = [0, 0, 0]\n' * 1001, "at most 1000 [[label]]"),
    ],
)
def test_bad_figure_keys_are_one_line_naming_the_file(tmp_path, body, says):
    p = tmp_path / "bad.toml"
    p.write_text(body)
    with pytest.raises(SceneError) as e:
        spec.load_scene(p)
    msg = str(e.value)
    assert "\n" not in msg and "bad.toml" in msg and says in msg, msg


def test_flags_set_the_render_keys():
    p = argparse.ArgumentParser()
    add_overlay_flags(p)
    base = spec.Scene(meshes=(spec.MeshSpec(path="m.ply"),))
    args = p.parse_args(["--axes", "--bounds", "--title", "Hi", "--scalar-bar"])
    r = figure_overrides(base, args).render
    assert (r.axes, r.bounds, r.title, r.scalar_bar) == (True, True, "Hi", True)
    assert figure_overrides(base, p.parse_args([])) is base
    with pytest.raises(SceneError, match="--title"):
        figure_overrides(base, p.parse_args(["--title", "x" * 300]))


def test_scalar_bar_checks_and_bands():
    table = np.linspace(0, 1, 30)[:, None].repeat(3, axis=1)
    bar = figures.scalar_bar(table, 0.0, 1.0, "T", bands=4)
    # band i: the entry at its centre, floor((i + 0.5) * 30 / 4) = 3, 11, 18, 26
    assert np.array_equal(bar.table, table[[3, 11, 18, 26]].astype(np.float32))
    for bad, says in [
        (dict(table=table[:, :2]), "(N, 3)"),
        (dict(lo=1.0, hi=1.0), "lo < hi"),
        (dict(lo=0.0, log=True), "lo > 0"),
        (dict(bands=0), "bands"),
        (dict(table=table * 2), "0..1"),
    ]:
        kw = dict(table=table, lo=0.0, hi=1.0, title="")
        kw.update(bad)
        with pytest.raises(SceneError, match="scalar bar") as e:
            figures.scalar_bar(**kw)
        assert says in str(e.value)


def test_keywords_reach_the_render_keys():
    from viewer.scene.overrides import keyword_overrides

    base = spec.Scene(meshes=(spec.MeshSpec(path="m.ply"),))
    s = keyword_overrides(base, {"axes": True, "bounds": True, "title": "K", "scalar_bar": True})
    assert (s.render.axes, s.render.bounds, s.render.title, s.render.scalar_bar) == (
        True,
        True,
        "K",
        True,
    )
    with pytest.raises(SceneError, match="render.title"):
        keyword_overrides(base, {"title": 3})


def test_the_figures_program_keeps_to_glsl_es_300():
    """What a browser's GLSL ES 3.00 lacks is absent: no geometry stage, no 1D samplers, no
    desktop-only built-ins; the fragment stage states its float precision under GL_ES
    before any declaration. (Compiled as desktop GLSL 3.30 by the pixel tests.)"""
    import re

    from viewer.rendering.plan import figures_key
    from viewer.rendering.programs import PROGRAM_STAGES

    assert PROGRAM_STAGES["text"] == ("vertex_shader", "fragment_shader")
    for srgb in (False, True):
        for stage, src in figures_key(srgb).sources().items():
            body = src.text.split("\n", 1)[1]  # after the #version line
            for banned in ("sampler1D", "texture1D", "texture2D(", "gl_FragColor", "#version"):
                assert banned not in body, (stage, banned)
            assert not re.search(r"\b(double|dvec\d|noperspective)\b", body), stage
            if stage == "fragment_shader":
                pre = body.index("precision highp float;")
                assert body.rfind("#ifdef GL_ES", 0, pre) >= 0
                assert pre < body.index("out vec4 f_color")


def test_a_tick_value_yields_to_a_string_it_would_overlap():
    fig = figures.Figure()
    figures._text(fig, "0.05", 100, 100, (1.0, 1.0, 1.0), 14, "l", True)
    figures._text(fig, "-0.05", 110, 104, (1.0, 1.0, 1.0), 14, "l", True)  # on top of it
    figures._text(fig, "0.10", 100, 130, (1.0, 1.0, 1.0), 14, "l", True)  # clear below
    assert [(st.x, st.y) for st in fig.stamps] == [(100, 100 - 17 // 2), (100, 130 - 17 // 2)]
