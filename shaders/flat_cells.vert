// Flat without a geometry stage (WebGL2, viewer/surfaces/webpage.py): the cells' corners are
// not shared, and each carries its cell's centre (the mean of its nodes), its normal (the
// cross product of two edges) and the mean of its nodes' colours, scalars and UVs. The model
// is evaluated once per cell at its centre, as flat.geom does, for both sides of the cell; the
// fragment takes the side the rasteriser saw (`flat` interpolation: the corners agree).
#include "lighting.glsl"
#include "texture.glsl"
#include "field.glsl"
in vec3 a_pos;
in vec3 a_centre;
in vec3 a_cell_normal;
#ifdef HAS_FIELD
in float a_field;  // the mean of the cell's corners' values (a cell field's own), as flat.geom
#elif defined(HAS_NODE_COLOR)
in vec3 a_color;  // the mean of the cell's node colours
#endif
#if defined(HAS_TEXTURE) || defined(HAS_EMISSIVE_TEXTURE)
in vec2 a_uv;  // the mean of the cell's node UVs
#endif
uniform mat4 u_mvp;
flat out vec3 f_I_front;
flat out vec3 f_I_back;
#ifdef ALPHA_MASK
flat out float f_masked;
#endif

void main() {
    vec3 N = safe_normalize(a_cell_normal, vec3(0.0, 0.0, 1.0));
#ifdef HAS_FIELD
    vec3 C = field_color(a_field);  // mapped once per cell, as flat.geom maps it
#elif defined(HAS_NODE_COLOR)
    vec3 C = a_color;
#else
    vec3 C = vec3(1.0);
#endif
#ifdef HAS_TEXTURE
    vec4 T = sample_texture(a_uv);  // the texture at the centre's UV, like the colour
#ifdef ALPHA_MASK
    f_masked = T.a < u_alpha_cutoff ? 1.0 : 0.0;  // the whole cell is masked
#endif
    C *= T.rgb;
#endif
    f_I_front = illuminate(a_centre, N, C);
    f_I_back = illuminate(a_centre, -N, C);
#ifdef HAS_EMISSIVE_TEXTURE
    vec3 E = emission_at(a_uv);  // Ie at the centre's UV too
    f_I_front += E;
    f_I_back += E;
#endif
    gl_Position = u_mvp * vec4(a_pos, 1.0);
}
