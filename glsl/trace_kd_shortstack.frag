// Kd-tree traversal + intersection pass with a short stack (Horn et al. 2007), beside the
// thesis' Kd-restart (trace_kd.frag): the far child of a split segment is pushed with the
// segment's end, popped after a leaf without a close enough hit; an empty stack restarts
// from the root as Kd-restart does. Node texels as Figure 4-8; state and the rules in
// src/gpu/layout/kd_shortstack.rs, whose CPU decoder runs this same state machine.
// One loop iteration is one node visit or one triangle test.
//
// Resume state: u_state0_in = (KD_FLAG, KD_NODE, KD_TMIN, KD_TMAX) as Figure 4-9;
// u_state1_in = (KDS_NODE0, KDS_TMAX0, KDS_NODE1, KDS_TMAX1), the stack, top first, an
// empty entry's node KDS_EMPTY.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"

EARLY_TESTS

layout(location = OUT_STATE1) out vec4 o_state1;

uniform sampler2D u_kd_nodes;
uniform vec3 u_kd_min;
uniform vec3 u_kd_max;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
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
    if (u_first != 0) {
        flag = int(KD_TRAVERSE);
        node = inside ? 0 : int(KD_FINISHED);
        t_min = t_enter;
        t_max = t_exit;
        n0 = int(KDS_EMPTY);
        n1 = int(KDS_EMPTY);
        m0 = 0.0;
        m1 = 0.0;
    } else {
        vec4 s = texelFetch(u_state0_in, px, 0);
        flag = IDX(s.KD_FLAG);
        node = IDX(s.KD_NODE);
        t_min = s.KD_TMIN;
        t_max = s.KD_TMAX;
        vec4 k = texelFetch(u_state1_in, px, 0);
        n0 = IDX(k.KDS_NODE0);
        m0 = k.KDS_TMAX0;
        n1 = IDX(k.KDS_NODE1);
        m1 = k.KDS_TMAX1;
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
    for (; it < u_iters && node >= 0; ++it) {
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
    vec4 s;
    s.KD_FLAG = IDXF(flag);
    s.KD_NODE = IDXF(node);
    s.KD_TMIN = t_min;
    s.KD_TMAX = t_max;
    o_state0 = s;
    vec4 k;
    k.KDS_NODE0 = IDXF(n0);
    k.KDS_TMAX0 = m0;
    k.KDS_NODE1 = IDXF(n1);
    k.KDS_TMAX1 = m1;
    o_state1 = k;
    write_best(b, it, node < 0);
}
