"""A scalar field's choice and mapping as flags and keywords: `--scalars NAME`, `--cmap`,
`--clim LO,HI`, `--log`, `--bands N`, `--nan-color` (and `scalars=`, `cmap=`, ... in
Python), set on every mesh, checked with the [[mesh]] table's rules (spec._field_keys).
`scalars=` may also be an array for a mesh given in memory: its one field, "scalars".
"""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

from viewer.errors import SceneError
from viewer.scene.fieldkeys import field_keys
from viewer.scene.spec import Scene

FIELD_FLAGS = {
    "scalars": "--scalars",
    "cmap": "--cmap",
    "clim": "--clim",
    "log": "--log",
    "bands": "--bands",
    "nan_color": "--nan-color",
}
ARRAY_FIELD = "scalars"  # the name of a field given as scalars=array


def field_overrides(scene: Scene, given: dict[str, Any]) -> Scene:
    """`given` (the keys of FIELD_FLAGS that are not None) over every mesh of `scene`."""
    given = {k: v for k, v in given.items() if v is not None}
    if not given:
        return scene
    array = given.get("scalars")
    if array is not None and not isinstance(array, str):
        return _array_scalars(scene, given)
    table = {k: _plain(v) for k, v in given.items()}
    kw = field_keys(_Plain(), table, "")
    if "cmap" in kw:
        from viewer.scene.colormaps import check_cmap

        try:
            check_cmap(kw["cmap"])
        except SceneError as e:
            raise SceneError(f"cmap: {e}") from None
    meshes = []
    for m in scene.meshes:
        m = dataclasses.replace(m, **kw)
        if m.log and m.clim is not None and m.clim[0] <= 0:
            raise SceneError(f"clim: log scale needs positive limits, got {list(m.clim)}")
        meshes.append(m)
    return dataclasses.replace(scene, meshes=tuple(meshes))


def _plain(v: Any) -> Any:
    """Python values as the TOML parser gives them (numpy scalars, tuples, arrays)."""
    if hasattr(v, "tolist"):
        v = v.tolist()
    return [_plain(x) for x in v] if isinstance(v, (tuple, list)) else v


class _Plain:
    """spec._Ctx's checks with errors that name the key alone (`clim: ...`)."""

    def __getattr__(self, name: str) -> Any:
        from viewer.scene import spec as sc

        ctx = sc._Ctx("")

        def err(key: str, problem: str) -> SceneError:
            return SceneError(f"{key.lstrip('.')}: {problem}")

        ctx.err = err  # type: ignore[method-assign]
        return getattr(ctx, name)


def _array_scalars(scene: Scene, given: dict[str, Any]) -> Scene:
    """scalars=array: the field of the one in-memory mesh (a viewer.Mesh) it is given to."""
    from viewer.scene.memory import Mesh

    meshes = scene.meshes
    if len(meshes) != 1 or not isinstance(meshes[0].data, Mesh):
        raise SceneError(
            "scalars: an array needs one mesh given in memory (viewer.Mesh or arrays); "
            "name a field of a file with scalars='NAME'"
        )
    m = meshes[0].data
    fields = {**(m.fields or {}), ARRAY_FIELD: given["scalars"]}
    data = dataclasses.replace(m, fields=fields)  # checked again: one row per node or cell
    rest = {k: v for k, v in given.items() if k != "scalars"}
    one = dataclasses.replace(meshes[0], data=data)
    out = field_overrides(
        dataclasses.replace(scene, meshes=(one,)), {**rest, "scalars": ARRAY_FIELD}
    )
    return out


def clim_flag(text: str) -> tuple[float, float]:
    """`--clim LO,HI`: two numbers."""
    try:
        lo, hi = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    return lo, hi


clim_flag.takes_negative = True  # type: ignore[attr-defined]  # `--clim -1,1` is its value


def add_field_flags(p: argparse.ArgumentParser) -> None:
    """The field flags of `viewer shot` and `viewer show` (docs/fields.md)."""
    p.add_argument(
        "--scalars",
        metavar="NAME",
        help="draw the field NAME through a colour map (NAME:x|y|z|magnitude|K: a vector's "
        "component; a vector alone: its magnitude)",
    )
    p.add_argument("--cmap", metavar="NAME", help="the colour map (matplotlib's; default viridis)")
    p.add_argument(
        "--clim", type=clim_flag, metavar="LO,HI", help="the mapped range (default: the data's)"
    )
    p.add_argument("--log", action="store_true", default=None, help="a log scale")
    p.add_argument("--bands", type=int, metavar="N", help="N discrete bands (0: continuous)")
    p.add_argument("--nan-color", metavar="COLOR", help="the colour of NaN (default grey 0.5)")


def field_flag_values(args: argparse.Namespace) -> dict[str, Any]:
    """apply_overrides' field keywords from the flags `add_field_flags` added."""
    return {k: getattr(args, k, None) for k in FIELD_FLAGS}
