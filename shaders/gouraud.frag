// Gouraud: interpolated node illuminations; the clamp applies to the pixel's value. With a
// texture: factor * T(uv) + rest, from the interpolated parts, clamped last.
#include "texture.glsl"
#include "output_frag.glsl"
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 v_uv;
#endif
#ifdef HAS_TEXTURE
in vec3 v_factor_front;
in vec3 v_factor_back;
in vec3 v_rest_front;
in vec3 v_rest_back;
#else
in vec3 v_I_front;
in vec3 v_I_back;
#endif

void main() {
#ifdef HAS_TEXTURE
    vec4 T = sample_texture(v_uv);
#ifdef ALPHA_MASK
    if (T.a < u_alpha_cutoff) discard;
#endif
#ifdef ALPHA_TEXTURE
    frag_alpha = T.a;  // glTF BLEND: the texel's alpha times u_opacity
#endif
    vec3 I = gl_FrontFacing ? v_factor_front * T.rgb + v_rest_front
                            : v_factor_back * T.rgb + v_rest_back;
#else
    vec3 I = gl_FrontFacing ? v_I_front : v_I_back;
#endif
#if defined(NODE_ALPHA) && defined(ALPHA_MASK) && defined(HAS_TEXTURE)
    if (T.a * v_alpha < u_alpha_cutoff) discard;  // glTF MASK: texel x COLOR_0 alpha
#elif defined(NODE_ALPHA) && defined(ALPHA_MASK)
    if (v_alpha < u_alpha_cutoff) discard;  // glTF MASK: COLOR_0's alpha
#endif
#ifdef HAS_EMISSIVE_TEXTURE
    I += emission_at(v_uv);
#endif
    write_pixel(I);
}
