"""Figures over a frame: the axes triad, the bounding box with ticks, the title, the
scene's `[[label]]`s and a field's scalar bar, laid out in output pixels (no GL here).

`layout` turns a scene, its meshes' bounds and the frame's view into plain primitives
(`Figure`: lines, coverage images such as text, and colour bars), which figuredraw.py draws
after the scene. Positions are the frame's own projection in float64 (the camera module's
view and projection matrices), so a test's numpy projection of the same points lands on the
same pixels. Coordinates: x right and y down from the image's top-left corner, pixel (i, j)
covering [i, i + 1) x [j, j + 1), as the PNG's rows run.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from viewer.errors import SceneError
from viewer.rendering.text import TEXT_PX, glyphs

if TYPE_CHECKING:
    from viewer.rendering.camera import View
    from viewer.rendering.frame import Frame
    from viewer.scene.labels import Label
    from viewer.scene.spec import RGB, Scene

TITLE_PX = 18  # the title's text height
TICK_PX = 6  # a tick's length, perpendicular to its edge on screen
MARGIN_PX = 8  # the figures' distance from the image's edges
AXIS_COLORS = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))  # X red, Y green, Z blue
INK: RGB = (1.0, 1.0, 1.0)  # text and lines on a dark background
INK_ON_LIGHT: RGB = (0.0, 0.0, 0.0)
BOUNDS_DEPTH_BIAS = 2e-4  # the box's edges drawn just in front of a face they lie on (NDC)
BAR_WIDTH_PX = 16
BAR_HEIGHT = 0.6  # of the image's height


# --------------------------------------------------------------------------- primitives


@dataclass(frozen=True)
class Line:
    """A segment from (x0, y0) to (x1, y1) in pixels; `depth` (NDC z of each end) when it
    is depth-tested against the scene, None when drawn on top."""

    x0: float
    y0: float
    x1: float
    y1: float
    color: RGB
    depth: tuple[float, float] | None = None


@dataclass(frozen=True)
class Stamp:
    """A coverage image (text, a marker) in `color`, its top-left corner at pixel (x, y)."""

    image: np.ndarray  # (h, w) uint8
    x: int
    y: int
    color: RGB


@dataclass(frozen=True)
class Bar:
    """The scalar bar's colours: `table[0]` at the bottom row of the box, the last entry at
    its top, each entry an equal share of the height (sampled nearest: exact entries)."""

    table: np.ndarray  # (N, 3) float32, linear colour values
    x: int
    y: int
    width: int
    height: int


@dataclass
class Figure:
    """What one frame's figures draw, and where the scalar bar went (`--explain`)."""

    lines: list[Line] = field(default_factory=list)
    stamps: list[Stamp] = field(default_factory=list)
    bars: list[Bar] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.lines or self.stamps or self.bars)


@dataclass(frozen=True)
class ScalarBar:
    """A field's legend as plain values: the map's table (N, 3) of linear colours, the
    value range, the title, log scale and the number of discrete bands (None: smooth)."""

    table: np.ndarray
    lo: float
    hi: float
    title: str = ""
    log: bool = False
    bands: int | None = None


def scalar_bar(
    table: np.ndarray,
    lo: float,
    hi: float,
    title: str = "",
    log: bool = False,
    bands: int | None = None,
) -> ScalarBar:
    """The scalar bar a frame draws (`Renderer.legend`), checked: a (N, 3) table of finite
    colours in 0..1, lo < hi finite (lo > 0 on a log scale), bands >= 1. With `bands`, the
    bar shows that many equal bands, band i the table's entry at its centre, i.e. entry
    floor((i + 0.5) * N / bands) (a table of exactly `bands` entries is drawn as it is)."""
    t = np.asarray(table, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] != 3 or len(t) < 1 or len(t) > 65536:
        raise SceneError(f"scalar bar: expected a (N, 3) colour table, got shape {t.shape}")
    if not np.isfinite(t).all() or t.min() < 0.0 or t.max() > 1.0:
        raise SceneError("scalar bar: the table's colours must be finite, in 0..1")
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise SceneError(f"scalar bar: expected finite lo < hi, got {lo!r}, {hi!r}")
    if log and lo <= 0.0:
        raise SceneError(f"scalar bar: a log scale needs lo > 0, got {lo!r}")
    if bands is not None:
        if isinstance(bands, bool) or int(bands) != bands or not 1 <= bands <= 4096:
            raise SceneError(f"scalar bar: bands must be an integer in 1..4096, got {bands!r}")
        bands = int(bands)
        if bands != len(t):
            t = t[np.floor((np.arange(bands) + 0.5) * len(t) / bands).astype(np.int64)]
    t32 = t.astype(np.float32)
    t32.setflags(write=False)
    return ScalarBar(t32, lo, hi, str(title), bool(log), bands)


# --------------------------------------------------------------------------- numbers


def nice_step(span: float, target: int = 6) -> float:
    """The 1-2-5 step (1, 2 or 5 times a power of ten) nearest above span / target."""
    if not span > 0.0 or not math.isfinite(span):
        return 1.0
    raw = span / target
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * mag >= raw * (1.0 - 1e-9):
            return m * mag
    return 10.0 * mag


def nice_ticks(lo: float, hi: float, target: int = 6) -> tuple[np.ndarray, float]:
    """The multiples of nice_step(hi - lo) within [lo, hi] (ends included within 1e-9 of
    the span), and the step."""
    step = nice_step(hi - lo, target)
    eps = 1e-9 * max(hi - lo, abs(lo), abs(hi), 1e-300)
    first = math.ceil((lo - eps) / step)
    last = math.floor((hi + eps) / step)
    ticks = np.arange(first, last + 1, dtype=np.float64) * step
    return ticks, step


def log_ticks(lo: float, hi: float) -> np.ndarray:
    """A log scale's ticks: the powers of ten within [lo, hi]; fewer than two, then also
    their 2 and 5 multiples; still fewer, the ends."""
    a, b = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    for mults in ((1.0,), (1.0, 2.0, 5.0)):
        ticks = [m * 10.0**e for e in range(a, b + 1) for m in mults]
        ticks = [t for t in ticks if lo * (1 - 1e-9) <= t <= hi * (1 + 1e-9)]
        if len(ticks) >= 2:
            return np.array(sorted(ticks))
    return np.array([lo, hi])


def tick_text(v: float, step: float) -> str:
    """A tick's value with the decimals its step needs (no "-0")."""
    if v == 0.0 or abs(v) < 1e-12 * step:
        v = 0.0
    if step >= 1e5 or step < 1e-4:
        return f"{v:.3g}"
    decimals = max(0, -math.floor(math.log10(step) + 1e-9))
    return f"{v:.{decimals}f}"


# --------------------------------------------------------------------------- projection


def project(
    points: np.ndarray, view: View, width: int, height: int, origin: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (n, 3) -> (pixel xy (n, 2), NDC z (n,), clip w (n,)) in float64, with the
    frame's matrices (world relative to `origin`, as the scene's buffers are)."""
    o = np.zeros(3) if origin is None else np.asarray(origin, np.float64)
    return project_with(view.projection_matrix() @ view.view_matrix(o), points, width, height, o)


def project_with(
    m: np.ndarray, points: np.ndarray, width: int, height: int, o: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`project` with the (4, 4) matrix m = P V(o) made once."""
    p = np.asarray(points, np.float64).reshape(-1, 3) - o
    clip = np.concatenate([p, np.ones((len(p), 1))], axis=1) @ m.T
    w = clip[:, 3]
    safe = np.where(np.abs(w) > 1e-300, w, 1e-300)
    ndc = clip[:, :3] / safe[:, None]
    xy = np.stack([(ndc[:, 0] + 1.0) * 0.5 * width, (1.0 - ndc[:, 1]) * 0.5 * height], axis=1)
    return xy, ndc[:, 2], w


def ink(scene: Scene) -> RGB:
    """The figures' colour: white, or black on a light background."""
    bg = scene.render.background
    if bg is not None and 0.2126 * bg[0] + 0.7152 * bg[1] + 0.0722 * bg[2] > 0.5:
        return INK_ON_LIGHT
    return INK


def _text(
    fig: Figure,
    s: str,
    x: float,
    y: float,
    color: RGB,
    px: int,
    anchor: str,
    yield_to_others: bool = False,
) -> None:
    """A string at (x, y): anchor "l" its left edge, "r" its right, "c" its centre (each
    vertically centred on y), "t" its top centre. `yield_to_others` (tick values): left
    out where its box would overlap a string already placed (two axes' values at a corner)."""
    img = glyphs(s, px)
    h, w = img.shape
    if anchor == "t":
        x0, y0 = x - w / 2.0, y
    else:
        x0 = {"l": x, "r": x - w, "c": x - w / 2.0}[anchor]
        y0 = y - h / 2.0
    st = Stamp(img, int(round(x0)), int(round(y0)), color)
    if yield_to_others and any(_overlap(st, other) for other in fig.stamps):
        return
    fig.stamps.append(st)


def _overlap(a: Stamp, b: Stamp) -> bool:
    """Whether two strings' boxes overlap (their ink's rows and columns, 1 px apart)."""
    (ah, aw), (bh, bw) = a.image.shape, b.image.shape
    return a.x < b.x + bw and b.x < a.x + aw and a.y + 2 < b.y + bh and b.y + 2 < a.y + ah


# --------------------------------------------------------------------------- the figures


@dataclass(frozen=True)
class Screen:
    """A frame's view at its output size: what every figure is projected with."""

    view: View
    width: int
    height: int
    origin: np.ndarray | None = None

    @functools.cached_property
    def _matrix(self) -> tuple[np.ndarray, np.ndarray]:
        o = np.zeros(3) if self.origin is None else np.asarray(self.origin, np.float64)
        return self.view.projection_matrix() @ self.view.view_matrix(o), o

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`project` of world points with this frame's view and size (its matrix made once)."""
        m, o = self._matrix
        return project_with(m, points, self.width, self.height, o)

    def shown(self, xy: np.ndarray) -> float:
        """The share of the segment xy[0] -> xy[1] (pixels) that lies within the image, in
        twentieths (33 points along it)."""
        t = np.linspace(0.0, 1.0, 33)[:, None]
        p = xy[0] + t * (xy[1] - xy[0])
        ok = (p >= 0).all(axis=1) & (p[:, 0] <= self.width) & (p[:, 1] <= self.height)
        return round(20.0 * np.count_nonzero(ok) / len(ok)) / 20.0


Bounds = tuple[np.ndarray, np.ndarray]


def layout(
    scene: Scene,
    bounds: Bounds | None,
    view: View,
    width: int,
    height: int,
    origin: np.ndarray | None = None,
    legend: ScalarBar | None = None,
) -> Figure:
    """The figures the scene asks for (render.axes, bounds, title, scalar_bar; its labels)
    over a frame of `view` at width x height."""
    r = scene.render
    fig = Figure()
    sc = Screen(view, width, height, origin)
    color = ink(scene)
    if r.bounds and bounds is not None:
        _bounds(fig, bounds, sc, color)
    if scene.labels:
        _labels(fig, scene.labels, sc)
    if r.axes:
        _triad(fig, sc)
    if r.title:
        _text(fig, r.title, width / 2.0, MARGIN_PX, color, TITLE_PX, "t")
    if r.scalar_bar and legend is not None:
        _scalar_bar(fig, legend, bounds, sc, color)
    return fig


def with_room(scene: Scene, frame: Frame, size: tuple[int, int], legend: ScalarBar | None) -> Frame:
    """The frame with room for the scalar bar: where one is drawn, the scene's image is
    scaled by (W - strip) / W about the image's left-middle point (View.shrink), so what
    the framing fitted in the image fits left of the bar's strip (its block and two
    margins) and the bar never covers it. The same for every view: orbits do not jump."""
    if not (scene.render.scalar_bar and legend is not None) or frame.view.shrink is not None:
        return frame  # (a frame given room already keeps it)
    w, h = size
    block, _, _ = bar_block(legend, h)
    s = max(w - block - 2 * MARGIN_PX, 1) / w
    view = dataclasses.replace(frame.view, shrink=(s, s - 1.0, 0.0))
    return dataclasses.replace(frame, view=view)


def box_edges(lo: np.ndarray, hi: np.ndarray, axis: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The box's four edges along `axis`, each (start at lo[axis], end at hi[axis])."""
    a, b = [k for k in range(3) if k != axis]
    out = []
    for sa in (lo[a], hi[a]):
        for sb in (lo[b], hi[b]):
            p, q = np.zeros(3), np.zeros(3)
            p[a] = q[a] = sa
            p[b] = q[b] = sb
            p[axis], q[axis] = lo[axis], hi[axis]
            out.append((p, q))
    return out


class Edge(NamedTuple):
    """One of the box's edges along `axis`, from p (at lo[axis]) to q, and on screen."""

    axis: int
    p: np.ndarray
    q: np.ndarray
    xy: np.ndarray  # (2, 2) pixels
    z: np.ndarray  # (2,) NDC depth
    w: np.ndarray  # (2,) clip w


def projected_edges(lo: np.ndarray, hi: np.ndarray, sc: Screen) -> list[Edge]:
    """The box's 12 edges, projected in one go."""
    ends = [(axis, p, q) for axis in range(3) for p, q in box_edges(lo, hi, axis)]
    xy, z, w = sc.project(np.array([pt for _, p, q in ends for pt in (p, q)]))
    return [
        Edge(axis, p, q, xy[2 * i : 2 * i + 2], z[2 * i : 2 * i + 2], w[2 * i : 2 * i + 2])
        for i, (axis, p, q) in enumerate(ends)
    ]


def labelled_edge(
    lo: np.ndarray, hi: np.ndarray, axis: int, sc: Screen, edges: list[Edge] | None = None
) -> Edge | None:
    """The edge along `axis` that carries its ticks: of the four, in front of the eye and
    at least 2 px long on screen, those most within the image first, then the one whose
    midpoint lies farthest from the box's projected centre (the outline, away from the
    object), ties to the lowest on screen, then the leftmost; None when none qualifies
    (an edge seen end on)."""
    centre, _, cw = sc.project((lo + hi) / 2.0)
    if cw[0] <= 0:
        return None
    best, key = None, None
    for e in edges if edges is not None else projected_edges(lo, hi, sc):
        xy = e.xy
        if e.axis != axis or (e.w <= 0).any() or math.dist(xy[0], xy[1]) < 2.0:
            continue
        mid = xy.mean(axis=0)
        dist = round(math.dist(mid, centre[0]), 6)
        k = (sc.shown(xy), dist, round(float(mid[1]), 6), -float(mid[0]))
        if key is None or k > key:
            best, key = e, k
    return best


def _bounds(fig: Figure, bounds: Bounds, sc: Screen, color: RGB) -> None:
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    edges = projected_edges(lo, hi, sc)
    for e in edges:
        if (e.w > 0).all():
            d = (float(e.z[0]) - BOUNDS_DEPTH_BIAS, float(e.z[1]) - BOUNDS_DEPTH_BIAS)
            (x0, y0), (x1, y1) = e.xy.tolist()
            fig.lines.append(Line(x0, y0, x1, y1, color, d))
    centre = sc.project((lo + hi) / 2.0)[0][0]
    for axis in range(3):
        edge = labelled_edge(lo, hi, axis, sc, edges)
        if edge is None:
            continue
        ticks, step = nice_ticks(float(lo[axis]), float(hi[axis]))
        pts = np.repeat(edge.p[None, :], len(ticks), axis=0)
        pts[:, axis] = ticks
        xy = sc.project(pts)[0]
        nx, ny = tick_normal(edge.xy, centre)
        for (x, y), v in zip(xy.tolist(), ticks.tolist(), strict=True):
            fig.lines.append(Line(x, y, x + TICK_PX * nx, y + TICK_PX * ny, color))
            tx, ty = x + (TICK_PX + 3) * nx, y + (TICK_PX + 3) * ny
            anchor = "c" if abs(nx) < 0.5 else ("l" if nx > 0 else "r")
            ty += 0.0 if abs(nx) >= 0.5 else (TEXT_PX * 0.6 * (1 if ny > 0 else -1))
            _text(fig, tick_text(v, step), tx, ty, color, TEXT_PX, anchor, True)


def tick_normal(edge_xy: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    """The unit screen direction perpendicular to the edge, away from the box's centre."""
    d = edge_xy[1] - edge_xy[0]
    n = np.array([-d[1], d[0]]) / max(float(np.hypot(*d)), 1e-300)
    if float(np.dot(edge_xy.mean(axis=0) - centre, n)) < 0:
        n = -n
    return float(n[0]), float(n[1])


MARK = np.full((3, 3), 255, np.uint8)  # a label's point: 3 x 3 pixels centred on it
MARK.setflags(write=False)


def _labels(fig: Figure, labels: tuple[Label, ...], sc: Screen) -> None:
    """Each label's text beside a 3 x 3 mark at its projected position (all projected at
    once); none behind the eye, outside the depth range or wholly off the image."""
    xy, z, w = sc.project(np.array([lb.position for lb in labels], np.float64))
    for lb, (x, y), zi, wi in zip(labels, xy.tolist(), z.tolist(), w.tolist(), strict=True):
        if wi <= 0 or not -1.0 <= zi <= 1.0 or not (-2 <= x <= sc.width + 1):
            continue
        if not -TEXT_PX <= y <= sc.height + TEXT_PX:
            continue
        fig.stamps.append(Stamp(MARK, int(math.floor(x)) - 1, int(math.floor(y)) - 1, lb.color))
        _text(fig, lb.text, x + 5, y, lb.color, TEXT_PX, "l")


def triad_size(width: int, height: int) -> float:
    """The triad's axis length in pixels: 8% of the smaller side, 20 to 60."""
    return float(min(max(0.08 * min(width, height), 20.0), 60.0))


def triad_centre(width: int, height: int) -> tuple[float, float]:
    """The triad's origin: the bottom-left corner, its axes and letters inside the image."""
    s = triad_size(width, height)
    return MARGIN_PX + s + TEXT_PX, height - MARGIN_PX - s - TEXT_PX


def triad_ends(view: View, width: int, height: int) -> list[tuple[float, float]]:
    """The pixel ends of the triad's X, Y and Z axes: each world axis turned by the view's
    rotation (no perspective), screen x right and y down."""
    rot = view.view_matrix()[:3, :3]
    cx, cy = triad_centre(width, height)
    s = triad_size(width, height)
    return [(cx + s * float(rot[0, k]), cy - s * float(rot[1, k])) for k in range(3)]


def _triad(fig: Figure, sc: Screen) -> None:
    """World X, Y, Z as the camera turns them, nearer axes drawn over farther ones."""
    rot = sc.view.view_matrix()[:3, :3]
    cx, cy = triad_centre(sc.width, sc.height)
    s = triad_size(sc.width, sc.height)
    ends = triad_ends(sc.view, sc.width, sc.height)
    order = sorted(range(3), key=lambda k: rot[2, k])  # farthest first
    for k in order:
        fig.lines.append(Line(cx, cy, *ends[k], AXIS_COLORS[k]))
    for k in order:
        dx, dy = (ends[k][0] - cx) / s, (ends[k][1] - cy) / s
        if math.hypot(dx, dy) > 0.15:  # an axis seen end on: its letter would sit on others
            _text(fig, "XYZ"[k], cx + (s + 7) * dx, cy + (s + 7) * dy, AXIS_COLORS[k], 12, "c")


def bar_block(legend: ScalarBar, height: int) -> tuple[int, int, list[tuple[float, str]]]:
    """The scalar bar's (block width, bar height) in pixels and its ticks (fraction of the
    bar's height from the bottom, text)."""
    if legend.log:
        values = log_ticks(legend.lo, legend.hi)
        lo, hi = math.log10(legend.lo), math.log10(legend.hi)
        fr = [(math.log10(v) - lo) / (hi - lo) for v in values]
        texts = [f"{v:g}" for v in values]
    else:
        values, step = nice_ticks(legend.lo, legend.hi)
        fr = [(v - legend.lo) / (legend.hi - legend.lo) for v in values]
        texts = [tick_text(float(v), step) for v in values]
    label_w = max((glyphs(t).shape[1] for t in texts), default=0)
    title_w = glyphs(legend.title).shape[1] if legend.title else 0
    block = max(BAR_WIDTH_PX + 4 + label_w, title_w)
    bar_h = max(int(round(BAR_HEIGHT * height)), 16)
    return block, bar_h, list(zip(fr, texts, strict=True))


def bar_place(block: int, bounds: Bounds | None, sc: Screen) -> tuple[int, str]:
    """The rule: the bar's block goes in the right margin the framing leaves beside the
    box's projection (at MARGIN_PX from the image's right edge), else in the left margin
    when that one fits, else at the right over the scene (noted). (x, where)."""
    right_x = sc.width - MARGIN_PX - block
    if bounds is None:
        return right_x, "right margin"
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    corners = np.array([[(lo, hi)[i >> k & 1][k] for k in range(3)] for i in range(8)])
    xy, _, w = sc.project(corners)
    if (w <= 0).any():
        return right_x, "over the scene (the eye is inside the box)"
    x_lo, x_hi = float(xy[:, 0].min()), float(xy[:, 0].max())
    if right_x >= x_hi + MARGIN_PX:
        return right_x, "right margin"
    if MARGIN_PX + block + MARGIN_PX <= x_lo:
        return MARGIN_PX, "left margin"
    return right_x, f"over the scene: the framing leaves no {block + 2 * MARGIN_PX} px margin"


def _scalar_bar(
    fig: Figure, legend: ScalarBar, bounds: Bounds | None, sc: Screen, color: RGB
) -> None:
    block, bar_h, ticks = bar_block(legend, sc.height)
    x, where = bar_place(block, bounds, sc)
    fig.notes.append(f"scalar bar: {where}")
    y = (sc.height - bar_h) // 2
    fig.bars.append(Bar(legend.table, x, y, BAR_WIDTH_PX, bar_h))
    right = x + BAR_WIDTH_PX
    for f, t in ticks:
        ty = y + bar_h - f * bar_h
        fig.lines.append(Line(right, ty, right + 4, ty, color))
        _text(fig, t, right + 5, ty, color, TEXT_PX, "l")
    if legend.title:  # above the bar, from the block's left edge (the block holds its width)
        _text(fig, legend.title, x, y - TEXT_PX, color, TEXT_PX, "l")


__all__ = [
    "Bar",
    "Figure",
    "Line",
    "Screen",
    "ScalarBar",
    "Stamp",
    "layout",
    "log_ticks",
    "nice_step",
    "nice_ticks",
    "project",
    "scalar_bar",
    "tick_text",
    "with_room",
]
