"""What a mesh file says about the look of each of its parts, in the lecture's terms.

A part is a glTF primitive, an OBJ `usemtl` group, or a whole PLY/OFF/STL/3MF body. Its
`FileMaterial` carries the colours the file gives (None where it gives none, so the scene's
material fills in) and its diffuse texture. The mapping (docs/materials.md):

- glTF: Cd = Ca = baseColorFactor (linear, as the glTF spec defines it), Ie = emissiveFactor,
  Cs = mix(white, baseColor, metallic), ks = (1 - roughness)^2, n = 2 / roughness^4 - 2
  (clamped to 1..1024); the diffuse texture multiplies Cd and Ca; alphaMode kept; Ie is
  emissiveFactor (times KHR_materials_emissive_strength) times emissiveTexture, and
  KHR_texture_transform sits on either texture (gltfextras.py).
- OBJ/MTL: Cd = Kd, Ca = Ka, Cs = Ks, n = Ns, Ie = Ke; map_Kd multiplies Cd and Ca, map_Ke Ie.
- PLY `TextureFile`: the texture alone (Cd = Ca = T).
ka, kd (and ks, outside glTF) stay the scene's coefficients.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from viewer.errors import warn
from viewer.files import describe

if TYPE_CHECKING:
    from pathlib import Path

    from viewer.geometry.sidefiles import SideFiles

RGB = tuple[float, float, float]
# Textures beyond this many pixels are not drawn (one warning): a 8192 x 8192 RGBA image is
# 256 MiB on the host and again on the GPU.
MAX_TEXTURE_PIXELS = 8192 * 8192
ALPHA_MODES = ("OPAQUE", "MASK", "BLEND")
# glTF maps we do not draw (the lecture's model has no use for them): said in one warning.
_OTHER_MAPS = (
    ("normalTexture", "normal"),
    ("occlusionTexture", "occlusion"),
    ("metallicRoughnessTexture", "metallic-roughness"),
)


@dataclass(frozen=True, eq=False)
class FileMaterial:
    """One part's material as its file gives it; None: the file does not say (the scene's)."""

    name: str = ""
    diffuse: RGB | None = None  # Cd
    ambient: RGB | None = None  # Ca (None with a diffuse colour: Ca follows Cd, as in glTF)
    specular: RGB | None = None  # Cs
    emission: RGB | None = None  # Ie
    ks: float | None = None
    n: float | None = None
    alpha: float = 1.0  # glTF baseColorFactor's alpha
    alpha_mode: str = "OPAQUE"  # glTF alphaMode: MASK discards below alpha_cutoff
    alpha_cutoff: float = 0.5
    # (H, W, 4) uint8 RGBA, row 0 at the top of the image, as decoded from its file.
    texture: np.ndarray | None = field(default=None, repr=False)
    texture_name: str = ""
    texture_srgb: bool = False  # its values are sRGB-encoded (glTF says so of base colour)
    # The emissive map: (H, W, 4) uint8 as `texture`; it multiplies Ie per point.
    emissive_texture: np.ndarray | None = field(default=None, repr=False)
    emissive_srgb: bool = False  # glTF's emissiveTexture is sRGB-encoded
    # KHR_texture_transform on each map: rows of the 2 x 3 matrix on the UVs (v up); None: none.
    texture_transform: tuple[float, ...] | None = None
    emissive_transform: tuple[float, ...] | None = None

    @property
    def has_texture(self) -> bool:
        return self.texture is not None

    @property
    def has_emissive_texture(self) -> bool:
        return self.emissive_texture is not None


def _rgb(value: Any, scale: float | None = None) -> RGB | None:
    if value is None:
        return None
    a = np.asarray(value, np.float64).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size < 3 or not np.isfinite(a[:3]).all():
        return None
    if scale is None:
        scale = 255.0 if a.dtype.kind in "ui" or np.max(a[:3]) > 1.0 else 1.0
    v = np.clip(a[:3] / scale, 0.0, None)
    return (float(v[0]), float(v[1]), float(v[2]))


@overload
def _float(value: Any, default: float) -> float: ...
@overload
def _float(value: Any, default: None) -> float | None: ...
def _float(value: Any, default: float | None) -> float | None:
    try:
        v = float(np.asarray(value, np.float64).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        return default
    return v if np.isfinite(v) else default


def texture_array(image: Any, where: str) -> np.ndarray | None:
    """A PIL image (or array) as (H, W, 4) uint8 RGBA; None, with one warning, if too large."""
    if image is None:
        return None
    size = getattr(image, "size", None)
    if size is not None and not isinstance(size, int):
        w, h = size
        if w * h > MAX_TEXTURE_PIXELS:
            warn(
                f"{where}: texture of {w} x {h} pixels is larger than "
                f"{MAX_TEXTURE_PIXELS} pixels; drawn without it (scale it down)"
            )
            return None
    try:
        if hasattr(image, "convert"):
            arr = np.asarray(image.convert("RGBA"), np.uint8)
        else:
            arr = np.asarray(image)
            if arr.dtype != np.uint8:
                arr = np.clip(np.round(arr * 255.0), 0, 255).astype(np.uint8)
            if arr.ndim == 2:
                arr = np.repeat(arr[:, :, None], 3, axis=2)
            if arr.shape[2] == 3:
                arr = np.concatenate([arr, np.full(arr.shape[:2] + (1,), 255, np.uint8)], 2)
    except (OSError, ValueError, SyntaxError) as e:  # a truncated or corrupt image file
        warn(f"{where}: texture could not be decoded ({e}); drawn without it")
        return None
    if arr.ndim != 3 or arr.shape[2] != 4 or 0 in arr.shape[:2]:
        warn(f"{where}: texture has an unusable shape {arr.shape}; drawn without it")
        return None
    return np.ascontiguousarray(arr)


def _mtl_entries(side: SideFiles) -> dict[str, dict]:
    """Every material of the OBJ's MTL files (as trimesh parses them), by name."""
    from trimesh.exchange.obj import parse_mtl

    out: dict[str, dict] = {}
    log = logging.getLogger("trimesh")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        for name, data in side.read.items():
            if name.lower().endswith(".mtl"):
                try:
                    out.update(parse_mtl(data, resolver=None))
                except Exception:  # noqa: BLE001 (a malformed MTL: no colours from it)
                    continue
    finally:
        log.setLevel(level)
    return out


def _texture_name(image: Any) -> str:
    info = getattr(image, "info", None) or {}
    return str(info.get("file_path", "")) if isinstance(info, dict) else ""


def _exact(values: Any, n: int) -> np.ndarray | None:
    try:
        a = np.asarray(values, np.float64).reshape(-1)
    except (TypeError, ValueError):
        return None
    return a if a.size == n and np.isfinite(a).all() else None


def from_visual(visual: Any, path: Path, side: SideFiles, cache: dict) -> FileMaterial | None:
    """The FileMaterial of a trimesh part's visual, or None when the file gives none.

    `cache` maps id(trimesh material) -> FileMaterial: parts sharing a material share its
    texture array (decoded once)."""
    if getattr(visual, "kind", None) != "texture":
        return None
    mat = getattr(visual, "material", None)
    if mat is None:
        return None
    got = cache.get(id(mat))
    if got is not None:
        return got
    ext = path.suffix.lower()
    where = describe(path)
    fm: FileMaterial | None
    if ext in (".glb", ".gltf") or type(mat).__name__ == "PBRMaterial":
        from viewer.geometry import gltfextras

        # the JSON material (readers.py put the file's JSON materials in the cache)
        jm = gltfextras.json_material(mat, cache.get("json materials"))
        fm = _from_pbr(mat, where, gltfextras.factors(jm))
        if ext in (".glb", ".gltf"):
            fm = _gltf_extras(fm, jm, where, cache)
        maps = [k for k, label in _OTHER_MAPS if getattr(mat, k, None) is not None]
        cache.setdefault("not drawn", set()).update(dict(_OTHER_MAPS)[k] for k in maps)
    elif ext == ".obj":
        if "mtl" not in cache:  # the MTL files parsed once per mesh, not once per material
            cache["mtl"] = _mtl_entries(side)
        fm = _from_mtl(mat, where, cache["mtl"], side)
    elif ext == ".ply":
        image = getattr(mat, "image", None)
        # trimesh puts a 2 x 2 placeholder where the named texture was not read.
        read = any(n.lower().endswith((".png", ".jpg", ".jpeg", ".bmp", ".tga")) for n in side.read)
        tex = texture_array(image, where) if (image is not None and read) else None
        fm = (
            FileMaterial(texture=tex, texture_name=_texture_name(image))
            if tex is not None
            else None
        )
    elif ext == "" and type(mat).__name__ == "SimpleMaterial":  # a trimesh object in memory
        fm = _from_simple(mat, where)
    else:
        fm = None
    cache[id(mat)] = fm
    return fm


def _gltf_extras(fm: FileMaterial, jm: dict | None, where: str, cache: dict) -> FileMaterial:
    """The material's emissive strength and texture transforms, from its JSON `jm`; a texture
    at a texCoord other than 0 is left out (one warning): only TEXCOORD_0 is read."""
    from viewer.geometry import gltfextras

    if jm is None:
        if gltfextras.has_extras(cache.get("json materials")) and "unmatched" not in cache:
            cache["unmatched"] = True
            warn(
                f"{where}: texture transforms or emissive strengths of some materials could "
                "not be matched to them (alike in name, maps and factors); drawn without those"
            )
        return fm
    kw: dict[str, Any] = {}
    strength = gltfextras.emissive_strength(jm)
    if strength != 1.0 and fm.emission is not None:
        kw["emission"] = tuple(strength * c for c in fm.emission)
    for key, image, matrix in (
        ("baseColorTexture", "texture", "texture_transform"),
        ("emissiveTexture", "emissive_texture", "emissive_transform"),
    ):
        affine, coord = gltfextras.texture_info(jm, key)
        if getattr(fm, image) is None:
            continue
        if coord != 0:
            warn(
                f"{where}: {key} reads TEXCOORD_{coord} (only TEXCOORD_0 is read); drawn without it"
            )
            kw[image] = None
        elif affine is not None:
            kw[matrix] = affine
    return dataclasses.replace(fm, **kw) if kw else fm


def gltf_default(where: str) -> FileMaterial:
    """glTF's default material, for a primitive without one (the spec: base colour white,
    metallic 1, roughness 1), mapped as every glTF material is: Cd = Ca = Cs = white, ks = 0,
    n = 1, Ie = 0. Not the scene's colour: the file says what it is."""
    return dataclasses.replace(
        _from_pbr(None, where), name="glTF default", emission=(0.0, 0.0, 0.0), texture_srgb=False
    )


def _from_simple(mat: Any, where: str) -> FileMaterial:
    """trimesh's SimpleMaterial of a mesh made in memory: its colours are what it says."""
    image = getattr(mat, "image", None)
    return FileMaterial(
        name=str(getattr(mat, "name", "") or ""),
        diffuse=_rgb(getattr(mat, "diffuse", None)),
        ambient=_rgb(getattr(mat, "ambient", None)),
        specular=_rgb(getattr(mat, "specular", None)),
        n=_float(getattr(mat, "glossiness", None), None),
        texture=texture_array(image, where) if image is not None else None,
        texture_name=_texture_name(image),
    )


def _from_pbr(mat: Any, where: str, exact: tuple | None = None) -> FileMaterial:
    factor = getattr(mat, "baseColorFactor", None)
    base = np.ones(4)
    if factor is not None:
        f = np.asarray(factor)
        scale = 255.0 if f.dtype.kind in "ui" or (f.size and f.max() > 1.0) else 1.0
        f = f.astype(np.float64).reshape(-1)
        base[: min(4, f.size)] = f[:4] / scale
    emissive = _rgb(getattr(mat, "emissiveFactor", None), 1.0)
    if exact is not None:  # the file's own floats, where trimesh rounded them to bytes
        b = _exact(exact[0], 4)
        if b is not None:
            base = b
        e = _exact(exact[1], 3)
        if e is not None:
            emissive = (float(e[0]), float(e[1]), float(e[2]))
    base = np.where(np.isfinite(base), np.clip(base, 0.0, 1.0), 1.0)
    metallic = min(max(_float(getattr(mat, "metallicFactor", None), 1.0), 0.0), 1.0)
    rough = min(max(_float(getattr(mat, "roughnessFactor", None), 1.0), 0.0), 1.0)
    rgb = (float(base[0]), float(base[1]), float(base[2]))
    spec = tuple(float((1 - metallic) + metallic * c) for c in rgb)
    r4 = max(rough, 0.05) ** 4
    n = float(min(max(2.0 / r4 - 2.0, 1.0), 1024.0))
    mode = str(getattr(mat, "alphaMode", None) or "OPAQUE").upper()
    image = getattr(mat, "baseColorTexture", None)
    glow = getattr(mat, "emissiveTexture", None)
    return FileMaterial(
        name=str(getattr(mat, "name", "") or ""),
        diffuse=rgb,
        specular=spec,  # type: ignore[arg-type]
        emission=emissive,
        ks=(1.0 - rough) ** 2,
        n=n,
        alpha=float(base[3]),
        alpha_mode=mode if mode in ALPHA_MODES else "OPAQUE",
        alpha_cutoff=_float(getattr(mat, "alphaCutoff", None), 0.5) or 0.0,
        texture=texture_array(image, where),
        texture_name=_texture_name(image),
        texture_srgb=True,
        emissive_texture=texture_array(glow, where) if glow is not None else None,
        emissive_srgb=True,
    )


def _from_mtl(
    mat: Any, where: str, entries: dict[str, dict], side: SideFiles
) -> FileMaterial | None:
    name = str(getattr(mat, "name", "") or "")
    entry = entries.get(name)
    image = getattr(mat, "image", None)
    # trimesh puts a 2 x 2 placeholder where an MTL or its map_Kd was not read.
    real = image is not None and _texture_name(image) in side.read
    tex = texture_array(image, where) if real else None
    if entry is None and tex is None:
        return None
    entry = entry or {}

    def color(key: str) -> RGB | None:
        v = entry.get(key)
        if isinstance(v, list):  # unparsed (a key trimesh does not map): strings
            try:
                v = [float(x) for x in v]
            except ValueError:
                return None
        return _rgb(v, 1.0) if v is not None else None

    ns = entry.get("ns", entry.get("glossiness"))
    glow = _mtl_map(entry.get("map_ke"), side, where)
    emission = color("ke")
    if glow is not None and emission is None:
        emission = (1.0, 1.0, 1.0)  # map_Ke without Ke: the map is Ie
    return FileMaterial(
        name=name,
        diffuse=color("kd"),
        ambient=color("ka"),
        specular=color("ks"),
        emission=emission,
        n=max(_float(ns, 0.0) or 0.0, 0.0) if ns is not None else None,
        texture=tex,
        texture_name=_texture_name(image),
        emissive_texture=glow,
    )


def _mtl_map(words: Any, side: SideFiles, where: str) -> np.ndarray | None:
    """An MTL map trimesh leaves unparsed (`map_Ke`, its words): the image, or None."""
    if not isinstance(words, list) or not words:
        return None
    return side_image(" ".join(str(w) for w in words), side, where)


def side_image(name: str, side: SideFiles, where: str) -> np.ndarray | None:
    """The texture a side file `name` holds, as texture_array gives it, or None where it is
    not read (the side-file rules: what was refused is one warning line) or not decoded."""
    try:
        data = side.get(name)
    except KeyError:
        return None
    import io

    from PIL import Image, UnidentifiedImageError

    try:
        image = Image.open(io.BytesIO(data))
        image.load()
    except (OSError, ValueError, SyntaxError, UnidentifiedImageError) as e:
        warn(f"{where}: texture could not be decoded ({e}); drawn without it")
        return None
    return texture_array(image, where)
