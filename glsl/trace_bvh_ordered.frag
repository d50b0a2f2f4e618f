// BVH traversal + intersection pass, nearer child first and stackless, beside the thesis'
// escape-index walk (trace_bvh.frag): the loop in traverse_bvh_ordered.glsl. Resume state
// (Figure 4-15): u_state0_in.BVH_NEXT, the next texel within the thread. One loop iteration
// is one texel.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "bvhtex.glsl"
#include "traverse_bvh_ordered.glsl"

EARLY_TESTS

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    BvhOrderedState s = BvhOrderedState(0);
    if (u_first == 0) {
        s.next = IDX(texelFetch(u_state0_in, px, 0).BVH_NEXT);
    }
    int it = bvh_ordered_traverse(r, b, s, u_first != 0, u_iters);
    vec4 o = vec4(0.0);
    o.BVH_NEXT = IDXF(s.next);
    o_state0 = o;
    write_best(b, it, bvh_ordered_done(s));
}
