// Depth peeling's full-screen passes (rendering/peeling.py), on premultiplied linear RGBA.
// PEEL_COMPOSITE: one peeled layer, drawn with the blend (1 - dst alpha, 1): the layer goes
// under those before it (front to back). Otherwise the final pass: the layers over the
// opaque image, then the output encoding once (OUTPUT_SRGB), premultiplied again by alpha
// (the pixel of a transparent background keeps its coverage, as the opaque path's MSAA does).
#include "output_frag.glsl"
#ifdef PEEL_COMPOSITE
uniform sampler2D u_layer;

void main() { f_color = texelFetch(u_layer, ivec2(gl_FragCoord.xy), 0); }
#else
uniform sampler2D u_opaque;
uniform sampler2D u_layers;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 o = texelFetch(u_opaque, px, 0);
    vec4 t = texelFetch(u_layers, px, 0);
    vec4 c = t + (1.0 - t.a) * o;
    if (c.a <= 0.0) {
        f_color = vec4(0.0);
        return;
    }
    f_color = vec4(encode_output(clamp(c.rgb / c.a, 0.0, 1.0)) * c.a, c.a);
}
#endif
