// Kd-tree traversal + intersection pass with a short stack (Horn et al. 2007), beside the
// thesis' Kd-restart (trace_kd.frag): the loop of traverse_kd_shortstack.glsl.
// Resume state: u_state0_in = (KD_FLAG, KD_NODE, KD_TMIN, KD_TMAX) as Figure 4-9;
// u_state1_in = (KDS_NODE0, KDS_TMAX0, KDS_NODE1, KDS_TMAX1), the stack, top first, an
// empty entry's node KDS_EMPTY. One loop iteration is one node visit or one triangle test.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "kdtex.glsl"
#include "traverse_kd_shortstack.glsl"

EARLY_TESTS

layout(location = OUT_STATE1) out vec4 o_state1;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    KdStackState s = KdStackState(0, 0, 0.0, 0.0, 0, 0.0, 0, 0.0);
    if (u_first == 0) {
        vec4 t = texelFetch(u_state0_in, px, 0);
        s.flag = IDX(t.KD_FLAG);
        s.node = IDX(t.KD_NODE);
        s.t_min = t.KD_TMIN;
        s.t_max = t.KD_TMAX;
        vec4 k = texelFetch(u_state1_in, px, 0);
        s.n0 = IDX(k.KDS_NODE0);
        s.m0 = k.KDS_TMAX0;
        s.n1 = IDX(k.KDS_NODE1);
        s.m1 = k.KDS_TMAX1;
    }
    int it = kd_shortstack_traverse(r, b, s, u_first != 0, u_iters);
    vec4 o;
    o.KD_FLAG = IDXF(s.flag);
    o.KD_NODE = IDXF(s.node);
    o.KD_TMIN = s.t_min;
    o.KD_TMAX = s.t_max;
    o_state0 = o;
    vec4 k;
    k.KDS_NODE0 = IDXF(s.n0);
    k.KDS_TMAX0 = s.m0;
    k.KDS_NODE1 = IDXF(s.n1);
    k.KDS_TMAX1 = s.m1;
    o_state1 = k;
    write_best(b, it, s.node < 0);
}
