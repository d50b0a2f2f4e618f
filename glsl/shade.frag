// Shading pass (Figure 3-5, last box): the flat head-light grey of src/base/output.rs,
//   s = 0.15 + 0.85 min(|cos|, 1), grey level floor(255 s + 0.5),
// cos between the ray direction and the unit geometric normal of the hit triangle (read
// from the normal texture by primitive id); misses are black. The grey level is written as
// level / 255, which the RGBA8 target stores exactly.

#include "texfetch.glsl"

uniform sampler2D u_result;
uniform sampler2D u_ray_d;
uniform sampler2D u_normals;

layout(location = 0) out vec4 o_color;

float dot3(vec3 a, vec3 b) {
    precise float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 h = texelFetch(u_result, px, 0);
    int prim = IDX(h.HIT_PRIM);
    if (prim < 0) {
        o_color = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    vec3 n = fetch(u_normals, prim).xyz;
    vec3 d = texelFetch(u_ray_d, px, 0).xyz;
    precise float c = dot3(n, d);
    precise float s = 0.15 + 0.85 * min(abs(c), 1.0);
    precise float level = floor(s * 255.0 + 0.5);
    o_color = vec4(vec3(DIV(level, 255.0)), 1.0);
}
