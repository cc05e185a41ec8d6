"""Long use: bounded memory, nothing lost.

- Targets release every GL object they make (the MSAA resolve renderbuffer too); one
  Renderer through 100 sizes and sample counts keeps its RSS growth under 40 MB.
- The geometry cache and the uploaded GPU buffers are bounded by bytes (least recently used
  out); a rewritten file replaces its entry; `release()` empties both.
- The window's reload watch (`ReloadWatch`, pure): an edit during or right after a load
  always brings another load.
- `write_png` killed by SIGTERM or SIGHUP mid-write leaves no temp file.
- A Renderer passes from thread to thread in turn; used by two at once it says so.
- Vector keywords of the Python API: 3 finite numbers, or one `ViewerError` line.
"""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import viewer
from viewer.errors import ViewerError
from viewer.geometry.loading import GeometryCache, geometry_bytes
from viewer.rendering.guard import IN_USE
from viewer.rendering.renderer import Renderer
from viewer.scene.overrides import apply_overrides, as_scene
from viewer.surfaces.window import ReloadWatch

SMALL = dict(size=(48, 36), samples=0)


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def invalid(obj: object) -> bool:
    return type(obj.mglo).__name__ == "InvalidObject"


def spheres(folder: Path, n: int, subdivisions: int = 2) -> list[Path]:
    """n different meshes: icospheres, each scaled and shifted its own way."""
    import trimesh

    out = []
    for i in range(n):
        m = trimesh.creation.icosphere(subdivisions=subdivisions)
        m.apply_scale(1.0 + 0.01 * i)
        m.apply_translation((0.001 * i, 0.0, 0.0))
        p = folder / f"s{i:03d}.ply"
        m.export(p)
        out.append(p)
    return out


# ---------------------------------------------------------------------- GL objects, RSS


def test_a_target_releases_every_gl_object_it_made(renderer):
    made = []
    for samples in (0, 2, 4):
        t = renderer.target(40 + samples, 30, samples)
        objects = list(t._objects)
        attached = [a for f in (t.fbo, t.resolved) for a in f.color_attachments]
        attached.append(t.fbo.depth_attachment)
        assert all(a in objects for a in attached)  # the resolve renderbuffer too
        made.append(objects)
    renderer.target(41, 31, 0)  # another size: the earlier targets are released
    for objects in made:
        assert all(invalid(o) for o in objects)


@pytest.mark.gpu
def test_one_renderer_through_100_sizes_and_sample_counts_keeps_its_memory():
    r = Renderer(backend="egl")
    try:
        for samples in (0, 2, 4):  # programs compiled, the allocator warmed, up to the
            r.render(None, size=(640, 480), samples=samples)  # largest target of the run,
        r.render(None, size=(640 + 3 * 99, 480 + 2 * 99), samples=4)  # so growth is a leak
        gc.collect()
        before = rss_mb()
        for i in range(100):
            # measured: +24 MB without the warm-up at the largest size, +10 MB with it;
            # +212 MB when the MSAA resolve renderbuffer leaked
            r.render(None, size=(640 + 3 * i, 480 + 2 * i), samples=(2, 4, 0, 4)[i % 4])
        gc.collect()
        grown = rss_mb() - before
        assert grown < 40, f"RSS grew {grown:.1f} MB over 100 sizes"
        assert len(r.targets.held) == 1
    finally:
        r.release()
    assert invalid(r.ctx)


# ---------------------------------------------------------------------- the mesh caches


def test_geometry_cache_is_bounded_by_bytes_least_recently_used_first(tmp_path, renderer):
    paths = spheres(tmp_path, 12)
    probe = Renderer(ctx=renderer.ctx)  # one geometry as a Gouraud frame leaves it cached
    try:
        probe.render(paths[0], shading="gouraud", **SMALL)
        (geo,) = probe.geometry_cache.values()
        one = geometry_bytes(geo)
    finally:
        probe.release()
    bound = int(3.5 * one)
    r = Renderer(ctx=renderer.ctx, cache_bytes=bound)
    try:
        for p in paths:
            r.render(p, shading="gouraud", **SMALL)
            assert r.geometry_cache.bytes <= bound + one  # normals computed after storing
            assert r.gpu_bytes <= bound
        assert 2 <= len(r.geometry_cache) <= 4, len(r.geometry_cache)
        assert len(r.gpu) <= len(r.geometry_cache) + 1
        # the last ones stayed: drawing the newest again loads nothing
        n, gpu = len(r.geometry_cache), r.gpu_bytes
        r.render(paths[-1], shading="gouraud", **SMALL)
        assert (len(r.geometry_cache), r.gpu_bytes) == (n, gpu)
        buffers = [b for g in r.gpu.meshes.values() for b in g.buffers.values()]
        r.release()
        assert len(r.geometry_cache) == 0 and r.geometry_cache.bytes == 0
        assert r.gpu_bytes == 0 and len(r.gpu) == 0 and not r.targets.held
        assert buffers and all(invalid(b) for b in buffers)
    finally:
        r.release()
    assert not invalid(renderer.ctx)  # a context passed in is the caller's


def test_evicted_geometry_frees_its_gpu_buffers(tmp_path, renderer):
    paths = spheres(tmp_path, 6)
    r = Renderer(ctx=renderer.ctx, cache_bytes=1)  # keeps only what the frame draws
    try:
        r.render(paths[0], **SMALL)
        first = [b for g in r.gpu.meshes.values() for b in g.buffers.values()]
        for p in paths[1:]:
            r.render(p, **SMALL)
            assert len(r.geometry_cache) == 1 and len(r.gpu) == 1
        gc.collect()
        r.render(paths[-1], **SMALL)
        assert first and all(invalid(b) for b in first)
    finally:
        r.release()


def test_a_rewritten_file_replaces_its_entry(tmp_path, renderer):
    import trimesh

    p = tmp_path / "edited.ply"
    r = Renderer(ctx=renderer.ctx)
    try:
        for i in range(10):
            trimesh.creation.icosphere(subdivisions=1 + i % 3).export(p)
            os.utime(p, ns=(10**18 + i, 10**18 + i))  # a new stamp even on a coarse clock
            r.render(p, **SMALL)
            assert len(r.geometry_cache) == 1
        assert len(r.gpu) == 1
    finally:
        r.release()


def test_geometry_cache_alone():
    def geo(n: int):
        from viewer.geometry.mesh import Geometry

        return Geometry(np.zeros((n, 3)), np.zeros((n, 3), np.uint32))

    a, b, d = geo(100), geo(100), geo(100)
    each = geometry_bytes(a)
    assert each == 100 * 3 * 8 + 100 * 3 * 4
    c = GeometryCache(max_bytes=int(2.5 * each))
    c[("a", 1)] = a
    c[("b", 1)] = b
    assert len(c) == 2 and c.bytes == 2 * each
    assert c.get(("a", 1)) is a  # a is now the most recent
    c[("d", 1)] = d
    assert list(c) == [("a", 1), ("d", 1)]  # b was the least recently used
    c[("a", 2)] = b  # a rewritten: replaces a's entry
    assert list(c) == [("d", 1), ("a", 2)]
    c[("big", 1)] = geo(1000)  # larger than the bound: kept alone, until the next
    assert list(c) == [("big", 1)]
    c.clear()
    assert len(c) == 0 and c.bytes == 0


# ---------------------------------------------------------------------- window reloads


class Files:
    """Fake stamps: each edit gives a file a new one."""

    def __init__(self, *names: str) -> None:
        self.paths = [Path(n) for n in names]
        self.version = dict.fromkeys(self.paths, 0)

    def edit(self, i: int = 0) -> None:
        self.version[self.paths[i]] += 1

    def stamp(self, paths: list[Path]) -> tuple:
        return tuple(self.version.get(p) for p in paths)


def settle(w: ReloadWatch, now: float) -> tuple[float, bool]:
    """Polls until the watch has decided (about two polls): (time, start a load)."""
    for _ in range(5):
        now = max(now, w.next_poll)
        if w.poll(now):
            return now, True
    return now, False


def test_an_edit_during_a_load_brings_another_load():
    f = Files("scene.toml", "mesh.ply")
    w = ReloadWatch(f.paths, 0.0, stamp=f.stamp)
    f.edit(1)
    now, go = settle(w, 0.0)
    assert go
    w.started()
    before = f.stamp(f.paths)  # the loader stamps, then reads
    f.edit(1)  # the edit lands while the load runs, before any poll sees it
    assert not w.finished(f.paths, before, now + 2.0)  # not settled yet
    now, go = settle(w, now + 2.0)
    assert go  # ... but the next polls see it: another load


def test_an_edit_that_settles_during_a_load_loads_again_when_it_ends():
    f = Files("mesh.ply")
    w = ReloadWatch(f.paths, 0.0, stamp=f.stamp)
    f.edit()
    now, go = settle(w, 0.0)
    assert go
    w.started()
    before = f.stamp(f.paths)
    f.edit()
    now, go = settle(w, now)
    assert not go and w.wanted  # a load is running: wanted when it ends
    assert w.finished(f.paths, before, now + 1.0)


def test_an_edit_right_after_a_slow_load_is_never_lost():
    for delay in (0.0, 0.01, 0.1, 0.2, 0.3, 0.5):  # seconds after the load ended
        f = Files("scene.toml", "mesh.ply")
        w = ReloadWatch(f.paths, 0.0, stamp=f.stamp)
        f.edit(0)
        now, go = settle(w, 0.0)
        assert go
        w.started()
        before = f.stamp(f.paths)
        end = now + 3.0  # a slow load
        for t in np.arange(now, end, 0.05):  # the event loop polls while it runs
            assert not w.poll(float(t))
        w.finished(f.paths, before, end)
        f.edit(0)
        _, go = settle(w, end + delay)
        assert go, delay


def test_an_edit_during_a_load_that_switches_meshes_is_not_lost():
    # The case the window used to lose (2 of 8 trials under Xvfb): the scene file now names
    # another mesh, so the watched files change; the old baseline was stamped after the load.
    f = Files("scene.toml", "a.ply", "b.ply")
    toml, a, b = f.paths
    w = ReloadWatch([toml, a], 0.0, stamp=f.stamp)
    f.edit(0)  # scene.toml: path = "b.ply"
    now, go = settle(w, 0.0)
    assert go
    w.started()
    before = f.stamp([toml]) + f.stamp([b])  # the loader stamps each file before reading it
    f.edit(0)  # an edit to the scene file near the end of the slow load of b.ply
    assert not w.finished([toml, b], before, now + 1.0)
    assert w.paths == [toml, b]
    _, go = settle(w, now + 1.0)
    assert go


def test_no_edit_no_second_load():
    f = Files("mesh.ply")
    w = ReloadWatch(f.paths, 0.0, stamp=f.stamp)
    f.edit()
    now, go = settle(w, 0.0)
    assert go
    w.started()
    assert not w.finished(f.paths, f.stamp(f.paths), now + 1.0)
    _, go = settle(w, now + 1.0)
    assert not go


def test_an_edit_between_the_change_and_the_read_costs_at_most_one_extra_load():
    f = Files("mesh.ply")
    w = ReloadWatch(f.paths, 0.0, stamp=f.stamp)
    f.edit()
    now, go = settle(w, 0.0)
    w.started()
    f.edit()  # before the loader stamps and reads: it reads this one
    before = f.stamp(f.paths)
    w.finished(f.paths, before, now + 1.0)
    _, go = settle(w, now + 1.0)
    assert not go  # what was read is what is on disk


# ---------------------------------------------------------------------- PNG and signals

CHILD = """
import os, sys, time
import numpy as np
from viewer.surfaces import offscreen
from viewer.surfaces.offscreen import write_png

def slow_save(fp, *a, **k):  # the encoder, made slow: bytes out, then a long wait
    fp.write(b"x" * 4096)
    fp.flush()
    print("writing", flush=True)
    while True:
        time.sleep(0.05)

offscreen.encode_png = slow_save
write_png(sys.argv[1], np.zeros((64, 64, 3), np.uint8))
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_a_signal_during_the_png_write_leaves_no_temp_file(tmp_path, sig):
    out = tmp_path / "out.png"
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert p.stdout.readline().strip() == "writing", p.stderr.read()
        assert list(tmp_path.glob(".out.png.*.tmp"))  # mid-write: the temp file is there
        p.send_signal(getattr(signal, sig))
        p.wait(30)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == -getattr(signal, sig)  # died by the signal, as before
    assert list(tmp_path.iterdir()) == []


def test_write_png_restores_the_signal_handlers(tmp_path):
    from viewer.surfaces.offscreen import write_png

    def mine(*_a: object) -> None:
        pass

    old = signal.signal(signal.SIGTERM, mine)
    try:
        write_png(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8))
        assert signal.getsignal(signal.SIGTERM) is mine
        assert signal.getsignal(signal.SIGHUP) is not None
    finally:
        signal.signal(signal.SIGTERM, old)
    assert [x.name for x in tmp_path.iterdir()] == ["a.png"]


# ---------------------------------------------------------------------- threads


@pytest.mark.gpu
def test_a_renderer_passes_from_thread_to_thread_in_turn():
    r = Renderer(backend="egl")  # made here, used first by a worker
    images: list = []
    errors: list = []

    def work(shading: str) -> None:
        try:
            images.append(r.render(None, shading=shading, **SMALL))
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    try:
        for shading in ("phong", "flat", "phong", "flat"):
            t = threading.Thread(target=work, args=(shading,))
            t.start()
            t.join()
        images.append(r.render(None, shading="phong", **SMALL))  # and back here
        assert not errors, errors
        assert np.array_equal(images[0], images[2]) and np.array_equal(images[0], images[4])
        assert np.array_equal(images[1], images[3]) and not np.array_equal(images[0], images[1])
    finally:
        r.release()


@pytest.mark.gpu
def test_a_renderer_used_by_two_threads_at_once_refuses():
    renderer = Renderer(backend="egl")
    entered, leave = threading.Event(), threading.Event()
    draw = renderer._draw  # what render() draws with
    result: list = []

    def slow_draw(*a: object, **k: object) -> None:
        entered.set()
        leave.wait(30)
        draw(*a, **k)

    def work() -> None:
        result.append(renderer.render(None, **SMALL))

    renderer._draw = slow_draw
    t = threading.Thread(target=work)
    try:
        t.start()
        assert entered.wait(30)
        with pytest.raises(ViewerError) as e:
            renderer.render(None, **SMALL)
        assert str(e.value) == IN_USE
        assert "in use by another thread" in str(e.value)
    finally:
        leave.set()
        t.join(30)
        del renderer._draw
    try:
        assert len(result) == 1 and result[0].shape == (36, 48, 3)
        assert renderer.render(None, **SMALL).shape == (36, 48, 3)  # free again
    finally:
        renderer.release()


def test_a_context_taken_outside_render_is_handed_back_with_release_thread(renderer):
    renderer.ctx.finish()  # raw use here: the context is current in this thread now
    out: list = []

    def work() -> None:
        try:
            out.append(renderer.render(None, **SMALL))
        except ViewerError as e:
            out.append(e)

    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert isinstance(out[0], ViewerError) and "release_thread()" in str(out[0])
    renderer.release_thread()
    t = threading.Thread(target=work)
    t.start()
    t.join()
    assert isinstance(out[1], np.ndarray) and np.array_equal(out[1], renderer.render(None, **SMALL))


# ---------------------------------------------------------------------- vector keywords


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(up=(0, 1)), "up: expected 3 numbers, got (0, 1)"),
        (dict(eye=(0, 0, 3, 1)), "eye: expected 3 numbers, got (0, 0, 3, 1)"),
        (dict(target=[0, "a", 1]), "target: expected 3 numbers, got (0, 'a', 1)"),
        (dict(up=(0, float("nan"), 1)), "up: expected 3 finite numbers, got (0, nan, 1)"),
        (dict(eye=(0, float("inf"), 3)), "eye: expected 3 finite numbers, got (0, inf, 3)"),
        (dict(eye=(0, 0, -float("inf"))), "eye: expected 3 finite numbers, got (0, 0, -inf)"),
        (dict(up=1.0), "up: expected 3 numbers, got 1.0"),
        (dict(up="0,1,0"), "up: expected 3 numbers, got '0,1,0'"),
        (dict(up=(True, 1, 0)), "up: expected 3 numbers, got (True, 1, 0)"),
        (dict(eye=None, up=(0, 0, 0)), "up: must not be the zero vector"),
        (dict(fov="wide"), "fov: expected a number of degrees, got 'wide'"),
        (dict(fov=float("nan")), "fov: must be in 1e-06..179.999 degrees, got nan"),
    ],
)
def test_vector_keywords_are_three_finite_numbers(kw, message):
    with pytest.raises(ViewerError) as e:
        apply_overrides(as_scene(None), **kw)
    assert str(e.value) == message


def test_vector_keywords_take_tuples_lists_and_arrays():
    s = apply_overrides(
        as_scene(None), eye=np.array([0.0, 1.0, 5.0]), target=[0, 0, 0], up=(0, np.float32(1), 0)
    )
    assert s.camera.eye == (0.0, 1.0, 5.0) and s.camera.target == (0.0, 0.0, 0.0)
    assert s.camera.up == (0.0, 1.0, 0.0) and all(type(x) is float for x in s.camera.up)


@pytest.mark.gpu
def test_the_python_api_gives_the_rule_not_an_index_error():
    for kw in (dict(up=(0, 1)), dict(eye=(0, 0, 3, 1))):
        with pytest.raises(ViewerError, match="expected 3 numbers"):
            viewer.render(None, **kw)


# ------------------------------------------------------------ the same Scene object again


def test_the_same_scene_object_again_sees_its_file_rewritten(tmp_path, renderer):
    """render(scene) with the Scene it drew before skips the checks and the load only while
    the file is the one it read (inode, mtime, size): a rewrite is drawn, a removal refused."""
    import trimesh

    p = tmp_path / "edited.ply"
    trimesh.creation.icosphere(subdivisions=1).export(p)
    s = apply_overrides(as_scene(p), **SMALL)
    r = Renderer(ctx=renderer.ctx)
    try:
        first = r.render(s)
        assert np.array_equal(r.render(s), first)  # again: the same pixels
        trimesh.creation.box(extents=(1.0, 0.5, 0.25)).export(p)
        os.utime(p, ns=(10**18, 10**18))
        box = r.render(s)
        fresh = Renderer(ctx=renderer.ctx)
        try:
            assert np.array_equal(box, fresh.render(s))
        finally:
            fresh.release()
        assert not np.array_equal(box, first)
        p.unlink()
        with pytest.raises(ViewerError, match="no such mesh file"):
            r.render(s)
    finally:
        r.release()


def test_scenes_of_two_sizes_in_turn_and_keywords_between(tmp_path, renderer):
    """Two Scenes of one mesh at two sizes drawn in turn (each size replaces the other's
    target), and the same Scene with a keyword in between: each is drawn as it is."""
    (p,) = spheres(tmp_path, 1)
    a = apply_overrides(as_scene(p), **SMALL)
    b = apply_overrides(a, size=(64, 40))
    r = Renderer(ctx=renderer.ctx)
    try:
        img_a, img_b = r.render(a), r.render(b)
        assert img_a.shape == (36, 48, 3) and img_b.shape == (40, 64, 3)
        for _ in range(2):
            assert np.array_equal(r.render(a), img_a)
            assert np.array_equal(r.render(b), img_b)
        assert r.render(a, size=(64, 40)).shape == (40, 64, 3)
        assert np.array_equal(r.render(a), img_a)  # the keyword was for that call only
        flat = r.render(a, shading="flat")
        assert not np.array_equal(flat, img_a) and np.array_equal(r.render(a), img_a)
    finally:
        r.release()
