// The BVH escape-index walk's loop (section 4.3.3, Thrane and Simonsen 2005; Figure 4-14
// over the texel sequence of Figure 4-13, layout in src/gpu/layout/bvh.rs), shared by the
// fragment pass (trace_bvh.frag) and the compute cast (compute_bvh.comp). An inner node's
// box is tested over [0, closest hit so far]: a hit goes to the next texel, a miss adds the
// escape offset; a triangle texel is intersected. The ray is finished when the index
// reaches u_bvh_count. One loop iteration is one texel.
// With WATERTIGHT (intersect.glsl) the box test is pbrt-v4's conservative one (exit distance
// widened by 1 + 2 gamma(3)) and the triangle test the watertight one.

// The resume state (Figure 4-15): the next texel (BVH_NEXT).
struct BvhState {
    int next;
};

// As naive_traverse (traverse_naive.glsl): at most `budget` iterations from s (or the
// start), the iterations run.
int bvh_traverse(Ray r, inout Best b, inout BvhState s, bool start, int budget) {
    int i = start ? 0 : s.next;
    int it = 0;
    for (; it < budget && i < u_bvh_count; ++it) {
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
    s.next = i;
    return it;
}

bool bvh_done(BvhState s) {
    return s.next >= u_bvh_count;
}
