// Phong: positions, node normals (and colours) go to the fragment stage for interpolation.
in vec3 a_pos;
in vec3 a_normal;
#ifdef HAS_NODE_COLOR
in vec3 a_color;
out vec3 v_color;
#endif
uniform mat4 u_mvp;
out vec3 v_pos;
out vec3 v_normal;

void main() {
    v_pos = a_pos;
    v_normal = a_normal;
#ifdef HAS_NODE_COLOR
    v_color = a_color;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
