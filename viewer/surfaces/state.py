"""The window's state as plain data, and the keyboard commands as pure functions of it.

No GL and no glfw: each command returns a new `State`; `frame()` turns a state and the
controller's view into the renderer's `Frame`, and `snapshot()` into a scene that
`viewer shot` renders to the same pixels (terms switched off become zero coefficients,
which the plan leaves out exactly as it leaves out a switched-off term).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import cast

from viewer.rendering import camera as cam
from viewer.rendering.frame import Frame
from viewer.rendering.lights import default_lights
from viewer.rendering.plan import Terms
from viewer.scene.spec import SHADINGS, Light, Material, Scene, Vec3

TERM_NAMES = ("ambient", "diffuse", "specular", "emission")
HEADLIGHT = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class State:
    """What the keys change; the camera lives in the controller."""

    shading: str
    materials: tuple[Material, ...]
    terms: Terms = Terms()
    light: int = -1  # -1: all of the scene's lights; i: light i alone
    headlight: bool = False
    wireframe: bool = False
    node_normals: bool = False
    cull_back: bool = False
    picking: bool = True  # a click without drag prints the point under it (`I` toggles)
    axes: bool = False
    bounds: bool = False
    scalar_bar: bool = True  # on in the window: drawn where a field is shown (a legend)

    @classmethod
    def of(cls, scene: Scene) -> State:
        r = scene.render
        return cls(
            shading=r.shading,
            materials=tuple(m.material for m in scene.meshes),
            wireframe=r.wireframe,
            node_normals=r.node_normals,
            cull_back=r.cull_back,
            axes=r.axes,
            bounds=r.bounds,
        )

    def reloaded(self, scene: Scene) -> State:
        """A reload takes the file's meshes and materials and keeps the keyboard toggles."""
        n = len(scene.lights) if scene.lights is not None else 1
        return dataclasses.replace(
            self,
            materials=tuple(m.material for m in scene.meshes),
            light=self.light if self.light < n else -1,
        )


def scene_lights(scene: Scene, view: cam.View) -> tuple[Light, ...]:
    """The scene's lights; the default kit (key and fill) turns with the moving eye."""
    return tuple(scene.lights) if scene.lights is not None else default_lights(view)


def frame(state: State, scene: Scene, view: cam.View) -> Frame:
    lights = scene_lights(scene, view)
    if state.light >= 0:
        lights = lights[state.light : state.light + 1]
    if state.headlight:
        forward = cast(Vec3, tuple(float(x) for x in view.forward))  # a 3-vector
        lights = (*lights, Light("directional", forward, HEADLIGHT))
    return Frame(
        view=view,
        lights=lights,
        shading=state.shading,
        terms=state.terms,
        materials=state.materials,
    )


def render_scene(state: State, scene: Scene) -> Scene:
    """The scene with the overlay and culling toggles the renderer reads from `render`."""
    r = dataclasses.replace(
        scene.render,
        wireframe=state.wireframe,
        node_normals=state.node_normals,
        cull_back=state.cull_back,
        axes=state.axes,
        bounds=state.bounds,
        scalar_bar=state.scalar_bar,
    )
    return dataclasses.replace(scene, render=r)


def baked_materials(state: State) -> tuple[Material, ...]:
    """Switched-off terms as zero coefficients: the plan leaves both out the same way."""
    t = state.terms
    out = []
    for m in state.materials:
        kw: dict = {}
        if not t.ambient:
            kw["ka"] = 0.0
        if not t.diffuse:
            kw["kd"] = 0.0
        if not t.specular:
            kw["ks"] = 0.0
        if not t.emission:
            kw["emission"] = (0.0, 0.0, 0.0)
        out.append(dataclasses.replace(m, **kw))
    return tuple(out)


def snapshot(state: State, scene: Scene, view: cam.View, size: tuple[int, int]) -> Scene:
    """The whole current state as a scene: `viewer shot` on its TOML gives the same pixels."""
    from viewer.rendering.frame import resolved_scene

    f = dataclasses.replace(
        frame(state, scene, view), terms=Terms(), materials=baked_materials(state)
    )
    s = resolved_scene(render_scene(state, scene), f)
    w, h = size
    return dataclasses.replace(s, render=dataclasses.replace(s.render, width=w, height=h))


# --------------------------------------------------------------------------- commands


def _shading(name: str) -> Callable[[State], State]:
    return lambda s: dataclasses.replace(s, shading=name)


def _cycle_shading(s: State) -> State:
    return dataclasses.replace(s, shading=SHADINGS[(SHADINGS.index(s.shading) + 1) % 3])


def _term(name: str) -> Callable[[State], State]:
    def toggle(s: State) -> State:
        t = dataclasses.replace(s.terms, **{name: not getattr(s.terms, name)})
        return dataclasses.replace(s, terms=t)

    return toggle


def _materials(fn: Callable[[Material], dict]) -> Callable[[State], State]:
    return lambda s: dataclasses.replace(
        s, materials=tuple(dataclasses.replace(m, **fn(m)) for m in s.materials)
    )


def _flag(name: str) -> Callable[[State], State]:
    # mypy checks each field's type against the dict's; name is one of State's bool fields
    return lambda s: dataclasses.replace(s, **{name: not getattr(s, name)})  # type: ignore[arg-type]


def cycle_light(s: State, n_lights: int) -> State:
    """all -> light 0 alone -> light 1 alone -> ... -> all (one light: nothing to cycle)."""
    nxt = s.light + 1
    return dataclasses.replace(s, light=-1 if nxt >= n_lights or n_lights < 2 else nxt)


COMMANDS: dict[str, Callable[[State], State]] = {
    "shading flat": _shading("flat"),
    "shading gouraud": _shading("gouraud"),
    "shading phong": _shading("phong"),
    "shading cycle": _cycle_shading,
    **{f"term {t}": _term(t) for t in TERM_NAMES},
    "n x2": _materials(lambda m: {"n": m.n * 2.0}),
    "n /2": _materials(lambda m: {"n": m.n / 2.0}),
    "ks -0.1": _materials(lambda m: {"ks": max(0.0, round(m.ks - 0.1, 10))}),
    "ks +0.1": _materials(lambda m: {"ks": round(m.ks + 0.1, 10)}),
    "headlight": _flag("headlight"),
    "wireframe": _flag("wireframe"),
    "node normals": _flag("node_normals"),
    "cull back": _flag("cull_back"),
    "picking": _flag("picking"),
    "axes": _flag("axes"),
    "bounds": _flag("bounds"),
    "scalar bar": _flag("scalar_bar"),
}
# Commands that need more than the state: the light count, the controller, the window.
LIGHT_COMMANDS = ("lights cycle",)
CAMERA_COMMANDS = ("camera projection", "camera reset", "camera orbit", "camera pan", "camera zoom")
WINDOW_COMMANDS = ("screenshot", "help", "quit", "pick")  # pick: the window's click


def describe(
    state: State,
    n_lights: int,
    frame_ms: float | None,
    projection: str = "perspective",
    level: str | None = None,
    loading: str = "",
) -> str:
    """The window title: method, terms on, n, ks, lights, toggles, the level of detail on
    screen ("full", "proxy 20k": what a moving camera sees), what is still loading, and
    the frame time."""
    t = state.terms
    terms = "".join(
        c if on else "-"
        for c, on in zip("ADSE", (t.ambient, t.diffuse, t.specular, t.emission), strict=True)
    )
    m = state.materials[0] if state.materials else Material()
    lights = "all" if state.light < 0 else f"{state.light + 1}/{n_lights}"
    lights = f"{lights} ({n_lights})" if state.light < 0 else lights
    parts = [
        state.shading,
        f"terms {terms}",
        f"n {m.n:g}",
        f"ks {m.ks:g}",
        f"lights {lights}{' +head' if state.headlight else ''}",
    ]
    for on, word in (
        (state.wireframe, "wire"),
        (state.node_normals, "normals"),
        (state.cull_back, "cull"),
        (state.axes, "axes"),
        (state.bounds, "bounds"),
        (projection == "orthographic", "ortho"),
    ):
        if on:
            parts.append(word)
    if level:
        parts.append(level)
    if loading:
        parts.append(f"loading {loading}")
    if frame_ms is not None:
        parts.append(f"{frame_ms:.1f} ms")
    return " | ".join(parts)
