// The lecture's illumination model, implemented once; flat, Gouraud and Phong differ only
// in where they call illuminate(). Per colour channel:
//   I = Ie + ka*Ca*Ia + sum_i Ii*(kd*Cd*max(N.L_i,0) + ks*Cs*max(V.R_i,0)^n)
// with R = 2(N.L)N - L, the specular term zero where N.L <= 0, no attenuation, no gamma.
// Terms absent from the scene are compiled out by the defines the program cache adds:
// HAS_EMISSION, HAS_AMBIENT, HAS_DIFFUSE, HAS_SPECULAR, NUM_DIR_LIGHTS, NUM_POINT_LIGHTS,
// HAS_NODE_COLOR, HAS_TEXTURE, HAS_EMISSIVE_TEXTURE, ORTHOGRAPHIC. All positions are
// relative to the scene origin (camera-relative rendering).
//
// Products of constants are formed once per draw on the CPU (in float64), not per pixel:
//   u_base             = Ie + ka*Ca*Ia          (Ie alone with node colours; without Ie
//                                               where an emissive map gives it per point)
//   u_ka_Ia            = ka*Ia                  (with node colours: times the node colour)
//   u_*_diffuse[i]     = Ii*kd*Cd               (Ii*kd with node colours)
//   u_*_specular[i]    = Ii*ks*Cs
// so the per-pixel work is the model's geometry: N.L, R, V.R and the power.
// A colour C that varies over the surface (node colours, a texture, or both multiplied)
// multiplies Ca and Cd per point; the uniforms then hold the part's Ca, Cd as factors.
#include "common.glsl"

// Ie is in u_base unless an emissive map gives it per point (texture.glsl's emission_at).
#if (defined(HAS_EMISSION) && !defined(HAS_EMISSIVE_TEXTURE)) || (defined(HAS_AMBIENT) && !(defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE)))
uniform vec3 u_base;
#endif
#if defined(HAS_AMBIENT) && (defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE))
uniform vec3 u_ka_Ia;
#endif
#if defined(HAS_SPECULAR) && !defined(SPECULAR_SQUARINGS)
uniform float u_n;
#endif
#if NUM_DIR_LIGHTS > 0
uniform vec3 u_dir_L[NUM_DIR_LIGHTS];   // unit, towards the light (minus its travel direction)
#ifdef HAS_DIFFUSE
uniform vec3 u_dir_diffuse[NUM_DIR_LIGHTS];
#endif
#ifdef HAS_SPECULAR
uniform vec3 u_dir_specular[NUM_DIR_LIGHTS];
#endif
#endif
#if NUM_POINT_LIGHTS > 0
uniform vec3 u_point_pos[NUM_POINT_LIGHTS];
#ifdef HAS_DIFFUSE
uniform vec3 u_point_diffuse[NUM_POINT_LIGHTS];
#endif
#ifdef HAS_SPECULAR
uniform vec3 u_point_specular[NUM_POINT_LIGHTS];
#endif
uniform float u_tiny2;                  // (1e-7 * scene extent)^2: L shorter than this is zero
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0 && defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC) && !defined(PHONG_TO_EYE)
uniform vec3 u_eye;
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0 && defined(HAS_SPECULAR) && (defined(ORTHOGRAPHIC) || !defined(SHADING_PHONG))
uniform vec3 u_to_viewer;               // unit, towards the viewer (orthographic V; fallback)
#endif

#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0
// One light's diffuse + specular contribution; kd_I = Ii*kd*Cd, ks_I = Ii*ks*Cs.
vec3 light_term(vec3 N, vec3 L, vec3 V, vec3 kd_I, vec3 ks_I) {
    float ndl = dot(N, L);
    if (!(ndl > 0.0)) return vec3(0.0);
    vec3 c = vec3(0.0);
#ifdef HAS_DIFFUSE
    c += kd_I * ndl;
#endif
#ifdef HAS_SPECULAR
    vec3 R = 2.0 * ndl * N - L;
#ifdef SPECULAR_SQUARINGS
    // n = 2^SPECULAR_SQUARINGS: the power by repeated squaring (what a compiler does for a
    // constant exponent; no exp2/log2 per pixel), exact to float rounding.
    float s = max(dot(R, V), 0.0);
    for (int k = 0; k < SPECULAR_SQUARINGS; ++k) s *= s;
    c += ks_I * s;
#else
    // max(V.R, 0)^n, exact at the edges: pow() is NaN for a base < 0, and pow(0, 0) is 0 at
    // run time but 1 by definition: n = 0 makes the factor 1 wherever N.L > 0.
    c += ks_I * pow(u_n == 0.0 ? 1.0 : max(dot(R, V), 0.0), u_n);
#endif
#endif
    return c;
}
#endif

// The model at surface point P (scene-relative) with unit normal N facing the viewer's side;
// C is the node colour (Ca = Cd = C), read only with HAS_NODE_COLOR or HAS_TEXTURE.
vec3 illuminate(vec3 P, vec3 N, vec3 C) {
#if (defined(HAS_EMISSION) && !defined(HAS_EMISSIVE_TEXTURE)) || (defined(HAS_AMBIENT) && !(defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE)))
    vec3 I = u_base;
#else
    vec3 I = vec3(0.0);
#endif
#if defined(HAS_AMBIENT) && (defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE))
    I += u_ka_Ia * C;
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0
#if defined(PHONG_TO_EYE)
    // Phong's interpolated E - P (phong_varyings.glsl). A fragment lies at least `near`
    // (> 0) in front of the eye, so it is never zero here and the plain normalize is safe
    // (and measurably cheaper per pixel).
    vec3 V = normalize(v_to_eye);
#elif defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC)
    // Nodes and cell centres can sit at the eye (they are clipped later): guard them.
    vec3 V = safe_normalize(u_eye - P, u_to_viewer);
#elif defined(HAS_SPECULAR)
    vec3 V = u_to_viewer;
#else
    vec3 V = vec3(0.0);
#endif
    vec3 lit = vec3(0.0);
#if NUM_DIR_LIGHTS > 0
    for (int i = 0; i < NUM_DIR_LIGHTS; ++i) {
#if defined(HAS_DIFFUSE) && (defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE))
        vec3 kd_I = u_dir_diffuse[i] * C;  // Cd is the point colour
#elif defined(HAS_DIFFUSE)
        vec3 kd_I = u_dir_diffuse[i];
#else
        vec3 kd_I = vec3(0.0);
#endif
#ifdef HAS_SPECULAR
        vec3 ks_I = u_dir_specular[i];
#else
        vec3 ks_I = vec3(0.0);
#endif
        lit += light_term(N, u_dir_L[i], V, kd_I, ks_I);
    }
#endif
#if NUM_POINT_LIGHTS > 0
    for (int i = 0; i < NUM_POINT_LIGHTS; ++i) {
        vec3 Lv = u_point_pos[i] - P;
        float l2 = dot(Lv, Lv);
#if defined(HAS_DIFFUSE) && (defined(HAS_NODE_COLOR) || defined(HAS_TEXTURE))
        vec3 kd_I = u_point_diffuse[i] * C;  // Cd is the point colour
#elif defined(HAS_DIFFUSE)
        vec3 kd_I = u_point_diffuse[i];
#else
        vec3 kd_I = vec3(0.0);
#endif
#ifdef HAS_SPECULAR
        vec3 ks_I = u_point_specular[i];
#else
        vec3 ks_I = vec3(0.0);
#endif
        if (l2 > u_tiny2) {  // a light at the surface point contributes nothing there
            lit += light_term(N, Lv * inversesqrt(l2), V, kd_I, ks_I);
        }
    }
#endif
    I += lit;
#endif
    return I;
}

#if defined(HAS_TEXTURE) && defined(SHADING_GOURAUD)
// Gouraud with a texture: the model split at the texture, I = factor * T + rest, with
//   factor = ka*Ca*Ia + sum_i Ii*kd*Cd*max(N.L_i,0)   (Ca, Cd without T; C the node colour)
//   rest   = Ie + sum_i Ii*ks*Cs*max(V.R_i,0)^n
// both evaluated per node and interpolated; the fragment multiplies by T(uv) and adds.
void illuminate_split(vec3 P, vec3 N, vec3 C, out vec3 factor, out vec3 rest) {
#if (defined(HAS_EMISSION) && !defined(HAS_EMISSIVE_TEXTURE))
    rest = u_base;
#else
    rest = vec3(0.0);
#endif
#if defined(HAS_AMBIENT)
    factor = u_ka_Ia * C;
#else
    factor = vec3(0.0);
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0
#if defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC)
    vec3 V = safe_normalize(u_eye - P, u_to_viewer);
#elif defined(HAS_SPECULAR)
    vec3 V = u_to_viewer;
#else
    vec3 V = vec3(0.0);
#endif
    for (int i = 0; i < NUM_DIR_LIGHTS + NUM_POINT_LIGHTS; ++i) {
        vec3 L, kd_I = vec3(0.0), ks_I = vec3(0.0);
        bool on = true;
#if NUM_DIR_LIGHTS > 0
        if (i < NUM_DIR_LIGHTS) {
            L = u_dir_L[i];
#ifdef HAS_DIFFUSE
            kd_I = u_dir_diffuse[i] * C;
#endif
#ifdef HAS_SPECULAR
            ks_I = u_dir_specular[i];
#endif
        }
#endif
#if NUM_POINT_LIGHTS > 0
        if (i >= NUM_DIR_LIGHTS) {
            int j = i - NUM_DIR_LIGHTS;
            vec3 Lv = u_point_pos[j] - P;
            float l2 = dot(Lv, Lv);
            on = l2 > u_tiny2;
            L = Lv * inversesqrt(max(l2, 1e-37));
#ifdef HAS_DIFFUSE
            kd_I = u_point_diffuse[j] * C;
#endif
#ifdef HAS_SPECULAR
            ks_I = u_point_specular[j];
#endif
        }
#endif
        if (on) {
            // light_term() of the diffuse and the specular part alone: the same sums.
            factor += light_term(N, L, V, kd_I, vec3(0.0));
            rest += light_term(N, L, V, vec3(0.0), ks_I);
        }
    }
#endif
}
#endif
