"""`viewer export` of a large mesh (issue #27's targets): a benchmark, not a timed test.

usage: python benchmarks/export.py [--cells 1300000] [--size 800x600] [--frames 60]
                                   [--keep DIR]

- a torus of about `--cells` cells (a regular grid, "auto" normals) written as binary PLY;
- `viewer.export` of it: the page's size against the PLY's (target: <= 1.5x), the export's
  time;
- the page in headless Chromium (Debian's `chromium`, WebGL2 through SwiftShader): from the
  navigation's start to its first picture (the proxy; target <= 3 s) and to its full-detail
  still (target <= 6 s), as the page's performance.now() records them;
- the orbit: `--frames` animation frames each orbiting a little, at the page's size, after 20
  frames of settling (the proxy where the full frame is over the frame budget, as the window
  does, and the pixels scaled down while moving frames come further apart than it; target
  >= 30 fps): the frames the browser presented per second, its compositing included; and
  the full-detail frame's rate beside it (each finished by a 1-pixel read-back).

Figures in docs/export.md.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import viewer
from viewer.checking.reference import write_ply  # float32 nodes, as most tools write

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def torus(cells: int) -> tuple[np.ndarray, np.ndarray]:
    nv = max(3, int(round((cells / 4) ** 0.5)))
    nu = max(3, cells // (2 * nv))
    u, v = np.meshgrid(np.arange(nu) / nu, np.arange(nv) / nv, indexing="ij")
    a, b = 2 * np.pi * u.ravel(), 2 * np.pi * v.ravel()
    r = 1 + 0.4 * np.cos(b)
    nodes = np.stack([r * np.cos(a), r * np.sin(a), 0.4 * np.sin(b)], axis=1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()
    n00, n10 = i * nv + j, ((i + 1) % nu) * nv + j
    n01, n11 = i * nv + (j + 1) % nv, ((i + 1) % nu) * nv + (j + 1) % nv
    cells_ = np.concatenate([np.stack([n00, n10, n11], 1), np.stack([n00, n11, n01], 1)])
    return nodes, cells_


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cells", type=int, default=1_300_000)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--samples", type=int, default=4, help="MSAA samples (the default scene's)")
    ap.add_argument("--keep", type=Path, help="keep the PLY and the page in this folder")
    args = ap.parse_args()
    if CHROMIUM is None:
        print("no chromium on PATH", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    folder = args.keep or Path(tempfile.mkdtemp(prefix="viewer-export-bench-"))
    folder.mkdir(parents=True, exist_ok=True)
    nodes, cells = torus(args.cells)
    ply = folder / "torus.ply"
    write_ply(ply, nodes, cells, single=True)
    w, h = (int(x) for x in args.size.split("x"))
    t0 = time.perf_counter()
    page_path = viewer.export(str(ply), folder / "torus.html", size=(w, h), samples=args.samples)
    t_export = time.perf_counter() - t0
    ratio = page_path.stat().st_size / ply.stat().st_size
    print(
        f"{len(cells):,} cells: PLY {ply.stat().st_size / 1e6:.1f} MB, page "
        f"{page_path.stat().st_size / 1e6:.1f} MB = {ratio:.2f}x (target <= 1.5x); "
        f"export {t_export:.1f} s"
    )
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": w + 100, "height": h + 300})
            page.goto(page_path.as_uri())
            page.wait_for_function(
                "['still', 'failed'].includes(document.documentElement.dataset.viewer)",
                timeout=120_000,
            )
            times = page.evaluate("window.viewerPage.times")
            print(
                f"first picture {times['first'] / 1000:.2f} s (target <= 3 s), full-detail "
                f"still {times['still'] / 1000:.2f} s (target <= 6 s)"
            )
            print(
                "  (script starts {script:.2f} s, full blob inflated {inflated:.2f} s, uploaded "
                "{uploaded:.2f} s, full frame drawn {still:.2f} s)".format(
                    **{k: times[k] / 1000 for k in ("script", "inflated", "uploaded", "still")}
                )
            )
            n = args.frames
            page.evaluate("window.viewerPage.orbitFps(20)")  # the pixels' scale settles
            moving = page.evaluate(f"window.viewerPage.orbitFps({n})")
            page.wait_for_function("document.documentElement.dataset.viewer === 'still'")
            full = page.evaluate("window.viewerPage.fullFps(3)")
            print(
                f"orbit at {w}x{h}: {moving['fps']:.1f} fps while moving (target >= 30; the "
                f"proxy, pixels 1/{moving['scale']} per axis, after 20 frames' settling), "
                f"{full:.1f} fps at full detail"
            )
        finally:
            browser.close()
    if args.keep is None:
        shutil.rmtree(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
