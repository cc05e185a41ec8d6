// The lecture's illumination model, implemented once; flat, Gouraud and Phong differ only
// in where they call illuminate(). Per colour channel:
//   I = Ie + ka*Ca*Ia + sum_i Ii*(kd*Cd*max(N.L_i,0) + ks*Cs*max(V.R_i,0)^n)
// with R = 2(N.L)N - L, the specular term zero where N.L <= 0, no attenuation, no gamma.
// Terms absent from the scene are compiled out by the defines the program cache adds:
// HAS_EMISSION, HAS_AMBIENT, HAS_DIFFUSE, HAS_SPECULAR, NUM_DIR_LIGHTS, NUM_POINT_LIGHTS,
// ORTHOGRAPHIC. All positions are relative to the scene origin (camera-relative rendering).
#include "common.glsl"

#ifdef HAS_EMISSION
uniform vec3 u_Ie;
#endif
#ifdef HAS_AMBIENT
uniform float u_ka;
uniform vec3 u_Ia;
#endif
#ifdef HAS_DIFFUSE
uniform float u_kd;
#endif
#ifdef HAS_SPECULAR
uniform float u_ks;
uniform float u_n;
uniform vec3 u_Cs;
#endif
#if NUM_DIR_LIGHTS > 0
uniform vec3 u_dir_L[NUM_DIR_LIGHTS];   // unit, towards the light (minus its travel direction)
uniform vec3 u_dir_I[NUM_DIR_LIGHTS];
#endif
#if NUM_POINT_LIGHTS > 0
uniform vec3 u_point_pos[NUM_POINT_LIGHTS];
uniform vec3 u_point_I[NUM_POINT_LIGHTS];
uniform float u_tiny2;                  // (1e-7 * scene extent)^2: L shorter than this is zero
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0 && defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC)
uniform vec3 u_eye;
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0 && defined(HAS_SPECULAR)
uniform vec3 u_to_viewer;               // unit, towards the viewer (orthographic V)
#endif

#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0
#ifdef HAS_SPECULAR
// max(x,0)^n, exact at the edges: pow() is NaN for x < 0 and pow(0,0) is 0 at run time.
float specular_factor(float rv) {
    if (u_n == 0.0) return 1.0;
    float x = clamp(rv, 0.0, 1.0);
    return x > 0.0 ? pow(x, u_n) : 0.0;
}
#endif

// One light's diffuse + specular contribution (before its intensity).
vec3 light_term(vec3 N, vec3 L, vec3 V, vec3 Cd) {
    float ndl = dot(N, L);
    if (!(ndl > 0.0)) return vec3(0.0);
    vec3 c = vec3(0.0);
#ifdef HAS_DIFFUSE
    c += u_kd * Cd * ndl;
#endif
#ifdef HAS_SPECULAR
    vec3 R = 2.0 * ndl * N - L;
    c += u_ks * u_Cs * specular_factor(dot(R, V));
#endif
    return c;
}
#endif

// The model at surface point P (scene-relative) with unit normal N facing the viewer's side.
vec3 illuminate(vec3 P, vec3 N, vec3 Ca, vec3 Cd) {
    vec3 I = vec3(0.0);
#ifdef HAS_EMISSION
    I += u_Ie;
#endif
#ifdef HAS_AMBIENT
    I += u_ka * Ca * u_Ia;
#endif
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0
#if defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC)
    vec3 V = safe_normalize(u_eye - P, u_to_viewer);
#elif defined(HAS_SPECULAR)
    vec3 V = u_to_viewer;
#else
    vec3 V = vec3(0.0);
#endif
#if NUM_DIR_LIGHTS > 0
    for (int i = 0; i < NUM_DIR_LIGHTS; ++i) {
        I += u_dir_I[i] * light_term(N, u_dir_L[i], V, Cd);
    }
#endif
#if NUM_POINT_LIGHTS > 0
    for (int i = 0; i < NUM_POINT_LIGHTS; ++i) {
        vec3 Lv = u_point_pos[i] - P;
        float l2 = dot(Lv, Lv);
        if (l2 > u_tiny2) {  // a light at the surface point contributes nothing there
            I += u_point_I[i] * light_term(N, Lv * inversesqrt(l2), V, Cd);
        }
    }
#endif
#endif
    return I;
}
