// Overlays (cell edges, node normals): unlit lines pulled slightly towards the eye so they
// win the depth test against the surface they lie on.
in vec3 a_pos;
uniform mat4 u_mvp;
uniform float u_depth_bias;

void main() {
    gl_Position = u_mvp * vec4(a_pos, 1.0);
    gl_Position.z -= u_depth_bias * gl_Position.w;
}
