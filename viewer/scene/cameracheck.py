"""The camera's checks in one place: the field of view's range, a zero up vector, an eye on
its target. The scene file (spec.py), the flags and keywords (overrides.py) and the framing
(rendering/camera.py) ask these, each wording the key its own way (`camera.fov` in a file,
`fov` for a keyword).
"""

from __future__ import annotations

from collections.abc import Sequence

# camera.fov, degrees: nearer 0 or 180, tan(fov/2) underflows or overflows in the framing
# (1e-200 was a ZeroDivisionError; 1e-100 still drew); tests/test_stiff.py frames a unit mesh
# at 1e5 with 8e-4. A closed range, the same for the scene, the flags and the keywords.
FOV_RANGE = (1e-6, 179.999)
UP_ZERO = "must not be the zero vector"  # what is wrong with an up of (0, 0, 0)
VIEW_UNDEFINED = "the view direction is undefined"  # why an eye may not be its target
EYE_ON_TARGET = f"camera: eye equals target; {VIEW_UNDEFINED}"


def fov_problem(fov: float) -> str | None:
    """What is wrong with a field of view of `fov` degrees (NaN included), or None."""
    if FOV_RANGE[0] <= fov <= FOV_RANGE[1]:
        return None
    return f"must be in {FOV_RANGE[0]:g}..{FOV_RANGE[1]:g} degrees, got {fov:g}"


def up_is_zero(up: Sequence[float]) -> bool:
    """Whether `up` (finite floats) is the zero vector, which names no direction."""
    return all(x == 0.0 for x in up)


def same_point(eye: Sequence[float], target: Sequence[float]) -> bool:
    """Whether eye and target are one point (IEEE equality: -0.0 is 0.0; give both as the
    same kind of sequence: tuples from a scene, lists from numpy's tolist())."""
    return eye == target
