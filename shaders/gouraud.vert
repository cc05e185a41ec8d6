// Gouraud: the model evaluated once per node with its node normal, for the front and the
// back side; the fragment takes its cell's side. Values are interpolated unclamped. With a
// texture the model is split at it (lighting.glsl illuminate_split): both parts interpolated.
// With an emissive map Ie is left out of the nodes' values: the fragment adds Ie * E(uv), the
// factor Ie (constant over the part, so its interpolation is itself) times the texel.
#include "lighting.glsl"
#include "field.glsl"
in vec3 a_pos;
in vec3 a_normal;
#ifdef HAS_FIELD
in float a_field;  // mapped here, per node: the colours are interpolated (field.glsl)
#elif defined(HAS_NODE_COLOR)
in vec3 a_color;
#endif
#ifdef NODE_ALPHA
in float a_alpha;  // glTF BLEND: COLOR_0's alpha (output_frag.glsl multiplies it in)
out float v_alpha;
#endif
uniform mat4 u_mvp;
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 a_uv;
out vec2 v_uv;
#endif
#ifdef HAS_TEXTURE
out vec3 v_factor_front;
out vec3 v_factor_back;
out vec3 v_rest_front;
out vec3 v_rest_back;
#else
out vec3 v_I_front;
out vec3 v_I_back;
#endif

void main() {
    vec3 N = safe_normalize(a_normal, vec3(0.0, 0.0, 1.0));
#ifdef HAS_FIELD
    vec3 C = field_color(a_field);
#elif defined(HAS_NODE_COLOR)
    vec3 C = a_color;
#else
    vec3 C = vec3(1.0);
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
    v_uv = a_uv;
#endif
#ifdef HAS_TEXTURE
    illuminate_split(a_pos, N, C, v_factor_front, v_rest_front);
    illuminate_split(a_pos, -N, C, v_factor_back, v_rest_back);
#else
    v_I_front = illuminate(a_pos, N, C);
    v_I_back = illuminate(a_pos, -N, C);
#endif
#ifdef NODE_ALPHA
    v_alpha = a_alpha;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
