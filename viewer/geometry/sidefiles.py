"""The one resolver for the files a mesh file pulls in: materials (OBJ `mtllib`), textures
(`map_Kd`, glTF images, PLY `TextureFile`) and glTF buffers.

A side file is read only from the mesh file's own folder or below, or from the one folder the
user allows on purpose (`mesh.side_files`, `--side-files`), after resolving symlinks; never
through an absolute path, a `..` escape, a URL or a device or special file, and never more
than the side-file size limit (viewer/files.py). Names are normalised as real files write
them: glTF's URIs are URI references, percent-decoded first (`my%20tex.png`, `a%2Fb.png`; what
decodes to `..` or an absolute path is refused like the same name written plainly);
`..\\textures\\a.png` and `C:\\work\\a.png` are tried as written (both refused) and
then as `a.png` beside the mesh, where exporters' users usually keep it. trimesh reads every
side file through `get`, so our own probes and trimesh's loaders obey the same rule; what was
refused is recorded, for one warning line (or one error, when the geometry needed it).
"""

from __future__ import annotations

import re
import stat
from pathlib import Path, PurePosixPath
from typing import NamedTuple
from urllib.parse import unquote

from trimesh.resolvers import Resolver

from viewer.errors import ViewerError
from viewer.files import describe, read_regular
from viewer.files import stamp as file_stamp

_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*://")  # http://, file://, ...
_DRIVE = re.compile(r"^[A-Za-z]:/")  # C:\... or C:/... (after the separators are normalised)


class SourceStamp(NamedTuple):
    """A side file's identity as a mesh's cache keeps it (Geometry.sources): a rewritten file
    (new mtime or size) is another file. Equal to the plain (path, mtime_ns, size) tuple."""

    path: str
    mtime_ns: int
    size: int


def stamp(path: Path) -> SourceStamp:
    """A file's identity for caches, from viewer.files.stamp (-1, -1 where it cannot be read)."""
    st = file_stamp(path)
    if not st.exists:
        return SourceStamp(str(path), -1, -1)
    return SourceStamp(str(path), st.mtime_ns, st.size)


# MTL map options and how many values follow each (`map_Kd -s 1 1 1 a.png`): trimesh passes
# them on as part of the file name.
_MTL_OPTIONS = {
    "-blendu": 1,
    "-blendv": 1,
    "-bm": 1,
    "-boost": 1,
    "-cc": 1,
    "-clamp": 1,
    "-imfchan": 1,
    "-mm": 2,
    "-o": 3,
    "-s": 3,
    "-t": 3,
    "-texres": 1,
    "-type": 1,
}


def _without_mtl_options(name: str) -> str:
    """`-s 1 1 1 a.png` -> `a.png`; a name not starting with an option is kept as written."""
    words = name.split()
    i = 0
    while i < len(words) and words[i].lower() in _MTL_OPTIONS:
        i += 1 + _MTL_OPTIONS[words[i].lower()]
    if i == 0 or i >= len(words):
        return name
    return " ".join(words[i:])


class SideFiles(Resolver):
    """Side files of one mesh file: `get(name)` returns their bytes or raises `KeyError`."""

    def __init__(self, mesh: Path, allowed: Path | None = None) -> None:
        self.mesh = Path(mesh)
        self.folder = self.mesh.resolve().parent
        # The folder the user named the mesh in counts too (a symlinked mesh file keeps its
        # materials beside the link or beside its target).
        self.beside = self.mesh.absolute().parent.resolve()
        self.roots = [self.folder, self.beside] + ([Path(allowed).resolve()] if allowed else [])
        self.refused: dict[str, str] = {}  # name as written -> why it was not read
        self.read: dict[str, bytes] = {}  # name as written -> its bytes (read once)
        self.paths: dict[str, Path] = {}  # name as written -> the file it was read from
        self.file_name = self.mesh.name  # trimesh asks for it
        # glTF names its side files by URI references (RFC 3986): percent-encoded names.
        self.uri_names = self.mesh.suffix.lower() in (".gltf", ".glb")

    def _candidates(self, name: str) -> tuple[list[Path], str]:
        """Places `name` may mean, inside the allowed folders, and why the literal was refused."""
        if self.uri_names:
            name = unquote(name)  # before the rules below: `%2E%2E%2F` is `../`
        if "\0" in name:  # `%00` (or a JSON \u0000): no file has such a name
            return [], "a NUL byte in the name"
        text = _without_mtl_options(name).strip().replace("\\", "/")
        if self.mesh.suffix.lower() == ".ply":  # MeshLab: `TextureFile <this>_A.png`
            text = text.replace("<this>", self.mesh.stem)
        base = PurePosixPath(text).name
        why = ""
        literal: PurePosixPath | None = None
        if _SCHEME.match(text):
            why = "a URL"
        elif text.startswith(("/", "~/")) or text == "~" or _DRIVE.match(text):
            why = "an absolute path"
        else:
            literal = PurePosixPath(text)
        folders = [self.folder] + ([self.beside] if self.beside != self.folder else [])
        out = [f / literal for f in folders] if literal is not None else []
        if base and base != text:
            out += [f / base for f in folders]  # the exporter's folder structure is gone
        return out, why

    def find(self, name: str) -> Path | None:
        """The regular file inside the allowed folders that `name` names, or None (recorded)."""
        candidates, why = self._candidates(name)
        for c in candidates:
            try:
                real = c.resolve()
            except (OSError, RuntimeError):  # a symlink loop
                why = why or "a symlink loop"
                continue
            if not any(real.is_relative_to(r) for r in self.roots):
                why = why or "outside the mesh file's folder"
                continue
            try:
                mode = real.stat().st_mode
            except OSError:
                continue  # not there: the next candidate, or missing
            if stat.S_ISREG(mode):
                return real
            why = why or "not a regular file"
        self.refused[name] = why or "not found beside the mesh file"
        return None

    def get(self, name: str) -> bytes:
        if name in self.read:
            return self.read[name]
        path = self.find(name)
        if path is None:
            raise KeyError(name)
        try:
            data = read_regular(path, "side file")
        except ViewerError as e:
            self.refused[name] = str(e).split(": ", 1)[-1]
            raise KeyError(name) from None
        self.read[name] = data
        self.paths[name] = path
        return data

    def __getitem__(self, name: str) -> bytes:
        return self.get(name)

    def __contains__(self, name: str) -> bool:
        return self.find(name) is not None

    def keys(self) -> list[str]:
        return []  # nothing is listed: a loader asks for what the file names

    def namespaced(self, namespace: str) -> SideFiles:
        """Not offered: the loaders read side files by their names from the mesh's folder."""
        raise ViewerError("side files are resolved from the mesh file's folder only")

    def write(self, name: str, data: bytes) -> None:
        raise ViewerError(f"{describe(name)}: side files are read only")

    def sources(self) -> tuple[SourceStamp, ...]:
        """(path, mtime_ns, size) of every side file read: a cache of the mesh checks them."""
        return tuple(stamp(p) for p in self.paths.values())

    def summary(self) -> str:
        """`a.mtl (outside the mesh file's folder), b.png (...)`: what was refused."""
        return ", ".join(f"{describe(n)} ({why})" for n, why in self.refused.items())
