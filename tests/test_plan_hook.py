"""Draws.plan_hook: the seam benchmarks/specialisation.py draws its general program through.

The hook's plan must be the one drawn (its key in `Renderer.plans`, not plan.py's), and the
all-features program with zero-valued extra terms must give the specialised pixels."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

from viewer.checking.reference import write_ply
from viewer.rendering.plan import HAS_EMISSION, HAS_SPECULAR, NUM_POINT_LIGHTS, MeshPlan
from viewer.rendering.programs import ProgramKey
from viewer.rendering.renderer import Renderer
from viewer.scene import spec as sc

DIR = sc.Light("directional", (-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


def scene(path, shading: str) -> sc.Scene:
    s = sc.load(None)
    mat = dataclasses.replace(s.meshes[0].material, ks=0.0, emission=(0.0, 0.0, 0.0))
    mesh = dataclasses.replace(s.meshes[0], path=path, material=mat)
    r = dataclasses.replace(s.render, shading=shading, width=64, height=48, samples=0)
    return dataclasses.replace(s, meshes=(mesh,), lights=(DIR,), render=r)


def everything(plan: MeshPlan, frame) -> MeshPlan:
    """plan.py's defines with the terms this scene leaves out (emission, specular, a point
    light slot) compiled in: their uniforms stay zero, so the picture must not change."""
    d = dict(plan.key.defines)
    d.update({HAS_EMISSION: "", HAS_SPECULAR: "", NUM_POINT_LIGHTS: "1"})
    return MeshPlan(ProgramKey(plan.key.method, tuple(d.items())), plan.attributes)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "phong"])
def test_the_hooks_plan_is_drawn_with_the_same_pixels(renderer, tmp_path, shading):
    m = trimesh.creation.icosphere(subdivisions=2)
    path = write_ply(tmp_path / "ball.ply", np.asarray(m.vertices), np.asarray(m.faces))
    s = scene(path, shading)
    special = renderer.render(s)
    spec_key = renderer.plans[0].key
    assert HAS_SPECULAR not in dict(spec_key.defines)  # ks = 0: left out by plan.py
    seen = []

    def hook(plan: MeshPlan, frame) -> MeshPlan:
        seen.append(plan.key)
        return everything(plan, frame)

    gen = Renderer(ctx=renderer.ctx)  # set before its first frame, as the benchmark does
    gen.draws.plan_hook = hook
    try:
        general = gen.render(s)
        key = gen.plans[0].key
    finally:
        gen.release()
    assert seen and seen[0] == spec_key  # the hook saw plan.py's plan
    assert key != spec_key and dict(key.defines)[NUM_POINT_LIGHTS] == "1"
    assert HAS_SPECULAR in dict(key.defines) and HAS_EMISSION in dict(key.defines)
    assert special.mean() > 5  # the ball is drawn
    assert np.abs(special.astype(int) - general.astype(int)).max() <= 1
