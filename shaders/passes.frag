// One float RGBA pixel per pass draw: the shading normal in view space (rgb) and the depth
// along the view axis (a, linear, in world units). The clear value a = -1 marks no surface.
in vec3 f_pos;
flat in vec3 f_cell_normal;
#ifdef NODE_NORMALS
in vec3 f_normal;
#endif
out vec4 f_out;

void main() {
#ifdef NODE_NORMALS
    // Phong's shading normal: interpolated, turned to the side seen, renormalised.
    vec3 n = gl_FrontFacing ? f_normal : -f_normal;
    float len2 = dot(n, n);
    vec3 N = (len2 > 1e-24 && len2 < 1e38) ? n * inversesqrt(len2) : f_cell_normal;
#else
    vec3 N = f_cell_normal;
#endif
    f_out = vec4(N, -f_pos.z);
}
