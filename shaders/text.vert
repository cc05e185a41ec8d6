// Figures (rendering/figures.py): screen-space quads and lines in output pixels, x right
// and y down from the top-left corner as the PNG's rows run; z is the point's NDC depth
// (the bounding box's edges are depth-tested against the scene, the rest is drawn on top).
// GLSL ES 3.00 as well: no geometry stage, sampler2D only.
in vec3 a_pos;
in vec2 a_uv;
in vec3 a_color;
uniform vec2 u_size;
out vec2 v_uv;
out vec3 v_color;

void main() {
    v_uv = a_uv;
    v_color = a_color;
    gl_Position = vec4(2.0 * a_pos.x / u_size.x - 1.0, 1.0 - 2.0 * a_pos.y / u_size.y, a_pos.z, 1.0);
}
