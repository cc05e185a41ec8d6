"""The scene's `[[label]]` tables (text at a 3D position, an optional colour) and the one
check of a figure's text (a label's, the title's): one line, at most MAX_TEXT characters.
Parsed with the scene file's own checks and messages (spec._Ctx, passed in)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from viewer.scene.spec import _Ctx

MAX_TEXT = 200  # characters of a title or a label's text
MAX_LABELS = 1000  # [[label]] tables: each is a texture drawn every frame
RGB = tuple[float, float, float]


@dataclass(frozen=True)
class Label:
    """A `[[label]]`: text drawn beside its projected 3D position (none behind the eye)."""

    text: str
    position: tuple[float, float, float]
    color: RGB = (1.0, 1.0, 1.0)


def text_value(c: _Ctx, value: Any, key: str) -> str:
    """A title or a label's text: a string of one line, at most MAX_TEXT characters."""
    if not isinstance(value, str):
        raise c.err(key, f"expected a string, got {type(value).__name__}")
    if len(value) > MAX_TEXT or "\n" in value or "\r" in value:
        raise c.err(key, f"expected one line of at most {MAX_TEXT} characters")
    return value


def parse_labels(c: _Ctx, raw: Any) -> tuple[Label, ...]:
    """`[[label]]` tables: `text` and `position` required, `color` optional (white)."""
    if isinstance(raw, dict):
        raw = [raw]
    if not isinstance(raw, list):
        raise c.err("label", "expected [[label]] entries")
    if len(raw) > MAX_LABELS:
        raise c.err("label", f"at most {MAX_LABELS} [[label]] tables, got {len(raw)}")
    out = []
    for i, t in enumerate(raw):
        key = f"label[{i}]"
        t = c.table(t, key, ("text", "position", "color"))
        for need in ("text", "position"):
            if need not in t:
                raise c.err(f"{key}.{need}", "missing (a label needs text and a position)")
        color = c.color(t["color"], f"{key}.color") if "color" in t else (1.0, 1.0, 1.0)
        text = text_value(c, t["text"], f"{key}.text")
        out.append(Label(text, c.vec3(t["position"], f"{key}.position"), color))
    return tuple(out)
