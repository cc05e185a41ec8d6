"""Progressive levels of detail in `viewer show` (render.frame_budget_ms).

While the camera moves the window draws the finest level whose measured cost fits the
budget (`Budget` of rendering/lod.py: the full scene, the full scene without MSAA, a proxy,
or the coarsest at half resolution); when it stops it draws the full scene at full quality
in pieces of cells that fit the budget, with input handled between them (`between`), so a
drag that starts during a slow full frame abandons it at once. The still frame is the one
`viewer shot` writes. This holds the levels of the mesh on screen, what each cost, the
targets they are drawn into, and the per-view objects the renderer's frame set-up reuses;
the window owns the surface, the input and the loop.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from viewer.rendering.lod import Budget
from viewer.surfaces import state as st

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.rendering.camera import View
    from viewer.rendering.frame import Frame
    from viewer.rendering.lod import Level
    from viewer.rendering.renderer import Renderer
    from viewer.rendering.targets import Target
    from viewer.scene.spec import Scene

FIRST_PIECE_UNITS = 100_000  # cells in a full frame's first piece, before its rate is known
PIECE_SHARE = 1.0  # a piece of the full frame takes about this share of the budget
HALF = -1  # a candidate's "samples" for the coarsest level at half resolution, scaled up

Candidate = tuple["Level", int]  # (level, samples): what one frame may draw


class Progressive:
    """The levels of the mesh on screen (coarsest first), a preview (the coarse proxy,
    before the full mesh is ready), what each level cost, the level on screen, and whether
    the screen still owes the full frame."""

    def __init__(self, renderer: Renderer, samples: int, budget_ms: float) -> None:
        self.renderer, self.samples = renderer, samples
        self.proxies: list[Level] = []
        self.preview: Level | None = None
        self.budget = Budget(budget_ms)
        self.level = ""  # the label of the level on screen ("full", "proxy 20k")
        self.owed_full = False
        self.building = False  # the loader is still building proxies of the mesh on screen
        self.unmeasured: list[Level] = []  # proxies not drawn yet: measured when idle
        self._views: dict[tuple[int | bool, ...], tuple[Loaded, Loaded]] = {}
        self._frame: tuple[st.State, View, Frame] | None = None  # one Frame per view
        self._targets: dict[tuple[int, int], Target] = {}  # single-sample: full and half size

    def reset(self, budget_ms: float) -> None:
        """A new mesh on screen: its levels come from its own load."""
        self.proxies, self._views, self.unmeasured = [], {}, []
        self.building = budget_ms > 0
        self.budget = Budget(budget_ms)

    def add(self, level: Level) -> None:
        """A proxy the loader built: drawn when it fits, measured when the window idles."""
        self.proxies.append(level)
        self.unmeasured.append(level)

    def view_loaded(self, loaded: Loaded, state: st.State, scene: Scene) -> Loaded:
        """`loaded` with the overlay and culling toggles, one object per (mesh, toggles):
        the renderer reuses a frame's set-up only for the very same objects. Every toggle
        render_scene reads is in the key (the figures' too: `A`, `X`, `C`)."""
        key: tuple[int | bool, ...] = (id(loaded), state.wireframe, state.node_normals)
        key += (state.cull_back, state.axes, state.bounds, state.scalar_bar)
        out = self._views.get(key)
        if out is None or out[0] is not loaded:
            shown = dataclasses.replace(loaded, scene=st.render_scene(state, scene))
            out = self._views[key] = (loaded, shown)
        return out[1]

    def frame(self, state: st.State, scene: Scene, view: View) -> Frame:
        """The renderer's Frame for the state and view, made again only when they change."""
        f = self._frame
        if f is None or f[0] is not state or f[1] is not view:
            f = self._frame = (state, view, st.frame(state, scene, view))
        return f[2]

    def candidates(self, loaded: Loaded | None) -> list[Candidate]:
        """(level, samples) finest first: the full scene with and without MSAA, the
        proxies without."""
        from viewer.rendering import lod

        if loaded is None:
            return [(self.preview, 0)] if self.preview is not None else []
        full = lod.full_level(loaded)
        out: list[Candidate] = [(full, self.samples)]
        if self.budget.budget_ms <= 0:
            return out  # no budget: the full scene at full quality, always
        if self.samples:
            out.append((full, 0))
        out += [(p, 0) for p in reversed(self.proxies)]
        return [*out, (out[-1][0], HALF)]  # the last resort: half the pixels

    def pick(self, loaded: Loaded | None, moving: bool) -> Candidate:
        """What this frame draws: the finest level that fits while moving, else the full."""
        cands = self.candidates(loaded)
        i = self.budget.pick([(lv.cells, smp) for lv, smp in cands]) if moving else 0
        return cands[i]

    def target(self, fw: int, fh: int, samples: int) -> Target:
        if samples == HALF:
            fw, fh = max(1, (fw + 1) // 2), max(1, (fh + 1) // 2)
        elif samples == self.samples:
            return self.renderer.target(fw, fh, self.samples)
        t = self._targets.get((fw, fh))
        if t is None:
            from viewer.rendering.targets import Target

            if len(self._targets) >= 2:  # a resize: the full and half sizes only
                for old in self._targets.values():
                    old.release()
                self._targets = {}
            t = self._targets[(fw, fh)] = Target(self.renderer.ctx, fw, fh, 0)
        return t

    def draw_moving(
        self, cand: Candidate, loaded: Loaded, frame: Frame, size: tuple[int, int], t0: float
    ) -> Target:
        """One frame of a moving camera: `cand`'s level (`loaded`: its view) in one go."""
        level, samples = cand
        target = self.target(*size, samples)
        self.renderer.draw(loaded, frame, target.fbo)
        self.budget.measured((level.cells, samples), (time.perf_counter() - t0) * 1000.0)
        self.level = f"{level.label} no MSAA" if level.full else level.label
        if samples == HALF:
            self.level += " half res"
        return target

    def measure_one(self, state: st.State, scene: Scene, view: View, fw: int, fh: int) -> None:
        """Draw one proxy that has not been drawn yet offscreen, twice (the first uploads
        it), and keep what the second took: the budget then knows it before a drag."""
        level = self.unmeasured.pop(0)
        target = self.target(fw, fh, 0)
        loaded, frame = self.view_loaded(level.loaded, state, scene), self.frame(state, scene, view)
        self.renderer.draw(loaded, frame, target.fbo)
        t0 = time.perf_counter()
        self.renderer.draw(loaded, frame, target.fbo)
        self.budget.measured((level.cells, 0), (time.perf_counter() - t0) * 1000.0)

    def draw_full(
        self,
        level: Level,
        loaded: Loaded,
        frame: Frame,
        size: tuple[int, int],
        between: Callable[[], bool],
    ) -> Target | None:
        """The full frame in pieces that fit the budget; `between` runs between them (input)
        and says True to abandon the frame (None then: the next frame starts anew)."""
        target = self.renderer.target(*size, self.samples)
        total = self.renderer.draw_units(loaded, frame)
        budget = self.budget.budget_ms
        rate = self.budget.full_rate  # ms per unit of the full frame, once measured
        lo, spent = 0, 0.0
        while True:
            if budget <= 0:
                hi = total
            elif rate is None:
                hi = min(total, lo + FIRST_PIECE_UNITS)
            else:
                hi = min(total, lo + max(1000, int(PIECE_SHARE * budget / max(rate, 1e-9))))
            t1 = time.perf_counter()
            self.renderer.draw(
                loaded, frame, target.fbo, cells=(lo, hi) if lo or hi < total else None
            )
            piece_ms = (time.perf_counter() - t1) * 1000.0
            spent += piece_ms
            if hi > lo:
                r = piece_ms / (hi - lo)
                rate = r if rate is None else 0.5 * rate + 0.5 * r
                self.budget.full_rate = rate
            lo = hi
            if lo >= total:
                break
            if between():
                return None
        self.level, self.owed_full = "full", False
        self.budget.measured((level.cells, self.samples), spent)
        return target
