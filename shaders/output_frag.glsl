// Pixel = round(255 * clamp(I, 0, 1)); DEBUG_NONFINITE paints non-finite results magenta.
out vec4 f_color;

void write_pixel(vec3 I) {
#ifdef DEBUG_NONFINITE
    if (any(isnan(I)) || any(isinf(I))) { f_color = vec4(1.0, 0.0, 1.0, 1.0); return; }
#endif
    f_color = vec4(clamp(I, 0.0, 1.0), 1.0);
}
