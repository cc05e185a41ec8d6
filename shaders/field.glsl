// A scalar field through a colour map (docs/fields.md): HAS_FIELD. The mapped colour is the
// point's Ca and Cd (HAS_NODE_COLOR's C). The table is a sampler2D of K x 1 texels (not a
// sampler1D: GLSL ES 3.00 has none), entry k at t = k / (K - 1): sampled with linear
// filtering at texel centres, u = (t * (K - 1) + 0.5) / K, so t = 0 and t = 1 hit the first
// and last entries exactly and t between interpolates neighbouring entries linearly.
// FIELD_BANDS: K entries, nearest filtering, band k over t in [k/K, (k+1)/K).
// FIELD_LOG: t from log(s) (values <= 0 below the range). NaN: u_nan_color.
#ifdef HAS_FIELD
uniform sampler2D u_cmap;
uniform vec3 u_field_map;  // t = clamp((s - x) * y + z, 0, 1): x = lo, y = 1 / (hi - lo)
uniform vec3 u_nan_color;

vec3 field_color(float s) {
    if (isnan(s)) return u_nan_color;
#ifdef FIELD_LOG
    s = s > 0.0 ? log(s) : -3.0e38;
#endif
    float t = clamp((s - u_field_map.x) * u_field_map.y + u_field_map.z, 0.0, 1.0);
#ifdef FIELD_BANDS
    float u = t;
#else
    float k = float(textureSize(u_cmap, 0).x);
    float u = (t * (k - 1.0) + 0.5) / k;
#endif
    return textureLod(u_cmap, vec2(u, 0.5), 0.0).rgb;
}
#endif
