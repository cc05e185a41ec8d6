// Pixel = round(255 * encode(clamp(I, 0, 1))); DEBUG_NONFINITE paints non-finite results
// magenta. encode is the identity (render.output = "linear": the model's value is the
// pixel, as the lecture defines it) or, with OUTPUT_SRGB, the sRGB transfer function
// (IEC 61966-2-1), which glTF's colours and textures are authored for.
// TRANSPARENT (a scene with transparency: rendering/peeling.py): the pixel is written to a
// float target, linear (OUTPUT_SRGB is then left out: the final pass encodes), premultiplied
// by the surface's alpha (u_opacity, times the texel's alpha with ALPHA_TEXTURE, times the
// node alpha with NODE_ALPHA: glTF BLEND's COLOR_0 alpha), and only
// for the fragment nearest behind the layer peeled before and in front of the opaque
// surfaces; location 1 keeps its depth, exactly, for the next layer.
#ifdef TRANSPARENT
layout(location = 0) out vec4 f_color;
layout(location = 1) out vec4 f_depth;
uniform float u_opacity;
uniform int u_peel_layer;  // 0: the nearest layer, no layer before it
uniform sampler2D u_peel_depth;  // the layer before's (depth, 1) (RG32F, unit 3)
uniform sampler2D u_opaque_depth;  // the opaque surfaces' depth buffer (unit 4)
uniform int u_peel_scale;  // the layers' samples per pixel along each axis (MSAA: 2x2, ...)
float frag_alpha = 1.0;  // the texel's alpha (ALPHA_TEXTURE), set by main before write_pixel
#if defined(ALPHA_TEXTURE) && defined(SHADING_FLAT)
flat in float f_alpha;  // flat.geom's: the texel's alpha at the cell centre's UV
#endif
#else
out vec4 f_color;
#endif
#ifdef NODE_ALPHA  // glTF COLOR_0's alpha: blended (BLEND, TRANSPARENT) or cut (ALPHA_MASK)
#ifdef SHADING_FLAT
flat in float f_node_alpha;  // flat.geom's: the mean of the cell's node alphas (COLOR_0)
#else
in float v_alpha;  // the node alphas (COLOR_0), interpolated as the colours are
#endif
#endif

vec3 encode_output(vec3 c) {
#ifdef OUTPUT_SRGB
    vec3 lo = 12.92 * c;
    vec3 hi = 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055;
    return mix(hi, lo, vec3(lessThanEqual(c, vec3(0.0031308))));
#else
    return c;
#endif
}

void write_pixel(vec3 I) {
#ifdef DEBUG_NONFINITE
    if (any(isnan(I)) || any(isinf(I))) { f_color = vec4(1.0, 0.0, 1.0, 1.0); return; }
#endif
#ifdef TRANSPARENT
    ivec2 px = ivec2(gl_FragCoord.xy);
    float z = gl_FragCoord.z;
    if (z >= texelFetch(u_opaque_depth, px / u_peel_scale, 0).r) discard;  // behind the opaque
    vec2 peeled = texelFetch(u_peel_depth, px, 0).rg;  // (depth, 1), or (0, 0): none there
    if (u_peel_layer > 0 && (peeled.g == 0.0 || z <= peeled.r)) discard;  // peeled already
#if defined(ALPHA_TEXTURE) && defined(SHADING_FLAT)
    frag_alpha = f_alpha;
#endif
#if defined(NODE_ALPHA) && defined(SHADING_FLAT) && !defined(ALPHA_MASK)
    frag_alpha *= f_node_alpha;
#elif defined(NODE_ALPHA) && !defined(ALPHA_MASK)
    frag_alpha *= v_alpha;  // (MASK's node alpha only cuts: the fragment stage's test)
#endif
    float a = clamp(u_opacity * frag_alpha, 0.0, 1.0);
    f_color = vec4(clamp(I, 0.0, 1.0) * a, a);
    f_depth = vec4(z, 1.0, 0.0, 1.0);
#else
    f_color = vec4(encode_output(clamp(I, 0.0, 1.0)), 1.0);
#endif
}
