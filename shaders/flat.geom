// Flat shading as defined: the model evaluated once per cell, at its centre (mean of its
// nodes), with the cell normal (cross product of two edges), flipped for a cell seen from
// behind. The side is the rasteriser's: the sign of the cell's homogeneous screen area.
layout(triangles) in;
layout(triangle_strip, max_vertices = 3) out;
#include "lighting.glsl"
#include "texture.glsl"
#include "field.glsl"

in vec3 g_pos[];
#ifdef HAS_FIELD
in float g_field[];
#elif defined(HAS_NODE_COLOR)
in vec3 g_color[];
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 g_uv[];
#endif
flat out vec3 f_I;
#ifdef NODE_ALPHA
in float g_alpha[];
flat out float f_node_alpha;  // the mean of the cell's node alphas, as C is of its colours
#endif
#ifdef ALPHA_TEXTURE
flat out float f_alpha;  // glTF BLEND: the texel's alpha at the centre's UV
#endif

void main() {
    vec3 p0 = g_pos[0], p1 = g_pos[1], p2 = g_pos[2];
    vec3 centre = (p0 + p1 + p2) / 3.0;
    // Edges scaled to a largest component of 1 first: the cross product of 1e-7 edges
    // (a 1e-6 mesh) is below safe_normalize's floor, that of 1e11 edges overflows float32.
    vec3 e1 = p1 - p0, e2 = p2 - p0;
    vec3 m = max(abs(e1), abs(e2));
    float s = max(m.x, max(m.y, m.z));
    vec3 N = s > 0.0 ? safe_normalize(cross(e1 / s, e2 / s), vec3(0.0, 0.0, 1.0))
                     : vec3(0.0, 0.0, 1.0);
    vec4 c0 = gl_in[0].gl_Position, c1 = gl_in[1].gl_Position, c2 = gl_in[2].gl_Position;
    float facing = determinant(mat3(c0.xyw, c1.xyw, c2.xyw));
    if (facing < 0.0) N = -N;
#ifdef HAS_FIELD
    // The cell's value (its own, on every corner, or the mean of its nodes), mapped.
    vec3 C = field_color((g_field[0] + g_field[1] + g_field[2]) / 3.0);
#elif defined(HAS_NODE_COLOR)
    vec3 C = (g_color[0] + g_color[1] + g_color[2]) / 3.0;  // the mean of the cell's nodes
#else
    vec3 C = vec3(1.0);
#endif
#ifdef HAS_TEXTURE
    // The texture at the centre's UV (the mean of the cell's node UVs), like the colour.
    vec4 T = sample_texture((g_uv[0] + g_uv[1] + g_uv[2]) / 3.0);
#ifdef ALPHA_MASK
    if (T.a < u_alpha_cutoff) return;  // the whole cell is masked: nothing emitted
#endif
    C *= T.rgb;
#endif
#ifdef ALPHA_TEXTURE
    float alpha = T.a;
#endif
#if defined(NODE_ALPHA) && defined(ALPHA_MASK)
    float cell_alpha = (g_alpha[0] + g_alpha[1] + g_alpha[2]) / 3.0;  // as C: the mean
#ifdef HAS_TEXTURE
    cell_alpha *= T.a;
#endif
    if (cell_alpha < u_alpha_cutoff) return;  // glTF MASK: the whole cell is cut
#endif
    vec3 I = illuminate(centre, N, C);
#ifdef HAS_EMISSIVE_TEXTURE
    I += emission_at((g_uv[0] + g_uv[1] + g_uv[2]) / 3.0);  // Ie at the centre's UV too
#endif
    for (int i = 0; i < 3; ++i) {
        f_I = I;
#ifdef ALPHA_TEXTURE
        f_alpha = alpha;
#endif
#ifdef NODE_ALPHA
        f_node_alpha = (g_alpha[0] + g_alpha[1] + g_alpha[2]) / 3.0;
#endif
        gl_Position = gl_in[i].gl_Position;
        EmitVertex();
    }
    EndPrimitive();
}
