// Pixel = round(255 * encode(clamp(I, 0, 1))); DEBUG_NONFINITE paints non-finite results
// magenta. encode is the identity (render.output = "linear": the model's value is the
// pixel, as the lecture defines it) or, with OUTPUT_SRGB, the sRGB transfer function
// (IEC 61966-2-1), which glTF's colours and textures are authored for.
out vec4 f_color;

vec3 encode_output(vec3 c) {
#ifdef OUTPUT_SRGB
    vec3 lo = 12.92 * c;
    vec3 hi = 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055;
    return mix(hi, lo, vec3(lessThanEqual(c, vec3(0.0031308))));
#else
    return c;
#endif
}

void write_pixel(vec3 I) {
#ifdef DEBUG_NONFINITE
    if (any(isnan(I)) || any(isinf(I))) { f_color = vec4(1.0, 0.0, 1.0, 1.0); return; }
#endif
    f_color = vec4(encode_output(clamp(I, 0.0, 1.0)), 1.0);
}
