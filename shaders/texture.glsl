// The part's textures. HAS_TEXTURE, the diffuse texture: T(uv) multiplies Ca and Cd per
// point (lighting.glsl). HAS_EMISSIVE_TEXTURE, the emissive map E: Ie = u_emission * E(uv)
// per point, u_emission the file's factor (lighting.glsl's u_base then leaves Ie out).
// Level 0 only (no mipmaps: the pixel is a sampling of the texture at its UV, nearest or
// bilinear as render.texture_filter says, wrapping); an sRGB-encoded texture (glTF's base
// colour and emissive maps) is decoded to linear by GL before filtering.
// TEXTURE_TRANSFORM, EMISSIVE_TRANSFORM: glTF KHR_texture_transform, the affine map of the
// UVs each texture is sampled at (rows u_*_u, u_*_v of the 2 x 3 matrix, on v-up UVs).
// ALPHA_MASK: glTF alphaMode MASK, texels whose alpha (times the factor's) is below the cutoff
// are not drawn; with NODE_ALPHA the alpha is the texel's times COLOR_0's (glTF's base colour
// alpha: factor x texture x COLOR_0), the cell's mean of it with flat.
#ifdef HAS_TEXTURE
uniform sampler2D u_texture;
#ifdef ALPHA_MASK
uniform float u_alpha_cutoff;  // alphaCutoff / baseColorFactor's alpha
#endif
#ifdef TEXTURE_TRANSFORM
uniform vec3 u_texture_u;
uniform vec3 u_texture_v;
#endif
vec4 sample_texture(vec2 uv) {
#ifdef TEXTURE_TRANSFORM
    uv = vec2(dot(u_texture_u, vec3(uv, 1.0)), dot(u_texture_v, vec3(uv, 1.0)));
#endif
    return textureLod(u_texture, uv, 0.0);
}
#endif
#if defined(ALPHA_MASK) && !defined(HAS_TEXTURE)
uniform float u_alpha_cutoff;  // MASK on COLOR_0's alpha alone (NODE_ALPHA), over the factor's
#endif
#ifdef HAS_EMISSIVE_TEXTURE
uniform sampler2D u_emissive;
uniform vec3 u_emission;  // Ie, the factor on the map
#ifdef EMISSIVE_TRANSFORM
uniform vec3 u_emissive_u;
uniform vec3 u_emissive_v;
#endif
vec3 emission_at(vec2 uv) {
#ifdef EMISSIVE_TRANSFORM
    uv = vec2(dot(u_emissive_u, vec3(uv, 1.0)), dot(u_emissive_v, vec3(uv, 1.0)));
#endif
    return u_emission * textureLod(u_emissive, uv, 0.0).rgb;
}
#endif
