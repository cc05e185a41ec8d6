"""The window's parts that need no display: the one command dispatch the window and the
notebook share (surfaces/commands.py), the loader's typed results (surfaces/loader.py), and
the scene a command line names (surfaces/arguments.py), each against values the test sets."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from viewer.files import stamp
from viewer.scene.spec import Light, Material, MeshSpec, Render, Scene
from viewer.surfaces import commands
from viewer.surfaces import state as st


class FakeHost:
    """A surface as the dispatch sees it, recording what it was asked."""

    def __init__(self, n_lights: int, controller: object | None = None) -> None:
        self.state = st.State(shading="phong", materials=(Material(n=8.0, ks=0.5),))
        self._n, self.controller, self.asked = n_lights, controller, []

    @property
    def n_lights(self) -> int:
        return self._n

    def screenshot(self) -> None:
        self.asked.append("screenshot")

    def help(self) -> None:
        self.asked.append("help")

    def quit(self) -> None:
        self.asked.append("quit")


class FakeController:
    def __init__(self) -> None:
        self.calls: list[str] = []

    def toggle_projection(self) -> None:
        self.calls.append("projection")

    def reset(self) -> None:
        self.calls.append("reset")


def test_state_commands_go_through_the_state_table():
    h = FakeHost(1)
    commands.run(h, "shading flat")
    commands.run(h, "n x2")
    commands.run(h, "ks -0.1")
    commands.run(h, "term specular")
    assert h.state.shading == "flat"
    assert h.state.materials[0].n == 16.0 and h.state.materials[0].ks == pytest.approx(0.4)
    assert h.state.terms.specular is False and h.asked == []


def test_lights_cycle_uses_the_hosts_light_count():
    h = FakeHost(3)
    seen = []
    for _ in range(4):
        commands.run(h, "lights cycle")
        seen.append(h.state.light)
    assert seen == [0, 1, 2, -1]  # all -> 1 -> 2 -> 3 -> all
    one = FakeHost(1)
    commands.run(one, "lights cycle")
    assert one.state.light == -1  # one light: nothing to cycle


def test_camera_commands_reach_the_controller_and_need_one():
    c = FakeController()
    h = FakeHost(1, c)
    commands.run(h, "camera projection")
    commands.run(h, "camera reset")
    assert c.calls == ["projection", "reset"]
    bare = FakeHost(1)  # nothing loaded yet: no controller, nothing happens
    before = bare.state
    commands.run(bare, "camera projection")
    commands.run(bare, "camera reset")
    assert bare.state is before and bare.asked == []


def test_surface_commands_are_the_hosts_own():
    h = FakeHost(1)
    before = h.state
    for name in ("screenshot", "help", "quit", "no such command"):
        commands.run(h, name)
    assert h.asked == ["screenshot", "help", "quit"] and h.state is before


def test_n_lights_counts_the_default_kit_as_one():
    assert commands.n_lights(Scene(meshes=(), lights=None)) == 1
    two = (Light("directional", (0.0, 0.0, -1.0), (1.0, 1.0, 1.0)),) * 2
    assert commands.n_lights(Scene(meshes=(), lights=two)) == 2


def test_scene_from_args_lays_the_flags_over_the_scene(tmp_path):
    from viewer.surfaces.arguments import scene_file, scene_from_args

    base = Scene(meshes=(), render=Render(width=160, height=120, shading="phong"))
    flags = dict(side_files=None, normals=None, crease_angle=None, encoding=None)
    show = argparse.Namespace(input=None, shading="flat", size=(64, 48), samples=0, **flags)
    s = scene_from_args(show, base)  # a show namespace: no --eye, --target, --fov
    assert (s.render.shading, s.render.width, s.render.height) == ("flat", 64, 48)
    assert s.camera == base.camera
    shot = argparse.Namespace(
        input=None, shading="all", size=None, samples=None, eye=(0.0, 0.0, 5.0),
        target=None, fov=30.0, up=None, view=None, debug_nonfinite=False, **flags,
    )  # fmt: skip
    s = scene_from_args(shot, base)
    assert s.render.shading == "phong"  # --shading all keeps the scene's own method
    assert s.camera.eye == (0.0, 0.0, 5.0) and s.camera.fov == 30.0
    assert scene_file(str(tmp_path / "a.TOML")) == [tmp_path / "a.TOML"]
    assert scene_file(str(tmp_path / "a.ply")) == [] and scene_file(None) == []


def test_the_loader_posts_typed_results_in_order(tmp_path):
    import trimesh

    from viewer.geometry.loading import GeometryCache
    from viewer.surfaces.loader import Built, Failed, Full, Loader, Proxy, Request

    p = tmp_path / "s.ply"
    trimesh.creation.icosphere(subdivisions=2).export(p)  # 320 cells
    scene = Scene(meshes=(MeshSpec(path=p),), render=Render(frame_budget_ms=0.0))
    woken = []
    loader = Loader(GeometryCache(), lambda: scene, lambda s: [p], lambda: woken.append(1))
    gen = loader.start(Request(scene, [p], 0, first=True))
    loader.job.join(30)
    results = loader.take()
    assert [type(r) for r in results] == [Full, Built]  # no budget: no proxies, no preview
    full = results[0]
    assert full.gen == gen == 1 and full.paths == [p]
    assert full.before == (stamp(p),)  # stamped before the read
    nodes = np.asarray(trimesh.load(p).vertices)
    assert len(full.loaded.geometries[0].nodes) == len(nodes)
    assert full.loaded.geometries[0].has_node_normals  # prepared off the loop
    assert len(woken) == len(results) and loader.take() == []
    assert not any(isinstance(r, Proxy) for r in results)
    (tmp_path / "bad.ply").write_bytes(b"ply\nformat nonsense\nend_header\n")
    bad = Scene(meshes=(MeshSpec(path=tmp_path / "bad.ply"),))
    gen = loader.start(Request(bad, [p], 0))
    loader.job.join(30)
    (failed,) = loader.take()
    assert isinstance(failed, Failed) and failed.gen == 2 and failed.paths == [p]


def test_a_frame_in_pieces_is_abandoned_on_new_input():
    """Window's Shown.changed_since: the state or view replaced (an equal copy too: they are
    compared by identity), a screenshot asked for, a drag begun or ended; the same again is
    no change."""
    from viewer.surfaces.window import Shown

    state, view = [1], [2]  # stand-ins (tests are not type-checked): only identity matters
    shown = Shown(state, view, False, True)
    assert not Shown(state, view, False, True).changed_since(shown)
    for now in (
        Shown([1], view, False, True),
        Shown(state, [2], False, True),
        Shown(state, view, True, True),
        Shown(state, view, False, False),
    ):
        assert now.changed_since(shown)
