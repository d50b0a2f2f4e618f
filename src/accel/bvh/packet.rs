//! Eight-ray packets through a [`Bvh`] for coherent primary rays (`--cpu-traversal packet`),
//! beside the thesis' one-ray traversal and giving the same answer ray for ray.
//!
//! A [`Packet`] holds eight rays from one origin (a pinhole camera's 4 x 2 pixels). The
//! packet walks the hierarchy as one: at an inner node both children's boxes are tested for
//! every lane still active (AVX2, eight lanes at once); a child is entered with the lanes
//! whose slab interval `[0, best t]` is not empty, the nearer child (by the smallest entry
//! distance of its lanes) first, the other pushed with its lanes and their entry distances;
//! a popped node keeps only the lanes whose entry is not beyond their own closest hit (the
//! scalar traversal's Figure 4-12 rule, per lane). A leaf's triangles are tested for the
//! active lanes with Möller–Trumbore.
//!
//! **Same answer.** Every floating-point operation a lane performs is the scalar code's, in
//! the same order and without fused multiply-adds: the slab distances
//! `(side - o) / d` as `(side - o) * (1 / d)`, the per-axis near and far sides picked by
//! the sign of the direction (here as the min and max of the two products, which is the
//! same value: the products are ordered as `1 / d` is signed, and no NaN arises), and
//! [`crate::base::intersect::moller_trumbore`]'s vector form, `s = o - v0` and `q = s x e1` being
//! shared by the eight lanes because the origin is. A lane's hit is the least
//! `(t, prim id)` ([`crate::base::geom::Hit::closer_than`]) over the triangles tested for it, as
//! in the scalar traversal; both test every triangle whose box the ray's slab interval up
//! to its closest hit reaches, so they agree (checked against the scalar traversal and the
//! naive caster in `tests/fast_cpu.rs`). Where a lane cannot take this path the whole packet
//! is cast ray by ray through [`Bvh::intersect`](crate::accel::Accel::intersect), the
//! thesis' own code: a direction component that is zero or subnormal (the slab test's
//! careful path), a hierarchy built for `--intersect watertight`, or a CPU without AVX2.
//!
//! **Work counters** are kept per lane as the scalar traversal keeps them: two box tests per
//! inner node and one test per triangle, counted for the lanes active there.

use super::Bvh;
use crate::accel::{Accel, Counters};
use crate::base::geom::{Hit, Ray, Vec3, MISS};
use crate::base::intersect::Intersect;
use std::mem::MaybeUninit;

/// Rays per packet.
pub const LANES: usize = 8;

/// Eight rays `o + t d[k]` from one origin, as arrays by component. Lanes whose bit is clear
/// in `valid` carry no ray (their results are misses with no work).
#[derive(Clone, Copy, Debug)]
pub struct Packet {
    pub o: Vec3,
    pub dx: [f32; LANES],
    pub dy: [f32; LANES],
    pub dz: [f32; LANES],
    pub valid: u8,
}

/// Per-lane results of a packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PacketHits {
    /// Closest distance, `inf` for a miss.
    pub t: [f32; LANES],
    /// Closest primitive id, [`MISS`] for a miss.
    pub prim: [u32; LANES],
    /// Box tests (two per inner node visited) and triangle tests, as the scalar counters.
    pub nodes: [u32; LANES],
    pub tri_tests: [u32; LANES],
}

impl Default for PacketHits {
    fn default() -> Self {
        PacketHits {
            t: [f32::INFINITY; LANES],
            prim: [MISS; LANES],
            nodes: [0; LANES],
            tri_tests: [0; LANES],
        }
    }
}

impl PacketHits {
    /// Lane `k`'s hit, if any.
    pub fn hit(&self, k: usize) -> Option<Hit> {
        (self.prim[k] != MISS).then_some(Hit {
            t: self.t[k],
            prim: self.prim[k],
        })
    }
}

/// A triangle as the packet test reads it: first vertex and the two edges from it (the
/// same `v1 - v0`, `v2 - v0` float32 subtractions Möller–Trumbore performs), and its id.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub(crate) struct PTri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    id: u32,
}

impl PTri {
    pub(crate) fn new(t: &crate::base::geom::Triangle, id: u32) -> PTri {
        PTri {
            v0: t.v[0],
            e1: t.v[1] - t.v[0],
            e2: t.v[2] - t.v[0],
            id,
        }
    }
}

/// A [`Bvh`] with its triangles laid out in leaf order for the packet traversal. The nodes
/// are the hierarchy's own (32 bytes each, depth-first); only the triangles are copied.
pub struct PacketBvh<'a> {
    bvh: &'a Bvh,
    tris: Vec<PTri>,
    /// Whether the packet path may run: Möller–Trumbore hierarchy and an AVX2 CPU.
    fast: bool,
}

impl<'a> PacketBvh<'a> {
    pub fn new(bvh: &'a Bvh) -> PacketBvh<'a> {
        let tris = bvh
            .prims
            .iter()
            .map(|&id| PTri::new(&bvh.tris[id as usize], id))
            .collect();
        PacketBvh {
            bvh,
            tris,
            fast: bvh.intersect == Intersect::Mt && avx2(),
        }
    }

    /// The hierarchy the packets walk.
    pub fn bvh(&self) -> &Bvh {
        self.bvh
    }

    /// Whether packets take the eight-lane path (false: every ray goes through the scalar
    /// traversal, with the same results).
    pub fn is_packet(&self) -> bool {
        self.fast
    }

    /// What casts the packets: `packet`, or why every ray goes through the scalar path.
    pub fn describe(&self) -> &'static str {
        describe(self.fast, self.bvh.intersect)
    }

    /// The closest hits of the packet's rays.
    pub fn intersect(&self, p: &Packet) -> PacketHits {
        #[cfg(target_arch = "x86_64")]
        if self.fast {
            // SAFETY: `fast` is only set when the CPU has AVX2.
            if let Some(h) = unsafe { self.trace_avx2(p) } {
                return h;
            }
        }
        self.intersect_scalar(p)
    }

    /// The packet cast ray by ray through the thesis' traversal.
    pub fn intersect_scalar(&self, p: &Packet) -> PacketHits {
        cast_scalar(self.bvh, p)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    /// `None` when a lane has a zero or subnormal direction component (`Ray::any_parallel`:
    /// the slab test's careful path), which the scalar traversal then casts.
    unsafe fn trace_avx2(&self, p: &Packet) -> Option<PacketHits> {
        use std::arch::x86_64::*;
        let nodes = &self.bvh.nodes;
        let mut out = PacketHits::default();
        if nodes.is_empty() || p.valid == 0 {
            return Some(out);
        }
        let o = p.o;
        let dx = _mm256_loadu_ps(p.dx.as_ptr());
        let dy = _mm256_loadu_ps(p.dy.as_ptr());
        let dz = _mm256_loadu_ps(p.dz.as_ptr());
        let one = _mm256_set1_ps(1.0);
        let (ix, iy, iz) = (
            _mm256_div_ps(one, dx),
            _mm256_div_ps(one, dy),
            _mm256_div_ps(one, dz),
        );
        let lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let valid = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
            _mm256_and_si256(_mm256_set1_epi32(p.valid as i32), lane_bits),
            lane_bits,
        ));
        let zero = _mm256_setzero_ps();
        let inf = _mm256_set1_ps(f32::INFINITY);
        if !regular(valid, [ix, iy, iz]) {
            return None;
        }
        let mut tb = inf;
        let mut pb = _mm256_set1_epi32(MISS as i32);
        let mut cn = _mm256_setzero_si256();
        let mut ct = _mm256_setzero_si256();

        // Slab test of one box for the active lanes: (lanes hit, entry distances).
        let slab = |b: &crate::base::geom::Aabb, act: __m256, tb: __m256| -> (__m256, __m256) {
            let ax = _mm256_mul_ps(_mm256_set1_ps(b.min.x - o.x), ix);
            let bx = _mm256_mul_ps(_mm256_set1_ps(b.max.x - o.x), ix);
            let ay = _mm256_mul_ps(_mm256_set1_ps(b.min.y - o.y), iy);
            let by = _mm256_mul_ps(_mm256_set1_ps(b.max.y - o.y), iy);
            let az = _mm256_mul_ps(_mm256_set1_ps(b.min.z - o.z), iz);
            let bz = _mm256_mul_ps(_mm256_set1_ps(b.max.z - o.z), iz);
            let t0 = _mm256_max_ps(
                _mm256_max_ps(
                    _mm256_max_ps(zero, _mm256_min_ps(ax, bx)),
                    _mm256_min_ps(ay, by),
                ),
                _mm256_min_ps(az, bz),
            );
            let t1 = _mm256_min_ps(
                _mm256_min_ps(
                    _mm256_min_ps(tb, _mm256_max_ps(ax, bx)),
                    _mm256_max_ps(ay, by),
                ),
                _mm256_max_ps(az, bz),
            );
            (_mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1), act), t0)
        };
        // The least entry distance over the lanes of `m`.
        let least = |t: __m256, m: __m256| -> f32 {
            let v = _mm256_blendv_ps(inf, t, m);
            let v = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
            let v = _mm_min_ps(v, _mm_movehl_ps(v, v));
            let v = _mm_min_ss(v, _mm_shuffle_ps::<1>(v, v));
            _mm_cvtss_f32(v)
        };

        let mut stack: PStack<Entry> = PStack::new();
        let mut i = 0usize;
        let mut act = valid;
        loop {
            let node = nodes.get_unchecked(i);
            if node.count == 0 {
                let (l, r) = (i + 1, node.index as usize);
                let two = _mm256_and_si256(_mm256_castps_si256(act), _mm256_set1_epi32(2));
                cn = _mm256_add_epi32(cn, two);
                let (hl, tl) = slab(&nodes.get_unchecked(l).bounds, act, tb);
                let (hr, tr) = slab(&nodes.get_unchecked(r).bounds, act, tb);
                let (ml, mr) = (_mm256_movemask_ps(hl), _mm256_movemask_ps(hr));
                match (ml != 0, mr != 0) {
                    (true, true) => {
                        let (near, nm, far, fm, ft) = if least(tr, hr) < least(tl, hl) {
                            (r, hr, l, hl, tl)
                        } else {
                            (l, hl, r, hr, tr)
                        };
                        let mut e = Entry {
                            node: far as u32,
                            mask: [0.0; LANES],
                            te: [0.0; LANES],
                        };
                        _mm256_storeu_ps(e.mask.as_mut_ptr(), fm);
                        _mm256_storeu_ps(e.te.as_mut_ptr(), ft);
                        stack.push(e);
                        i = near;
                        act = nm;
                        continue;
                    }
                    (true, false) => {
                        i = l;
                        act = hl;
                        continue;
                    }
                    (false, true) => {
                        i = r;
                        act = hr;
                        continue;
                    }
                    (false, false) => {}
                }
            } else {
                let first = node.index as usize;
                let ones = _mm256_and_si256(_mm256_castps_si256(act), _mm256_set1_epi32(1));
                for tri in self.tris.get_unchecked(first..first + node.count as usize) {
                    ct = _mm256_add_epi32(ct, ones);
                    (tb, pb) = mt8(o, tri, [dx, dy, dz], act, tb, pb);
                }
            }
            // Pop the next node with a lane whose entry is not beyond its closest hit.
            loop {
                match stack.pop() {
                    None => {
                        _mm256_storeu_ps(out.t.as_mut_ptr(), tb);
                        _mm256_storeu_si256(out.prim.as_mut_ptr() as *mut __m256i, pb);
                        _mm256_storeu_si256(out.nodes.as_mut_ptr() as *mut __m256i, cn);
                        _mm256_storeu_si256(out.tri_tests.as_mut_ptr() as *mut __m256i, ct);
                        return Some(out);
                    }
                    Some(e) => {
                        let m = _mm256_and_ps(
                            _mm256_loadu_ps(e.mask.as_ptr()),
                            _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_loadu_ps(e.te.as_ptr()), tb),
                        );
                        if _mm256_movemask_ps(m) != 0 {
                            i = e.node as usize;
                            act = m;
                            break;
                        }
                    }
                }
            }
        }
    }
}

/// Whether every lane of `valid` has finite reciprocal direction components, i.e. no
/// component that is zero or subnormal: `!Ray::new(o, d).any_parallel` for each.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn regular(
    valid: std::arch::x86_64::__m256,
    inv: [std::arch::x86_64::__m256; 3],
) -> bool {
    use std::arch::x86_64::*;
    let abs = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
    let inf = _mm256_set1_ps(f32::INFINITY);
    // |x| < inf is false for an infinite or NaN reciprocal.
    let fin = |v: __m256| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(v, abs), inf);
    let ok = _mm256_and_ps(_mm256_and_ps(fin(inv[0]), fin(inv[1])), fin(inv[2]));
    _mm256_movemask_ps(_mm256_andnot_ps(ok, valid)) == 0
}

/// Möller–Trumbore for the lanes of `act`, the operations of
/// [`crate::base::intersect::moller_trumbore`] lane by lane (`s = o - v0`, `q = s x e1` and
/// `e2 . q` shared, the origin being), keeping in `(tb, pb)` the least `(t, id)` per lane.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn mt8(
    o: Vec3,
    tri: &PTri,
    [dx, dy, dz]: [std::arch::x86_64::__m256; 3],
    act: std::arch::x86_64::__m256,
    mut tb: std::arch::x86_64::__m256,
    mut pb: std::arch::x86_64::__m256i,
) -> (std::arch::x86_64::__m256, std::arch::x86_64::__m256i) {
    use std::arch::x86_64::*;
    let one = _mm256_set1_ps(1.0);
    let zero = _mm256_setzero_ps();
    let sign = _mm256_set1_epi32(i32::MIN);
    // Möller–Trumbore, the operations of `moller_trumbore` lane by lane.
    let (e1, e2) = (tri.e1, tri.e2);
    let s = o - tri.v0;
    let q = s.cross(e1);
    let e2q = e2.dot(q);
    let s1 = |v: f32| _mm256_set1_ps(v);
    let mul = |a: __m256, b: __m256| _mm256_mul_ps(a, b);
    // p = d x e2
    let px = _mm256_sub_ps(mul(dy, s1(e2.z)), mul(s1(e2.y), dz));
    let py = _mm256_sub_ps(mul(dz, s1(e2.x)), mul(s1(e2.z), dx));
    let pz = _mm256_sub_ps(mul(dx, s1(e2.y)), mul(s1(e2.x), dy));
    // det = e1 . p
    let det = _mm256_add_ps(
        _mm256_add_ps(mul(s1(e1.x), px), mul(s1(e1.y), py)),
        mul(s1(e1.z), pz),
    );
    let inv_det = _mm256_div_ps(one, det);
    let u = mul(
        _mm256_add_ps(
            _mm256_add_ps(mul(s1(s.x), px), mul(s1(s.y), py)),
            mul(s1(s.z), pz),
        ),
        inv_det,
    );
    let v = mul(
        _mm256_add_ps(
            _mm256_add_ps(mul(dx, s1(q.x)), mul(dy, s1(q.y))),
            mul(dz, s1(q.z)),
        ),
        inv_det,
    );
    let t = mul(s1(e2q), inv_det);
    let mut hit = _mm256_and_ps(act, _mm256_cmp_ps::<_CMP_NEQ_UQ>(det, zero));
    hit = _mm256_and_ps(hit, _mm256_cmp_ps::<_CMP_GE_OQ>(u, zero));
    hit = _mm256_and_ps(hit, _mm256_cmp_ps::<_CMP_LE_OQ>(u, one));
    hit = _mm256_and_ps(hit, _mm256_cmp_ps::<_CMP_NLT_UQ>(v, zero));
    hit = _mm256_and_ps(hit, _mm256_cmp_ps::<_CMP_NGT_UQ>(_mm256_add_ps(u, v), one));
    hit = _mm256_and_ps(hit, _mm256_cmp_ps::<_CMP_GT_OQ>(t, zero));
    if _mm256_movemask_ps(hit) == 0 {
        return (tb, pb);
    }
    // closer_than: smaller t, or the same t and a smaller id (unsigned).
    let id = _mm256_set1_epi32(tri.id as i32);
    let id_less = _mm256_castsi256_ps(_mm256_cmpgt_epi32(
        _mm256_xor_si256(pb, sign),
        _mm256_xor_si256(id, sign),
    ));
    let closer = _mm256_or_ps(
        _mm256_cmp_ps::<_CMP_LT_OQ>(t, tb),
        _mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(t, tb), id_less),
    );
    let upd = _mm256_and_ps(hit, closer);
    tb = _mm256_blendv_ps(tb, t, upd);
    pb = _mm256_castps_si256(_mm256_blendv_ps(
        _mm256_castsi256_ps(pb),
        _mm256_castsi256_ps(id),
        upd,
    ));
    (tb, pb)
}

/// A stack of 64 entries that spills to the heap beyond; unlike `Stack` its slots are not
/// initialised when it is made (a packet's entries are large, and most packets push few).
pub(crate) struct PStack<T: Copy> {
    inline: [MaybeUninit<T>; 64],
    len: usize,
    spill: Vec<T>,
}

impl<T: Copy> PStack<T> {
    #[inline(always)]
    pub(crate) fn new() -> Self {
        PStack {
            inline: [const { MaybeUninit::uninit() }; 64],
            len: 0,
            spill: Vec::new(),
        }
    }
    #[inline(always)]
    pub(crate) fn push(&mut self, v: T) {
        if self.len < 64 {
            self.inline[self.len].write(v);
            self.len += 1;
        } else {
            self.spill.push(v);
        }
    }
    #[inline(always)]
    pub(crate) fn pop(&mut self) -> Option<T> {
        if let Some(v) = self.spill.pop() {
            return Some(v);
        }
        if self.len == 0 {
            return None;
        }
        self.len -= 1;
        // SAFETY: slots below `len` were written by `push`.
        Some(unsafe { self.inline[self.len].assume_init() })
    }
}

/// A pending node: its lanes (all-ones or zero per lane) and their entry distances.
#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    mask: [f32; LANES],
    te: [f32; LANES],
}

/// The packet's valid lanes cast one by one through `acc`'s scalar traversal (the path
/// every packet caster falls back to).
pub(crate) fn cast_scalar(acc: &impl Accel, p: &Packet) -> PacketHits {
    let mut out = PacketHits::default();
    for k in 0..LANES {
        if p.valid & (1 << k) == 0 {
            continue;
        }
        let mut c = Counters::default();
        let ray = Ray::new(p.o, Vec3::new(p.dx[k], p.dy[k], p.dz[k]));
        if let Some(h) = acc.intersect(&ray, &mut c) {
            out.t[k] = h.t;
            out.prim[k] = h.prim;
        }
        out.nodes[k] = c.nodes.min(u32::MAX as u64) as u32;
        out.tri_tests[k] = c.tri_tests.min(u32::MAX as u64) as u32;
    }
    out
}

/// What casts a packet caster's packets: `packet`, or why every ray goes through the
/// scalar path (`fast` is false).
pub(crate) fn describe(fast: bool, intersect: Intersect) -> &'static str {
    if fast {
        "packet"
    } else if intersect != Intersect::Mt {
        "scalar (packets need --intersect mt)"
    } else {
        "scalar (packets need AVX2)"
    }
}

/// Whether this CPU runs the eight-lane path.
pub fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{BuildParams, Method};
    use crate::scene::Mesh;

    fn soup(n: usize, seed: u64) -> Mesh {
        // A deterministic soup of small triangles in the unit cube, with some shared edges.
        let mut s = seed;
        let mut r = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        let mut tris = Vec::new();
        for _ in 0..n {
            let c = Vec3::new(r(), r(), r());
            let a = c + Vec3::new(r(), r(), r()) * 0.2 - 0.1;
            let b = c + Vec3::new(r(), r(), r()) * 0.2 - 0.1;
            tris.push(crate::base::geom::Triangle::new(c, a, b));
            if r() < 0.3 {
                tris.push(crate::base::geom::Triangle::new(
                    a,
                    b,
                    c + Vec3::splat(0.05),
                ));
            }
        }
        Mesh::new("soup", "test", tris).unwrap()
    }

    #[test]
    fn packets_equal_the_scalar_traversal() {
        for (seed, method) in [(1, Method::Faithful), (2, Method::Sah), (3, Method::Sah)] {
            let mesh = soup(300, seed);
            let bvh = Bvh::build_with(
                &mesh,
                &BuildParams {
                    method,
                    ..BuildParams::default()
                },
            );
            let pb = PacketBvh::new(&bvh);
            let o = Vec3::new(0.5, 0.4, 2.5);
            for k in 0..200 {
                let mut p = Packet {
                    o,
                    dx: [0.0; LANES],
                    dy: [0.0; LANES],
                    dz: [0.0; LANES],
                    valid: if k % 7 == 0 { 0b1011_0110 } else { 0xFF },
                };
                for l in 0..LANES {
                    let a = (k * 8 + l) as f32 * 0.013;
                    let d = Vec3::new(a.sin() * 0.3, (a * 1.7).cos() * 0.3, -1.0).normalize();
                    (p.dx[l], p.dy[l], p.dz[l]) = (d.x, d.y, d.z);
                }
                let got = pb.intersect(&p);
                let want = pb.intersect_scalar(&p);
                assert_eq!(got.t.map(f32::to_bits), want.t.map(f32::to_bits));
                assert_eq!(got.prim, want.prim, "packet {k}");
                for l in 0..LANES {
                    if p.valid & (1 << l) == 0 {
                        assert_eq!((got.nodes[l], got.tri_tests[l]), (0, 0));
                    }
                }
            }
        }
    }
}
