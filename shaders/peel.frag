// Depth peeling's full-screen passes (rendering/peeling.py), on premultiplied linear RGBA.
// PEEL_COMPOSITE: one peeled layer, drawn with the blend (1 - dst alpha, 1): the layer goes
// under those before it (front to back). Otherwise the final pass, into the 8-bit target the
// opaque surfaces were drawn in: where no layer covers the pixel it is discarded (the opaque
// path's own samples stay); elsewhere the layers go over the opaque pixel (read back
// resolved, decoded to linear), and the sum is encoded once (OUTPUT_SRGB), premultiplied
// again by its alpha (a transparent background keeps the coverage, as the MSAA edges do).
#include "output_frag.glsl"
#ifdef PEEL_COMPOSITE
uniform sampler2D u_layer;

void main() { f_color = texelFetch(u_layer, ivec2(gl_FragCoord.xy), 0); }
#else
uniform sampler2D u_opaque;  // the opaque pixels (RGBA8: encoded, premultiplied by coverage)
uniform sampler2D u_layers;  // the layers composited (RGBA32F: linear, premultiplied)
uniform int u_scale;  // u_layers' samples per pixel along each axis

vec3 decode_output(vec3 c) {
#ifdef OUTPUT_SRGB
    vec3 lo = c / 12.92;
    vec3 hi = pow((c + 0.055) / 1.055, vec3(2.4));
    return mix(hi, lo, vec3(lessThanEqual(c, vec3(0.04045))));
#else
    return c;
#endif
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 o = texelFetch(u_opaque, px, 0);
    vec3 o_lin = o.a > 0.0 ? decode_output(o.rgb / o.a) * o.a : vec3(0.0);
    vec4 sum = vec4(0.0);
    float covered = 0.0;
    for (int j = 0; j < u_scale; ++j) {
        for (int i = 0; i < u_scale; ++i) {  // each sample: its layers over the opaque pixel
            vec4 t = texelFetch(u_layers, px * u_scale + ivec2(i, j), 0);
            covered = max(covered, t.a);
            sum += vec4(t.rgb + (1.0 - t.a) * o_lin, t.a + (1.0 - t.a) * o.a);
        }
    }
    if (covered <= 0.0) discard;  // no transparent surface here
    vec4 c = sum / float(u_scale * u_scale);  // the samples' mean, on linear values
    f_color = vec4(encode_output(clamp(c.rgb / max(c.a, 1e-30), 0.0, 1.0)) * c.a, c.a);
}
#endif
