"""The wireframe overlay, checked on pixels against an independent projection.

A square of two cells faces an orthographic camera; its corners are placed so that its
sides run through pixel centres (computed here from the camera's definition, not by the
renderer). The lines are drawn without multisampling, so with and without MSAA every pixel
a side or the diagonal runs through is exactly the wire colour, round(255 * 0.05) = 13, and
pixels away from every edge are what the square is without the overlay.
"""

from __future__ import annotations

import numpy as np
import pytest

from viewer.checking import reference as ref
from viewer.scene.spec import Camera, Material, MeshSpec, Render, Scene

pytestmark = pytest.mark.gpu

W, H, HEIGHT = 320, 240, 2.0  # image size; the orthographic view's height in world units
WIRE = 13  # round(255 * WIRE_COLOR)
LEFT, RIGHT, TOP, BOTTOM = 64.5, 255.5, 48.5, 191.5  # the square's sides, in pixel centres


def world(x: float, row: float) -> tuple[float, float]:
    """Pixel coordinates (x right, row down, centres at .5) -> world x, y on z = 0, for an
    orthographic camera at +z looking at the origin, up +y, HEIGHT tall."""
    half_w, half_h = HEIGHT * W / H / 2.0, HEIGHT / 2.0
    return (x / (W / 2.0) - 1.0) * half_w, (1.0 - row / (H / 2.0)) * half_h


def scene(path, samples: int, wireframe: bool) -> Scene:
    return Scene(
        meshes=(MeshSpec(path=path, material=Material(ka=1.0)),),
        camera=Camera(
            eye=(0.0, 0.0, 5.0),
            target=(0.0, 0.0, 0.0),
            up=(0.0, 1.0, 0.0),
            projection="orthographic",
            height=HEIGHT,
        ),  # fmt: skip
        lights=(),
        render=Render(shading="flat", width=W, height=H, samples=samples, wireframe=wireframe),
    )


def distance_to_segment(px: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = b - a
    t = np.clip(((px - a) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(px - (a + t[..., None] * d), axis=-1)


@pytest.mark.parametrize("samples", [0, 4])
def test_wireframe_lines_are_the_wire_colour_and_touch_nothing_else(renderer, tmp_path, samples):
    corners = [(LEFT, BOTTOM), (RIGHT, BOTTOM), (RIGHT, TOP), (LEFT, TOP)]
    nodes = np.array([[*world(x, row), 0.0] for x, row in corners])
    path = ref.write_ply(tmp_path / "square.ply", nodes, np.array([[0, 1, 2], [0, 2, 3]]))
    wired = renderer.render(scene(path, samples, True)).astype(int)
    plain = renderer.render(scene(path, samples, False)).astype(int)

    rows, cols = np.mgrid[0:H, 0:W]
    centres = np.stack([cols + 0.5, rows + 0.5], -1).astype(float)
    pts = np.array(corners)
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)]  # the sides and the shared diagonal
    dist = np.min([distance_to_segment(centres, pts[i], pts[j]) for i, j in edges], axis=0)
    ends = np.min(np.linalg.norm(centres[:, :, None, :] - pts, axis=-1), axis=-1)

    on = (dist < 0.2) & (ends > 2.0)  # a line runs through the pixel's centre
    assert on.sum() > 4 * 150  # the sides and the diagonal were checked
    assert (wired[on] == WIRE).all(), np.unique(wired[on], axis=0)[:5]
    away = dist > 1.5
    assert np.array_equal(wired[away], plain[away])  # the overlay touches nothing else
    inside = away & (centres[..., 0] > LEFT) & (centres[..., 0] < RIGHT)
    inside &= (centres[..., 1] > TOP) & (centres[..., 1] < BOTTOM)
    assert (plain[inside] != WIRE).any(axis=-1).all()  # the square is not wire coloured
