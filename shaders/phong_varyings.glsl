// Phong's varyings, shared by phong.vert and phong.frag so both stages agree.
// PHONG_TO_EYE: the vertex stage passes E - P (eye minus position) and the fragment stage
// normalises its interpolation for V. Interpolation is affine (perspective-correct) and
// E - P is affine in P, so this is the per-pixel E - P, and it saves the fragment stage the
// eye uniform (llvmpipe measurably prefers fewer uniform reads per pixel).
// PHONG_POSITION: P itself, needed by point lights, and for the cell-normal fallback when
// there is no E - P to take derivatives of.
#if (NUM_DIR_LIGHTS + NUM_POINT_LIGHTS) > 0 && defined(HAS_SPECULAR) && !defined(ORTHOGRAPHIC)
#define PHONG_TO_EYE
#endif
#if NUM_POINT_LIGHTS > 0 || !defined(PHONG_TO_EYE)
#define PHONG_POSITION
#endif
