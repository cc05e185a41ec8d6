// Phong: the interpolated normal renormalised and the model evaluated per pixel. Where the
// interpolated normal vanishes (opposite node normals), the cell's own normal is used.
#include "lighting.glsl"
#include "surface_color_pars.glsl"
#include "output_frag.glsl"
in vec3 v_pos;
in vec3 v_normal;
#ifdef HAS_NODE_COLOR
in vec3 v_color;
#endif

void main() {
    // Cell normal facing the viewer, from screen-space derivatives (only a fallback).
    vec3 cell_n = safe_normalize(cross(dFdx(v_pos), dFdy(v_pos)), vec3(0.0, 0.0, 1.0));
    vec3 N = safe_normalize(gl_FrontFacing ? v_normal : -v_normal, cell_n);
#ifdef HAS_NODE_COLOR
    vec3 Ca = v_color, Cd = v_color;
#else
    vec3 Ca = vec3(0.0), Cd = vec3(0.0);
#ifdef HAS_AMBIENT
    Ca = u_Ca;
#endif
#ifdef HAS_DIFFUSE
    Cd = u_Cd;
#endif
#endif
    write_pixel(illuminate(v_pos, N, Ca, Cd));
}
