"""One command dispatch for every surface: the window and the notebook widget run a command
of the bindings table (viewer/surfaces/bindings.py) through `run`, so a key does the same in
both. State commands are pure functions of the state (state.COMMANDS); the rest need the
light count, the camera controller, or the surface itself (a screenshot, help, quit), which
the surface provides as a `Host`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from viewer.surfaces import state as st

if TYPE_CHECKING:
    from viewer.scene.spec import Scene
    from viewer.surfaces.controller import Controller


class Host(Protocol):
    """What a surface gives the dispatch: its state, its lights, its controller (None while
    nothing is loaded), and its own way to take a screenshot, show help and quit."""

    state: st.State

    @property
    def n_lights(self) -> int: ...

    @property
    def controller(self) -> Controller | None: ...

    def screenshot(self) -> None: ...

    def help(self) -> None: ...

    def quit(self) -> None: ...


def n_lights(scene: Scene) -> int:
    """The lights `lights cycle` goes through (the default kit counts as one)."""
    return len(scene.lights) if scene.lights is not None else 1


def run(host: Host, name: str) -> None:
    """Run the command `name` on `host`; a camera command without a controller does nothing."""
    if name in st.COMMANDS:
        host.state = st.COMMANDS[name](host.state)
    elif name in st.LIGHT_COMMANDS:
        host.state = st.cycle_light(host.state, host.n_lights)
    elif name == "camera projection":
        if host.controller is not None:
            host.controller.toggle_projection()
    elif name == "camera reset":
        if host.controller is not None:
            host.controller.reset()
    elif name == "screenshot":
        host.screenshot()
    elif name == "help":
        host.help()
    elif name == "quit":
        host.quit()
