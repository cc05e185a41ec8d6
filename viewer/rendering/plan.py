"""What a scene needs: the program variant (defines) and the buffers of each mesh.

Pure Python, no GL: the renderer compiles and uploads exactly what this says, `--explain`
prints it, and tests check it as text. Structure (methods, light kinds and counts, terms
absent from the scene, attributes) goes into defines; coefficients stay uniforms.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from viewer.errors import MeshError
from viewer.rendering.programs import ProgramKey
from viewer.scene.spec import Light, Material

if TYPE_CHECKING:
    from viewer.geometry.mesh import Geometry

RGB = tuple[float, float, float]

# The defines' names, written here only: mesh_plan writes them, `Features` reads them back
# (uniforms.py and the renderer read its typed fields, never the names).
HAS_EMISSION = "HAS_EMISSION"
HAS_AMBIENT = "HAS_AMBIENT"
HAS_DIFFUSE = "HAS_DIFFUSE"
HAS_SPECULAR = "HAS_SPECULAR"
HAS_NODE_COLOR = "HAS_NODE_COLOR"
HAS_TEXTURE = "HAS_TEXTURE"
HAS_EMISSIVE_TEXTURE = "HAS_EMISSIVE_TEXTURE"
ALPHA_MASK = "ALPHA_MASK"
TEXTURE_TRANSFORM = "TEXTURE_TRANSFORM"
EMISSIVE_TRANSFORM = "EMISSIVE_TRANSFORM"
HAS_FIELD = "HAS_FIELD"  # a scalar field through a colour map is Cd and Ca (field.glsl)
FIELD_LOG = "FIELD_LOG"
FIELD_BANDS = "FIELD_BANDS"
TRANSPARENT = "TRANSPARENT"
ALPHA_TEXTURE = "ALPHA_TEXTURE"
NODE_ALPHA = "NODE_ALPHA"  # COLOR_0's alpha per node (a_alpha): BLEND's, or MASK's cutoff
NUM_DIR_LIGHTS = "NUM_DIR_LIGHTS"
NUM_POINT_LIGHTS = "NUM_POINT_LIGHTS"
_TERMS = {"EMISSION": HAS_EMISSION, "AMBIENT": HAS_AMBIENT}
_TERMS.update(DIFFUSE=HAS_DIFFUSE, SPECULAR=HAS_SPECULAR)


@dataclass(frozen=True)
class Features:
    """What a program's defines switch on, as typed fields (`features(defines)`)."""

    emission: bool = False
    ambient: bool = False
    node_colored: bool = False
    textured: bool = False
    emissive_textured: bool = False
    alpha_mask: bool = False
    texture_transform: bool = False
    emissive_transform: bool = False
    transparent: bool = False
    node_alpha: bool = False
    dir_lights: int = 0
    point_lights: int = 0
    field: bool = False
    field_log: bool = False
    field_bands: bool = False


def features(defines: tuple[tuple[str, str], ...]) -> Features:
    """The typed reading of a program's defines (the one place their names are read)."""
    d = dict(defines)
    return Features(
        emission=HAS_EMISSION in d,
        ambient=HAS_AMBIENT in d,
        node_colored=HAS_NODE_COLOR in d,
        textured=HAS_TEXTURE in d,
        emissive_textured=HAS_EMISSIVE_TEXTURE in d,
        alpha_mask=ALPHA_MASK in d,
        texture_transform=TEXTURE_TRANSFORM in d,
        emissive_transform=EMISSIVE_TRANSFORM in d,
        transparent=TRANSPARENT in d,
        node_alpha=NODE_ALPHA in d,
        dir_lights=int(d.get(NUM_DIR_LIGHTS, 0)),
        point_lights=int(d.get(NUM_POINT_LIGHTS, 0)),
        field=HAS_FIELD in d,
        field_log=FIELD_LOG in d,
        field_bands=FIELD_BANDS in d,
    )


@dataclass(frozen=True)
class Terms:
    """Which of the model's terms are switched on (the window's 1..4 keys)."""

    ambient: bool = True
    diffuse: bool = True
    specular: bool = True
    emission: bool = True


@dataclass(frozen=True)
class MeshPlan:
    key: ProgramKey
    attributes: tuple[str, ...]  # a_pos, a_normal, a_color, a_uv, a_field, a_alpha
    left_out: tuple[str, ...] = field(default=())  # one sentence per feature left out
    # The defines read back once, as typed fields (not part of the plan's identity).
    features: Features = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "features", features(self.key.defines))

    @property
    def needs_node_normals(self) -> bool:
        return "a_normal" in self.attributes


def _nonzero(c: RGB) -> bool:
    return any(x != 0.0 for x in c)


def _why(switched_on: bool, *checks: tuple[str, bool]) -> str:
    """Why a term is left out: the window switched it off, or the first zero factor."""
    if not switched_on:
        return "switched off"
    return next((text for text, ok in checks if not ok), "not needed")


def _squarings(n: float) -> int | None:
    """k where n = 2**k (1 <= n <= 1024): the power is then k squarings, not exp2(n*log2 x).
    The window's +/- keys double and halve n, so they stay on this path."""
    if n >= 1.0 and n <= 1024.0 and float(n).is_integer():
        k = int(n).bit_length() - 1
        if 1 << k == int(n):
            return k
    return None


def mesh_plan(
    method: str,
    material: Material,
    lights: tuple[Light, ...],
    ambient: RGB,
    *,
    has_node_colors: bool,
    orthographic: bool,
    terms: Terms = Terms(),
    debug_nonfinite: bool = False,
    has_texture: bool = False,
    alpha_mask: bool = False,
    srgb: bool = False,
    has_emissive_texture: bool = False,
    transforms: tuple[bool, bool] = (False, False),
    field: tuple[bool, bool] | None = None,
    node_mask: bool = False,
) -> MeshPlan:
    """Decide the defines and attributes for one mesh (or part) drawn with `method`.

    `has_texture`: the part's diffuse texture multiplies Cd and Ca (rendering/materials.py);
    `alpha_mask`: its texels below the glTF alpha cutoff are not drawn; `srgb`: the pixel is
    sRGB-encoded (render.output); `has_emissive_texture`: its emissive map multiplies Ie;
    `transforms`: the diffuse and the emissive map have a UV transform (glTF); `field`: a
    scalar field's (log scale, bands) where one is drawn: its mapped colour is the node's
    (or cell's) Cd and Ca, in place of file colours and textures; `node_mask`: glTF MASK
    whose nodes carry COLOR_0's alpha: it takes part in the cutoff test (NODE_ALPHA)."""
    left: list[str] = []
    colors = (has_node_colors and material.file_colors) or field is not None
    if field is not None:
        has_texture = has_emissive_texture = False
    textured = has_texture and material.file_colors
    Ca_nz = colors or _nonzero(material.ambient_color)
    Cd_nz = colors or _nonzero(material.diffuse_color)
    emission = terms.emission and _nonzero(material.emission)
    ambient_on = terms.ambient and material.ka > 0 and Ca_nz and _nonzero(ambient)
    diffuse = terms.diffuse and material.kd > 0 and Cd_nz
    specular = terms.specular and material.ks > 0 and _nonzero(material.specular_color)
    lit = [light for light in lights if _nonzero(light.intensity)]
    if len(lit) < len(lights):
        left.append(f"{len(lights) - len(lit)} light(s) of zero intensity: not compiled in")
    if not (diffuse or specular):
        if lit:
            left.append("no diffuse or specular term: lights not compiled in")
        lit = []
    n_dir = sum(1 for light in lit if light.type == "directional")
    n_point = len(lit) - n_dir
    if not lit:
        specular = diffuse = False
    defines: list[tuple[str, str]] = [(f"SHADING_{method.upper()}", "")]
    why_ambient = _why(
        terms.ambient,
        ("ka = 0", material.ka > 0),
        ("Ca is zero", Ca_nz),
        ("Ia is zero", _nonzero(ambient)),
    )
    why_diffuse = _why(
        terms.diffuse,
        ("kd = 0", material.kd > 0),
        ("Cd is zero", Cd_nz),
        ("no light of non-zero intensity", bool(lit)),
    )
    why_specular = _why(
        terms.specular,
        ("ks = 0", material.ks > 0),
        ("Cs is zero", _nonzero(material.specular_color)),
        ("no light of non-zero intensity", bool(lit)),
    )
    for name, on, why in (
        ("EMISSION", emission, _why(terms.emission, ("Ie is zero", emission))),
        ("AMBIENT", ambient_on, why_ambient),
        ("DIFFUSE", diffuse, why_diffuse),
        ("SPECULAR", specular, why_specular),
    ):
        if on:
            defines.append((_TERMS[name], ""))
            k = _squarings(material.n) if name == "SPECULAR" else None
            if k is not None:
                defines.append(("SPECULAR_SQUARINGS", str(k)))
        else:
            left.append(f"{name.lower()}: {why}")
    defines.append((NUM_DIR_LIGHTS, str(n_dir)))
    defines.append((NUM_POINT_LIGHTS, str(n_point)))
    if n_point == 0:
        left.append("point-light code: no point lights")
    if n_dir == 0:
        left.append("directional-light code: no directional lights")
    if orthographic:
        defines.append(("ORTHOGRAPHIC", ""))
    attributes = ["a_pos"]
    if method == "flat":
        left.append("node normals: flat uses cell normals only (not computed, not uploaded)")
    elif lit:
        attributes.append("a_normal")
    else:
        left.append("node normals: no light term reads a normal (not computed, not uploaded)")
    if field is not None and (ambient_on or diffuse):
        defines.append((HAS_NODE_COLOR, ""))
        defines.append((HAS_FIELD, ""))
        defines += [(FIELD_LOG, "")] if field[0] else []
        defines += [(FIELD_BANDS, "")] if field[1] else []
        attributes.append("a_field")
    elif field is not None:
        left.append("scalar field: no ambient or diffuse term reads its colour")
    elif colors and (ambient_on or diffuse):
        defines.append((HAS_NODE_COLOR, ""))
        attributes.append("a_color")
    elif has_node_colors and not material.file_colors:
        left.append("node colours: material.file_colors = false")
    elif has_node_colors:
        left.append("node colours: no ambient or diffuse term reads them")
    else:
        left.append("colour attribute: the mesh has no colours")
    sampled = textured and (ambient_on or diffuse or alpha_mask)
    if sampled:
        defines.append((HAS_TEXTURE, ""))
        attributes.append("a_uv")
        if alpha_mask:
            defines.append((ALPHA_MASK, ""))
    elif textured:
        left.append("texture: no ambient or diffuse term reads it")
    if sampled and transforms[0]:
        defines.append((TEXTURE_TRANSFORM, ""))
    if has_emissive_texture and material.file_colors and emission:
        defines.append((HAS_EMISSIVE_TEXTURE, ""))
        if "a_uv" not in attributes:
            attributes.append("a_uv")
        if transforms[1]:
            defines.append((EMISSIVE_TRANSFORM, ""))
    elif has_emissive_texture and material.file_colors:
        left.append("emissive texture: no emission term reads it")
    if node_mask and material.file_colors and field is None:
        if (ALPHA_MASK, "") not in defines:
            defines.append((ALPHA_MASK, ""))
        defines.append((NODE_ALPHA, ""))
        attributes.append("a_alpha")
    if srgb:
        defines.append(("OUTPUT_SRGB", ""))
    if debug_nonfinite:
        defines.append(("DEBUG_NONFINITE", ""))
    return MeshPlan(ProgramKey(method, tuple(defines)), tuple(attributes), tuple(left))


def transparent_plan(plan: MeshPlan, texel_alpha: bool, node_alpha: bool = False) -> MeshPlan:
    """`plan` drawn as a transparent layer (rendering/peeling.py): premultiplied linear
    output (no OUTPUT_SRGB: the composite is encoded once, after) with u_opacity, times the
    texel's alpha where `texel_alpha` (glTF BLEND with a base-colour texture it samples),
    times COLOR_0's alpha per node where `node_alpha` (NODE_ALPHA and the a_alpha buffer:
    only then, so a mesh without node alpha keeps its program and its buffers)."""
    extra = [(TRANSPARENT, "")]
    if texel_alpha and plan.features.textured:
        extra.append((ALPHA_TEXTURE, ""))
    attributes = plan.attributes
    if node_alpha:
        extra.append((NODE_ALPHA, ""))
        attributes += ("a_alpha",)
    kept = tuple(d for d in plan.key.defines if d[0] != "OUTPUT_SRGB")  # encoded after
    key = ProgramKey(plan.key.method, kept + tuple(extra), plan.key.constants)
    return MeshPlan(key, attributes, plan.left_out)


def marks_plan(
    kind: str,
    material: Material,
    lights: tuple[Light, ...],
    ambient: RGB,
    *,
    has_node_colors: bool,
    has_normals: bool,
    orthographic: bool,
    terms: Terms = Terms(),
    srgb: bool = False,
    debug_nonfinite: bool = False,
) -> MeshPlan:
    """Points ("points") or polylines ("lines"): a point cloud with normals is lit per point
    by the model (the defines as for a mesh); without normals, and lines always, unlit."""
    mark = ("MARKS_POINTS", "") if kind == "points" else ("MARKS_LINES", "")
    extra = [("OUTPUT_SRGB", "")] if srgb else []
    extra += [("DEBUG_NONFINITE", "")] if debug_nonfinite else []
    if kind == "points" and has_normals:
        p = mesh_plan(
            "marks",
            material,
            lights,
            ambient,
            has_node_colors=has_node_colors,
            orthographic=orthographic,
            terms=terms,
            srgb=srgb,
            debug_nonfinite=debug_nonfinite,
        )
        lit_defines = (p.key.defines[0], mark, ("MARKS_LIT", "")) + p.key.defines[1:]
        lit_attrs = p.attributes if "a_normal" in p.attributes else p.attributes + ("a_normal",)
        return MeshPlan(ProgramKey("marks", lit_defines), lit_attrs, p.left_out)
    defines = [("SHADING_MARKS", ""), mark]
    attrs = ["a_pos"]
    left = ["lighting: " + ("lines are drawn unlit" if kind == "lines" else "no point normals")]
    if has_node_colors and material.file_colors:
        defines.append((HAS_NODE_COLOR, ""))
        attrs.append("a_color")
    return MeshPlan(ProgramKey("marks", tuple(defines + extra)), tuple(attrs), tuple(left))


def nothing_to_draw(geometry: Geometry) -> str | None:
    """Why the mesh covers no pixel from any view, or None: every cell has zero area (its
    nodes collinear, within the degenerate threshold of viewer/geometry/normals.py), which
    the rasteriser draws as nothing."""
    if geometry.kind != "cells":
        return None  # points and lines are drawn at any size
    from viewer.geometry.normals import any_cell_area  # the cell normals' zero rows

    if len(geometry.cells) and not any_cell_area(geometry.nodes, geometry.cells):
        n = len(geometry.cells)
        return (
            f"{geometry.name}: all {n} cell{'s' if n != 1 else ''} have zero area (collinear "
            "nodes); nothing to draw (repair the mesh in a modeller)"
        )
    return None


def check_drawable(geometries: list[Geometry]) -> None:
    """Refuse (MeshError, one line) a loaded mesh of which nothing can be drawn."""
    for geo in geometries:
        why = nothing_to_draw(geo)
        if why is not None:
            raise MeshError(why)


def figures_key(srgb: bool) -> ProgramKey:
    """The figures' program (rendering/figuredraw.py): only its output encoding varies.
    A scene without figures never asks for it (figures.wanted)."""
    return ProgramKey("text", (("OUTPUT_SRGB", ""),) if srgb else ())
