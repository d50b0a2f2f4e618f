// The flat head-light grey of src/base/output.rs, shared by the fragment pipeline's shading
// pass (shade.frag) and the compute pipeline's (compute_shade.comp):
//   s = 0.15 + 0.85 min(|cos|, 1), grey level floor(255 s + 0.5),
// cos between the ray direction and the unit geometric normal of the hit triangle (read
// from the normal texture by primitive id). The grey level is returned as level / 255,
// which an RGBA8 target or image stores exactly.

#include "texfetch.glsl"

uniform sampler2D u_normals;

float dot3(vec3 a, vec3 b) {
    precise float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

// The grey of a hit on primitive `prim` (>= 0) by a ray of direction `d`.
float shade_grey(int prim, vec3 d) {
    vec3 n = fetch(u_normals, prim).xyz;
    precise float c = dot3(n, d);
    precise float s = 0.15 + 0.85 * min(abs(c), 1.0);
    precise float level = floor(s * 255.0 + 0.5);
    return DIV(level, 255.0);
}
