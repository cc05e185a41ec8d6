// The part's diffuse texture (HAS_TEXTURE): T(uv) multiplies Ca and Cd per point
// (lighting.glsl). Level 0 only (no mipmaps: the pixel is a sampling of the texture at its
// UV, nearest or bilinear as render.texture_filter says, wrapping); an sRGB-encoded texture
// (glTF's base colour, with sRGB output) is decoded to linear by GL before filtering.
// ALPHA_MASK: glTF alphaMode MASK, texels whose alpha (times the factor's) is below the cutoff
// are not drawn.
#ifdef HAS_TEXTURE
uniform sampler2D u_texture;
#ifdef ALPHA_MASK
uniform float u_alpha_cutoff;  // alphaCutoff / baseColorFactor's alpha
#endif
vec4 sample_texture(vec2 uv) { return textureLod(u_texture, uv, 0.0); }
#endif
