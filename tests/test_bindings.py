"""The bindings table: the issue's keys, every command handled, docs/window.md's table generated."""

from __future__ import annotations

import re
import subprocess
import sys
import types

from datapaths import ROOT

from viewer.surfaces import bindings, state

# The issue's list, written out here independently of the table.
ISSUE = {
    ("f", ""): "shading flat",
    ("g", ""): "shading gouraud",
    ("p", ""): "shading phong",
    ("Tab", ""): "shading cycle",
    ("1", ""): "term ambient",
    ("2", ""): "term diffuse",
    ("3", ""): "term specular",
    ("4", ""): "term emission",
    ("l", ""): "lights cycle",
    ("L", ""): "headlight",
    ("+", ""): "n x2",
    ("-", ""): "n /2",
    ("[", ""): "ks -0.1",
    ("]", ""): "ks +0.1",
    ("w", ""): "wireframe",
    ("n", ""): "node normals",
    ("b", ""): "cull back",
    ("o", ""): "camera projection",
    ("r", ""): "camera reset",
    ("s", ""): "screenshot",
    ("F12", ""): "screenshot",
    ("Esc", ""): "quit",
    ("q", ""): "quit",
    ("h", ""): "help",
}


def test_issue_keys_are_bound():
    for (key, mods), command in ISSUE.items():
        assert bindings.lookup(key, mods) == command, key


def test_drags_come_from_the_table():
    """The window, a figure's window and the notebook widget start drags from bindings.drag:
    left orbits, right and shift-left pan, shift-right still pans, a middle button nothing."""
    expected = {
        ("Left", False): "camera orbit",
        ("Left", True): "camera pan",
        ("Right", False): "camera pan",
        ("Right", True): "camera pan",
        ("Middle", False): None,
    }
    for (button, shift), command in expected.items():
        assert bindings.drag(button, shift) == command, (button, shift)


def test_glfw_buttons_and_shift_map_to_the_same_drags():
    """The two GLFW windows pass glfw's button and modifier values: GLFW's own constants
    (left 0, right 1, middle 2, Shift bit 1), written out here."""
    g = types.SimpleNamespace(MOUSE_BUTTON_LEFT=0, MOUSE_BUTTON_RIGHT=1, MOD_SHIFT=1)
    expected = {
        (0, 0): "camera orbit",
        (0, 1): "camera pan",
        (0, 2): "camera orbit",  # Ctrl alone: the plain drag
        (1, 0): "camera pan",
        (1, 1): "camera pan",
        (2, 0): None,
    }
    for (button, mods), command in expected.items():
        assert bindings.glfw_drag(g, button, mods) == command, (button, mods)


def test_unbound_keys_do_nothing():
    for key in ("z", "Z", "9", "=", "F1"):
        assert bindings.lookup(key) is None, key


def test_every_command_is_handled():
    handled = (
        set(state.COMMANDS)
        | set(state.LIGHT_COMMANDS)
        | set(state.CAMERA_COMMANDS)
        | set(state.WINDOW_COMMANDS)
    )
    used = {b.command for b in bindings.BINDINGS}
    assert used <= handled, used - handled
    assert set(state.COMMANDS) <= used  # no state command without a key


def test_no_key_is_bound_twice():
    keys = [(b.key, b.mods) for b in bindings.BINDINGS]
    assert len(keys) == len(set(keys))


def test_help_lists_every_binding():
    text = bindings.help_text()
    for b in bindings.BINDINGS:
        assert b.label in text and b.doc.split(" (")[0] in text, b


def _readme_table() -> str:
    page = (ROOT / "docs" / "window.md").read_text(encoding="utf-8")
    m = re.search(
        r"<!-- BEGIN window-keys[^>]*-->\n(.*?)\n<!-- END window-keys -->", page, re.DOTALL
    )
    assert m, "docs/window.md has no window-keys table"
    return m.group(1)


def test_window_page_key_table_is_the_generated_one():
    assert _readme_table() == bindings.markdown()


def test_markdown_command_line():
    r = subprocess.run(
        [sys.executable, "-m", "viewer.surfaces.bindings", "--markdown"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert r.stdout.strip() == bindings.markdown()
    rows = [line for line in r.stdout.splitlines() if line.startswith("| `")]
    assert len(rows) == len({(b.command, b.group) for b in bindings.BINDINGS})
