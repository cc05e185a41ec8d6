// Gouraud: interpolated node illuminations; the clamp applies to the pixel's value.
#include "output_frag.glsl"
in vec3 v_I_front;
in vec3 v_I_back;

void main() { write_pixel(gl_FrontFacing ? v_I_front : v_I_back); }
