// Shading pass (Figure 3-5, last box): the grey of shade.glsl from the result record and
// the ray direction texture; misses are black.

#include "shade.glsl"

uniform sampler2D u_result;
uniform sampler2D u_ray_d;

layout(location = 0) out vec4 o_color;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec4 h = texelFetch(u_result, px, 0);
    int prim = IDX(h.HIT_PRIM);
    if (prim < 0) {
        o_color = vec4(0.0, 0.0, 0.0, 1.0);
        return;
    }
    vec3 d = texelFetch(u_ray_d, px, 0).xyz;
    o_color = vec4(vec3(shade_grey(prim, d)), 1.0);
}
