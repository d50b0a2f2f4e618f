// Naive traversal + intersection pass (the thesis' BasicAS on the GPU): every ray against
// every triangle texel, in texel order (the loop in traverse_naive.glsl). Resume state:
// u_state0_in.NAIVE_NEXT, the next triangle texel (src/gpu/layout/naive.rs). One loop
// iteration is one triangle test.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "traverse_naive.glsl"

EARLY_TESTS

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    NaiveState s = NaiveState(0);
    if (u_first == 0) {
        s.next = IDX(texelFetch(u_state0_in, px, 0).NAIVE_NEXT);
    }
    int it = naive_traverse(r, b, s, u_first != 0, u_iters);
    vec4 o = vec4(0.0);
    o.NAIVE_NEXT = IDXF(s.next);
    o_state0 = o;
    write_best(b, it, naive_done(s));
}
