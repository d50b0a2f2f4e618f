// The nearer-child-first BVH walk's loop, shared by the fragment pass
// (trace_bvh_ordered.frag) and the compute cast (compute_bvh_ordered.comp): the tree is
// threaded once per ray-direction octant (after Hachisuka's multiple-threaded BVH), each
// thread a Figure 4-13 texel sequence whose inner nodes list the child a ray of that octant
// meets first first; the ray walks the thread of its octant as Figure 4-14 walks the single
// one. Layout in src/gpu/layout/bvh_ordered.rs, whose CPU decoder runs this same state
// machine. Thread o (bit a set when the direction is negative along axis a) occupies texels
// o * u_bvh_count .. (o + 1) * u_bvh_count of u_bvh0..2. One loop iteration is one texel.

// BVH_LOAD(tex, buf, index): texel `index` of u_bvh<k> (tex) or of its shader storage buffer
// copy (buf, compute_bvh_ordered_buf.comp defines it so); the texture's by default.
#ifndef BVH_LOAD
#define BVH_LOAD(tex, buf, index) texelFetch(tex, tex_addr(index), 0)
#endif

// The resume state (Figure 4-15): the next texel within the thread (BVH_NEXT).
struct BvhOrderedState {
    int next;
};

// As naive_traverse (traverse_naive.glsl): at most `budget` iterations from s (or the
// start), the iterations run.
int bvh_ordered_traverse(Ray r, inout Best b, inout BvhOrderedState s, bool start, int budget) {
    // The octant's bits: AXIS_BITS[a] where d[a] < 0 (bvh_ordered::octant).
    ivec3 neg = ivec3(lessThan(r.d, vec3(0.0))) * AXIS_BITS;
    int octant = neg.x | neg.y | neg.z;
    int base = octant * u_bvh_count;
    int i = start ? 0 : s.next;
    int it = 0;
    for (; it < budget && i < u_bvh_count; ++it) {
        vec4 t1 = BVH_LOAD(u_bvh0, b_bvh0, base + i);
        vec4 t2 = BVH_LOAD(u_bvh1, b_bvh1, base + i);
        if (t1.BVH_FLAG == BVH_BOX) {
            float far = (b.prim >= 0) ? b.t : INF;
            if (ray_box_hit(r, t1.xyz, t2.xyz, far)) {
                i += 1;
            } else {
                i += IDX(t2.BVH_ESCAPE);
            }
        } else {
            vec4 t3 = BVH_LOAD(u_bvh2, b_bvh2, base + i);
            float t = hit_triangle(r, t1.xyz, t2.xyz, t3.xyz);
            if (t > 0.0) {
                keep_closer(b, t, IDX(t2.BVH_PRIM));
            }
            i += 1;
        }
    }
    s.next = i;
    return it;
}

bool bvh_ordered_done(BvhOrderedState s) {
    return s.next >= u_bvh_count;
}
