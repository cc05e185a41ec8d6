"""The compare report's live views (`viewer compare DIR_A DIR_B --html R.html --live`): per
differing pair whose PNGs carry their scenes (the `viewer:scene` text chunk `viewer shot`
writes), the two scenes exported as pages (surfaces/webpage.py) side by side in the report,
their cameras kept together by the report's one script.

A PNG's scene is untrusted input: its text is read within the PNG's size limit and parsed as
any scene file is (nesting limit, every key checked), and each mesh path it names is resolved
by the side-file rules (geometry/sidefiles.py): a regular file in the PNG's folder or below
the compared folder of its side, never a URL, an absolute path elsewhere or a `..` out of
them, and a mesh's `side_files` folder (the user's permission) only inside the compared
folder; the mesh is then read by the readers' own checks and limits. A pair that cannot have
its live views says why, in one line, in its section.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Any

from viewer.errors import ViewerError
from viewer.files import describe, read_regular

SCENE_KEY = "viewer:scene"
MAX_SCENE_TEXT = 1 << 20  # bytes of scene text read from one PNG (inflated too)
SYNC_SCRIPT = """
<script>
// Live views: a still camera in one view of a pair is set in the other (assets/viewer.js).
window.addEventListener("message", (e) => {
  const d = e.data;
  if (!d || d.viewer !== "camera") return;
  for (const f of document.querySelectorAll("iframe.live")) {
    if (f.contentWindow !== e.source) continue;
    for (const g of f.closest(".live-pair").querySelectorAll("iframe.live")) {
      if (g !== f) g.contentWindow.postMessage({ viewer: "set", camera: d.camera }, "*");
    }
  }
});
</script>
"""


def png_text(path: Path, key: str) -> str | None:
    """The text of the PNG's tEXt, zTXt or iTXt chunk `key`, or None; read as any compared
    PNG is (regular file, size limit), inflated text limited to MAX_SCENE_TEXT."""
    data = read_regular(path, "image")
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    at = 8
    while at + 8 <= len(data):
        n, kind = struct.unpack(">I4s", data[at : at + 8])
        body = data[at + 8 : at + 8 + n]
        at += 12 + n
        if kind == b"IEND":
            break
        if kind not in (b"tEXt", b"zTXt", b"iTXt"):
            continue
        name, _, rest = body.partition(b"\0")
        if name.decode("latin-1") != key:
            continue
        if kind == b"tEXt":
            return rest[:MAX_SCENE_TEXT].decode("latin-1")
        if kind == b"zTXt":
            return _inflate(rest[1:]).decode("latin-1")
        flag, _method, rest = rest[0], rest[1], rest[2:]
        _lang, _, rest = rest.partition(b"\0")
        _translated, _, text = rest.partition(b"\0")
        return (_inflate(text) if flag else text[:MAX_SCENE_TEXT]).decode("utf-8", "replace")
    return None


def _inflate(data: bytes) -> bytes:
    d = zlib.decompressobj()
    try:
        return d.decompress(data, MAX_SCENE_TEXT)
    except zlib.error:
        return b""


def png_scene(png: Path, root: Path) -> Any:
    """The Scene a PNG carries, its mesh paths resolved by the side-file rules inside the
    PNG's folder and `root`; ViewerError (one line) where it has none or names a mesh it may
    not read."""
    from viewer.geometry.sidefiles import SideFiles
    from viewer.scene.spec import parse_scene
    from viewer.scene.tomlfile import loads_toml

    text = png_text(png, SCENE_KEY)
    if text is None:
        raise ViewerError(f"{describe(png)}: carries no scene ({SCENE_KEY})")
    data = loads_toml(text, f"{describe(png)}: its scene")
    raw = data.get("mesh")
    tables = [raw] if isinstance(raw, dict) else raw if isinstance(raw, list) else []
    if not tables:
        raise ViewerError(f"{describe(png)}: its scene names no mesh")
    side = SideFiles(png, allowed=root)
    for t in tables:
        name = t.get("path") if isinstance(t, dict) else None
        if not isinstance(name, str):
            raise ViewerError(f"{describe(png)}: its scene's mesh has no path")
        real = side.find(name)
        if real is None:
            why = side.refused.get(name, "not found")
            raise ViewerError(f"{describe(png)}: its mesh {describe(name)}: {why}")
        t["path"] = str(real)
        if isinstance(t.get("side_files"), str):
            t["side_files"] = _side_folder(png, root, name, t["side_files"])
    return parse_scene(data, str(png), png.parent, None)


def _side_folder(png: Path, root: Path, mesh: str, name: str) -> str:
    """A mesh's `side_files` folder as a PNG's scene names it, allowed only inside `root`
    (the compared folder): the folder side_files grants is the user's to give, never an
    untrusted file's. ViewerError (one line) where it is outside."""
    folder = (png.parent / name).resolve()
    top = root.resolve()
    if folder != top and top not in folder.parents:
        raise ViewerError(
            f"{describe(png)}: its mesh {describe(mesh)}: side_files {describe(name)}: "
            "outside the compared folder"
        )
    return str(folder)


def live_pair(expected: Path, actual: Path, roots: tuple[Path, Path], out: Path) -> str:
    """The two scenes' pages written as out/expected.html and out/actual.html (atomically);
    ViewerError naming the side and why where either cannot be."""
    from viewer.surfaces.offscreen import atomic_file
    from viewer.surfaces.webpage import scene_page

    pages = []
    for side, png, root in (("expected", expected, roots[0]), ("actual", actual, roots[1])):
        try:
            pages.append(scene_page(png_scene(png, root))[1])
        except ViewerError as e:
            raise ViewerError(f"{side}: {e}") from None
    out.mkdir(parents=True, exist_ok=True)
    for side, text in zip(("expected", "actual"), pages, strict=True):
        with atomic_file(out / f"{side}.html") as tmp:
            tmp.write_text(text, encoding="utf-8")
    return str(out)
