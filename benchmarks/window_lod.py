"""`viewer show` while the camera moves (#15): frames presented per second during XTEST
drags, the still frame after release, first picture, memory, idle CPU; and the proxies.

    .venv/bin/python benchmarks/window_lod.py [--subdivisions 8 9] [--size 800x600]
        [--samples 4] [--drag-s 4] [--rate 60] [--overhead 2 5 6 8] [--no-proxies-run]

For each icosphere (20 * 4^s cells, written to PLY under /tmp) it starts Xvfb and
`viewer show`, and from a second X client (python-xlib):
- first picture: the first title with the window's state (the coarse proxy of a large file),
  and the first title saying `full`, both from the process's start;
- idle CPU over 3 s once the full mesh is on screen;
- a drag: button 1 held while XTEST pointer moves go out at `--rate` per second for
  `--drag-s`; every frame the window presents sets its title right after the swap, so the
  PropertyNotify events of _NET_WM_NAME are the frames as they reach the X server (their
  server timestamps give the gaps); the titles say the level and its frame time;
- the release: the time until the title says `full`, then `S` and `viewer shot` of the
  TOML it wrote: the maximum pixel difference;
- the process's peak RSS (VmHWM), and again with `render.frame_budget_ms = 0` (no proxies).
Then, in this process: each proxy level's cells and build time by vertex clustering
(rendering/lod.py) and by quadric decimation (fast-simplification, if installed), with
their silhouette and interior errors against the full frame; the offscreen frame time
beside the window's full frame (`--overhead` sizes, budget 0, the same drag).
A benchmark, not a test: it prints numbers and asserts nothing. Needs Xvfb and the `bench`
extra (python-xlib); fast-simplification is compared when it is installed.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from xvfb import display  # benchmarks/xvfb.py

SCENE = """[mesh]
path = "{mesh}"
[render]
width = {w}
height = {h}
samples = {samples}
frame_budget_ms = {budget}
"""
MS = re.compile(r"\| ([0-9.]+) ms$")


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def peak_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def pct(xs: list[float], q: float) -> float:
    return float(np.percentile(xs, q)) if xs else float("nan")


class Client:
    """A second X client: finds the window, reads its title, sends XTEST input."""

    def __init__(self, env: dict[str, str]) -> None:
        from Xlib import X, display

        self.X = X
        self.d = display.Display(env["DISPLAY"])
        self.root = self.d.screen().root
        self.net_name = self.d.intern_atom("_NET_WM_NAME")
        self.utf8 = self.d.intern_atom("UTF8_STRING")
        self.win = None

    def find(self, prefix: str, timeout: float = 120.0) -> float:
        """Wait for a top-level window whose name starts with prefix; its time."""
        end = time.perf_counter() + timeout
        while time.perf_counter() < end:
            for w in self.root.query_tree().children:
                try:
                    name = w.get_wm_name()
                except Exception:  # noqa: BLE001 (a window that went away)
                    continue
                if isinstance(name, str) and name.startswith(prefix):
                    self.win = w
                    w.change_attributes(event_mask=self.X.PropertyChangeMask)
                    self.d.sync()
                    return time.perf_counter()
            time.sleep(0.005)
        raise SystemExit(f"no window {prefix!r}")

    def title(self) -> str:
        p = self.win.get_full_property(self.net_name, self.utf8)
        return p.value.decode() if p is not None else ""

    def wait_title(self, pattern: str, timeout: float = 120.0) -> float:
        """The local time the title first matches pattern. It waits on the X connection for
        the title's PropertyNotify (no polling: a client asking 200 times a second takes CPU
        from the window it measures, and its answer is up to 5 ms late)."""
        import select

        end = time.perf_counter() + timeout
        if re.search(pattern, self.title()):
            return time.perf_counter()
        while time.perf_counter() < end:
            got = self.drain()
            for _server, t in got:
                if re.search(pattern, self.title()):
                    return t
            if not got:  # (the title's round trips may have read more events: drain first)
                select.select([self.d.fileno()], [], [], min(0.5, end - time.perf_counter()))
        raise SystemExit(f"title never matched {pattern!r}: {self.title()!r}")

    def next_frame(self, pattern: str, timeout: float = 60.0) -> float:
        """The local time of the first title change from now on that matches pattern."""
        end = time.perf_counter() + timeout
        while time.perf_counter() < end:
            got = self.drain()
            if got and re.search(pattern, self.title()):
                return got[-1][1]
            time.sleep(0.001)
        raise SystemExit(f"no new frame matched {pattern!r}: {self.title()!r}")

    def drain(self) -> list[tuple[int, float]]:
        """(server ms, local time) of each title change since the last drain."""
        out = []
        while self.d.pending_events():
            e = self.d.next_event()
            if e.type == self.X.PropertyNotify and e.atom == self.net_name:
                out.append((e.time, time.perf_counter()))
        return out

    def move_to(self, x: int, y: int) -> None:
        from Xlib.ext import xtest

        g = self.win.get_geometry()
        pos = self.win.translate_coords(self.root, 0, 0)
        xtest.fake_input(self.d, self.X.MotionNotify, x=x - pos.x, y=y - pos.y)
        self.d.sync()
        del g

    def motion(self, dx: int, dy: int) -> None:
        from Xlib.ext import xtest

        xtest.fake_input(self.d, self.X.MotionNotify, detail=1, x=dx, y=dy)  # relative
        self.d.flush()

    def button(self, press: bool, number: int = 1) -> None:
        from Xlib.ext import xtest

        xtest.fake_input(self.d, self.X.ButtonPress if press else self.X.ButtonRelease, number)
        self.d.sync()

    def key(self, keysym_name: str) -> None:
        from Xlib import XK
        from Xlib.ext import xtest

        code = self.d.keysym_to_keycode(XK.string_to_keysym(keysym_name))
        xtest.fake_input(self.d, self.X.KeyPress, code)
        xtest.fake_input(self.d, self.X.KeyRelease, code)
        self.d.sync()


def drag(c: Client, seconds: float, rate: float, w: int, h: int) -> dict:
    """Hold button 1 and move at `rate` Hz; frames from the title's PropertyNotify."""
    c.move_to(w // 2, h // 2)
    c.drain()
    c.button(True)
    t_end = time.perf_counter() + seconds
    step, n, events, titles = 1.0 / rate, 0, [], []
    t_next = time.perf_counter()
    while time.perf_counter() < t_end:
        direction = 1 if int(n / rate) % 2 == 0 else -1  # back and forth, 1 s each way
        c.motion(3 * direction, 0)
        n += 1
        t_next += step
        while True:
            got = c.drain()
            if got:
                events += got
                titles.append(c.title())
            if time.perf_counter() >= t_next:
                break
            time.sleep(0.001)
    events += c.drain()
    c.button(False)
    t_release = time.perf_counter()
    server = [e[0] for e in events]
    gaps = list(np.diff(server)) if len(server) > 1 else []
    span = (server[-1] - server[0]) / 1000 if len(server) > 1 else float("nan")
    ms = [float(m.group(1)) for t in titles if (m := MS.search(t))]
    levels = sorted({t.split(" | ")[-2] for t in titles if t.count(" | ") >= 2})
    return {
        "moves": n,
        "frames": len(server),
        "fps": (len(server) - 1) / span if span == span and span > 0 else float("nan"),
        "gap_p50": pct(gaps, 50),
        "gap_p95": pct(gaps, 95),
        "gap_max": max(gaps) if gaps else float("nan"),
        "ms_p50": pct(ms, 50),
        "ms_p95": pct(ms, 95),
        "levels": levels,
        "t_release": t_release,
    }


def run_window(env: dict, folder: Path, a: argparse.Namespace, budget: float) -> dict:
    w, h = a.w, a.h
    (folder / "scene.toml").write_text(
        SCENE.format(mesh=folder / "sphere.ply", w=w, h=h, samples=a.samples, budget=budget)
    )
    t0 = time.perf_counter()
    p = subprocess.Popen(
        [sys.executable, "-m", "viewer", "show", "scene.toml"],
        cwd=folder,
        env=env,
        stdout=subprocess.PIPE,
        text=True,
    )
    c = Client(env)
    c.find("viewer: scene.toml")
    out: dict = {}
    out["first_picture_s"] = c.wait_title(r"^viewer: scene\.toml \|") - t0
    out["first_title"] = c.title()
    out["full_s"] = c.wait_title(r"\| full \|") - t0
    out["proxies_s"] = c.wait_title(r"\| full \|(?!.*loading)") - t0
    time.sleep(1.0)
    c0, t1 = cpu_seconds(p.pid), time.perf_counter()
    time.sleep(3.0)
    out["idle_cpu"] = (cpu_seconds(p.pid) - c0) / (time.perf_counter() - t1)
    d = drag(c, a.drag_s, a.rate, w, h)
    out.update(d)
    out["still_s"] = c.wait_title(r"\| full \|", timeout=60) - d["t_release"]
    out["interrupt_s"] = float("nan")
    if budget > 0:  # a drag that starts 50 ms into a full frame: its first proxy frame
        c.button(True)
        c.motion(5, 0)
        time.sleep(0.1)
        c.button(False)
        time.sleep(0.05)
        c.drain()
        t = time.perf_counter()
        c.button(True)
        c.motion(5, 0)
        out["interrupt_s"] = c.next_frame(r"\| proxy ", timeout=30) - t
        c.button(False)
        c.wait_title(r"\| full \|", timeout=60)
    stills = [out["still_s"]]
    for _ in range(a.releases - 1):  # more releases: one is one sample of a noisy machine
        time.sleep(0.5)
        dd = drag(c, 1.0, a.rate, w, h)
        stills.append(c.wait_title(r"\| full \|", timeout=60) - dd["t_release"])
    out["stills_s"] = stills
    out["rss_mb"] = peak_rss_mb(p.pid)
    c.key("s")
    png = Path(p.stdout.readline().strip())
    toml = Path(p.stdout.readline().strip())
    shot = folder / "shot.png"
    subprocess.run(
        [sys.executable, "-m", "viewer", "shot", str(toml), "-o", str(shot)],
        cwd=folder,
        env=env,
        check=True,
        capture_output=True,
    )
    from PIL import Image

    a_img = np.asarray(Image.open(png)).astype(int)
    b_img = np.asarray(Image.open(shot)).astype(int)
    out["still_vs_shot"] = int(np.abs(a_img - b_img).max())
    c.key("Escape")
    p.wait(60)
    return out


def proxies(path: Path, a: argparse.Namespace) -> None:
    """Each level's size, build time and error, by clustering and by quadric decimation."""
    from viewer.rendering import lod
    from viewer.rendering.frame import resolve_frame
    from viewer.rendering.renderer import Renderer
    from viewer.scene import spec as sc

    s = sc.load(path)
    s = s.replace(render=sc.Render(width=a.w, height=a.h, samples=0))
    with Renderer(backend="egl") as r:
        loaded = r.load(s)
        loaded.geometries[0].with_node_normals()
        frame = resolve_frame(s, loaded)
        target = r.target(a.w, a.h, 0)

        def image(lv) -> np.ndarray:
            r.draw(lv, frame, target.fbo)
            return target.read(alpha=False).astype(int)

        full = image(loaded)
        try:
            import fast_simplification as fs
        except ImportError:
            fs = None
        geo = loaded.geometries[0]
        for target_cells in lod.LEVEL_CELLS:
            if len(geo.cells) < lod.MIN_RATIO * target_cells:
                continue
            t = time.perf_counter()
            p = lod.proxy(geo, target_cells, s.meshes[0])
            t_cluster = time.perf_counter() - t
            row = [("clustering", p, t_cluster)]
            if fs is not None:
                import dataclasses

                t = time.perf_counter()
                reduction = 1.0 - target_cells / len(geo.cells)
                pts, faces = fs.simplify(
                    geo.nodes.astype(np.float32), geo.cells.astype(np.int32), reduction
                )
                q = lod.Geometry(
                    nodes=pts.astype(np.float64),
                    cells=faces.astype(np.uint32),
                    groups=np.arange(len(pts)),
                )
                q._crease = s.meshes[0].crease_angle
                t_fs = time.perf_counter() - t
                del dataclasses
                row.append(("fast-simplification", q, t_fs))
            for name, g, secs in row:
                g.with_node_normals()
                import dataclasses

                img = image(dataclasses.replace(loaded, geometries=[g]))
                sil = silhouette_px(full.any(axis=2), img.any(axis=2))
                inside = erode(full.any(axis=2) & img.any(axis=2), 3)
                err = float(np.abs(full - img)[inside].mean())
                print(
                    f"  proxy {name:<20} {len(g.cells):>9,} cells  build {secs:6.3f} s  "
                    f"silhouette {sil:.0f} px  interior mean {err:.2f}/255"
                )


def dilate(m: np.ndarray, k: int) -> np.ndarray:
    for _ in range(k):
        m = m | np.roll(m, 1, 0) | np.roll(m, -1, 0) | np.roll(m, 1, 1) | np.roll(m, -1, 1)
    return m


def erode(m: np.ndarray, k: int) -> np.ndarray:
    return ~dilate(~m, k)


def silhouette_px(a: np.ndarray, b: np.ndarray) -> int:
    """The smallest k such that each mask lies within k pixels of the other."""
    for k in range(0, 50):
        if not (a & ~dilate(b, k)).any() and not (b & ~dilate(a, k)).any():
            return k
    return 50


def wireframe_ratio(path: Path, a: argparse.Namespace, rounds: int = 7) -> tuple:
    """The full-quality frame (the window's still frame, `viewer shot`'s draw) with the
    wireframe overlay against without: (median of per-round ratios, shaded ms, wire ms),
    interleaved rounds, render() with the read-back."""
    import dataclasses

    from viewer.rendering.renderer import Renderer
    from viewer.scene.overrides import apply_overrides, as_scene

    s = apply_overrides(as_scene(path), size=(a.w, a.h), samples=a.samples)
    wire = s.replace(render=dataclasses.replace(s.render, wireframe=True))
    with Renderer(backend="egl", freeze_after=0) as r:  # the window's renderer
        r.render(s), r.render(wire)  # uploads, compiles
        shaded, wired = [], []
        for _ in range(rounds):
            for scene, out in ((s, shaded), (wire, wired)):
                t = time.perf_counter()
                r.render(scene)
                out.append(1000 * (time.perf_counter() - t))
    ratio = statistics.median(w / x for w, x in zip(wired, shaded, strict=True))
    return ratio, statistics.median(shaded), statistics.median(wired)


def offscreen_ms(path: Path, a: argparse.Namespace, samples: int, n: int = 12) -> float:
    """The same orbit drawn offscreen (no window): median ms of draw and resolve."""
    from viewer.rendering.frame import resolve_frame
    from viewer.rendering.renderer import Renderer
    from viewer.scene import spec as sc
    from viewer.surfaces import state as st
    from viewer.surfaces.controller import Controller

    s = sc.load(path)
    s = s.replace(render=sc.Render(width=a.w, height=a.h, samples=samples))
    with Renderer(backend="egl") as r:
        loaded = r.load(s)
        loaded.geometries[0].with_node_normals()
        resolve_frame(s, loaded)
        target = r.target(a.w, a.h, samples)
        c = Controller(s.camera, loaded.centre, loaded.radius, a.w / a.h)
        state = st.State.of(s)
        times = []
        for _ in range(n + 2):
            c.orbit(3, 0)
            f = st.frame(state, s, c.view)
            t = time.perf_counter()
            r.draw(loaded, f, target.fbo)
            target.resolve()
            r.ctx.finish()
            times.append((time.perf_counter() - t) * 1000)
        return statistics.median(times[2:])


def main() -> int:
    import trimesh

    ap = argparse.ArgumentParser()
    ap.add_argument("--subdivisions", type=int, nargs="+", default=[8, 9])
    ap.add_argument("--overhead", type=int, nargs="*", default=[2, 5, 6, 8])
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--drag-s", type=float, default=4.0)
    ap.add_argument("--rate", type=float, default=60.0)
    ap.add_argument("--no-proxies-run", action="store_true", help="also budget 0 (RSS)")
    ap.add_argument("--releases", type=int, default=5, help="drags whose still frame is timed")
    a = ap.parse_args()
    a.w, a.h = (int(x) for x in a.size.split("x"))
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with display() as (env, _xdo), tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for s in sorted(set(a.subdivisions) | set(a.overhead)):
            folder = Path(tmp) / f"s{s}"
            folder.mkdir()
            mesh = trimesh.creation.icosphere(subdivisions=s)
            mesh.export(folder / "sphere.ply")
            cells = len(mesh.faces)
            del mesh
            if s in a.overhead:
                r = run_window(env, folder, a, budget=0)
                off = offscreen_ms(folder / "sphere.ply", a, a.samples)
                print(
                    f"{cells:>9,} cells, budget 0 (full frames only): window frame "
                    f"{r['ms_p50']:.1f} ms median (title), offscreen {off:.1f} ms; presented "
                    f"{r['fps']:.1f} fps"
                )
            if s not in a.subdivisions:
                continue
            r = run_window(env, folder, a, budget=33)
            still = statistics.median(r["stills_s"])
            met = {
                ">= 30 fps while dragging": r["fps"] >= 30,
                "gap p95 < 50 ms": r["gap_p95"] < 50,
                "still frame = viewer shot": r["still_vs_shot"] == 0,
            }
            if s == 8:  # the 1.3M-cell targets
                met["first picture <= 1.5 s"] = r["first_picture_s"] <= 1.5
                met["still frame <= 600 ms (median)"] = still <= 0.6
            print(
                f"{cells:>9,} cells at {a.w}x{a.h} samples={a.samples}: first picture "
                f"{r['first_picture_s']:.2f} s ({r['first_title'].split(' | ')[-3:]}), full "
                f"{r['full_s']:.2f} s, proxies built {r['proxies_s']:.2f} s; "
                f"idle CPU {100 * r['idle_cpu']:.2f} %\n"
                f"  drag {a.drag_s:g} s, {r['moves']} XTEST moves ({a.rate:g} Hz): "
                f"{r['frames']} frames presented, {r['fps']:.1f} fps; gap p50 "
                f"{r['gap_p50']:.0f} ms, p95 {r['gap_p95']:.0f} ms, max {r['gap_max']:.0f} ms; "
                f"frame time p50 {r['ms_p50']:.1f} ms, p95 {r['ms_p95']:.1f} ms; "
                f"levels {r['levels']}\n"
                f"  still frame after release: median {1000 * still:.0f}"
                f" ms of {len(r['stills_s'])} releases (each: "
                f"{', '.join(f'{1000 * x:.0f}' for x in r['stills_s'])} ms), max diff to "
                f"viewer shot {r['still_vs_shot']}; a drag 50 ms into a full frame: first "
                f"proxy frame after {1000 * r['interrupt_s']:.0f} ms; peak RSS "
                f"{r['rss_mb']:.0f} MB\n"
                "  targets: "
                + "; ".join(k + (": met" if v else ": MISSED") for k, v in met.items())
            )
            if a.no_proxies_run:
                r0 = run_window(env, folder, a, budget=0)
                print(
                    f"  without proxies (budget 0): peak RSS {r0['rss_mb']:.0f} MB "
                    f"(+{100 * (r['rss_mb'] / r0['rss_mb'] - 1):.0f} % with them); drag "
                    f"{r0['fps']:.1f} fps, gap p95 {r0['gap_p95']:.0f} ms"
                )
            ratio, shaded, wired = wireframe_ratio(folder / "sphere.ply", a)
            print(
                f"  wireframe on, full quality (offscreen, {a.samples}x MSAA): {wired:.0f} ms "
                f"against {shaded:.0f} ms shaded, {ratio:.2f}x (median of 7 interleaved "
                f"rounds; target <= 2x: {'met' if ratio <= 2.0 else 'MISSED'})"
            )
            proxies(folder / "sphere.ply", a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
