// What every traversal pass shares: the rays written by the ray generation pass, the
// closest hit so far, the first-pass flag and the loop limit, and the outputs of Figure 3-5
// (right): the result record every pass writes and the ping-ponged hit record.
//
// Ray textures (raygen.frag, one texel per pixel; or given rays written by
// GpuSession::trace_rays, src/gpu/layout/texels.rs ray_texels, one texel per ray):
//   u_ray_o   = (origin xyz, parallel mask: bit a set when axis a does not move)
//   u_ray_d   = (direction xyz, sign mask: bit a set when d[a] > 0 as the CPU sees it)
//   u_ray_inv = (1 / direction xyz, 0): 0 on a parallel axis, never infinity
// A parallel axis (|d| <= 2^-128, zeros of either sign included: the float32 reciprocal
// would overflow) is decided by the origin alone in every traversal pass, in both
// intersection variants, so no shader ever forms or uses a reciprocal of zero.
// Hit record (HIT_*; src/gpu/record.rs): (t, primitive id or HIT_NONE, loop iterations,
// HIT_FINISHED or HIT_ACTIVE). The generated prelude defines these, INF, the outputs'
// locations (OUT_*) and the masks' axis bits (AXIS_BITS, src/gpu/layout/texels.rs).
// Every integer a texel holds (indices, counts, primitive ids, also in the states and the
// hit record) is read with IDX(x) and written with IDXF(i): int(x) and float(i) in the
// thesis' coding, the biased bit pattern (floatBitsToUint) where the structure stores an
// index of 2^24 or more (INDEX_BITS; IndexCoding in src/gpu/layout/texels.rs).

#include "hit.glsl"
#include "rays.glsl"

uniform sampler2D u_hit_in;
uniform sampler2D u_state0_in;
uniform sampler2D u_state1_in;
// 1 on the first traversal pass: the state textures hold nothing yet.
uniform int u_first;
// --iters-per-pass: loop iterations per ray in one pass.
uniform int u_iters;

layout(location = OUT_RESULT) out vec4 o_result;
layout(location = OUT_HIT) out vec4 o_hit;
layout(location = OUT_STATE0) out vec4 o_state0;

Best load_best(ivec2 px) {
    Best b;
    if (u_first != 0) {
        b.t = INF;
        b.prim = int(HIT_NONE);
        b.cost = 0.0;
    } else {
        vec4 h = texelFetch(u_hit_in, px, 0);
        b.t = h.HIT_T;
        b.prim = IDX(h.HIT_PRIM);
        b.cost = h.HIT_COST;
    }
    return b;
}

// Write the hit record (ping-pong) and the result record (shared) after `iters` iterations.
void write_best(Best b, int iters, bool done) {
    vec4 h;
    h.HIT_T = b.t;
    h.HIT_PRIM = IDXF(b.prim);
    h.HIT_COST = b.cost + float(iters);
    h.HIT_DONE = done ? HIT_FINISHED : HIT_ACTIVE;
    o_hit = h;
    o_result = h;
}
