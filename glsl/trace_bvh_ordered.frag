// BVH traversal + intersection pass, nearer child first and stackless, beside the thesis'
// escape-index walk (trace_bvh.frag): the tree is threaded once per ray-direction octant
// (after Hachisuka's multiple-threaded BVH), each thread a Figure 4-13 texel sequence
// whose inner nodes list the child a ray of that octant meets first first. The ray walks
// the thread of its octant as Figure 4-14 walks the single one. Layout in
// src/gpu/layout/bvh_ordered.rs, whose CPU decoder runs this same state machine.
//
// Thread o (bit a set when the direction is negative along axis a) occupies texels
// o * u_bvh_count .. (o + 1) * u_bvh_count of u_bvh0..2. Resume state (Figure 4-15):
// u_state0_in.BVH_NEXT, the next texel within the thread. One loop iteration is one texel.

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
    // The octant's bits: AXIS_BITS[a] where d[a] < 0 (bvh_ordered::octant).
    ivec3 neg = ivec3(lessThan(r.d, vec3(0.0))) * AXIS_BITS;
    int octant = neg.x | neg.y | neg.z;
    int base = octant * u_bvh_count;
    int i = (u_first != 0) ? 0 : IDX(texelFetch(u_state0_in, px, 0).BVH_NEXT);
    int it = 0;
    for (; it < u_iters && i < u_bvh_count; ++it) {
        ivec2 a = tex_addr(base + i);
        vec4 t1 = texelFetch(u_bvh0, a, 0);
        vec4 t2 = texelFetch(u_bvh1, a, 0);
        if (t1.BVH_FLAG == BVH_BOX) {
            float far = (b.prim >= 0) ? b.t : INF;
            if (ray_box_hit(r, t1.xyz, t2.xyz, far)) {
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
