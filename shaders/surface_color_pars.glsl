// Ca and Cd: per-node colours from the file replace the material's when present.
#ifndef HAS_NODE_COLOR
#ifdef HAS_AMBIENT
uniform vec3 u_Ca;
#endif
#ifdef HAS_DIFFUSE
uniform vec3 u_Cd;
#endif
#endif
