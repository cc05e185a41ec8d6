"""Transparency: order-independent, by depth peeling, blended on linear values.

A scene with a transparent surface (a mesh's `opacity` below 1, a glTF part with alphaMode
BLEND whose baseColorFactor alpha is below 1 or whose base-colour texture it samples):

1. the opaque surfaces (and marks, overlays) are drawn as without transparency, into the
   8-bit target (MSAA and all), then read back resolved, with their depth;
2. up to MAX_LAYERS layers of the transparent surfaces, nearest first, into float targets
   (RGBA32F), their programs' output linear (no OUTPUT_SRGB): layer k keeps, per pixel, the
   nearest fragment behind layer k-1's (its depth kept exactly in an RG32F target, with a
   flag: a pixel layer k-1 left empty stays empty) and in front of the opaque depth; each
   layer is composited under those before it (premultiplied alpha, blend 1 - dst alpha, 1).
   Two surfaces at one depth at a pixel count as one (the one drawn first). An occlusion
   query stops at the first empty layer; surfaces beyond the MAX_LAYERS nearest at a pixel
   are left out;
3. one full-screen pass over the target: where a layer covers the pixel, the layers over
   the opaque pixel (decoded to linear), encoded once (sRGB or linear), the same value to
   every sample; elsewhere nothing, so those pixels are the opaque path's own.

A scene without transparency takes none of this: the same programs, passes and pixels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from viewer.errors import SceneError
from viewer.rendering.draws import begin
from viewer.rendering.overlays import draw_overlays
from viewer.rendering.programs import ProgramCache, ProgramKey
from viewer.rendering.transparency import MAX_LAYERS

if TYPE_CHECKING:
    from collections.abc import Callable

    import moderngl

    from viewer.geometry.loading import Loaded
    from viewer.rendering.draws import DrawCall, DrawItem, Draws
    from viewer.rendering.frame import Frame
    from viewer.rendering.plan import MeshPlan
    from viewer.rendering.renderer import Renderer
    from viewer.scene.spec import Render

UNIT_PEEL_DEPTH, UNIT_OPAQUE_DEPTH = 3, 4  # texture units (0, 1: the maps; 2: the field's)


@dataclass(frozen=True)
class Peeled:
    """What the last transparent frame drew (`--explain`)."""

    layers: int  # layers that held a fragment
    full: bool  # MAX_LAYERS were peeled and the last still held one: deeper ones left out
    transparent_items: int
    scale: int = 1  # layer samples a pixel along each axis (layer_scale)


# Bytes a pixel: RGBA8 + depth (the opaque image read back), and per sample of the layers
# (SCALE x SCALE a pixel) two RGBA32F (a layer, the layers), two RG32F and a depth buffer.
OPAQUE_BYTES, LAYER_BYTES = 4 + 4, 2 * 16 + 2 * 8 + 4
FLOAT_BYTES_PER_PIXEL = OPAQUE_BYTES + LAYER_BYTES  # at scale 1 (no MSAA)


def layer_scale(samples: int) -> int:
    """The layers' samples per pixel along each axis for the render's MSAA count: the
    square grid nearest it (4 -> 2x2, 8 -> 3x3, 16 and more -> 4x4; 0 and 2 -> 1)."""
    return max(1, min(4, round(max(samples, 1) ** 0.5)))


def float_targets_problem(
    ctx: moderngl.Context, width: int, height: int, scale: int = 1
) -> str | None:
    """Why the context cannot hold the targets of a width x height frame with layers of
    `scale` x `scale` samples a pixel, or None: the driver's texture size limit, then
    memory (llvmpipe keeps them in system memory)."""
    limit = int(ctx.info.get("GL_MAX_TEXTURE_SIZE") or 0)
    if limit and max(width, height) * scale > limit:
        w, h = width * scale, height * scale
        return f"transparency at {width}x{height} needs {w}x{h} textures, more than {limit}"
    from viewer.geometry.readers import available_memory

    need = width * height * (OPAQUE_BYTES + scale * scale * LAYER_BYTES)
    have = available_memory()
    if have and need > have:
        return (
            f"transparency at {width}x{height} needs about {need / 2**30:.1f} GiB of float "
            f"targets, more than the {have / 2**30:.1f} GiB available"
        )
    return None


class Peeler:
    """The float targets (kept for the last size) and the full-screen programs."""

    def __init__(self, ctx: moderngl.Context, programs: ProgramCache) -> None:
        self.ctx, self.programs = ctx, programs
        self.size: tuple[int, int, int] | None = None  # width, height, scale
        self._objects: list = []
        self._vao: dict[ProgramKey, moderngl.VertexArray] = {}
        self.last: Peeled | None = None
        self._query: moderngl.Query | None = None

    def _targets(self, size: tuple[int, int], scale: int) -> None:
        import moderngl

        if self.size == (*size, scale):
            return
        self.release()
        ctx = self.ctx
        problem = float_targets_problem(ctx, *size, scale)
        if problem is not None:
            raise SceneError(f"render: {problem}; use a smaller size or fewer samples")
        fine = (size[0] * scale, size[1] * scale)  # the layers' samples

        def rgba(components: int = 4) -> moderngl.Texture:
            t = ctx.texture(fine, components, dtype="f4")
            t.filter = (moderngl.NEAREST, moderngl.NEAREST)
            return t

        self.opaque = ctx.texture(size, 4)  # the opaque image, resolved: the 8-bit pixels
        self.opaque.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.opaque_depth = ctx.depth_texture(size)
        self.opaque_depth.compare_func = ""  # read as depth values, not compared
        self.opaque_fbo = ctx.framebuffer([self.opaque], self.opaque_depth)
        self.layer = rgba()
        self.layer_z = (rgba(2), rgba(2))  # (depth, 1) ping-pong: one written, one read
        self.layer_depth = ctx.depth_renderbuffer(fine)
        self.layer_fbos = tuple(
            ctx.framebuffer([self.layer, z], self.layer_depth) for z in self.layer_z
        )
        self.accum = rgba()
        self.accum_fbo = ctx.framebuffer([self.accum])
        self._objects = [self.opaque, self.opaque_depth, self.opaque_fbo, self.layer]
        self._objects += [*self.layer_z, self.layer_depth, *self.layer_fbos]
        self._objects += [self.accum, self.accum_fbo]
        self.size = (*size, scale)

    def _pass(self, defines: tuple[tuple[str, str], ...]) -> tuple:
        key = ProgramKey("peel", defines)
        prog = self.programs.get(key)
        vao = self._vao.get(key)
        if vao is None:
            vao = self._vao[key] = self.ctx.vertex_array(prog, [])
        return prog, vao

    def frame(
        self, renderer: Renderer, loaded: Loaded, frame: Frame, fbo: moderngl.Framebuffer
    ) -> tuple[Peeled, list[MeshPlan]]:
        """The renderer's whole frame, peeled into `fbo` (Renderer._draw calls it for a frame
        with transparency); returns what it peeled and the items' plans."""
        memo, calls = renderer.record.calls(loaded, frame, None)
        r = loaded.scene.render
        srgb = loaded.scene.output == "srgb"

        def overlays() -> None:  # in the opaque image, as without transparency
            if r.wireframe or r.node_normals:
                wire, normals = r.wireframe, r.node_normals
                gpu, mvp = renderer.gpu, memo.mvp
                draw_overlays(self.ctx, self.programs, gpu, loaded, mvp, wire, normals)

        peeled = self.draw(fbo, r, srgb, memo.items, calls, renderer.draws, overlays)
        return peeled, [item.plan for item in memo.items]

    def draw(
        self,
        fbo: moderngl.Framebuffer,
        r: Render,
        srgb: bool,
        items: list[DrawItem],
        calls: list[DrawCall],
        draws: Draws,
        opaque_extra: Callable[[], None],
    ) -> Peeled:
        """The frame's `calls` (one per item) into `fbo`, cleared and bound: the opaque
        ones as without transparency (`opaque_extra`: the overlays too), then the
        transparent ones peeled and composited over them."""
        import moderngl

        ctx = self.ctx
        pairs = list(zip(items, calls, strict=True))
        opaque = [c for i, c in pairs if not i.plan.features.transparent]
        clear = [c for i, c in pairs if i.plan.features.transparent]
        draws.run(opaque)  # the opaque path's own pixels, MSAA and all
        opaque_extra()
        if not clear:
            self.last = Peeled(0, False, 0)
            return self.last
        scale = layer_scale(r.samples)
        self._targets(fbo.size, scale)
        ctx.copy_framebuffer(self.opaque_fbo, fbo)  # resolved colour, and depth
        self.accum_fbo.clear(0.0, 0.0, 0.0, 0.0)
        comp, comp_vao = self._pass((("PEEL_COMPOSITE", ""),))
        comp["u_layer"].value = 0
        layers, full = 0, False
        progs = {c.program: c.names for c in clear}
        for k in range(MAX_LAYERS):
            write = self.layer_fbos[k % 2]
            begin(ctx, write, r, clear=False)
            write.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
            self.layer_z[(k + 1) % 2].use(location=UNIT_PEEL_DEPTH)
            self.opaque_depth.use(location=UNIT_OPAQUE_DEPTH)
            for prog, names in progs.items():
                for name, v in (
                    ("u_peel_layer", k),
                    ("u_peel_depth", UNIT_PEEL_DEPTH),
                    ("u_opaque_depth", UNIT_OPAQUE_DEPTH),
                    ("u_peel_scale", scale),
                ):
                    if name in names:
                        prog[name].value = v  # type: ignore[union-attr]
            if self._query is None:  # one, reused (moderngl's queries have no release())
                self._query = ctx.query(samples=True)
            query = self._query
            with query:
                draws.run(clear)
            if query.samples == 0:
                break
            layers += 1
            full = k == MAX_LAYERS - 1
            self.accum_fbo.use()
            ctx.viewport = (0, 0, self.accum.width, self.accum.height)
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            ctx.enable(moderngl.BLEND)
            ctx.blend_equation = (moderngl.FUNC_ADD, moderngl.FUNC_ADD)
            ctx.blend_func = moderngl.ONE_MINUS_DST_ALPHA, moderngl.ONE
            self.layer.use(location=0)
            comp_vao.render(moderngl.TRIANGLES, vertices=3)
            ctx.disable(moderngl.BLEND)
            ctx.blend_func = moderngl.ONE, moderngl.ZERO  # GL's initial state
        final, final_vao = self._pass((("OUTPUT_SRGB", ""),) if srgb else ())
        begin(ctx, fbo, r, clear=False)
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        self.opaque.use(location=0)
        self.accum.use(location=1)
        final["u_scale"].value = scale
        final["u_opaque"].value = 0
        final["u_layers"].value = 1
        final_vao.render(moderngl.TRIANGLES, vertices=3)
        ctx.enable(moderngl.DEPTH_TEST)
        if r.cull_back:
            ctx.enable(moderngl.CULL_FACE)
        self.last = Peeled(layers, full, len(clear), scale)
        return self.last

    def release(self) -> None:
        """Free the float targets (the programs stay in the cache)."""
        if getattr(self.ctx, "fbo", None) in self._objects:
            # moderngl rebinds the framebuffer bound last after each creation: not a
            # released one (as targets.py's Target.release).
            (self.ctx.screen or self.ctx.detect_framebuffer(0)).use()
        for o in self._objects:
            o.release()
        self._objects, self.size = [], None
        for vao in self._vao.values():
            vao.release()
        self._vao = {}


def explain_line(peeled: Peeled | None) -> str:
    """`--explain`'s line: the peeling pass and its layers, or that it was left out."""
    if peeled is None:
        return "  transparency: left out (no transparent surface: no peeling pass, no float target)"
    if not peeled.transparent_items:
        return "  transparency: every transparent part has opacity 0 (not drawn, nothing peeled)"
    why = "the last still full: deeper surfaces left out" if peeled.full else "then empty"
    return (
        f"  transparency: depth peeling of {peeled.transparent_items} transparent draw(s), "
        f"{peeled.layers} layer(s) of at most {MAX_LAYERS} ({why}) at "
        f"{peeled.scale}x{peeled.scale} sample(s) a pixel, blended in RGBA32F on linear "
        "values, encoded once after"
    )


__all__ = ["Peeled", "Peeler", "explain_line"]
