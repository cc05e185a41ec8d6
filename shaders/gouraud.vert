// Gouraud: the model evaluated once per node with its node normal, for the front and the
// back side; the fragment takes its cell's side. Values are interpolated unclamped.
#include "lighting.glsl"
#include "surface_color_pars.glsl"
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
    vec3 Ca = a_color, Cd = a_color;
#else
    vec3 Ca = vec3(0.0), Cd = vec3(0.0);
#ifdef HAS_AMBIENT
    Ca = u_Ca;
#endif
#ifdef HAS_DIFFUSE
    Cd = u_Cd;
#endif
#endif
    v_I_front = illuminate(a_pos, N, Ca, Cd);
    v_I_back = illuminate(a_pos, -N, Ca, Cd);
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
