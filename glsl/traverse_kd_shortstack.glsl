// The short-stack Kd-tree loop (Horn et al. 2007), beside the thesis' Kd-restart
// (traverse_kd.glsl), shared by the fragment pass (trace_kd_shortstack.frag) and the
// compute cast (compute_kd_shortstack.comp): the far child of a split segment is pushed
// with the segment's end, popped after a leaf without a close enough hit; an empty stack
// restarts from the root as Kd-restart does. Node texels as Figure 4-8; state and the rules
// in src/gpu/layout/kd_shortstack.rs, whose CPU decoder runs this same state machine.
// One loop iteration is one node visit or one triangle test.

// The resume state: Kd-restart's (KdState in traverse_kd.glsl, Figure 4-9), and the
// stack, top first (n0, m0), (n1, m1): a far child and its segment's end, an empty entry's
// node KDS_EMPTY (src/gpu/layout/kd_shortstack.rs).
struct KdStackState {
    int flag;
    int node;
    float t_min;
    float t_max;
    int n0;
    float m0;
    int n1;
    float m1;
};

// As naive_traverse (traverse_naive.glsl): at most `budget` iterations from s (or the
// start), the iterations run.
int kd_shortstack_traverse(Ray r, inout Best b, inout KdStackState s, bool start, int budget) {
    float t_enter, t_exit;
    bool inside = ray_box(r, u_kd_min, u_kd_max, 0.0, INF, t_enter, t_exit);
    if (!inside) {
        t_exit = 0.0;
    }
    int flag;
    int node;
    precise float t_min;
    precise float t_max;
    int n0, n1;
    float m0, m1;
    if (start) {
        flag = int(KD_TRAVERSE);
        node = inside ? 0 : int(KD_FINISHED);
        t_min = t_enter;
        t_max = t_exit;
        n0 = int(KDS_EMPTY);
        n1 = int(KDS_EMPTY);
        m0 = 0.0;
        m1 = 0.0;
    } else {
        flag = s.flag;
        node = s.node;
        t_min = s.t_min;
        t_max = s.t_max;
        n0 = s.n0;
        m0 = s.m0;
        n1 = s.n1;
        m1 = s.m1;
    }
    // The current leaf's triangles, when resuming inside a leaf.
    int first = 0;
    int count = 0;
    if (node >= 0 && flag >= 0) {
        vec4 n = fetch(u_kd_nodes, node);
        first = IDX(n.KD_INDEX);
        count = IDX(n.KD_TYPE);
    }
    int it = 0;
    for (; it < budget && node >= 0; ++it) {
        bool leaf_done = false;
        if (flag < 0) {
            // Visit a node.
            vec4 n = fetch(u_kd_nodes, node);
            int ty = IDX(n.KD_TYPE);
            if (ty < 0) {
                int a = KD_AXIS_OF(ty);
                float split = n.KD_SPLIT;
                int left = IDX(n.KD_INDEX);
                float o = r.o[a];
                bool below = o < split || (o == split && !D_POS(r, a));
                int near = below ? left : left + 1;
                int far = below ? left + 1 : left;
                if (r.par[a]) {
                    node = near;
                } else {
                    precise float t_split = (split - o) * r.inv[a];
                    if (t_split > t_max || t_split <= 0.0) {
                        node = near;
                    } else if (t_split <= t_min) {
                        node = far;
                    } else {
                        // Push the far child (the bottom entry falls off).
                        n1 = n0;
                        m1 = m0;
                        n0 = far;
                        m0 = t_max;
                        node = near;
                        t_max = t_split;
                    }
                }
            } else {
                first = IDX(n.KD_INDEX);
                count = ty;
                flag = 0;
                leaf_done = count == 0;
            }
        } else {
            // Test the leaf's next triangle.
            test_tri(r, first + flag, b);
            flag += 1;
            leaf_done = flag >= count;
        }
        if (leaf_done) {
            // End of a leaf: finish, pop, or restart past it.
            flag = int(KD_TRAVERSE);
            if ((b.prim >= 0 && b.t <= t_max) || t_max >= t_exit) {
                node = int(KD_FINISHED);
            } else if (n0 >= 0) {
                t_min = t_max;
                node = n0;
                t_max = m0;
                n0 = n1;
                m0 = m1;
                n1 = int(KDS_EMPTY);
            } else {
                t_min = t_max;
                t_max = t_exit;
                node = 0;
            }
        }
    }
    s.flag = flag;
    s.node = node;
    s.t_min = t_min;
    s.t_max = t_max;
    s.n0 = n0;
    s.m0 = m0;
    s.n1 = n1;
    s.m1 = m1;
    return it;
}

bool kd_shortstack_done(KdStackState s) {
    return s.node < 0;
}
