"""The record of what a renderer drew lately, so that the same frame is drawn again
without the set-up that found it: the scenes render() checked and loaded (`Seen`, by the
Scene's id, with its files' stamps), each frame's set-up (`FrameSetup`: items, uniform
values, and its draw calls once they settled), the last settled whole draw (`Drawn`,
`Moved`) and the last render()'s replay (`Replay`). The scene-level checks and camera
moves a replay needs (scene/overrides.py) are called from here, not from the renderer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, NamedTuple

from viewer.errors import SceneError
from viewer.files import stamp
from viewer.geometry.loading import Loaded, side_files_changed
from viewer.rendering.draws import with_values
from viewer.rendering.figuredraw import wanted
from viewer.rendering.frame import Frame, resolve_frame
from viewer.rendering.upright import world_up
from viewer.scene import overrides
from viewer.scene.spec import Camera, Scene

if TYPE_CHECKING:
    from viewer.rendering.draws import DrawCall, DrawItem, Draws, Values
    from viewer.rendering.plan import MeshPlan
    from viewer.rendering.programs import ProgramKey
    from viewer.rendering.targets import Target

_new = tuple.__new__  # a NamedTuple made without its Python-level __new__ (per frame)
MEMO_FRAMES = 4  # frames whose set-up is kept (a draw and a render() of one frame alternate)
# The keywords of a render() that only moves the camera of a Scene drawn before.
CAMERA_MOVES = ("eye", "target", "up")
MOVES = frozenset(CAMERA_MOVES)

FileStamp = tuple[int, int, int, int] | None  # (inode, device, mtime, size); None: in memory
UNREADABLE: tuple[FileStamp, ...] = ((-1, -1, -1, -1),)  # a file's stamp could not be read


class Seen(NamedTuple):
    """A Scene render() drew lately: its files' stamps, loaded meshes, fitted frame."""

    scene: Scene
    stamps: tuple[FileStamp, ...]  # UNREADABLE: a file could not be read
    loaded: Loaded
    fitted: Frame | None  # fitted once, when first drawn without a frame


class LastFrame(NamedTuple):
    """What the last render() drew: what extra passes (depth, normals, mask) redraw."""

    loaded: Loaded
    frame: Frame
    target: Target


class FrameSetup(NamedTuple):
    """What a frame's draws share, computed once per frame; `settled`: its calls, once
    two whole draws chose the same programs (`keys`: those of the last whole draw)."""

    loaded: Loaded
    frame: Frame
    mvp: bytes
    items: list[DrawItem]
    per_item: list[Values]
    settled: list[DrawCall] | None = None
    keys: tuple[ProgramKey, ...] | None = None


class Moved(NamedTuple):
    """The last whole draw that set its calls up: its items, calls, and whether the two
    last chose the same programs (a later frame that only moves the camera reuses them)."""

    items: list[DrawItem]
    calls: list[DrawCall]
    settled: bool


class Drawn(NamedTuple):
    """A settled whole draw: what `Replay` records."""

    loaded: Loaded
    frame: Frame
    items: list[DrawItem]
    calls: list[DrawCall]


class Upright(NamedTuple):
    """A scene's camera with its up made concrete (world_up), kept for the scene."""

    scene: Scene
    loaded: Loaded
    camera: Camera


@dataclass(frozen=True)
class Replay:
    """The settled draw of the last render(): a Scene drawn again as it was (`last`; None
    if it was drawn with a moved camera) or with its camera moved (`base`: the items'
    view-free uniform values; None where a moved camera changes them)."""

    scene: Scene
    seen: Seen
    target: Target
    calls: list[DrawCall]
    items: list[DrawItem]
    base: list[Values] | None
    plans: list[MeshPlan]
    alpha: bool
    last: LastFrame | None


def stamps(scene: Scene) -> tuple[FileStamp, ...]:
    """Each mesh file's identity and state (viewer.files.stamp): equal stamps mean the
    files render() loaded are the files there now. UNREADABLE if one cannot be read."""
    out: list[FileStamp] = []
    for m in scene.meshes:
        if m.data is not None:
            out.append(None)  # in memory: the object is its own key
            continue
        s = stamp(m.path)
        if s.size < 0:  # (not s.exists: a property call, per mesh per frame)
            return UNREADABLE  # never equal to a stamp taken: checked again in full
        out.append((s.ino, s.dev, s.mtime_ns, s.size))
    return tuple(out)


def changed(seen: Seen) -> bool:
    """Have the files of a scene drawn before changed since (mesh or side files)?"""
    return stamps(seen.scene) != seen.stamps or any(
        side_files_changed(g) for g in seen.loaded.geometries
    )


def recent(entries: dict, key: object, value: Any, loaded_of: Callable[[Any], Loaded]) -> dict:
    """`entries` with `value` stored last under `key`, keeping only those of the same
    geometries as it (a scene let go of is not held: its GPU buffers go at the next draw),
    at most MEMO_FRAMES, the oldest dropped first."""
    geos = loaded_of(value).geometries
    kept = {}
    for k, v in entries.items():
        g = loaded_of(v).geometries
        if k != key and (
            g is geos or (len(g) == len(geos) and all(a is b for a, b in zip(g, geos, strict=True)))
        ):
            kept[k] = v
    kept[key] = value
    while len(kept) > MEMO_FRAMES:
        del kept[next(iter(kept))]
    return kept


def remember(
    seen: dict[int, Seen], entry: Seen, up: Upright | None
) -> tuple[dict[int, Seen], Upright | None]:
    """The scenes drawn lately with `entry` the most recent, of the geometries drawn now
    only (a scene let go of is not held: its GPU buffers go at the next draw), and the
    kept upright camera, if its scene is still among them."""
    if seen and next(reversed(seen.values())) is entry:
        return seen, up  # the most recent already (a steady frame, an orbit's next)
    seen = recent(seen, id(entry.scene), entry, lambda v: v.loaded)
    if up is not None:
        kept = seen.get(id(up.scene))
        if kept is None or kept.scene is not up.scene:
            up = None  # a scene let go of is not held here either
    return seen, up


def scene_of(scene: object, shading: str | None, moves: dict[str, Any]) -> Scene:
    """The Scene a render() draws: `scene` as the CLI's flags and keywords make it."""
    return overrides.keyword_overrides(overrides.as_scene(scene), {**moves, "shading": shading})


def naming(scene: Scene) -> Any:
    """A context in which a SceneError names the scene's file (scene/overrides.py)."""
    return overrides.naming(scene)


def check_meshes(scene: Scene) -> None:
    overrides.check_meshes(scene)


def fitted_frame(seen: Seen) -> Frame:
    """The scene's own frame, fitted to its loaded meshes."""
    with overrides.naming(seen.scene):
        return resolve_frame(seen.scene, seen.loaded)


def moved_frame(seen: Seen, moves: dict[str, Any], last: Upright | None) -> tuple[Frame, Upright]:
    """The frame of a scene drawn before with only its camera moved (CAMERA_MOVES), and
    its camera with the up made concrete (`upright`, kept by the caller for the next)."""
    try:  # (naming's `with`, without its generator: an orbit's every frame)
        up = upright(seen, last)
        moved = overrides.moved_camera(up.camera, *map(moves.get, CAMERA_MOVES))
        return resolve_frame(seen.scene, seen.loaded, camera=moved), up
    except SceneError:
        with overrides.naming(seen.scene):
            raise


def upright(seen: Seen, last: Upright | None) -> Upright:
    """The camera of a scene drawn before with its up made concrete (world_up): `last` if
    it is this scene's. A new eye or target leaves the up axis as it is (a new up is
    given, or "auto", which world_up then guesses again)."""
    s, loaded = seen.scene, seen.loaded
    if last is None or last.scene is not s or last.loaded is not loaded:
        camera = world_up(s.camera, [m.path for m in s.meshes], loaded.bounds)
        last = Upright(s, loaded, camera)
    return last


def reuse(seen: dict[int, Seen], s: Scene, now: tuple[FileStamp, ...]) -> Seen | None:
    """A recent render()'s meshes for `s`, if it drew the same meshes from unchanged files
    (a new eye, light or size: nothing to read); its fitted frame only for the same scene."""
    for old in reversed(seen.values()):
        o = old.loaded
        if (
            old.stamps == now
            and o.scene.meshes == s.meshes
            and not any(side_files_changed(g) for g in o.geometries)
        ):
            same = o.scene == s
            return Seen(s, now, o if same else replace(o, scene=s), old.fitted if same else None)
    return None


class Recorder:
    """The set-ups and settled calls of the frames drawn lately (`memos`, by the ids of
    (loaded, frame)), the last whole draw that set its calls up (`moved`) and the last
    settled one (`drawn`): a frame drawn again, or with only its camera moved, takes its
    calls from here instead of choosing them again."""

    def __init__(self, draws: Draws) -> None:
        self.draws = draws
        self.memos: dict[tuple[int, int], FrameSetup] = {}
        self.moved: Moved | None = None
        self.drawn: Drawn | None = None

    def forget(self) -> None:
        self.memos, self.moved, self.drawn = {}, None, None

    def setup(self, loaded: Loaded, frame: Frame) -> FrameSetup:
        """What a frame's draws share, computed once per frame."""
        items, base = self.draws.look(loaded, frame)
        mvp_b, per_item = self.draws.view_values(loaded, frame, items, base)
        memo = FrameSetup(loaded, frame, mvp_b, items, per_item)
        self.memos = recent(self.memos, (id(loaded), id(frame)), memo, lambda m: m.loaded)
        return memo

    def calls(
        self, loaded: Loaded, frame: Frame, cells: tuple[int, int] | None
    ) -> tuple[FrameSetup, list[DrawCall]]:
        """The frame's set-up and its draw calls (of the piece `cells`): recorded ones where
        they hold, else chosen now (and recorded: settled once two whole draws of the frame
        chose the same programs, the frozen ones chosen by then)."""
        draws = self.draws
        at_key = (id(loaded), id(frame))
        memo = self.memos.pop(at_key, None)
        if memo is not None and memo.loaded is loaded and memo.frame is frame:
            # The same frame again (both are frozen dataclasses): skip the Python set-up.
            self.memos[at_key] = memo  # the most recent now
            calls = draws.valid(memo.settled) if cells is None else None
        else:
            memo, calls = self.setup(loaded, frame), None
            moved = self.moved
            if cells is None and moved is not None and moved.items is memo.items and moved.settled:
                # Only the camera moved since a settled whole draw of these items (an orbit):
                # its calls with this frame's uniform values (the view's are all that differ).
                calls = draws.valid(moved.calls)
                if calls is not None:
                    calls = with_values(calls, memo.per_item)
        items = memo.items
        settled = calls is not None  # replayed: chosen by the draws before
        if calls is None:  # the set-up of each item's draw: program, vertex array, range
            calls = draws.calls(loaded, items, memo.per_item, cells)
            if cells is None:
                keys = tuple(c.key for c in calls)
                settled = memo.keys == keys
                done = calls if settled else None  # (memo._replace, without its 1.5 us)
                m = memo
                memo = _new(FrameSetup, (m.loaded, m.frame, m.mvp, m.items, m.per_item, done, keys))
                self.memos[at_key] = memo
                # Two whole draws of these items in a row with the same programs, whatever
                # the camera: a later frame that only moves it may reuse these calls.
                moved = self.moved
                again = (
                    moved is not None
                    and moved.items is items
                    and tuple(c.key for c in moved.calls) == keys
                )
                self.moved = Moved(items, calls, again)
                settled = settled or again
        self.drawn = Drawn(loaded, frame, items, calls) if settled and cells is None else None
        return memo, calls

    def replayable(
        self, seen: Seen, last: LastFrame, fits: bool, plans: list[MeshPlan]
    ) -> Replay | None:
        """What a replay needs to draw this scene again, if the draw just made settled (its
        programs are the ones later draws choose) and nothing but its cells is drawn; for a
        camera moved, only where the lights stay fixed in the world (the default lights
        follow the eye: their values change with the view)."""
        drew = self.drawn
        r = seen.scene.render
        if drew is None or drew.loaded is not last.loaded or drew.frame is not last.frame:
            return None
        if r.wireframe or r.node_normals or wanted(seen.scene):
            return None  # (the replay draws cells only)
        looks = self.draws.looks
        base = None  # view-free values, where the lights are fixed in the world
        if seen.scene.lights is not None and looks is not None and looks.items is drew.items:
            base = looks.base
        return Replay(
            scene=seen.scene,
            seen=seen,
            target=last.target,
            calls=drew.calls,
            items=drew.items,
            base=base,
            plans=plans,
            alpha=r.background is None,
            last=last if fits else None,
        )
