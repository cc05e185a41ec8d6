"""The window's bindings: ONE table of key, modifiers, command, group and doc.

The window dispatches through `lookup`, `H` prints `help_text()`, and docs/window.md's key
table is `markdown()` (`python -m viewer.surfaces.bindings --markdown`; a test checks they agree).
Keys are the characters typed (so `+` is whatever key types a plus on the user's layout),
or the names of keys that type nothing (Tab, Esc, F12); mouse rows are documentation for
the gestures the window handles itself.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Binding:
    key: str
    mods: str  # "" or "Shift"
    command: str
    group: str
    doc: str

    @property
    def label(self) -> str:
        return f"{self.mods}+{self.key}" if self.mods else self.key


NAMED_KEYS = ("Tab", "Esc", "F12")
MOUSE = ("Left drag", "Right drag", "Shift+Left drag", "Scroll", "Left click")

BINDINGS: tuple[Binding, ...] = (
    Binding("F", "", "shading flat", "shading", "flat: the model once per cell, at its centre"),
    Binding("G", "", "shading gouraud", "shading", "Gouraud: once per node, colours interpolated"),
    Binding(
        "P", "", "shading phong", "shading", "Phong: node normals interpolated, once per pixel"
    ),
    Binding("Tab", "", "shading cycle", "shading", "cycle flat -> Gouraud -> Phong"),
    Binding("1", "", "term ambient", "terms", "toggle the ambient term ka Ca Ia"),
    Binding("2", "", "term diffuse", "terms", "toggle the diffuse term kd Cd max(N.L, 0)"),
    Binding("3", "", "term specular", "terms", "toggle the specular term ks Cs max(V.R, 0)^n"),
    Binding("4", "", "term emission", "terms", "toggle the emission term Ie"),
    Binding("L", "", "lights cycle", "lights", "cycle the lights: all, then each alone"),
    Binding("L", "Shift", "headlight", "lights", "toggle a headlight along the view direction"),
    Binding("+", "", "n x2", "material", "specular exponent n times 2 (narrower highlight)"),
    Binding("-", "", "n /2", "material", "specular exponent n divided by 2 (wider highlight)"),
    Binding("[", "", "ks -0.1", "material", "specular coefficient ks down by 0.1"),
    Binding("]", "", "ks +0.1", "material", "specular coefficient ks up by 0.1"),
    Binding("W", "", "wireframe", "display", "wireframe overlay of the cells"),
    Binding("N", "", "node normals", "display", "node normals as short segments"),
    Binding("B", "", "cull back", "display", "back-face culling"),
    Binding("A", "", "axes", "display", "the X, Y, Z axes triad in the bottom-left corner"),
    Binding("X", "", "bounds", "display", "the bounding box with ticks and labelled values"),
    Binding("C", "", "scalar bar", "display", "the shown field's scalar bar (colour bar)"),
    Binding("O", "", "camera projection", "camera", "perspective / orthographic"),
    Binding("R", "", "camera reset", "camera", "reset the camera to the framing"),
    Binding("Left drag", "", "camera orbit", "camera", "orbit around the target"),
    Binding("Right drag", "", "camera pan", "camera", "pan"),
    Binding("Left drag", "Shift", "camera pan", "camera", "pan"),
    Binding("Scroll", "", "camera zoom", "camera", "zoom towards the target"),
    Binding(
        "Left click",
        "",
        "pick",
        "window",
        "print the node under the cursor: index, position, field value (no drag)",
    ),
    Binding("I", "", "picking", "window", "toggle picking on a click (on at start)"),
    Binding(
        "S",
        "",
        "screenshot",
        "window",
        "screenshot of the window to ./viewer-NNNN.png, its scene to ./viewer-NNNN.toml",
    ),
    Binding("F12", "", "screenshot", "window", "screenshot (as S)"),
    Binding("H", "", "help", "window", "print this table"),
    Binding("Esc", "", "quit", "window", "quit"),
    Binding("Q", "", "quit", "window", "quit"),
)

_KEYS: dict[tuple[str, str], str] = {}
_DRAGS: dict[tuple[str, str], str] = {}  # ("Left", "Shift") -> "camera pan"
for _b in BINDINGS:
    if _b.key not in MOUSE:
        _KEYS[(_b.key, _b.mods)] = _b.command
    elif _b.key.endswith(" drag"):
        _DRAGS[(_b.key.removesuffix(" drag"), _b.mods)] = _b.command


def drag(button: str, shift: bool) -> str | None:
    """The command a drag with this button ("Left", "Right") starts, from the table: every
    surface (the window, a figure's window, the notebook widget) reads it here. Shift with
    a button the table binds only plain drags the plain command (Shift+Right pans)."""
    plain = _DRAGS.get((button, ""))
    return _DRAGS.get((button, "Shift"), plain) if shift else plain


def glfw_drag(glfw: Any, button: int, mods: int) -> str | None:
    """drag() for a GLFW mouse button and modifier bits (the window and a figure's window)."""
    which = {glfw.MOUSE_BUTTON_LEFT: "Left", glfw.MOUSE_BUTTON_RIGHT: "Right"}.get(button)
    return drag(which, bool(mods & glfw.MOD_SHIFT)) if which else None


def lookup(key: str, mods: str = "") -> str | None:
    """The command bound to a key: a typed character ("l", "L", "+") or a named key."""
    if len(key) == 1 and key.isalpha():
        key, mods = key.upper(), ("Shift" if key.isupper() else mods)
    return _KEYS.get((key, mods))


def _merged() -> list[tuple[str, str, str]]:
    """(keys, group, doc) with the keys of one command and doc joined: `S, F12`."""
    rows: list[tuple[list[str], str, str, str]] = []
    for b in BINDINGS:
        for r in rows:
            if r[3] == b.command and r[1] == b.group and (b.doc == r[2] or "(as " in b.doc):
                r[0].append(b.label)
                break
        else:
            rows.append(([b.label], b.group, b.doc, b.command))
    return [(", ".join(k), g, d) for k, g, d, _ in rows]


def help_text() -> str:
    lines, group = [], None
    for keys, g, doc in _merged():
        if g != group:
            lines.append(f"{g}:")
            group = g
        lines.append(f"  {keys:<30} {doc}")
    return "\n".join(lines)


def markdown() -> str:
    """The key table of docs/window.md (generated from BINDINGS)."""
    out = ["| Key | Group | Does |", "|---|---|---|"]
    for keys, g, doc in _merged():
        ks = ", ".join(f"`{k}`" for k in keys.split(", "))
        out.append(f"| {ks} | {g} | {doc.replace('|', '&#124;')} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    print(markdown() if "--markdown" in args else help_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
