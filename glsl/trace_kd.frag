// Kd-tree traversal + intersection pass (section 4.2.3): Kd-restart (Foley and Sugerman
// 2005), the loop of traverse_kd.glsl, resuming from the state of Figure 4-9 (layouts in
// src/gpu/layout/kd.rs). One loop iteration is one node visit or one triangle test.

#include "common.glsl"
#include "texfetch.glsl"
#include "intersect.glsl"
#include "tritex.glsl"
#include "kdtex.glsl"
#include "traverse_kd.glsl"

EARLY_TESTS

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    Ray r = load_ray(px);
    Best b = load_best(px);
    KdState s = KdState(0, 0, 0.0, 0.0);
    if (u_first == 0) {
        vec4 t = texelFetch(u_state0_in, px, 0);
        s.flag = IDX(t.KD_FLAG);
        s.node = IDX(t.KD_NODE);
        s.t_min = t.KD_TMIN;
        s.t_max = t.KD_TMAX;
    }
    int it = kd_traverse(r, b, s, u_first != 0, u_iters);
    vec4 o;
    o.KD_FLAG = IDXF(s.flag);
    o.KD_NODE = IDXF(s.node);
    o.KD_TMIN = s.t_min;
    o.KD_TMAX = s.t_max;
    o_state0 = o;
    write_best(b, it, s.node < 0);
}
