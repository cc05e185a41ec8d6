"""PNG encoders on real renders: Pillow at zlib levels 1, 3 and 6 (its default) against the
stdlib encoder `viewer shot` uses (viewer.surfaces.offscreen.encode_png: filter none, zlib),
interleaved, medians; the import each needs, cold, beside. Lossless: every output is decoded
and compared with the pixels.

usage: python benchmarks/png_encoders.py [MESH] [--repeats N]
"""

import argparse
import io
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import viewer
from viewer.surfaces.offscreen import encode_png

ROOT = Path(__file__).resolve().parents[1]


def encoders() -> dict:
    from PIL import Image

    def pil(level: int):
        def run(img: np.ndarray) -> bytes:
            b = io.BytesIO()
            Image.fromarray(img).save(b, format="PNG", compress_level=level)
            return b.getvalue()

        return run

    def ours(level: int):
        def run(img: np.ndarray) -> bytes:
            b = io.BytesIO()
            encode_png(b, img, {}, level)
            return b.getvalue()

        return run

    return {
        "Pillow level 1": pil(1),
        "Pillow level 3": pil(3),
        "Pillow level 6 (default)": pil(6),
        "zlib, filter none, level 1 (viewer shot)": ours(1),
        "zlib, filter none, level 6": ours(6),
    }


def import_ms(module: str, repeats: int = 5) -> float:
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    runs = [
        float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout)
        for _ in range(repeats)
    ]
    return 1000 * statistics.median(runs)


def main() -> None:
    from PIL import Image

    p = argparse.ArgumentParser()
    p.add_argument("mesh", nargs="?", default=str(ROOT / "examples" / "bunny.ply"))
    p.add_argument("--repeats", type=int, default=15)
    args = p.parse_args()
    print(
        f"imports, cold: PIL.PngImagePlugin {import_ms('PIL.PngImagePlugin'):.1f} ms, "
        f"zlib {import_ms('zlib'):.1f} ms"
    )
    for size in ((800, 600), (1920, 1080)):
        img = viewer.render(args.mesh, size=size, samples=0)
        encs = encoders()
        times: dict[str, list[float]] = {k: [] for k in encs}
        sizes = {}
        names = list(encs)
        for i in range(args.repeats):
            k = i % len(names)
            for name in names[k:] + names[:k]:
                t0 = time.perf_counter()
                data = encs[name](img)
                times[name].append(time.perf_counter() - t0)
                sizes[name] = len(data)
        for name in names:
            back = np.asarray(Image.open(io.BytesIO(encs[name](img))))
            assert np.array_equal(back, img), name
            print(
                f"{size[0]}x{size[1]}  {name:42s} {1000 * statistics.median(times[name]):6.1f} ms "
                f"{sizes[name] / 1024:7.1f} KiB"
            )


if __name__ == "__main__":
    main()
