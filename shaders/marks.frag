// Points and polylines: the node's value; a point is the disc inscribed in its square.
#include "output_frag.glsl"
in vec3 v_I;

void main() {
#ifdef MARKS_POINTS
    vec2 d = gl_PointCoord - vec2(0.5);
    if (dot(d, d) > 0.25) discard;
#endif
    write_pixel(v_I);
}
