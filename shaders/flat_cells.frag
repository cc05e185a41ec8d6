// Flat without a geometry stage: the cell's value for the side the rasteriser saw (front:
// counter-clockwise on screen, where flat.geom keeps the cell normal as it is).
#include "output_frag.glsl"
flat in vec3 f_I_front;
flat in vec3 f_I_back;
#ifdef ALPHA_MASK
flat in float f_masked;
#endif

void main() {
#ifdef ALPHA_MASK
    if (f_masked > 0.5) discard;
#endif
    write_pixel(gl_FrontFacing ? f_I_front : f_I_back);
}
