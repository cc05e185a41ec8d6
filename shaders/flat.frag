// Flat: one colour per cell, computed in the geometry stage.
#include "output_frag.glsl"
flat in vec3 f_I;

void main() { write_pixel(f_I); }
