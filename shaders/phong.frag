// Phong: the interpolated normal renormalised and the model evaluated per pixel. Where the
// interpolated normal vanishes (opposite node normals), the cell's own normal is used.
#include "phong_varyings.glsl"
#ifdef PHONG_TO_EYE
in vec3 v_to_eye;  // read by illuminate() for V
#endif
#include "lighting.glsl"
#include "texture.glsl"
#include "output_frag.glsl"
#include "field.glsl"
#ifdef PHONG_POSITION
in vec3 v_pos;
#endif
in vec3 v_normal;
#ifdef HAS_FIELD
in float v_field;
#elif defined(HAS_NODE_COLOR)
in vec3 v_color;
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 v_uv;
#endif

void main() {
    // The cell normal facing the viewer, from screen-space derivatives (derivatives need
    // uniform control flow, so they are taken here; normalised only if needed). The
    // derivatives of E - P are minus those of P: the cross product is the same.
#ifdef PHONG_TO_EYE
    vec3 cell_n = cross(dFdx(v_to_eye), dFdy(v_to_eye));
#else
    vec3 cell_n = cross(dFdx(v_pos), dFdy(v_pos));
#endif
#ifdef PHONG_POSITION
    vec3 P = v_pos;
#else
    vec3 P = vec3(0.0);  // not read: no point lights, and V comes from v_to_eye
#endif
    vec3 n = gl_FrontFacing ? v_normal : -v_normal;
    float len2 = dot(n, n);
    vec3 N = n * inversesqrt(len2);
    if (!(len2 > 1e-24 && len2 < 1e38)) N = safe_normalize(cell_n, vec3(0.0, 0.0, 1.0));
#ifdef HAS_FIELD
    vec3 C = field_color(v_field);  // the interpolated scalar, mapped per fragment
#elif defined(HAS_NODE_COLOR)
    vec3 C = v_color;
#else
    vec3 C = vec3(1.0);
#endif
#ifdef HAS_TEXTURE
    vec4 T = sample_texture(v_uv);  // at the fragment's interpolated UV
#ifdef ALPHA_MASK
    if (T.a < u_alpha_cutoff) discard;
#endif
    C *= T.rgb;
#ifdef ALPHA_TEXTURE
    frag_alpha = T.a;  // glTF BLEND: the texel's alpha times u_opacity
#endif
#endif
#if defined(NODE_ALPHA) && defined(ALPHA_MASK) && defined(HAS_TEXTURE)
    if (T.a * v_alpha < u_alpha_cutoff) discard;  // glTF MASK: texel x COLOR_0 alpha
#elif defined(NODE_ALPHA) && defined(ALPHA_MASK)
    if (v_alpha < u_alpha_cutoff) discard;  // glTF MASK: COLOR_0's alpha
#endif
#ifdef HAS_EMISSIVE_TEXTURE
    write_pixel(illuminate(P, N, C) + emission_at(v_uv));  // Ie at the fragment's UV
#else
    write_pixel(illuminate(P, N, C));
#endif
}
