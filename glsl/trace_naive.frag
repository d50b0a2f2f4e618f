// Naive traversal + intersection pass (the thesis' BasicAS on the GPU): every ray against
// every triangle texel, in texel order. Resume state: u_state0_in.NAIVE_NEXT, the next
// triangle texel (src/gpu/layout/naive.rs). One loop iteration is one triangle test.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"

EARLY_TESTS

uniform int u_tri_count;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    int k = (u_first != 0) ? 0 : IDX(texelFetch(u_state0_in, px, 0).NAIVE_NEXT);
    int it = 0;
    for (; it < u_iters && k < u_tri_count; ++it) {
        test_tri(r, k, b);
        ++k;
    }
    vec4 s = vec4(0.0);
    s.NAIVE_NEXT = IDXF(k);
    o_state0 = s;
    write_best(b, it, k >= u_tri_count);
}
