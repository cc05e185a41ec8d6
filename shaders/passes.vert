// Extra passes (depth, normals, mask): positions in view space and, for Gouraud and Phong,
// node normals turned into view space. The view matrix is a rotation and a translation, so
// mat3(u_view) turns normals without a normal matrix.
in vec3 a_pos;
#ifdef NODE_NORMALS
in vec3 a_normal;
out vec3 g_normal;
#endif
uniform mat4 u_mvp;
uniform mat4 u_view;
out vec3 g_pos;

void main() {
    g_pos = (u_view * vec4(a_pos, 1.0)).xyz;
#ifdef NODE_NORMALS
    g_normal = mat3(u_view) * a_normal;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
