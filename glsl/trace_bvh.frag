// BVH traversal + intersection pass (section 4.3.3, Thrane and Simonsen 2005): the
// stackless depth-first walk of Figure 4-14 over the texel sequence of Figure 4-13 (layout
// in src/gpu/layout/bvh.rs). An inner node's box is tested over [0, closest hit so far]: a
// hit goes to the next texel, a miss adds the escape offset; a triangle texel is
// intersected. The ray is finished when the index reaches u_bvh_count. Resume state
// (Figure 4-15): u_state0_in.BVH_NEXT. One loop iteration is one texel.
// With WATERTIGHT (intersect.glsl) the box test is pbrt-v4's conservative one (exit distance
// widened by 1 + 2 gamma(3)) and the triangle test the watertight one.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"

EARLY_TESTS

uniform sampler2D u_bvh0;
uniform sampler2D u_bvh1;
uniform sampler2D u_bvh2;
uniform int u_bvh_count;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    int i = (u_first != 0) ? 0 : IDX(texelFetch(u_state0_in, px, 0).BVH_NEXT);
    int it = 0;
    for (; it < u_iters && i < u_bvh_count; ++it) {
        ivec2 a = tex_addr(i);
        vec4 t1 = texelFetch(u_bvh0, a, 0);
        vec4 t2 = texelFetch(u_bvh1, a, 0);
        if (t1.BVH_FLAG == BVH_BOX) {
            float t0, tx;
            float far = (b.prim >= 0) ? b.t : INF;
            if (ray_box(r, t1.xyz, t2.xyz, 0.0, far, t0, tx)) {
                i += 1;
            } else {
                i += IDX(t2.BVH_ESCAPE);
            }
        } else {
            vec4 t3 = texelFetch(u_bvh2, a, 0);
            float t = hit_triangle(r, t1.xyz, t2.xyz, t3.xyz);
            if (t > 0.0) {
                keep_closer(b, t, IDX(t2.BVH_PRIM));
            }
            i += 1;
        }
    }
    vec4 s = vec4(0.0);
    s.BVH_NEXT = IDXF(i);
    o_state0 = s;
    write_best(b, it, i >= u_bvh_count);
}
