"""Colours: "#rrggbb" is byte/255 (no gamma), "hsv(h,s,v)" is the hexcone model (checked
against the standard library's colorsys), [r, g, b] takes integers; bad input names its key."""

from __future__ import annotations

import colorsys

import pytest

from viewer.errors import SceneError
from viewer.scene.colors import hsv_to_rgb, parse_color


@pytest.mark.parametrize(
    "text, rgb",
    [
        ("#cc4d33", (204 / 255, 77 / 255, 51 / 255)),
        ("#CC4D33", (204 / 255, 77 / 255, 51 / 255)),
        ("#000000", (0.0, 0.0, 0.0)),
        ("#ffffff", (1.0, 1.0, 1.0)),
        (
            "#0a8001",
            (10 / 255, 128 / 255, 1 / 255),
        ),  # 128 -> 0.50196 (no sRGB decoding: not 0.2158)
    ],
)
def test_hex_is_bytes_over_255(text, rgb):
    assert parse_color(text, "k") == pytest.approx(rgb, abs=1e-15)


# One hue inside each of the six sextants, the sextant borders, and hues outside 0..360.
HUES = [0, 30, 60, 90, 120, 150, 180, 210, 240, 270, 300, 330, 359.5, 12.25, 275.0]


@pytest.mark.parametrize("h", HUES)
@pytest.mark.parametrize("s, v", [(1.0, 1.0), (0.5, 0.8), (0.25, 0.3), (0.0, 0.7)])
def test_hsv_matches_colorsys_in_every_sextant(h, s, v):
    expected = colorsys.hsv_to_rgb(h / 360.0, s, v)
    assert hsv_to_rgb(h, s, v) == pytest.approx(expected, abs=1e-12)
    assert parse_color(f"hsv({h}, {s}, {v})", "k") == pytest.approx(expected, abs=1e-12)


def test_hsv_sextants_are_all_distinct_primaries_and_secondaries():
    got = [tuple(round(c, 12) for c in hsv_to_rgb(h, 1, 1)) for h in (0, 60, 120, 180, 240, 300)]
    assert got == [(1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1), (1, 0, 1)]


@pytest.mark.parametrize("h, same_as", [(360, 0), (480, 120), (-60, 300), (-360, 0), (725, 5)])
def test_hsv_hue_wraps(h, same_as):
    assert hsv_to_rgb(h, 0.6, 0.9) == pytest.approx(hsv_to_rgb(same_as, 0.6, 0.9), abs=1e-12)
    assert hsv_to_rgb(h, 0.6, 0.9) == pytest.approx(
        colorsys.hsv_to_rgb((same_as % 360) / 360, 0.6, 0.9), abs=1e-12
    )


def test_hsv_string_forms():
    assert parse_color("hsv(0, 0, 1)", "k") == (1.0, 1.0, 1.0)  # the default Cs
    assert parse_color("HSV( 120 ,1,1 )", "k") == pytest.approx((0.0, 1.0, 0.0))
    assert parse_color("hsv(1.2e2, .5, 1)", "k") == pytest.approx((0.5, 1.0, 0.5))


def test_lists_take_ints_and_floats():
    assert parse_color([1, 0, 0], "k") == (1.0, 0.0, 0.0)
    assert all(type(c) is float for c in parse_color([1, 0, 0], "k"))
    assert parse_color([0.8, 0.3, 0.2], "k") == (0.8, 0.3, 0.2)


def test_intensities_may_exceed_one_colours_may_not():
    assert parse_color([2, 0.5, 3], "light.intensity", allow_above_one=True) == (2.0, 0.5, 3.0)
    with pytest.raises(SceneError, match=r"^material\.kd_color: .*0\.\.1"):
        parse_color([2, 0.5, 3], "material.kd_color")


@pytest.mark.parametrize(
    "value, fragment",
    [
        ("#cc4d3", "is not"),
        ("#cc4d33ff", "is not"),
        ("reddish", "is not a CSS colour name"),  # "red" is one (issue 26)
        ("hsv(0, 2, 1)", "s and v in 0..1"),
        ("hsv(0, 0.5, -0.1)", "s and v in 0..1"),
        ("hsv(a, 0.5, 1)", "three numbers"),
        ("hsv(nan, 0.5, 1)", "finite"),
        ("hsv(0, 1)", "is not"),
        ([1, 0], "three numbers"),
        ([1, 0, "x"], "three numbers"),
        ([True, 0, 0], "three numbers"),
        ([float("inf"), 0, 0], "three numbers"),
        ([-0.1, 0, 0], "in 0..1"),
        ({"r": 1}, "expected a colour"),
        (None, "expected a colour"),
    ],
)
def test_bad_colours_name_the_key(value, fragment):
    with pytest.raises(SceneError) as e:
        parse_color(value, "material.diffuse_color")
    msg = str(e.value)
    assert msg.startswith("material.diffuse_color: ") and fragment in msg, msg
    assert "\n" not in msg
