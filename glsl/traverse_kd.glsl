// The Kd-restart loop (section 4.2.3, Foley and Sugerman 2005) over the node texels of
// Figure 4-8, shared by the fragment pass (trace_kd.frag, resuming from the state of
// Figure 4-9) and the compute cast (compute_kd.comp). Layouts and the restart rule in
// src/gpu/layout/kd.rs, whose CPU decoder runs this same state machine. One loop iteration
// is one node visit or one triangle test.
// With WATERTIGHT (intersect.glsl; the rules are in src/gpu/layout/kd.rs): the box test
// is conservative, a split just beyond tMax (within the factor WT_WIDEN) sends the ray into
// both children, and a leaf's hit ends the ray up to tMax WT_WIDEN.

// The resume state (Figure 4-9): KD_TRAVERSE or the next triangle of the current leaf, the
// node (KD_FINISHED: done), and the segment [t_min, t_max] of the ray being traversed.
struct KdState {
    int flag;
    int node;
    float t_min;
    float t_max;
};

// As naive_traverse (traverse_naive.glsl): at most `budget` iterations from s (or the
// start), the iterations run.
int kd_traverse(Ray r, inout Best b, inout KdState s, bool start, int budget) {
    float t_enter, t_exit;
    bool inside = ray_box(r, u_kd_min, u_kd_max, 0.0, INF, t_enter, t_exit);
    if (!inside) {
        t_exit = 0.0;
    }
    int flag;
    int node;
    precise float t_min;
    precise float t_max;
    if (start) {
        flag = int(KD_TRAVERSE);
        node = inside ? 0 : int(KD_FINISHED);
        t_min = t_enter;
        t_max = t_exit;
    } else {
        flag = s.flag;
        node = s.node;
        t_min = s.t_min;
        t_max = s.t_max;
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
#ifdef WATERTIGHT
                    precise float t_beyond = t_max * WT_WIDEN;
#else
                    float t_beyond = t_max;
#endif
                    if (t_split > t_beyond || t_split <= 0.0) {
                        node = near;
                    } else if (t_split <= t_min) {
                        node = far;
                    } else {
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
            // End of a leaf: finish, or restart from the root past it.
#ifdef WATERTIGHT
            precise float t_accept = t_max * WT_WIDEN;
#else
            float t_accept = t_max;
#endif
            if ((b.prim >= 0 && b.t <= t_accept) || t_max >= t_exit) {
                node = int(KD_FINISHED);
            } else {
                t_min = t_max;
                t_max = t_exit;
                node = 0;
                flag = int(KD_TRAVERSE);
            }
        }
    }
    s.flag = flag;
    s.node = node;
    s.t_min = t_min;
    s.t_max = t_max;
    return it;
}

bool kd_done(KdState s) {
    return s.node < 0;
}
