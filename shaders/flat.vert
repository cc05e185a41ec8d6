// Flat: nodes pass through; the geometry stage evaluates the model once per cell.
in vec3 a_pos;
#ifdef HAS_FIELD
in float a_field;  // the node's scalar (field.glsl)
out float g_field;
#elif defined(HAS_NODE_COLOR)
in vec3 a_color;
out vec3 g_color;
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 a_uv;
out vec2 g_uv;
#endif
out vec3 g_pos;
#ifdef NODE_ALPHA
in float a_alpha;  // glTF BLEND: COLOR_0's alpha (output_frag.glsl multiplies it in)
out float g_alpha;
#endif
uniform mat4 u_mvp;

void main() {
    g_pos = a_pos;
#ifdef HAS_FIELD
    g_field = a_field;
#elif defined(HAS_NODE_COLOR)
    g_color = a_color;
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
    g_uv = a_uv;
#endif
#ifdef NODE_ALPHA
    g_alpha = a_alpha;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
