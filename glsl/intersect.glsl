// The two intersection tests every structure shares, ported operation for operation from
// src/base/intersect.rs so that the GPU rounds as the CPU does:
// - moller_trumbore: Möller–Trumbore in the form of Thrane and Simonsen (Figure 3-2), no
//   epsilon: det == 0 is a miss, a hit needs u in [0, 1], v >= 0, u + v <= 1 and t > 0;
// - ray_box: Woo's slab test (Figure 4-1), an axis the ray does not move along tested by
//   the origin alone.
// Every intermediate is `precise` (where GLSL has it): no fused multiply-adds, no
// reassociation. Dot and cross products are spelled out in the CPU's order (glam's).
// The traversal passes call them as hit_triangle() and ray_box(): with WATERTIGHT defined
// (--intersect watertight) those are the watertight pair at the end of this file.
// ISECT_P qualifies the arithmetic of Möller–Trumbore and the slab tests: empty (the
// default float precision, highp), or `mediump` with --gpu-precision mediump, where the
// tests' inputs, intermediates and results are mediump and everything else (indices, the
// loop's state, the ray record) stays highp.

#ifndef ISECT_P
#define ISECT_P
#endif

ISECT_P float dot3(ISECT_P vec3 a, ISECT_P vec3 b) {
    precise ISECT_P float r = a.x * b.x + a.y * b.y + a.z * b.z;
    return r;
}

ISECT_P vec3 cross3(ISECT_P vec3 a, ISECT_P vec3 b) {
    precise ISECT_P vec3 r = vec3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
    return r;
}

// The distance t > 0 at which the ray crosses triangle (v0, v1, v2), or -1 for none.
float moller_trumbore(Ray r, ISECT_P vec3 v0, ISECT_P vec3 v1, ISECT_P vec3 v2) {
    precise ISECT_P vec3 e1 = v1 - v0;
    precise ISECT_P vec3 e2 = v2 - v0;
    precise ISECT_P vec3 p = cross3(r.d, e2);
    precise ISECT_P float det = dot3(e1, p);
    if (det == 0.0) {
        return -1.0;
    }
    precise ISECT_P float inv_det = RCP(det);
    precise ISECT_P vec3 s = r.o - v0;
    precise ISECT_P float u = dot3(s, p) * inv_det;
    if (!(u >= 0.0 && u <= 1.0)) {
        return -1.0;
    }
    precise ISECT_P vec3 q = cross3(s, e1);
    precise ISECT_P float v = dot3(r.d, q) * inv_det;
    precise ISECT_P float uv = u + v;
    if (v < 0.0 || uv > 1.0) {
        return -1.0;
    }
    precise ISECT_P float t = dot3(e2, q) * inv_det;
    return (t > 0.0) ? t : -1.0;
}

// Woo's slab test one axis at a time, each axis' exit distance multiplied by `widen` (1 for
// the thesis' test, WT_WIDEN for the watertight one): whether the ray meets box
// [bmin, bmax] within [t_min, t_max]; the interval is returned in t0, t1. Written so that
// a NaN fails the test (as pbrt-v4's; the thesis' test never meets one: its inputs and
// reciprocals are finite, and multiplying by 1 is exact).
bool slab_test(Ray r, ISECT_P vec3 bmin, ISECT_P vec3 bmax, float t_min, float t_max, float widen, out float t0, out float t1) {
    precise float a0 = t_min;
    precise float a1 = t_max;
    t0 = a0;
    t1 = a1;
    for (int a = 0; a < 3; ++a) {
        if (r.par[a]) {
            if (r.o[a] < bmin[a] || r.o[a] > bmax[a]) {
                return false;
            }
            continue;
        }
        precise ISECT_P float tn = (bmin[a] - r.o[a]) * r.inv[a];
        precise ISECT_P float tf = (bmax[a] - r.o[a]) * r.inv[a];
        if (tn > tf) {
            precise ISECT_P float x = tn;
            tn = tf;
            tf = x;
        }
        tf = tf * widen;
        if (tn > a0) {
            a0 = tn;
        }
        if (tf < a1) {
            a1 = tf;
        }
        if (!(a0 <= a1)) {
            return false;
        }
    }
    t0 = a0;
    t1 = a1;
    return true;
}

// Woo's slab test: whether the ray meets box [bmin, bmax] within [t_min, t_max]; the
// interval is returned in t0, t1.
bool ray_box(Ray r, vec3 bmin, vec3 bmax, float t_min, float t_max, out float t0, out float t1) {
    return slab_test(r, bmin, bmax, t_min, t_max, 1.0, t0, t1);
}

// Woo's slab test without branches, for the faster traversals (trace_bvh_ordered.frag):
// whether the ray meets box [bmin, bmax] within [0, t_max]. The same answer as ray_box for
// every ray the ray textures hold: the reciprocal is finite (0 on a parallel axis, which
// the origin decides), so no slab distance is NaN and min/max pick what ray_box's swaps
// and comparisons pick; the interval only shrinks, so one test at the end decides as the
// per-axis early exits do. A SIMD driver (llvmpipe) runs it without masking.
bool ray_box_hit(Ray r, ISECT_P vec3 bmin, ISECT_P vec3 bmax, float t_max) {
    precise ISECT_P vec3 tn = (bmin - r.o) * r.inv;
    precise ISECT_P vec3 tf = (bmax - r.o) * r.inv;
    vec3 lo = mix(min(tn, tf), vec3(-INF), r.par);
    vec3 hi = mix(max(tn, tf), vec3(INF), r.par);
    float a0 = max(0.0, max(lo.x, max(lo.y, lo.z)));
    float a1 = min(t_max, min(hi.x, min(hi.y, hi.z)));
    bool outside = any(bvec3(uvec3(r.par) & (uvec3(lessThan(r.o, bmin)) | uvec3(greaterThan(r.o, bmax)))));
    return a0 <= a1 && !outside;
}

// ---------------------------------------------------------------------------------------
// The watertight variant (`--intersect watertight`; the program compiler defines WATERTIGHT
// and the float32 constants GAMMA2, GAMMA3, GAMMA5 = gamma32(n) and WT_WIDEN = 1 + 2
// gamma32(3), bit for bit the CPU's). The traversal passes call hit_triangle() and
// ray_box(), which are Möller–Trumbore and Woo's slab test without WATERTIGHT (the shaders
// above, unchanged) and, with it:
// - hit_triangle = watertight(): the test of Woop, Benthin and Wald (JCGT 2013) with
//   pbrt-v4's conservative bound on t, src/base/intersect.rs `watertight`, operation for
//   operation. Quotients (the shear, 1 / det) are computed in float64 where the GPU has it
//   (HAVE_FP64; a float64 quotient of two float32 values rounded to float32 is the
//   correctly rounded float32 quotient the CPU computes), else in float32 (GLSL allows
//   2.5 ULP there). An edge function that rounds to exactly zero is recomputed in float64
//   as on the CPU, where the GPU has float64; without it the float32 zero stands (a ray
//   exactly through a vertex or along an edge may then decide differently from the CPU).
// - ray_box = ray_box_conservative(): each axis' exit distance widened by WT_WIDEN before
//   the interval is clipped (pbrt-v4 Bounds3::IntersectP).
// An axis the ray does not move along (r.par) is decided by the origin alone in both
// variants, as on the CPU: no reciprocal of zero is ever formed or used.

// D_POS(r, a): whether the ray moves towards +axis a, as the CPU's d[a] > 0 decides it (the
// ray textures' sign mask, in both variants: a GPU may flush a subnormal direction
// component to zero, and would then step the grid and pick kd children the other way).
#define D_POS(r, a) ((r).pos[a])

#ifdef WATERTIGHT

// a / b rounded once to float32, as the CPU divides.
float div32(float a, float b) {
#ifdef HAVE_FP64
    precise double q = double(a) / double(b);
    return float(q);
#else
    precise float q = DIV(a, b);
    return q;
#endif
}

bool finite32(float x) {
    return !isinf(x) && !isnan(x);
}

// The 2D edge function a.x b.y - a.y b.x of two sheared vertices, in float32.
float edge32(vec3 a, vec3 b) {
    precise float e = a.x * b.y - a.y * b.x;
    return e;
}

#ifdef HAVE_FP64
// The same in float64 (the products are exact), rounded once to float32.
float edge64(vec3 a, vec3 b) {
    precise double e = double(a.x) * double(b.y) - double(a.y) * double(b.x);
    return float(e);
}
#endif

// The distance t at which the ray crosses triangle (v0, v1, v2), or -1 for none.
// The CPU's first step, "a degenerate triangle is a miss", is left out: no structure packs
// one (Mesh::active holds the triangles with area), and its test (the squared length of
// the edge cross product > 0) would underflow on a GPU that flushes subnormals to zero,
// calling tiny triangles (edges of 1e-10) degenerate that the CPU tests.
float watertight(Ray r, vec3 v0, vec3 v1, vec3 v2) {
    vec3 ad = abs(r.d);
    int kz = (ad.x > ad.y) ? ((ad.x > ad.z) ? 0 : 2) : ((ad.y > ad.z) ? 1 : 2);
    int kx = (kz + 1) % 3;
    int ky = (kx + 1) % 3;
    float dz = r.d[kz];
    if (dz == 0.0 || !finite32(dz)) {
        return -1.0;
    }
    precise float sx = div32(-r.d[kx], dz);
    precise float sy = div32(-r.d[ky], dz);
    precise float sz = div32(1.0, dz);
    // Translated, permuted and sheared vertices (x, y, z).
    precise vec3 q0 = v0 - r.o;
    precise vec3 q1 = v1 - r.o;
    precise vec3 q2 = v2 - r.o;
    precise vec3 p0 = vec3(q0[kx] + sx * q0[kz], q0[ky] + sy * q0[kz], q0[kz]);
    precise vec3 p1 = vec3(q1[kx] + sx * q1[kz], q1[ky] + sy * q1[kz], q1[kz]);
    precise vec3 p2 = vec3(q2[kx] + sx * q2[kz], q2[ky] + sy * q2[kz], q2[kz]);
    precise float e0 = edge32(p1, p2);
    precise float e1 = edge32(p2, p0);
    precise float e2 = edge32(p0, p1);
#ifdef HAVE_FP64
    if (e0 == 0.0 || e1 == 0.0 || e2 == 0.0) {
        e0 = edge64(p1, p2);
        e1 = edge64(p2, p0);
        e2 = edge64(p0, p1);
    }
#endif
    if ((e0 < 0.0 || e1 < 0.0 || e2 < 0.0) && (e0 > 0.0 || e1 > 0.0 || e2 > 0.0)) {
        return -1.0;
    }
    precise float det = e0 + e1 + e2;
    if (det == 0.0 || !finite32(det)) {
        return -1.0;
    }
    precise float z0 = p0.z * sz;
    precise float z1 = p1.z * sz;
    precise float z2 = p2.z * sz;
    precise float t_scaled = e0 * z0 + e1 * z1 + e2 * z2;
    if ((det < 0.0 && t_scaled >= 0.0) || (det > 0.0 && t_scaled <= 0.0)) {
        return -1.0;
    }
    precise float inv_det = div32(1.0, det);
    precise float t = t_scaled * inv_det;
    // pbrt-v4's conservative bound on the error of t: a closer hit may lie behind the origin.
    precise float max_zt = max(max(abs(z0), abs(z1)), abs(z2));
    precise float delta_z = GAMMA3 * max_zt;
    precise float max_xt = max(max(abs(p0.x), abs(p1.x)), abs(p2.x));
    precise float max_yt = max(max(abs(p0.y), abs(p1.y)), abs(p2.y));
    precise float delta_x = GAMMA5 * (max_xt + max_zt);
    precise float delta_y = GAMMA5 * (max_yt + max_zt);
    precise float delta_e = 2.0 * (GAMMA2 * max_xt * max_yt + delta_y * max_xt + delta_x * max_yt);
    precise float max_e = max(max(abs(e0), abs(e1)), abs(e2));
    precise float delta_t = 3.0 * (GAMMA3 * max_e * max_zt + delta_e * max_zt + delta_z * max_e) * abs(inv_det);
    return (t > delta_t && finite32(t)) ? t : -1.0;
}

// pbrt-v4's conservative slab test: as ray_box above, each exit distance widened by WT_WIDEN.
bool ray_box_wt(Ray r, vec3 bmin, vec3 bmax, float t_min, float t_max, out float t0, out float t1) {
    return slab_test(r, bmin, bmax, t_min, t_max, WT_WIDEN, t0, t1);
}

// From here on (the traversal passes), the watertight pair.
#define hit_triangle watertight
#define ray_box ray_box_wt

#else

#define hit_triangle moller_trumbore

#endif
