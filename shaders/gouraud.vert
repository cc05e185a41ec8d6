// Gouraud: the model evaluated once per node with its node normal, for the front and the
// back side; the fragment takes its cell's side. Values are interpolated unclamped.
#include "lighting.glsl"
in vec3 a_pos;
in vec3 a_normal;
#ifdef HAS_NODE_COLOR
in vec3 a_color;
#endif
uniform mat4 u_mvp;
out vec3 v_I_front;
out vec3 v_I_back;

void main() {
    vec3 N = safe_normalize(a_normal, vec3(0.0, 0.0, 1.0));
#ifdef HAS_NODE_COLOR
    vec3 C = a_color;
#else
    vec3 C = vec3(1.0);
#endif
    v_I_front = illuminate(a_pos, N, C);
    v_I_back = illuminate(a_pos, -N, C);
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
