// Phong: positions (or eye minus position), node normals (and colours) go to the fragment
// stage for interpolation.
#include "phong_varyings.glsl"
in vec3 a_pos;
in vec3 a_normal;
#ifdef HAS_FIELD
in float a_field;  // interpolated, then mapped per fragment (field.glsl)
out float v_field;
#elif defined(HAS_NODE_COLOR)
in vec3 a_color;
out vec3 v_color;
#endif
#ifdef NODE_ALPHA
in float a_alpha;  // glTF BLEND: COLOR_0's alpha (output_frag.glsl multiplies it in)
out float v_alpha;
#endif
uniform mat4 u_mvp;
#ifdef PHONG_POSITION
out vec3 v_pos;
#endif
#ifdef PHONG_TO_EYE
uniform vec3 u_eye;
out vec3 v_to_eye;
#endif
out vec3 v_normal;
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 a_uv;
out vec2 v_uv;
#endif

void main() {
#ifdef PHONG_POSITION
    v_pos = a_pos;
#endif
#ifdef PHONG_TO_EYE
    v_to_eye = u_eye - a_pos;
#endif
    v_normal = a_normal;
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
    v_uv = a_uv;
#endif
#ifdef HAS_FIELD
    v_field = a_field;
#elif defined(HAS_NODE_COLOR)
    v_color = a_color;
#endif
#ifdef NODE_ALPHA
    v_alpha = a_alpha;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
