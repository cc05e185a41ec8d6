// Helpers shared by every program.

// normalize() of a zero vector is NaN, and of vec3(1e-20) +inf (denormals flush): take the
// fallback when the length is not a sane positive number.
vec3 safe_normalize(vec3 v, vec3 fallback) {
    float len2 = dot(v, v);
    // A select, not a branch: llvmpipe shades pixels in SIMD lanes, where this is cheaper.
    // (NaN fails both comparisons; 1e38 rejects +inf.)
    return (len2 > 1e-24 && len2 < 1e38) ? v * inversesqrt(len2) : fallback;
}
