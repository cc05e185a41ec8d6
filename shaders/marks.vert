// Points and polylines ("marks"): one evaluation per node. A point cloud with normals is lit
// by the lecture's model at each point (its normal turned towards the viewer, as a cell's is
// for the side it is seen from); without normals, and for lines, the node's own colour (or the
// material's Cd) is drawn unlit. MARKS_POINTS: screen-space discs of u_point_size pixels.
#ifdef MARKS_LIT
#include "lighting.glsl"
in vec3 a_normal;
uniform vec3 u_facing_eye;   // the eye, scene-relative (perspective)
uniform vec3 u_facing_dir;   // unit, towards the viewer (orthographic)
#else
uniform vec3 u_unlit;        // Cd, or 1 with node colours (then C alone)
#endif
in vec3 a_pos;
#ifdef HAS_NODE_COLOR
in vec3 a_color;
#endif
uniform mat4 u_mvp;
#ifdef MARKS_POINTS
uniform float u_point_size;  // framebuffer pixels
#endif
out vec3 v_I;

void main() {
#ifdef HAS_NODE_COLOR
    vec3 C = a_color;
#else
    vec3 C = vec3(1.0);
#endif
#ifdef MARKS_LIT
    vec3 N = safe_normalize(a_normal, vec3(0.0, 0.0, 1.0));
#ifdef ORTHOGRAPHIC
    vec3 toward = u_facing_dir;
#else
    vec3 toward = u_facing_eye - a_pos;
#endif
    if (dot(N, toward) < 0.0) N = -N;
    v_I = illuminate(a_pos, N, C);
#else
    v_I = u_unlit * C;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
#ifdef MARKS_POINTS
    gl_PointSize = u_point_size;
#endif
}
