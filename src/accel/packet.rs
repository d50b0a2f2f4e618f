//! What the two eight-ray packet traversals share (`--cpu-traversal packet`): the BVH's in
//! `bvh/packet.rs`, the Kd-tree's in `kdtree/packet.rs`.
//!
//! A [`Packet`] holds eight rays from one origin (a pinhole camera's 4 x 2 pixels);
//! [`PacketHits`] their per-lane answers and work counters. [`Packets`] is a structure with
//! its leaves' triangles laid out for the eight-lane Möller–Trumbore test ([`PTri`]); it
//! casts a packet through the structure's AVX2 traversal ([`PacketCast`]) where it can, and
//! otherwise ray by ray through the structure's own one-ray traversal (the thesis' code):
//! for a tree built for `--intersect watertight`, on a CPU without AVX2, or when the
//! traversal gives the packet up (a lane with a zero or subnormal direction component, and
//! for the Kd-tree an origin on a split plane the lanes cross in different directions).
//! Either way every lane's hit and work counters are its scalar ones (checked in
//! `tests/fast_cpu.rs`).
//!
//! The AVX2 pieces both traversals use are in [`simd`]: the lanes' directions and their
//! reciprocals, the slab test of one box, and the per-lane closest hit with its counters.

use crate::accel::bvh::Bvh;
use crate::accel::kdtree::KdTree;
use crate::accel::{Accel, Counters};
use crate::base::geom::{Hit, Ray, Triangle, Vec3, MISS};
use crate::base::intersect::Intersect;

/// Rays per packet.
pub const LANES: usize = 8;

/// Up to 64 rays `o + t d[k]` from one origin, as arrays by component: the eight-ray
/// [`Packet`] and the 64-ray tile ([`crate::accel::bvh::tile::Tile`]). Lanes whose bit is
/// clear in `valid` carry no ray (their results are misses with no work).
#[derive(Clone, Copy, Debug)]
pub struct Rays<const N: usize> {
    pub o: Vec3,
    pub dx: [f32; N],
    pub dy: [f32; N],
    pub dz: [f32; N],
    pub valid: u64,
}

/// Eight rays from one origin (4 x 2 pixels).
pub type Packet = Rays<LANES>;

impl<const N: usize> Rays<N> {
    const FITS: () = assert!(N <= 64, "one bit of `valid` per lane");

    /// Rays from `o`, none in it yet.
    pub fn empty(o: Vec3) -> Rays<N> {
        let () = Self::FITS;
        Rays {
            o,
            dx: [0.0; N],
            dy: [0.0; N],
            dz: [0.0; N],
            valid: 0,
        }
    }

    /// Put the ray of direction `d` in lane `l`.
    pub fn set(&mut self, l: usize, d: Vec3) {
        (self.dx[l], self.dy[l], self.dz[l]) = (d.x, d.y, d.z);
        self.valid |= 1 << l;
    }

    /// Whether lane `l` carries a ray.
    pub fn has(&self, l: usize) -> bool {
        self.valid & (1 << l) != 0
    }

    /// Lane `l`'s direction.
    pub fn dir(&self, l: usize) -> Vec3 {
        Vec3::new(self.dx[l], self.dy[l], self.dz[l])
    }
}

/// Per-lane results of [`Rays`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hits<const N: usize> {
    /// Closest distance, `inf` for a miss.
    pub t: [f32; N],
    /// Closest primitive id, [`MISS`] for a miss.
    pub prim: [u32; N],
    /// Box tests or nodes visited, and triangle tests, as the scalar counters.
    pub nodes: [u32; N],
    pub tri_tests: [u32; N],
}

/// The answers of a [`Packet`].
pub type PacketHits = Hits<LANES>;

impl<const N: usize> Default for Hits<N> {
    fn default() -> Self {
        Hits {
            t: [f32::INFINITY; N],
            prim: [MISS; N],
            nodes: [0; N],
            tri_tests: [0; N],
        }
    }
}

impl<const N: usize> Hits<N> {
    /// Lane `k`'s hit, if any.
    pub fn hit(&self, k: usize) -> Option<Hit> {
        (self.prim[k] != MISS).then_some(Hit {
            t: self.t[k],
            prim: self.prim[k],
        })
    }

    /// Lane `k`'s work as the scalar traversal counts it for one ray.
    pub fn counters(&self, k: usize) -> Counters {
        Counters {
            rays: 1,
            nodes: self.nodes[k] as u64,
            tri_tests: self.tri_tests[k] as u64,
        }
    }
}

/// A triangle as the packet test reads it: first vertex and the two edges from it (the
/// same `v1 - v0`, `v2 - v0` float32 subtractions Möller–Trumbore performs), and its id.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub struct PTri {
    v0: Vec3,
    e1: Vec3,
    e2: Vec3,
    id: u32,
}

impl PTri {
    fn new(t: &Triangle, id: u32) -> PTri {
        PTri {
            v0: t.v[0],
            e1: t.v[1] - t.v[0],
            e2: t.v[2] - t.v[0],
            id,
        }
    }
}

/// An AVX2 traversal: the packet's hits through a structure whose leaves' triangles are
/// laid out as given, or `None` where it gives the packet up. Unsafe: only on a CPU with
/// AVX2.
#[cfg(target_arch = "x86_64")]
pub type Trace<A> = unsafe fn(&A, &[PTri], &Packet) -> Option<PacketHits>;

/// A structure with an eight-lane traversal.
pub trait PacketCast: Accel + Sized {
    /// The primitive ids its leaves reference, leaf after leaf, and the triangles they name.
    fn leaf_refs(&self) -> (&[u32], &[Triangle]);
    /// Its AVX2 traversal.
    #[cfg(target_arch = "x86_64")]
    const TRACE: Trace<Self>;
}

impl PacketCast for Bvh {
    fn leaf_refs(&self) -> (&[u32], &[Triangle]) {
        (&self.prims, &self.tris)
    }
    #[cfg(target_arch = "x86_64")]
    const TRACE: Trace<Self> = crate::accel::bvh::packet::trace;
}

impl PacketCast for KdTree {
    fn leaf_refs(&self) -> (&[u32], &[Triangle]) {
        (&self.leaf_tris, &self.tris)
    }
    #[cfg(target_arch = "x86_64")]
    const TRACE: Trace<Self> = crate::accel::kdtree::packet::trace;
}

/// A [`Bvh`] with its triangles laid out in leaf order for the packet traversal
/// (`bvh/packet.rs`).
pub type PacketBvh<'a> = Packets<'a, Bvh>;

/// A [`KdTree`] with its leaves' triangle references laid out for the packet traversal
/// (`kdtree/packet.rs`).
pub type KdPackets<'a> = Packets<'a, KdTree>;

/// A structure with its leaves' triangle references laid out for the packet test. The
/// nodes are the structure's own; only the triangles are copied.
pub struct Packets<'a, A: PacketCast> {
    acc: &'a A,
    tris: Vec<PTri>,
    /// The structure's triangles' unit geometric normals by primitive id, for the frame's
    /// shading ([`crate::base::output::Rows::put_unit`]).
    normals: Vec<Vec3>,
    /// Whether the packet path may run: Möller–Trumbore structure and an AVX2 CPU.
    fast: bool,
}

impl<'a, A: PacketCast> Packets<'a, A> {
    pub fn new(acc: &'a A) -> Packets<'a, A> {
        let (ids, tris) = acc.leaf_refs();
        Packets {
            acc,
            tris: ids
                .iter()
                .map(|&id| PTri::new(&tris[id as usize], id))
                .collect(),
            normals: crate::base::output::unit_normals(tris),
            fast: acc.test() == Intersect::Mt && avx2(),
        }
    }

    /// The unit geometric normals of the structure's triangles, by primitive id.
    pub fn normals(&self) -> &[Vec3] {
        &self.normals
    }

    /// The structure the packets walk.
    pub fn structure(&self) -> &'a A {
        self.acc
    }

    /// Whether packets take the eight-lane path (false: every ray goes through the scalar
    /// traversal, with the same results).
    pub fn is_packet(&self) -> bool {
        self.fast
    }

    /// What casts the packets: `packet`, or why every ray goes through the scalar path.
    pub fn describe(&self) -> &'static str {
        if self.fast {
            "packet"
        } else if self.acc.test() != Intersect::Mt {
            "scalar (packets need --intersect mt)"
        } else {
            "scalar (packets need AVX2)"
        }
    }

    /// The closest hits of the packet's rays.
    pub fn intersect(&self, p: &Packet) -> PacketHits {
        #[cfg(target_arch = "x86_64")]
        if self.fast {
            // SAFETY: `fast` is only set when the CPU has AVX2.
            if let Some(h) = unsafe { (A::TRACE)(self.acc, &self.tris, p) } {
                return h;
            }
        }
        self.intersect_scalar(p)
    }

    /// The packet's valid lanes cast one by one through the structure's own traversal (the
    /// thesis' code).
    pub fn intersect_scalar(&self, p: &Packet) -> PacketHits {
        let mut out = PacketHits::default();
        for k in (0..LANES).filter(|&k| p.has(k)) {
            let mut c = Counters::default();
            if let Some(h) = self.acc.intersect(&Ray::new(p.o, p.dir(k)), &mut c) {
                out.t[k] = h.t;
                out.prim[k] = h.prim;
            }
            out.nodes[k] = c.nodes.min(u32::MAX as u64) as u32;
            out.tri_tests[k] = c.tri_tests.min(u32::MAX as u64) as u32;
        }
        out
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

/// The AVX2 steps both traversals take, lane by lane the scalar code's float operations in
/// the same order and without fused multiply-adds.
#[cfg(target_arch = "x86_64")]
pub(crate) mod simd {
    use super::{PTri, Packet, PacketHits};
    use crate::base::geom::{Aabb, Vec3, MISS};
    use std::arch::x86_64::*;

    /// The packet's lanes: origin, directions, reciprocal directions and the all-ones mask
    /// of the lanes that carry a ray.
    #[derive(Clone, Copy)]
    pub(crate) struct Lanes {
        pub o: Vec3,
        pub d: [__m256; 3],
        pub inv: [__m256; 3],
        pub valid: __m256,
    }

    impl Lanes {
        /// The packet's lanes, or `None` when a valid lane has a zero or subnormal direction
        /// component (the slab test's careful path, `Ray::any_parallel`).
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn load(p: &Packet) -> Option<Lanes> {
            let d = [
                _mm256_loadu_ps(p.dx.as_ptr()),
                _mm256_loadu_ps(p.dy.as_ptr()),
                _mm256_loadu_ps(p.dz.as_ptr()),
            ];
            let one = _mm256_set1_ps(1.0);
            let inv = [
                _mm256_div_ps(one, d[0]),
                _mm256_div_ps(one, d[1]),
                _mm256_div_ps(one, d[2]),
            ];
            let lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            let valid = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                _mm256_and_si256(_mm256_set1_epi32(p.valid as i32), lane_bits),
                lane_bits,
            ));
            regular(valid, inv).then_some(Lanes {
                o: p.o,
                d,
                inv,
                valid,
            })
        }

        /// The slab test of `b`, as `ray_box(ray, b, 0, t_max)` for each lane: the entry and
        /// exit distances `(t0, t1)`, the box hit where `t0 <= t1`. The per-axis near and
        /// far distances are the min and max of the two products, the values the scalar
        /// test picks by the direction's sign (no NaN arises: no lane is axis-parallel).
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn slab(&self, b: &Aabb, t_max: __m256) -> (__m256, __m256) {
            let (o, inv) = (self.o, self.inv);
            let axis = |lo: f32, hi: f32, o: f32, inv: __m256| {
                let a = _mm256_mul_ps(_mm256_set1_ps(lo - o), inv);
                let c = _mm256_mul_ps(_mm256_set1_ps(hi - o), inv);
                (_mm256_min_ps(a, c), _mm256_max_ps(a, c))
            };
            let (nx, fx) = axis(b.min.x, b.max.x, o.x, inv[0]);
            let (ny, fy) = axis(b.min.y, b.max.y, o.y, inv[1]);
            let (nz, fz) = axis(b.min.z, b.max.z, o.z, inv[2]);
            let t0 = _mm256_max_ps(
                _mm256_max_ps(_mm256_max_ps(_mm256_setzero_ps(), nx), ny),
                nz,
            );
            let t1 = _mm256_min_ps(_mm256_min_ps(_mm256_min_ps(t_max, fx), fy), fz);
            (t0, t1)
        }
    }

    /// Whether every lane of `valid` has finite reciprocal direction components, i.e. no
    /// component that is zero or subnormal: `!Ray::new(o, d).any_parallel` for each.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn regular(valid: __m256, inv: [__m256; 3]) -> bool {
        let abs = _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX));
        let inf = _mm256_set1_ps(f32::INFINITY);
        // |x| < inf is false for an infinite or NaN reciprocal.
        let fin = |v: __m256| _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_and_ps(v, abs), inf);
        let ok = _mm256_and_ps(_mm256_and_ps(fin(inv[0]), fin(inv[1])), fin(inv[2]));
        _mm256_movemask_ps(_mm256_andnot_ps(ok, valid)) == 0
    }

    /// Per lane: the closest hit so far, `(t, prim id)` with `inf` and [`MISS`] for none,
    /// and the work counters.
    pub(crate) struct Best {
        pub t: __m256,
        pub prim: __m256i,
        nodes: __m256i,
        tri_tests: __m256i,
    }

    impl Best {
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn new() -> Best {
            Best {
                t: _mm256_set1_ps(f32::INFINITY),
                prim: _mm256_set1_epi32(MISS as i32),
                nodes: _mm256_setzero_si256(),
                tri_tests: _mm256_setzero_si256(),
            }
        }

        /// Count `per_lane` node visits (or box tests) for the lanes of `act`.
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn visit(&mut self, act: __m256, per_lane: i32) {
            let n = _mm256_and_si256(_mm256_castps_si256(act), _mm256_set1_epi32(per_lane));
            self.nodes = _mm256_add_epi32(self.nodes, n);
        }

        /// Test a leaf's triangles for the lanes of `act`, counting one test per triangle.
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn leaf(&mut self, lanes: &Lanes, tris: &[PTri], act: __m256) {
            let ones = _mm256_and_si256(_mm256_castps_si256(act), _mm256_set1_epi32(1));
            for tri in tris {
                self.tri_tests = _mm256_add_epi32(self.tri_tests, ones);
                (self.t, self.prim) = mt8(lanes.o, tri, lanes.d, act, self.t, self.prim);
            }
        }

        /// The lanes of `m` that have a hit.
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn found(&self, m: __m256) -> __m256 {
            let miss = _mm256_cmpeq_epi32(self.prim, _mm256_set1_epi32(MISS as i32));
            _mm256_andnot_ps(_mm256_castsi256_ps(miss), m)
        }

        /// The answers, lane by lane.
        #[target_feature(enable = "avx2")]
        #[inline]
        pub(crate) unsafe fn hits(&self) -> PacketHits {
            let mut out = PacketHits::default();
            _mm256_storeu_ps(out.t.as_mut_ptr(), self.t);
            _mm256_storeu_si256(out.prim.as_mut_ptr() as *mut __m256i, self.prim);
            _mm256_storeu_si256(out.nodes.as_mut_ptr() as *mut __m256i, self.nodes);
            _mm256_storeu_si256(out.tri_tests.as_mut_ptr() as *mut __m256i, self.tri_tests);
            out
        }
    }

    /// Möller–Trumbore for the lanes of `act`, the operations of
    /// [`crate::base::intersect::moller_trumbore`] lane by lane (`s = o - v0`, `q = s x e1`
    /// and `e2 . q` shared, the origin being), keeping in `(tb, pb)` the least `(t, id)` per
    /// lane ([`crate::base::geom::Hit::closer_than`]).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn mt8(
        o: Vec3,
        tri: &PTri,
        [dx, dy, dz]: [__m256; 3],
        act: __m256,
        mut tb: __m256,
        mut pb: __m256i,
    ) -> (__m256, __m256i) {
        let one = _mm256_set1_ps(1.0);
        let zero = _mm256_setzero_ps();
        let sign = _mm256_set1_epi32(i32::MIN);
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
}
