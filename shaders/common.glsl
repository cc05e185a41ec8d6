// Helpers shared by every program.

// normalize() of a zero vector is NaN, and of vec3(1e-20) +inf (denormals flush): take the
// fallback when the length is not a sane positive number.
vec3 safe_normalize(vec3 v, vec3 fallback) {
    float len2 = dot(v, v);
    if (!(len2 > 1e-24) || isinf(len2)) return fallback;
    return v * inversesqrt(len2);
}
