"""Viewing in float64: matrices against pyrr (an independent implementation of the OpenGL
conventions; its matrices are row-vector, so we compare with their transposes), the framing
rule by projecting the bounding sphere, fitted near/far, and the degenerate cases."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from pyrr import matrix44

from viewer.errors import SceneError
from viewer.rendering import camera as cam
from viewer.rendering.framing import FRAME_MARGIN
from viewer.rendering.lights import default_lights
from viewer.rendering.matrices import look_at, orthographic, perspective
from viewer.scene.spec import Camera

RNG = np.random.default_rng(7)


def sphere_points(centre, radius, n=20000):
    d = RNG.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return np.asarray(centre) + radius * d


def to_ndc(view: cam.View, pts: np.ndarray) -> np.ndarray:
    m = view.projection_matrix() @ view.view_matrix()
    h = np.c_[pts, np.ones(len(pts))] @ m.T
    return h[:, :3] / h[:, 3:]


# --------------------------------------------------------------------------- matrices


@pytest.mark.parametrize(
    "eye, target, up",
    [
        ((1, 2, 3), (0, 0, 0), (0, 1, 0)),
        ((0, 0, 5), (0, 0, 0), (0, 1, 0)),
        ((-3, 0.5, -2), (1, 1, 1), (0, 0, 1)),
        ((1e7, 1e7, 1e7 + 4), (1e7, 1e7, 1e7), (0, 1, 0)),
        ((2, 2, 2), (0, 0, 0), (0.3, 1, -0.2)),  # up not perpendicular: made so
    ],
)
def test_look_at_matches_pyrr(eye, target, up):
    eye, target, up = (np.asarray(v, np.float64) for v in (eye, target, up))
    expected = matrix44.create_look_at(eye, target, up, dtype=np.float64).T
    got = look_at(eye, target, up)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-9 * np.abs(eye).max())
    # And by definition: the eye goes to the origin, the target onto -z.
    np.testing.assert_allclose(got @ [*eye, 1], [0, 0, 0, 1], atol=1e-9 * np.abs(eye).max())
    t = got @ [*target, 1]
    assert abs(t[0]) < 1e-6 and abs(t[1]) < 1e-6 and t[2] < 0


@pytest.mark.parametrize(
    "fov, aspect, near, far",
    [(30, 4 / 3, 0.5, 10), (90, 1, 0.01, 1000), (5, 0.5, 3, 4), (170, 2.5, 1e-3, 1e3)],
)
def test_perspective_matches_pyrr(fov, aspect, near, far):
    expected = matrix44.create_perspective_projection(fov, aspect, near, far, dtype=np.float64).T
    np.testing.assert_allclose(perspective(fov, aspect, near, far), expected, rtol=1e-12)


@pytest.mark.parametrize("height, aspect, near, far", [(2, 4 / 3, 0.5, 10), (0.01, 0.5, 1, 2)])
def test_orthographic_matches_pyrr(height, aspect, near, far):
    w = height * aspect
    expected = matrix44.create_orthogonal_projection(
        -w / 2, w / 2, -height / 2, height / 2, near, far, dtype=np.float64
    ).T
    np.testing.assert_allclose(
        orthographic(height, aspect, near, far), expected, rtol=1e-12, atol=1e-15
    )


# --------------------------------------------------------------------------- framing


@pytest.mark.parametrize("aspect", [4 / 3, 1.0, 0.5, 3.0])
@pytest.mark.parametrize("fov", [30.0, 60.0, 10.0])
def test_framing_sphere_fills_narrower_fov_with_margin(aspect, fov):
    centre, r = np.array([1.0, -2.0, 0.5]), 0.7
    view = cam.frame(Camera(fov=fov), centre, r, aspect)
    np.testing.assert_array_equal(view.target, centre)
    # Eye straight along +z from the target (y-up default direction).
    d = view.eye - centre
    assert d[0] == 0 and d[1] == 0 and d[2] > 0
    # The sphere enlarged by the margin is tangent to the narrower pair of frustum planes.
    ndc = to_ndc(view, sphere_points(centre, r * FRAME_MARGIN))
    narrow = 1 if aspect >= 1 else 0
    assert np.abs(ndc[:, narrow]).max() == pytest.approx(1.0, abs=2e-3)
    assert np.abs(ndc[:, 1 - narrow]).max() <= 1.0 + 1e-9
    # The sphere itself is inside the view and inside near/far (no clipping).
    ndc = to_ndc(view, sphere_points(centre, r))
    assert np.abs(ndc).max() < 1.0
    # Independent distance: tangent cone half angle = the narrower half fov.
    half_v = math.radians(fov) / 2
    half = min(half_v, math.atan(math.tan(half_v) * aspect))
    assert np.linalg.norm(d) == pytest.approx(FRAME_MARGIN * r / math.sin(half), rel=1e-12)


def test_fitted_near_far_bracket_the_sphere():
    centre, r = np.zeros(3), 1.0
    view = cam.frame(Camera(eye=(0.0, 0.0, 5.0)), centre, r, 1.0)
    assert view.near == pytest.approx(0.99 * 4.0) and view.far == pytest.approx(1.01 * 6.0)
    pts = sphere_points(centre, r)
    z = to_ndc(view, pts)[:, 2]
    assert -1.0 < z.min() and z.max() < 1.0  # nothing clipped
    depth = -(np.c_[pts, np.ones(len(pts))] @ view.view_matrix().T)[:, 2]
    assert view.near < depth.min() < 1.02 * view.near  # tight on both sides
    assert 0.98 * view.far < depth.max() < view.far


def test_eye_inside_sphere_keeps_near_positive():
    view = cam.frame(Camera(eye=(0.0, 0.0, 0.2)), np.zeros(3), 1.0, 1.0)
    assert view.far == pytest.approx(1.01 * 1.2)
    assert view.near == pytest.approx(view.far * 1e-4)
    assert np.isfinite(view.projection_matrix()).all()


def test_scene_behind_the_eye_still_gives_valid_matrices():
    view = cam.frame(Camera(eye=(0.0, 0.0, -5.0), target=(0.0, 0.0, -10.0)), np.zeros(3), 1.0, 1)
    assert 0 < view.near < view.far
    assert np.isfinite(view.projection_matrix() @ view.view_matrix()).all()


def test_given_near_or_far_only():
    v = cam.frame(Camera(eye=(0.0, 0.0, 5.0), far=3.0), np.zeros(3), 1.0, 1.0)
    assert v.far == 3.0 and 0 < v.near < 3.0
    v = cam.frame(Camera(eye=(0.0, 0.0, 5.0), near=8.0), np.zeros(3), 1.0, 1.0)
    assert v.near == 8.0 and v.far > 8.0
    with pytest.raises(SceneError, match="near"):
        cam.frame(Camera(eye=(0.0, 0.0, 5.0), near=4.0, far=2.0), np.zeros(3), 1.0, 1.0)


def test_z_up_frames_a_front_view_upright():
    view = cam.frame(Camera(up=(0.0, 0.0, 1.0)), np.zeros(3), 1.0, 4 / 3)
    d = view.eye / np.linalg.norm(view.eye)
    np.testing.assert_allclose(d, [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(view.up, [0, 0, 1], atol=1e-15)
    # A point above the centre (+z) lands in the upper half of the image.
    assert to_ndc(view, np.array([[0.0, 0.0, 0.5]]))[0, 1] > 0.1


def test_orthographic_default_height_frames_the_sphere():
    for aspect in (4 / 3, 0.5):
        view = cam.frame(Camera(projection="orthographic"), np.zeros(3), 2.0, aspect)
        assert view.height == pytest.approx(2 * FRAME_MARGIN * 2.0 / min(1.0, aspect))
        ndc = to_ndc(view, sphere_points(np.zeros(3), 2.0 * FRAME_MARGIN))
        narrow = 1 if aspect >= 1 else 0
        assert np.abs(ndc[:, narrow]).max() == pytest.approx(1.0, abs=1e-3)
    view = cam.frame(Camera(projection="orthographic", height=3.0), np.zeros(3), 2.0, 2.0)
    assert view.height == 3.0
    np.testing.assert_allclose(to_ndc(view, np.array([[3.0, 1.5, 0.0]]))[0, :2], [1, 1])


# --------------------------------------------------------------------------- degenerate cases


def test_eye_equal_target_is_an_error():
    with pytest.raises(SceneError, match="eye equals target"):
        cam.frame(Camera(eye=(1.0, 2.0, 3.0), target=(1.0, 2.0, 3.0)), np.zeros(3), 1.0, 1.0)
    # The eye defaults to the sphere centre target: eye at the centre is the same error.
    with pytest.raises(SceneError, match="eye equals target"):
        cam.frame(Camera(eye=(0.0, 0.0, 0.0)), np.zeros(3), 1.0, 1.0)
    with pytest.raises(SceneError):
        look_at(np.ones(3), np.ones(3), np.array([0.0, 1.0, 0.0]))


@pytest.mark.parametrize("up", [(0.0, 1.0, 0.0), (0.0, -3.0, 0.0)])
def test_up_parallel_to_view_falls_back(up, capsys):
    view = cam.frame(
        Camera(eye=(0.0, 5.0, 0.0), target=(0.0, 0.0, 0.0), up=up), np.zeros(3), 1.0, 1.0
    )
    assert "up is parallel to the view direction" in capsys.readouterr().err
    m = view.view_matrix()
    assert np.isfinite(m).all()
    r3 = m[:3, :3]
    np.testing.assert_allclose(r3 @ r3.T, np.eye(3), atol=1e-12)  # orthonormal
    assert abs(float(np.dot(view.up, view.forward))) < 1e-12


def test_zero_up_is_an_error():
    with pytest.raises(SceneError, match="up"):
        cam.frame(Camera(up=(0.0, 0.0, 0.0)), np.zeros(3), 1.0, 1.0)


@pytest.mark.parametrize("fov", [0.0, 180.0, -5.0, 200.0])
def test_fov_outside_0_180_is_an_error(fov):
    with pytest.raises(SceneError, match="fov"):
        cam.frame(Camera(fov=fov), np.zeros(3), 1.0, 1.0)


@pytest.mark.parametrize("fov", [1e-3, 0.5, 179.0, 179.999])
def test_extreme_fovs_give_finite_matrices(fov):
    view = cam.frame(Camera(fov=fov), np.zeros(3), 1.0, 1.5)
    m = view.projection_matrix() @ view.view_matrix()
    assert np.isfinite(m).all() and 0 < view.near < view.far
    assert np.abs(to_ndc(view, sphere_points(np.zeros(3), 1.0, 2000))).max() < 1.0


def test_no_nan_matrices_over_random_cameras():
    bad = 0
    for _ in range(300):
        eye = tuple(RNG.normal(size=3) * 10 ** RNG.uniform(-3, 6))
        target = tuple(RNG.normal(size=3) * 10 ** RNG.uniform(-3, 6))
        up = tuple(RNG.normal(size=3))
        c = Camera(
            eye=eye,
            target=target,
            up=up,
            fov=float(RNG.uniform(1, 170)),
            projection=str(RNG.choice(["perspective", "orthographic"])),
        )
        centre, r = RNG.normal(size=3) * 10, float(10 ** RNG.uniform(-4, 4))
        view = cam.frame(c, centre, r, float(RNG.uniform(0.2, 5)))
        m = view.projection_matrix() @ view.view_matrix(centre)
        bad += not np.isfinite(m).all()
    assert bad == 0


def test_bad_aspect_is_an_error():
    with pytest.raises(SceneError):
        cam.frame(Camera(), np.zeros(3), 1.0, 0.0)


# --------------------------------------------------------------------------- default light


@pytest.mark.parametrize("c", [Camera(), Camera(eye=(3.0, 1.0, -2.0), up=(0.0, 0.0, 1.0))])
def test_default_lights_are_the_kit_in_eye_space(c):
    """Key over the shoulder (-1,-1,-1) at 1, fill (2,1,-1) at 1/3, in eye coordinates."""
    view = cam.frame(c, np.zeros(3), 1.0, 4 / 3)
    key, fill = default_lights(view)
    assert key.type == fill.type == "directional"
    assert key.intensity == (1.0, 1.0, 1.0) and fill.intensity == (1 / 3, 1 / 3, 1 / 3)
    rot = view.view_matrix()[:3, :3]
    np.testing.assert_allclose(rot @ key.vector, -np.ones(3) / math.sqrt(3), atol=1e-12)
    np.testing.assert_allclose(rot @ fill.vector, np.array([2, 1, -1]) / math.sqrt(6), atol=1e-12)
    # The key is the single default light of earlier versions, bit for bit.
    f = view.forward
    r = np.cross(f, view.up)
    old = -r - view.up + f
    assert key.vector == tuple(float(x) for x in old / np.linalg.norm(old))


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], 1)


def test_default_kit_diffuse_sum_never_exceeds_one():
    """sum_i Ii max(N.L_i, 0) <= 1 for every unit normal: 200,000 normals on a sphere, plus
    the exact bound (the largest |sum of Ii L_i| over the subsets of lights, attained at N
    along that sum)."""
    view = cam.frame(Camera(), np.zeros(3), 1.0, 4 / 3)
    kit = default_lights(view)
    L = -np.array([k.vector for k in kit])
    intensity = np.array([k.intensity[0] for k in kit])
    N = _fibonacci_sphere(200_000)
    total = (np.maximum(N @ L.T, 0.0) * intensity).sum(axis=1)
    assert total.max() <= 1.0 + 1e-12
    assert total.max() > 0.999  # attained at the key's own direction: the bound is tight
    subsets = [intensity[:1] @ L[:1], intensity[1:] @ L[1:], intensity @ L]
    bound = max(float(np.linalg.norm(v)) for v in subsets)
    assert bound == pytest.approx(1.0)
    assert float(np.linalg.norm(intensity @ L)) == pytest.approx(
        math.sqrt(10 - 2 * math.sqrt(2)) / 3
    )
    # Every normal within 60 degrees of the view faces the key or the fill: none of it is
    # left to the ambient term alone.
    to_eye = -view.forward
    front = N[N @ to_eye > 0.5]
    assert (front @ L.T).max(axis=1).min() > 0.0


def test_camera_relative_view_matrix():
    # Subtracting the origin from eye and target is the same view of origin-relative nodes.
    view = cam.frame(Camera(eye=(1e7 + 1, 2e7, 3e7 + 4)), np.array([1e7, 2e7, 3e7]), 1.0, 1.0)
    origin = np.array([1e7, 2e7, 3e7])
    p = np.array([1e7 + 0.25, 2e7 - 0.5, 3e7 + 0.125])
    a = view.view_matrix(origin) @ [*(p - origin), 1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = view.view_matrix() @ [*p, 1]
    np.testing.assert_allclose(a, b, atol=1e-8)


def test_cross3_is_np_cross_bit_for_bit():
    """look_at's cross product: the same float64 operations as np.cross, so every view
    matrix (and pixel) is what it was; tiny, huge, signed-zero and non-finite inputs too."""
    from viewer.rendering.matrices import cross3

    rng = np.random.default_rng(7)
    special = [0.0, -0.0, 1e-310, -1e-200, 1e200, -1e308, np.inf, -np.inf, np.nan, 1.0]
    vecs = list(rng.standard_normal((300, 3)) * 10.0 ** rng.integers(-300, 300, (300, 1)))
    vecs += [np.array(rng.choice(special, 3)) for _ in range(300)]
    with np.errstate(all="ignore"):
        for a, b in zip(vecs, vecs[::-1], strict=True):
            want, got = np.cross(a, b), cross3(a, b)
            assert got.dtype == want.dtype and got.shape == (3,)
            assert np.array_equal(got.view(np.int64), want.view(np.int64)) or (
                np.array_equal(np.isnan(got), np.isnan(want))
                and np.array_equal(got[~np.isnan(got)], want[~np.isnan(want)])
            )
