// The naive traversal's loop (the thesis' BasicAS on the GPU), shared by the fragment pass
// (trace_naive.frag, at most --iters-per-pass iterations, state in a texture) and the compute
// cast (compute_naive.comp, to the end): every ray against every triangle texel, in texel
// order. One loop iteration is one triangle test.

uniform int u_tri_count;

// The resume state: the next triangle texel (NAIVE_NEXT, src/gpu/layout/naive.rs).
struct NaiveState {
    int next;
};

// Run at most `budget` iterations for ray r from state s (ignored when `start`: the ray
// starts), keeping the closest hit in b: the iterations run; s is where to resume.
int naive_traverse(Ray r, inout Best b, inout NaiveState s, bool start, int budget) {
    int k = start ? 0 : s.next;
    int it = 0;
    for (; it < budget && k < u_tri_count; ++it) {
        test_tri(r, k, b);
        ++k;
    }
    s.next = k;
    return it;
}

bool naive_done(NaiveState s) {
    return s.next >= u_tri_count;
}
