// Probe (src/gpu/probe.rs): whether this context's float32 division, reciprocal, sqrt and
// normalize, and float64 division and sqrt, round as the CPU does, on a fixed set of hard
// cases. Built with the traversal passes' prelude, so DIV, RCP and NORMALIZE are the
// passes' own (perturbed by WATTCAST_GPU_PERTURB=1) and `precise` is what they get.
//
// Input u_cases (RGBA32UI, PROBE_CASES texels wide, one row per check, written by
// src/gpu/probe.rs `run`): texel (k, row) holds case k of the check numbered `row`
// (PROBE_F32_DIV ... PROBE_F64_SQRT, generated from probe::Op), as bit patterns:
//   float32 a / b:        (a, b, 0, 0)
//   float32 1 / x, sqrt:  (x, 0, 0, 0)
//   float32 normalize(v): (v.x, v.y, v.z, 0)
//   float64 a / b:        (a low word, a high word, b low word, b high word)
//   float64 sqrt(x):      (x low word, x high word, 0, 0)
// The operands come from a texture, so no compiler can fold them.
// Output o_bits (RGBA32UI, the same size): the result's bits, a float32 in .x (normalize:
// .xyz), a float64 as (low word, high word) in .xy, the rest 0. Integer targets keep every
// bit pattern (a float target may flush or canonicalise).

uniform highp usampler2D u_cases;

layout(location = 0) out highp uvec4 o_bits;

void main() {
    ivec2 px = ivec2(gl_FragCoord.xy);
    uvec4 c = texelFetch(u_cases, px, 0);
    vec3 v = uintBitsToFloat(c.xyz);
    uvec4 r = uvec4(0u);
    if (px.y == PROBE_F32_DIV) {
        precise float q = DIV(v.x, v.y);
        r.x = floatBitsToUint(q);
    } else if (px.y == PROBE_F32_RCP) {
        precise float q = RCP(v.x);
        r.x = floatBitsToUint(q);
    } else if (px.y == PROBE_F32_SQRT) {
        precise float q = sqrt(v.x);
        r.x = floatBitsToUint(q);
    } else if (px.y == PROBE_F32_NORMALIZE) {
        precise vec3 n = NORMALIZE(v);
        r.xyz = floatBitsToUint(n);
    }
#ifdef PROBE_FP64
    else if (px.y == PROBE_F64_DIV) {
        precise double q = packDouble2x32(c.xy) / packDouble2x32(c.zw);
        r.xy = unpackDouble2x32(q);
    } else if (px.y == PROBE_F64_SQRT) {
        precise double q = sqrt(packDouble2x32(c.xy));
        r.xy = unpackDouble2x32(q);
    }
#endif
    o_bits = r;
}
