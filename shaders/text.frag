// Figures' pixels, encoded as the scene's output says (output_frag.glsl), blended over the
// scene's encoded pixels (in output space). u_mode 0: the vertex colour (lines); 1: the
// vertex colour with u_tex's red channel as coverage (strings from Pillow, one atlas); 2:
// u_tex's colour itself (the scalar bar's table, sampled nearest, so each pixel is one
// entry of the map exactly).
#ifdef GL_ES
precision highp float;
#endif
#include "output_frag.glsl"
in vec2 v_uv;
in vec3 v_color;
uniform int u_mode;
uniform sampler2D u_tex;

void main() {
    if (u_mode == 2) {
        f_color = vec4(encode_output(clamp(texture(u_tex, v_uv).rgb, 0.0, 1.0)), 1.0);
        return;
    }
    float a = u_mode == 1 ? texture(u_tex, v_uv).r : 1.0;
    f_color = vec4(encode_output(clamp(v_color, 0.0, 1.0)), a);
}
