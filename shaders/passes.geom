// The cell normal as flat.geom computes it (edges scaled first, flipped for a cell seen from
// behind by the sign of its homogeneous screen area), in view space: flat's shading normal,
// and the fallback where an interpolated node normal vanishes (as phong.frag's).
layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;
#include "common.glsl"

in vec3 g_pos[];
#ifdef NODE_NORMALS
in vec3 g_normal[];
out vec3 f_normal;
#endif
out vec3 f_pos;
flat out vec3 f_cell_normal;

void main() {
    vec3 e1 = g_pos[1] - g_pos[0], e2 = g_pos[2] - g_pos[0];
    vec3 m = max(abs(e1), abs(e2));
    float s = max(m.x, max(m.y, m.z));
    vec3 N = s > 0.0 ? safe_normalize(cross(e1 / s, e2 / s), vec3(0.0, 0.0, 1.0))
                     : vec3(0.0, 0.0, 1.0);
    vec4 c0 = gl_in[0].gl_Position, c1 = gl_in[1].gl_Position, c2 = gl_in[2].gl_Position;
    if (determinant(mat3(c0.xyw, c1.xyw, c2.xyw)) < 0.0) N = -N;
    for (int i = 0; i < 3; ++i) {
        f_pos = g_pos[i];
#ifdef NODE_NORMALS
        f_normal = g_normal[i];
#endif
        f_cell_normal = N;
        gl_Position = gl_in[i].gl_Position;
        EmitVertex();
    }
    EndPrimitive();
}
