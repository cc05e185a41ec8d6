"""The scene reference (docs/scene.md) lists the true defaults: its TOML parses to the
default scene."""

from __future__ import annotations

import colorsys
import dataclasses
import re
from pathlib import Path

import pytest

from viewer.scene import spec as sc_spec
from viewer.scene.colors import parse_color
from viewer.scene.spec import Camera, Light, Material, Render, Transform, parse_scene, tomllib

PAGE = Path(__file__).resolve().parents[1] / "docs" / "scene.md"


def _section() -> str:
    text = PAGE.read_text(encoding="utf-8")
    m = re.search(r"<!-- BEGIN scene -->(.*?)<!-- END scene -->", text, re.DOTALL)
    assert m, "docs/scene.md has no scene section"
    return m.group(1)


def test_reference_toml_is_the_defaults(tmp_path):
    block = re.search(r"```toml\n(.*?)```", _section(), re.DOTALL).group(1)
    scene = parse_scene(tomllib.loads(block), "docs/scene.md", tmp_path)
    (mesh,) = scene.meshes
    assert mesh.path == tmp_path / "bunny.ply" and mesh.normals == "auto"
    assert mesh.crease_angle == sc_spec.DEFAULT_CREASE_ANGLE
    assert (mesh.scalars, mesh.cmap, mesh.clim, mesh.log, mesh.bands) == (
        None,
        "viridis",
        None,
        False,
        0,
    )
    assert mesh.nan_color == (0.5, 0.5, 0.5)
    # every key is written: each one the user gave (they win over the file's materials)
    keys = {f.name for f in dataclasses.fields(Material)} - {"given"}
    assert mesh.material.given == keys
    assert dataclasses.replace(mesh.material, given=frozenset()) == Material()
    assert mesh.transform == Transform()
    assert scene.camera == Camera() and scene.render == Render()
    assert scene.ambient == (1.0, 1.0, 1.0)
    assert scene.lights[0] == Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    assert scene.lights[1] == Light("point", (2.0, 1.0, 3.0), (0.5, 0.5, 0.5))


@pytest.mark.parametrize(
    "text,expected",
    [
        ("#cc4d33", (0xCC / 255, 0x4D / 255, 0x33 / 255)),
        ("hsv(120, 0.5, 0.8)", colorsys.hsv_to_rgb(120 / 360, 0.5, 0.8)),
        ("hsv(0, 0, 1)", (1.0, 1.0, 1.0)),
        (0.5, (0.5, 0.5, 0.5)),
    ],
)
def test_colour_table_examples(text, expected):
    assert _section().count(str(text).split(",")[0]) >= 1
    assert parse_color(text, "c") == pytest.approx(expected, abs=1e-12)
