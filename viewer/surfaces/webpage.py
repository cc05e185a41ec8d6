"""The third surface: one self-contained HTML page that draws a scene in the browser (WebGL2).

The page gets the same programs as the other surfaces: plan.py's defines for each method,
set of terms and projection the page can switch to, expanded by programs.py for GLSL ES 3.00
(flat by its `flat_cells` route: WebGL2 has no geometry stage), and uniforms.py's values.
The page itself (assets/viewer.js) only feeds them: it computes the camera's matrices and
the cells' centres and normals, never the illumination model. The meshes and textures go in
one deflated, base64-encoded blob the page inflates with the browser's DecompressionStream.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import itertools
import json
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from viewer.errors import SceneError
from viewer.files import installed
from viewer.rendering import lod
from viewer.rendering import plan as planmod
from viewer.rendering.draws import Draws
from viewer.rendering.plan import Terms
from viewer.rendering.programs import ProgramKey
from viewer.rendering.uniforms import overlay_values
from viewer.scene.spec import Light
from viewer.surfaces.bindings import BINDINGS
from viewer.surfaces.state import HEADLIGHT

if TYPE_CHECKING:
    from viewer.geometry.loading import Loaded
    from viewer.geometry.mesh import Geometry
    from viewer.rendering.frame import Frame
    from viewer.rendering.legend import Legend
    from viewer.scene.spec import MeshSpec, Scene

METHODS = ("flat", "gouraud", "phong")
# The window's commands the page has (bindings.py's rows of these go into the page). Not
# there: material keys, node normals, figures, screenshot, quit (a page has its own).
PAGE_COMMANDS = frozenset(
    {
        "shading flat",
        "shading gouraud",
        "shading phong",
        "shading cycle",
        "term ambient",
        "term diffuse",
        "term specular",
        "term emission",
        "wireframe",
        "camera projection",
        "camera reset",
        "camera orbit",
        "camera pan",
        "camera zoom",
        "cull back",
        "lights cycle",
        "headlight",
    }
)
# The defines whose inputs the page provides; a program with any other (a feature added to
# the desktop surfaces since) is refused by name rather than drawn without it.
PAGE_DEFINES = frozenset(
    {
        planmod.HAS_EMISSION,
        planmod.HAS_AMBIENT,
        planmod.HAS_DIFFUSE,
        planmod.HAS_SPECULAR,
        planmod.HAS_NODE_COLOR,
        planmod.HAS_TEXTURE,
        planmod.HAS_EMISSIVE_TEXTURE,
        planmod.ALPHA_MASK,
        planmod.TEXTURE_TRANSFORM,
        planmod.EMISSIVE_TRANSFORM,
        planmod.NUM_DIR_LIGHTS,
        planmod.NUM_POINT_LIGHTS,
        planmod.HAS_FIELD,
        planmod.FIELD_LOG,
        planmod.FIELD_BANDS,
        planmod.TRANSPARENT,  # depth peeling: the peel passes below (not ALPHA_TEXTURE yet)
        "SPECULAR_SQUARINGS",
        "ORTHOGRAPHIC",
        "OUTPUT_SRGB",
        "DEBUG_NONFINITE",
        "SHADING_FLAT",
        "SHADING_GOURAUD",
        "SHADING_PHONG",
    }
)
PROXY_CELLS = lod.LEVEL_CELLS[0]  # the proxy drawn first and while moving (rendering/lod.py)
TERM_NAMES = ("ambient", "diffuse", "specular", "emission")  # the keys 1..4, in order


# The scene keys the page draws as viewer shot does (every other key, one added to the scene
# for a later feature included, is refused by name when it is not at its default).
PAGE_KEYS = {
    "Scene": frozenset({"meshes", "camera", "ambient", "lights", "render", "source"}),
    "MeshSpec": frozenset(
        {"path", "normals", "crease_angle", "material", "transform", "side_files", "data"}
        | {"scalars", "cmap", "clim", "log", "bands", "nan_color"}  # the field (field.glsl)
        | {"opacity"}  # transparency: depth peeling (peeling.py's passes)
    ),
    "Render": frozenset(
        {
            "shading",
            "width",
            "height",
            "background",
            "samples",
            "wireframe",
            "node_normals",
            "cull_back",
            "debug_nonfinite",
            "output",
            "point_size",
            "texture_filter",
            "frame_budget_ms",
        }
    ),
}
_TABLES = {"Scene": "", "MeshSpec": "mesh.", "Render": "render."}


# What each key the page refuses draws, for its one line (`bunny.ply: --background
# (a transparent background): not drawn by the browser page yet`).
FEATURES = {
    "labels": "text labels",
    "axes": "the axes triad",
    "bounds": "the bounding box",
    "title": "a title",
    "scalar_bar": "the scalar bar",
    "background": "a transparent background",
    "node_normals": "the node-normal overlay",
}


def _where(scene: Scene, spec: MeshSpec | None = None) -> str:
    """The input a refusal names: the scene file, else the mesh's (or the meshes') path."""
    if scene.source is not None:
        return str(scene.source)
    specs = [spec] if spec is not None else scene.meshes
    return ", ".join(str(s.path) for s in specs) or "<scene>"


def _refusal(scene: Scene, table: str, key: str, spec: MeshSpec | None = None) -> SceneError:
    """One line naming the input and the key: its flag where the input is a mesh (set by a
    flag or keyword, not a scene file) and the key has one."""
    from viewer.scene.overrides import FLAG_NAMES

    flags = {**FLAG_NAMES, "background": "--background"}
    name = flags[key] if scene.source is None and key in flags else f"{table}{key}"
    feature = FEATURES.get(key)
    what = f"{name} ({feature})" if feature else name
    return SceneError(f"{_where(scene, spec)}: {what}: not drawn by the browser page yet")


def _unknown_keys(obj: object, scene: Scene, spec: MeshSpec | None = None) -> None:
    """Refuse a key of `obj` (a Scene, MeshSpec or Render) the page does not know, set;
    the line names `scene`'s input (the mesh `spec`'s for a mesh key)."""
    name = type(obj).__name__
    for f in dataclasses.fields(cast(Any, obj)):
        if f.name in PAGE_KEYS[name]:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        if getattr(obj, f.name) != default:
            table = _TABLES[name]
            if spec is not None and len(scene.meshes) > 1:  # which [[mesh]], as check_meshes
                table = f"mesh[{[id(m) for m in scene.meshes].index(id(spec))}]."
            raise _refusal(scene, table, f.name, spec)


def _refuse(scene: Scene, loaded: Loaded) -> None:
    """What the page cannot draw, refused with one line naming the input and the key."""
    _unknown_keys(scene, scene)
    _unknown_keys(scene.render, scene)
    for spec in scene.meshes:
        _unknown_keys(spec, scene, spec)
    r = scene.render
    if r.background is None:
        raise _refusal(scene, "render.", "background")
    if r.node_normals:
        raise _refusal(scene, "render.", "node_normals")
    for spec, geo in zip(scene.meshes, loaded.geometries, strict=True):
        if geo.kind != "cells":
            kind = "point cloud" if geo.kind == "points" else "polyline"
            where = f"{scene.source}: {spec.path}" if scene.source is not None else str(spec.path)
            raise SceneError(f"{where}: a {kind}; the page draws cells only")


class _Plans(Draws):
    """Draws' choice of items, plans and uniform values, without a context (no GL call is
    made: the page does the drawing)."""

    def __init__(self) -> None:
        super().__init__(cast(Any, None), cast(Any, None), cast(Any, None), {}, freeze_after=0)


def _json_value(v: object) -> object:
    if isinstance(v, bytes):
        return [float(x) for x in np.frombuffer(v, np.float32)]
    if isinstance(v, tuple):
        return [float(x) for x in v]
    return v


class _Blob:
    """Binary data of the page: arrays one after the other, each 4-byte aligned."""

    def __init__(self, index: int) -> None:
        self.index = index
        self.parts: list[bytes] = []
        self.size = 0

    def add(self, a: np.ndarray) -> dict[str, object]:
        data = np.ascontiguousarray(a).tobytes()
        at = self.size
        pad = (-len(data)) % 4
        self.parts.append(data + b"\0" * pad)
        self.size += len(data) + pad
        return {"blob": self.index, "offset": at, "length": len(data), "type": str(a.dtype)}

    def encoded(self) -> str:
        return base64.b64encode(zlib.compress(b"".join(self.parts), 6)).decode("ascii")


def _check_defines(key: ProgramKey, scene: Scene) -> None:
    for name, _ in key.defines:
        if name not in PAGE_DEFINES:
            where = _where(scene)
            raise SceneError(f"{where}: {name}: a feature the browser page does not draw yet")


def _level(blob: _Blob, geo: Geometry, origin: np.ndarray) -> dict[str, object]:
    """One level of detail of a mesh: its arrays in `blob` and its parts' cell ranges."""
    drawn = geo.with_node_normals()
    m: dict[str, object] = {
        "a_pos": blob.add((drawn.nodes - origin).astype("<f4")),
        "a_normal": blob.add(np.asarray(drawn.normals(), "<f4")),
        "cells": blob.add(np.asarray(drawn.cells, "<u4")),
        "parts": [[p.start, p.count] for p in geo.draw_parts],
    }
    if drawn.node_colors is not None:
        m["a_color"] = blob.add(np.ascontiguousarray(drawn.node_colors[:, :3], "<f4"))
    if drawn.uv is not None:
        m["a_uv"] = blob.add(np.asarray(drawn.uv, "<f4"))
    if drawn.field_values is not None:  # gpumeshes.py's a_field: one float32 per node
        m["a_field"] = blob.add(np.asarray(drawn.field_values, "<f4"))
    return m


def page_data(
    scene: Scene, loaded: Loaded, frame: Frame
) -> tuple[dict[str, Any], tuple[_Blob, _Blob]]:
    """(the page's description as JSON-ready data, the blobs of its arrays: the first
    picture's, the rest)."""
    _refuse(scene, loaded)
    blobs = (_Blob(0), _Blob(1))  # the proxies' (read first: the first picture), the rest
    meshes: list[dict[str, Any]] = []
    for spec, geo in zip(scene.meshes, loaded.geometries, strict=True):
        levels = []
        if scene.render.frame_budget_ms > 0 and lod.units(geo) >= lod.MIN_RATIO * PROXY_CELLS:
            p = lod.proxy(geo.drawn(), PROXY_CELLS, spec)
            if len(p.draw_parts) == len(geo.draw_parts):  # item i draws part i at each level
                levels.append(_level(blobs[0], p, loaded.origin))
        levels.append(_level(blobs[1 if levels else 0], geo, loaded.origin))
        textures = {}
        for j, part in enumerate(geo.draw_parts):
            fm = part.material
            if fm is None:
                continue
            for which, image, srgb in (
                ("diffuse", fm.texture, fm.texture_srgb),
                ("emissive", fm.emissive_texture, fm.emissive_srgb),
            ):
                if image is not None:
                    img = np.ascontiguousarray(np.asarray(image, np.uint8)[::-1])  # GL's rows
                    h, w = img.shape[:2]
                    entry = {"width": w, "height": h, "srgb": bool(srgb), **blobs[0].add(img)}
                    textures[f"{j}:{which}"] = entry
        meshes.append({"levels": levels, "textures": textures})
    sources: dict[tuple[str, str], int] = {}
    values: dict[str, int] = {}
    variants: dict[str, list[dict[str, object]]] = {}
    looks = _Plans()
    peeled: list[bool] = []  # whether a variant draws a transparent item
    # `L` (state.py's cycle_light): all of the scene's lights, then each alone; the
    # default kit counts as one (commands.n_lights), so it has no cycle.
    n_lights = len(scene.lights) if scene.lights is not None else 1
    choices = (-1, *range(n_lights)) if n_lights > 1 else (-1,)
    # Shift+L (state.py's frame): a directional light of HEADLIGHT along the view direction,
    # after the others. Planned here at the exported view; the page sets its one
    # camera-made value, u_dir_L's last row, -forward (the u_to_viewer it computes too).
    fx, fy, fz = (float(x) for x in frame.view.forward)
    head = Light("directional", (fx, fy, fz), HEADLIGHT)
    for method, on, projection, light, headlight in itertools.product(
        METHODS,
        itertools.product((True, False), repeat=4),
        ("perspective", "orthographic"),
        choices,
        (False, True),
    ):
        terms = Terms(ambient=on[0], diffuse=on[1], specular=on[2], emission=on[3])
        view = dataclasses.replace(frame.view, projection=projection)
        lights = frame.lights if light < 0 else frame.lights[light : light + 1]
        lights = (*lights, head) if headlight else lights
        f = dataclasses.replace(frame, view=view, shading=method, terms=terms, lights=lights)
        items, base = looks.look(loaded, f)
        drawn_items = []
        for item, vals in zip(items, base, strict=True):
            key = item.plan.key
            _check_defines(key, scene)
            if method == "flat":
                key = ProgramKey("flat_cells", key.defines)
            srcs = key.sources(es=True)
            pair = (srcs["vertex_shader"].text, srcs["fragment_shader"].text)
            program = sources.setdefault(pair, len(sources))
            text = json.dumps({k: _json_value(x) for k, x in vals.items()}, sort_keys=True)
            value = values.setdefault(text, len(values))
            maps = {}
            feats = item.plan.features
            if feats.textured:
                maps["u_texture"] = f"{item.index}:diffuse"
            if feats.emissive_textured:
                maps["u_emissive"] = f"{item.index}:emissive"
            if feats.field and item.legend is not None:
                maps["u_cmap"] = _cmap(blobs[0], meshes[item.mesh]["textures"], item.legend)
            drawn_items.append(
                {
                    "mesh": item.mesh,
                    "part": item.index,
                    "program": program,
                    "values": value,
                    "textures": maps,
                    "transparent": item.plan.features.transparent,
                }
            )
        terms_on = "".join("1" if x else "0" for x in on)
        name = f"{method}:{terms_on}:{projection}:{light}:{int(headlight)}"
        variants[name] = drawn_items
        peeled.append(any(d["transparent"] for d in drawn_items))
    v = frame.view
    r = scene.render
    data: dict[str, Any] = {
        "width": r.width,
        "height": r.height,
        "samples": r.samples if r.samples > 1 else 0,
        "background": list(r.background or (0.0, 0.0, 0.0)),
        "cull_back": r.cull_back,
        "nearest": r.texture_filter == "nearest",
        "shading": frame.shading,
        "frame_budget_ms": r.frame_budget_ms,
        "camera": {
            "eye": [float(x) for x in v.eye],
            "target": [float(x) for x in v.target],
            "up": [float(x) for x in v.up],
            "fov": v.fov,
            "projection": v.projection,
            "near": v.near,
            "far": v.far,
            "height": v.height,
        },
        "origin": [float(x) for x in loaded.origin],
        "centre": [float(x) for x in loaded.centre],
        "radius": float(loaded.radius),
        "meshes": meshes,
        "programs": [{"vertex": a, "fragment": b} for a, b in sources],  # deflated apart
        "wireframe": r.wireframe,
        "lines": _lines_program(),
        "peel": _peel_programs(scene) if any(peeled) else None,
        "values": [json.loads(s) for s in values],
        "variants": variants,
        "bindings": [
            {"key": b.key, "mods": b.mods, "command": b.command, "doc": b.doc}
            for b in BINDINGS
            if b.command in PAGE_COMMANDS
        ],
        "terms": list(TERM_NAMES),
        "lights": [  # for the snippet of a light alone (`L`) or the headlight, as TOML has it
            {"type": li.type, "vector": [float(x) for x in li.vector], "intensity": li.intensity}
            for li in frame.lights
        ],
        "n_lights": n_lights,
        "headlight": list(HEADLIGHT),
    }
    return data, blobs


def _cmap(blob: _Blob, textures: dict[str, Any], legend: Legend) -> str:
    """The name of `legend`'s table among a mesh's textures, added once: K x 1 float32 RGB
    texels, linear (nearest for bands), clamped, as gpumeshes.py's colormap."""
    table = np.ascontiguousarray(legend.table, "<f4")
    name = f"cmap:{legend.cmap}:{len(table)}:{'bands' if legend.bands else 'linear'}"
    if name not in textures:
        entry = {"width": len(table), "height": 1, "cmap": True, "nearest": bool(legend.bands)}
        textures[name] = {**entry, **blob.add(table)}
    return name


def _peel_programs(scene: Scene) -> dict[str, object]:
    """peeling.py's full-screen passes (shaders/peel.*) and its constants: the composite of
    one layer, the final pass over the opaque pixels, the layers' samples per pixel."""
    from viewer.rendering.peeling import layer_scale
    from viewer.rendering.transparency import MAX_LAYERS

    final = (("OUTPUT_SRGB", ""),) if scene.output == "srgb" else ()
    out: dict[str, object] = {"layers": MAX_LAYERS, "scale": layer_scale(scene.render.samples)}
    for name, defines in (("composite", (("PEEL_COMPOSITE", ""),)), ("final", final)):
        srcs = ProgramKey("peel", defines).sources(es=True)
        out[name] = {"vertex": srcs["vertex_shader"].text, "fragment": srcs["fragment_shader"].text}
    return out


def _lines_program() -> dict[str, object]:
    """The overlays' program (shaders/lines.*) for the W key, with the wireframe's values."""
    srcs = ProgramKey("lines", ()).sources(es=True)
    return {
        "vertex": srcs["vertex_shader"].text,
        "fragment": srcs["fragment_shader"].text,
        "values": {k: _json_value(v) for k, v in overlay_values("wire").items()},
    }


def page_html(scene: Scene, loaded: Loaded, frame: Frame) -> str:
    """The whole page: its canvas first, then the help and camera text, the data, the script."""
    data, blobs = page_data(scene, loaded, frame)
    # The programs' GLSL (84 programs, 1.5 MB for a lit scene with the headlight's) deflates
    # 58-fold.
    programs = zlib.compress(json.dumps(data.pop("programs")).encode("utf-8"), 9)
    script = installed("viewer.assets", "viewer.js").read_text(encoding="utf-8")
    meta = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    w, h = data["width"], data["height"]
    title = html.escape(", ".join(Path(m.path).name for m in scene.meshes) or "viewer")
    return (
        "<!doctype html>\n<html><head><meta charset='utf-8'>"
        f"<title>viewer: {title}</title>"
        "<style>body{margin:0;font:12px monospace}canvas{display:block}"
        "pre{margin:4px}</style></head><body>"
        f"<canvas id='view' width='{w}' height='{h}' style='width:{w}px;height:{h}px'>"
        "</canvas><div id='status'></div><pre id='camera'></pre><pre id='help'></pre>"
        f"<script type='application/json' id='viewer-meta'>{meta}</script>"
        "<script type='application/octet-stream' id='viewer-programs'>"
        f"{base64.b64encode(programs).decode('ascii')}</script>"
        f"<script type='application/octet-stream' id='viewer-data0'>{blobs[0].encoded()}"
        "</script>"
        f"<script type='application/octet-stream' id='viewer-data1'>{blobs[1].encoded()}"
        "</script>"
        f"<script>\n{script}\n</script></body></html>\n"
    )


def scene_page(scene: Any = None, **overrides: Any) -> tuple[Scene, str]:
    """(the Scene drawn, its page): `scene` as viewer.render takes it, with its keywords;
    checked and loaded as a shot's, refused (one line) where the page cannot draw it."""
    from viewer.geometry.loading import load_scene_geometry
    from viewer.rendering import replay
    from viewer.rendering.frame import resolve_frame
    from viewer.rendering.plan import check_drawable

    s = replay.scene_of(scene, overrides.pop("shading", None), overrides)
    with replay.naming(s):
        replay.check_meshes(s)
        loaded = load_scene_geometry(s)
        check_drawable(loaded.geometries)
        return s, page_html(s, loaded, resolve_frame(s, loaded))
