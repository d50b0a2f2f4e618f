//! Tiles of 8 x 8 camera rays through a [`Bvh`] (`--cpu-traversal tile`), beside the
//! thesis' one-ray traversal and the eight-ray packets, giving the same hit ray for ray.
//!
//! **Traversal.** The 64 rays of a tile walk the hierarchy together (large packets after
//! Reshetov et al. 2005, Wald et al. 2007 and Overbeck et al. 2008), with a lane mask of 64
//! bits. At an inner node each child's box is first tested for the whole tile with interval
//! arithmetic: the tile's range of reciprocal directions per axis bounds every lane's slab
//! distances, and the tile's least and greatest closest hit bound the lanes' `t_max`. That
//! test answers *no lane hits* (the child is culled), *every active lane hits* (it is
//! entered with the same mask, no lane tested), or *some*: then the active lanes are tested
//! one SIMD vector at a time (16 lanes with AVX-512, 8 with AVX2 or portable Rust),
//! vectors without an active lane skipped. Both children hit: the nearer by the tile's
//! least entry distance is entered, the other pushed with its lanes; a popped node keeps
//! the lanes whose entry distance is not beyond their own closest hit (the same
//! three-answer test first). A leaf's triangles are tested with Möller–Trumbore for the
//! active lanes, vector by vector.
//!
//! **Same answer.** A lane is active at a node exactly when the scalar traversal's rules
//! let the ray there: each box on the way passed the lane's own slab test with its closest
//! hit at that time, and a popped node's entry is not beyond it. The interval test never
//! changes that decision, only skips computing it: the lanes share the origin, so per axis
//! a lane's slab distance is `round((side - o) * inv)` with the same `side - o` for all
//! lanes, and a rounded product is monotone in `inv`; the products at the tile's least and
//! greatest `inv` bound every lane's float distance exactly (not merely up to rounding), and
//! the mins and maxes that follow are exact. Every lane operation is the scalar code's in
//! the same order without fused multiply-adds (the slab distances and
//! [`crate::base::intersect::moller_trumbore`] as in `bvh/packet.rs`), and the closest hit
//! is the least `(t, prim id)` ([`crate::base::geom::Hit::closer_than`]). A lane with a
//! zero or subnormal direction component is cast by [`Bvh::intersect`](Accel::intersect)
//! (the slab test's careful path), as is every ray of a hierarchy built for
//! `--intersect watertight` (tiles need Möller–Trumbore). Lanes without a ray take a copy
//! of a cast lane's direction, so that they change no bound, and their results are dropped.
//!
//! **Work counters** per lane as the scalar traversal counts them: two box tests per inner
//! node and one test per triangle, for the lanes active there.

use crate::accel::bvh::{Bvh, BvhNode};
use crate::accel::packet::{Hits, Rays};
#[cfg(target_arch = "x86_64")]
use crate::accel::simd::{Avx2, Avx512};
use crate::accel::simd::{Plain, Simd};
use crate::accel::stack::Stack;
use crate::accel::{Accel, Counters};
use crate::base::geom::{Aabb, Hit, Ray, Triangle, Vec3, MISS};
use crate::base::intersect::Intersect;

/// Pixels per tile side.
pub const SIDE: usize = 8;
/// Rays per tile: lane `SIDE * r + c` is the ray of row `r`, column `c`.
pub const RAYS: usize = SIDE * SIDE;

/// Up to 64 rays from one origin; lane `SIDE * r + c` is the ray of row `r`, column `c`.
pub type Tile = Rays<RAYS>;

/// Per-lane results of a tile.
pub type TileHits = Hits<RAYS>;

impl Hits<RAYS> {
    fn put(&mut self, k: usize, hit: Option<Hit>, c: &Counters) {
        if let Some(h) = hit {
            (self.t[k], self.prim[k]) = (h.t, h.prim);
        }
        self.nodes[k] = c.nodes.min(u32::MAX as u64) as u32;
        self.tri_tests[k] = c.tri_tests.min(u32::MAX as u64) as u32;
    }
}

/// Which lanes cast the tiles: chosen at run time from the CPU ([`Lanes::detect`]), or
/// named (tests and benchmarks; a set the CPU lacks falls back to [`Lanes::Plain`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Lanes {
    /// 16 lanes of AVX-512.
    Avx512,
    /// 8 lanes of AVX2.
    Avx2,
    /// 8 lanes of portable Rust.
    Plain,
}

impl Lanes {
    /// The widest set this CPU runs.
    pub fn detect() -> Lanes {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Lanes::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Lanes::Avx2;
            }
        }
        Lanes::Plain
    }

    /// `self` if this CPU runs it, else [`Lanes::Plain`].
    pub(super) fn supported(self) -> Lanes {
        #[cfg(target_arch = "x86_64")]
        {
            let ok = match self {
                Lanes::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
                Lanes::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
                Lanes::Plain => true,
            };
            if ok {
                return self;
            }
        }
        Lanes::Plain
    }
}

/// A triangle as the lanes read it: first vertex, the two edges from it (Möller–Trumbore's
/// own `v1 - v0`, `v2 - v0`) and its id.
#[derive(Clone, Copy, Debug)]
pub(super) struct TTri {
    pub(super) v0: Vec3,
    pub(super) e1: Vec3,
    pub(super) e2: Vec3,
    pub(super) id: u32,
}

impl TTri {
    pub(super) fn new(t: &Triangle, id: u32) -> TTri {
        TTri {
            v0: t.v[0],
            e1: t.v[1] - t.v[0],
            e2: t.v[2] - t.v[0],
            id,
        }
    }
}

/// A [`Bvh`] with its triangles laid out in leaf order for the tile traversal; the nodes
/// are the hierarchy's own.
pub struct TileBvh<'a> {
    bvh: &'a Bvh,
    tris: Vec<TTri>,
    /// The lanes tiles take, or `None`: every ray through the scalar traversal (a
    /// watertight hierarchy).
    lanes: Option<Lanes>,
}

impl<'a> TileBvh<'a> {
    /// Tiles on the widest lanes this CPU has.
    pub fn new(bvh: &'a Bvh) -> TileBvh<'a> {
        Self::with_lanes(bvh, Lanes::detect())
    }

    /// Tiles on `lanes` (or [`Lanes::Plain`] where the CPU lacks them).
    pub fn with_lanes(bvh: &'a Bvh, lanes: Lanes) -> TileBvh<'a> {
        TileBvh {
            bvh,
            tris: bvh
                .prims
                .iter()
                .map(|&id| TTri::new(&bvh.tris[id as usize], id))
                .collect(),
            lanes: (bvh.intersect == Intersect::Mt).then(|| lanes.supported()),
        }
    }

    /// The hierarchy the tiles walk.
    pub fn structure(&self) -> &'a Bvh {
        self.bvh
    }

    /// The lanes the tiles take; `None` when every ray goes through the scalar traversal.
    pub fn lanes(&self) -> Option<Lanes> {
        self.lanes
    }

    /// What casts the tiles.
    pub fn describe(&self) -> &'static str {
        match self.lanes {
            Some(Lanes::Avx512) => "tile (8x8, AVX-512)",
            Some(Lanes::Avx2) => "tile (8x8, AVX2)",
            Some(Lanes::Plain) => "tile (8x8, portable)",
            None => "scalar (tiles need --intersect mt)",
        }
    }

    /// The closest hits of the tile's rays.
    pub fn intersect(&self, tile: &Tile) -> TileHits {
        let Some(lanes) = self.lanes else {
            return self.intersect_scalar(tile);
        };
        let mut out = TileHits::default();
        let (mut st, cast) = State::new(tile);
        if cast != 0 && !self.bvh.nodes.is_empty() {
            let (nodes, tris) = (&self.bvh.nodes[..], &self.tris[..]);
            match lanes {
                // SAFETY: `lanes` is only AVX-512 or AVX2 where the CPU has it
                // (`Lanes::supported`).
                #[cfg(target_arch = "x86_64")]
                Lanes::Avx512 => unsafe { trace_avx512(nodes, tris, &mut st) },
                #[cfg(target_arch = "x86_64")]
                Lanes::Avx2 => unsafe { trace_avx2(nodes, tris, &mut st) },
                _ => trace_plain(nodes, tris, &mut st),
            }
        }
        for k in 0..RAYS {
            if cast & (1 << k) != 0 {
                (out.t[k], out.prim[k]) = (st.t.0[k], st.prim.0[k]);
                (out.nodes[k], out.tri_tests[k]) = (st.nodes.0[k], st.tris.0[k]);
            } else if tile.has(k) {
                // Not cast (a zero or subnormal direction component), or an empty tree.
                let mut c = Counters::default();
                let hit = self.bvh.intersect(&Ray::new(tile.o, tile.dir(k)), &mut c);
                out.put(k, hit, &c);
            }
        }
        out
    }

    /// The tile's valid lanes cast one by one through the hierarchy's own traversal.
    pub fn intersect_scalar(&self, tile: &Tile) -> TileHits {
        let mut out = TileHits::default();
        for k in (0..RAYS).filter(|&k| tile.has(k)) {
            let mut c = Counters::default();
            let hit = self.bvh.intersect(&Ray::new(tile.o, tile.dir(k)), &mut c);
            out.put(k, hit, &c);
        }
        out
    }
}

/// 64 lanes of one kind, aligned for vector loads.
#[repr(C, align(64))]
#[derive(Clone, Copy)]
struct A64<T>([T; RAYS]);

/// The tile while it is cast: the lanes' directions, reciprocals, closest hits and work,
/// the range of the reciprocals per axis and of the closest hits over the lanes.
struct State {
    o: Vec3,
    d: [A64<f32>; 3],
    inv: [A64<f32>; 3],
    t: A64<f32>,
    prim: A64<u32>,
    nodes: A64<u32>,
    tris: A64<u32>,
    inv_lo: [f32; 3],
    inv_hi: [f32; 3],
    /// The least and greatest closest hit over the lanes.
    t_lo: f32,
    t_hi: f32,
}

/// What the interval test says of a box for the active lanes.
enum Class {
    None,
    All,
    Some,
}

impl State {
    /// The tile's cast lanes (valid, and every direction component's reciprocal finite)
    /// and their state; the other lanes copy the first cast lane.
    fn new(tile: &Tile) -> (State, u64) {
        let mut st = State {
            o: tile.o,
            d: [A64([0.0; RAYS]); 3],
            inv: [A64([0.0; RAYS]); 3],
            t: A64([f32::INFINITY; RAYS]),
            prim: A64([MISS; RAYS]),
            nodes: A64([0; RAYS]),
            tris: A64([0; RAYS]),
            inv_lo: [f32::INFINITY; 3],
            inv_hi: [f32::NEG_INFINITY; 3],
            t_lo: f32::INFINITY,
            t_hi: f32::INFINITY,
        };
        let mut cast = 0u64;
        let mut first = None;
        for k in (0..RAYS).filter(|&k| tile.has(k)) {
            let d = [tile.dx[k], tile.dy[k], tile.dz[k]];
            let inv = d.map(|x| 1.0 / x);
            if inv.iter().all(|x| x.is_finite()) {
                cast |= 1 << k;
                first.get_or_insert((d, inv));
                for a in 0..3 {
                    (st.d[a].0[k], st.inv[a].0[k]) = (d[a], inv[a]);
                    st.inv_lo[a] = st.inv_lo[a].min(inv[a]);
                    st.inv_hi[a] = st.inv_hi[a].max(inv[a]);
                }
            }
        }
        if let Some((d, inv)) = first {
            for k in (0..RAYS).filter(|&k| cast & (1 << k) == 0) {
                for a in 0..3 {
                    (st.d[a].0[k], st.inv[a].0[k]) = (d[a], inv[a]);
                }
            }
        }
        (st, cast)
    }

    /// Bounds over the lanes of `b`'s slab distances: `(entry lo, entry hi, exit lo,
    /// exit hi)`, the entry clipped below by 0 and the exit not yet by the closest hits.
    #[inline(always)]
    fn bounds(&self, b: &Aabb) -> (f32, f32, f32, f32) {
        let (mut n_lo, mut n_hi) = (0f32, 0f32);
        let (mut f_lo, mut f_hi) = (f32::INFINITY, f32::INFINITY);
        for a in 0..3 {
            let (c0, c1) = (b.min[a] - self.o[a], b.max[a] - self.o[a]);
            let (lo, hi) = (self.inv_lo[a], self.inv_hi[a]);
            // A rounded product is monotone in `inv`: these bound each side's distances.
            let (p, q) = (c0 * lo, c0 * hi);
            let (r, s) = (c1 * lo, c1 * hi);
            let (s0_lo, s0_hi) = (p.min(q), p.max(q));
            let (s1_lo, s1_hi) = (r.min(s), r.max(s));
            // A lane's near side is the min of its two distances, the far side the max.
            n_lo = n_lo.max(s0_lo.min(s1_lo));
            n_hi = n_hi.max(s0_hi.min(s1_hi));
            f_lo = f_lo.min(s0_lo.max(s1_lo));
            f_hi = f_hi.min(s0_hi.max(s1_hi));
        }
        (n_lo, n_hi, f_lo, f_hi)
    }

    /// The interval test of `b` against the lanes' slab intervals `[0, t]`, and the least
    /// entry distance over the lanes.
    #[inline(always)]
    fn classify(&self, b: &Aabb) -> (Class, f32) {
        let (n_lo, n_hi, f_lo, f_hi) = self.bounds(b);
        let class = if n_lo > f_hi.min(self.t_hi) {
            Class::None
        } else if n_hi <= f_lo.min(self.t_lo) {
            Class::All
        } else {
            Class::Some
        };
        (class, n_lo)
    }

    /// The interval test of a popped node's entry distance against the lanes' closest hits.
    #[inline(always)]
    fn classify_entry(&self, b: &Aabb) -> Class {
        let (n_lo, n_hi, _, _) = self.bounds(b);
        if n_lo > self.t_hi {
            Class::None
        } else if n_hi <= self.t_lo {
            Class::All
        } else {
            Class::Some
        }
    }

    /// The active lanes of vector `v`, as bits.
    #[inline(always)]
    fn bits<S: Simd>(act: u64, v: usize) -> u32 {
        ((act >> (v * S::W)) & ((1u64 << S::W) - 1)) as u32
    }

    /// Per lane of `act`: `b`'s slab entry and exit (`exit` false: entry only) for vector
    /// `v`, as the scalar `ray_box(ray, b, 0, t)`.
    #[inline(always)]
    unsafe fn slab<S: Simd>(&self, b: &Aabb, v: usize, exit: bool) -> (S::F, S::F) {
        let off = v * S::W;
        let mut t0 = S::splat(0.0);
        let mut t1 = S::load(self.t.0.as_ptr().add(off));
        for a in 0..3 {
            let inv = S::load(self.inv[a].0.as_ptr().add(off));
            let p = S::mul(S::splat(b.min[a] - self.o[a]), inv);
            let q = S::mul(S::splat(b.max[a] - self.o[a]), inv);
            t0 = S::max(t0, S::min(p, q));
            if exit {
                t1 = S::min(t1, S::max(p, q));
            }
        }
        (t0, t1)
    }

    /// Whether the lanes of `act` span more than one vector (the interval test pays off).
    #[inline(always)]
    fn wide<S: Simd>(act: u64) -> bool {
        let v = act.trailing_zeros() / S::W as u32;
        act.checked_shr(v * S::W as u32).unwrap_or(0) >= (1u64 << S::W)
    }

    /// The lanes of `act` whose slab interval `[0, t]` meets `b`, and the least entry
    /// distance (over the tile, or over those lanes).
    #[inline(always)]
    unsafe fn hit_box<S: Simd>(&self, b: &Aabb, act: u64) -> (u64, f32) {
        if Self::wide::<S>(act) {
            match self.classify(b) {
                (Class::None, _) => return (0, f32::INFINITY),
                (Class::All, t0) => return (act, t0),
                (Class::Some, _) => {}
            }
        }
        let (mut m, mut least) = (0u64, S::splat(f32::INFINITY));
        for v in 0..RAYS / S::W {
            let bits = Self::bits::<S>(act, v);
            if bits != 0 {
                let (t0, t1) = self.slab::<S>(b, v, true);
                let hit = S::and(S::le(t0, t1), S::from_bits(bits));
                least = S::min(least, S::blend(S::splat(f32::INFINITY), t0, hit));
                m |= (S::bits(hit) as u64) << (v * S::W);
            }
        }
        (m, S::reduce_min(least))
    }

    /// The lanes of `act` whose entry into `b` is not beyond their closest hit (a popped
    /// node, Figure 4-12's rule per lane).
    #[inline(always)]
    unsafe fn reached<S: Simd>(&self, b: &Aabb, act: u64) -> u64 {
        if Self::wide::<S>(act) {
            match self.classify_entry(b) {
                Class::None => return 0,
                Class::All => return act,
                Class::Some => {}
            }
        }
        let mut m = 0u64;
        for v in 0..RAYS / S::W {
            let bits = Self::bits::<S>(act, v);
            if bits != 0 {
                let (t0, t) = self.slab::<S>(b, v, false);
                let hit = S::and(S::le(t0, t), S::from_bits(bits));
                m |= (S::bits(hit) as u64) << (v * S::W);
            }
        }
        m
    }

    /// Add `n` to the counters `c` of the lanes of `act`.
    #[inline(always)]
    unsafe fn count<S: Simd>(c: &mut A64<u32>, act: u64, n: u32) {
        for v in 0..RAYS / S::W {
            let bits = Self::bits::<S>(act, v);
            if bits != 0 {
                let p = c.0.as_mut_ptr().add(v * S::W);
                S::storei(p, S::addi(S::loadi(p), S::from_bits(bits), n));
            }
        }
    }

    /// A leaf's triangles for the lanes of `act`, then the range of the closest hits.
    #[inline(always)]
    unsafe fn leaf<S: Simd>(&mut self, tris: &[TTri], act: u64) {
        Self::count::<S>(&mut self.tris, act, tris.len() as u32);
        let (mut lo, mut hi) = (S::splat(f32::INFINITY), S::splat(f32::NEG_INFINITY));
        for v in 0..RAYS / S::W {
            let off = v * S::W;
            let tp = self.t.0.as_mut_ptr().add(off);
            let bits = Self::bits::<S>(act, v);
            if bits != 0 {
                let m = S::from_bits(bits);
                let d = [0, 1, 2].map(|a| S::load(self.d[a].0.as_ptr().add(off)));
                let pp = self.prim.0.as_mut_ptr().add(off);
                let (mut tb, mut pb) = (S::load(tp), S::loadi(pp));
                for tri in tris {
                    (tb, pb) = mt::<S>(self.o, tri, d, m, tb, pb);
                }
                S::store(tp, tb);
                S::storei(pp, pb);
            }
            let t = S::load(tp);
            (lo, hi) = (S::min(lo, t), S::max(hi, t));
        }
        (self.t_lo, self.t_hi) = (S::reduce_min(lo), S::reduce_max(hi));
    }
}

/// Möller–Trumbore for the lanes of `act`, the operations of
/// [`crate::base::intersect::moller_trumbore`] lane by lane (`s = o - v0`, `q = s x e1` and
/// `e2 . q` shared, the origin being), keeping in `(tb, pb)` the least `(t, id)` per lane.
#[inline(always)]
unsafe fn mt<S: Simd>(
    o: Vec3,
    tri: &TTri,
    [dx, dy, dz]: [S::F; 3],
    act: S::M,
    tb: S::F,
    pb: S::I,
) -> (S::F, S::I) {
    let (e1, e2) = (tri.e1, tri.e2);
    let s = o - tri.v0;
    let q = s.cross(e1);
    let e2q = e2.dot(q);
    let k = |v: f32| S::splat(v);
    let (one, zero) = (k(1.0), k(0.0));
    // p = d x e2
    let px = S::sub(S::mul(dy, k(e2.z)), S::mul(k(e2.y), dz));
    let py = S::sub(S::mul(dz, k(e2.x)), S::mul(k(e2.z), dx));
    let pz = S::sub(S::mul(dx, k(e2.y)), S::mul(k(e2.x), dy));
    let dot = |a: [S::F; 3], b: [S::F; 3]| {
        S::add(
            S::add(S::mul(a[0], b[0]), S::mul(a[1], b[1])),
            S::mul(a[2], b[2]),
        )
    };
    let det = dot([k(e1.x), k(e1.y), k(e1.z)], [px, py, pz]);
    let inv_det = S::div(one, det);
    let u = S::mul(dot([k(s.x), k(s.y), k(s.z)], [px, py, pz]), inv_det);
    let v = S::mul(dot([dx, dy, dz], [k(q.x), k(q.y), k(q.z)]), inv_det);
    let t = S::mul(k(e2q), inv_det);
    let mut hit = S::and(act, S::ne(det, zero));
    hit = S::and(hit, S::and(S::ge(u, zero), S::le(u, one)));
    hit = S::and(hit, S::and(S::nlt(v, zero), S::ngt(S::add(u, v), one)));
    hit = S::and(hit, S::gt(t, zero));
    if S::bits(hit) == 0 {
        return (tb, pb);
    }
    // closer_than: a smaller t, or the same t and a smaller id.
    let id = S::splati(tri.id);
    let closer = S::or(S::lt(t, tb), S::and(S::eq(t, tb), S::lti(id, pb)));
    let upd = S::and(hit, closer);
    (S::blend(tb, t, upd), S::blendi(pb, id, upd))
}

/// The tile's walk through the hierarchy on the lanes `S` (module docs).
#[inline(always)]
unsafe fn trace<S: Simd>(nodes: &[BvhNode], tris: &[TTri], st: &mut State) {
    let mut stack: Stack<(u32, u64)> = Stack::new();
    let (mut i, mut act) = (0usize, u64::MAX);
    loop {
        let node = nodes.get_unchecked(i);
        if node.count == 0 {
            // Step: test both children, enter the nearer, push the farther.
            State::count::<S>(&mut st.nodes, act, 2);
            let (l, r) = (i + 1, node.index as usize);
            let (ml, tl) = st.hit_box::<S>(&nodes.get_unchecked(l).bounds, act);
            let (mr, tr) = st.hit_box::<S>(&nodes.get_unchecked(r).bounds, act);
            match (ml != 0, mr != 0) {
                (true, true) => {
                    let (near, nm, far, fm) = if tr < tl {
                        (r, mr, l, ml)
                    } else {
                        (l, ml, r, mr)
                    };
                    stack.push((far as u32, fm));
                    (i, act) = (near, nm);
                    continue;
                }
                (true, false) => {
                    (i, act) = (l, ml);
                    continue;
                }
                (false, true) => {
                    (i, act) = (r, mr);
                    continue;
                }
                (false, false) => {}
            }
        } else {
            // Step: the leaf's triangles for the active lanes.
            let first = node.index as usize;
            st.leaf::<S>(tris.get_unchecked(first..first + node.count as usize), act);
        }
        // Step: pop the next node with a lane whose entry is not beyond its closest hit.
        loop {
            let Some((n, m)) = stack.pop() else {
                return;
            };
            let m = st.reached::<S>(&nodes.get_unchecked(n as usize).bounds, m);
            if m != 0 {
                (i, act) = (n as usize, m);
                break;
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn trace_avx512(nodes: &[BvhNode], tris: &[TTri], st: &mut State) {
    trace::<Avx512>(nodes, tris, st)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn trace_avx2(nodes: &[BvhNode], tris: &[TTri], st: &mut State) {
    trace::<Avx2>(nodes, tris, st)
}

fn trace_plain(nodes: &[BvhNode], tris: &[TTri], st: &mut State) {
    // SAFETY: the portable lanes run on any CPU.
    unsafe { trace::<Plain>(nodes, tris, st) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{BuildParams, Method};
    use crate::base::camera::{Camera, RayGen};
    use crate::scene::{soup, Mesh};

    const ALL: [Lanes; 3] = [Lanes::Avx512, Lanes::Avx2, Lanes::Plain];

    fn bvh(mesh: &Mesh, method: Method, leaf: usize) -> Bvh {
        let params = BuildParams {
            method,
            sah_leaf_size: leaf,
            ..BuildParams::default()
        };
        Bvh::build_with(mesh, &params)
    }

    /// Every lane of `tile` against its own scalar ray: the same prim and `t` bit for bit,
    /// no work in an empty lane.
    fn same(tb: &TileBvh, tile: &Tile, what: &str) {
        let got = tb.intersect(tile);
        for k in 0..RAYS {
            let want = if tile.has(k) {
                let mut c = Counters::default();
                tb.bvh
                    .intersect(&Ray::new(tile.o, tile.dir(k)), &mut c)
                    .map_or((MISS, f32::INFINITY.to_bits()), |h| (h.prim, h.t.to_bits()))
            } else {
                assert_eq!((got.nodes[k], got.tri_tests[k]), (0, 0), "{what}: lane {k}");
                (MISS, f32::INFINITY.to_bits())
            };
            assert_eq!(
                (got.prim[k], got.t[k].to_bits()),
                want,
                "{what} {:?}: lane {k}",
                tb.lanes()
            );
        }
    }

    /// The camera's primary rays in 8 x 8 tiles (the border's tiles cut short), each tile
    /// through every lane set against the scalar traversal.
    fn camera_tiles(b: &Bvh, cam: &RayGen, what: &str) {
        let tbs = ALL.map(|l| TileBvh::with_lanes(b, l));
        for j0 in (0..cam.height).step_by(SIDE) {
            for i0 in (0..cam.width).step_by(SIDE) {
                let mut tile = Tile::empty(cam.eye);
                for l in 0..RAYS {
                    let (i, j) = (i0 + (l % SIDE) as u32, j0 + (l / SIDE) as u32);
                    if i < cam.width && j < cam.height {
                        tile.set(l, cam.ray(i, j).d);
                    }
                }
                for tb in &tbs {
                    same(tb, &tile, &format!("{what} tile ({i0}, {j0})"));
                }
            }
        }
    }

    #[test]
    fn tiles_equal_scalar_on_the_builtin_scenes_turned_and_odd_sizes() {
        for name in crate::scene::builtin::NAMES {
            let mesh = crate::scene::resolve(name).unwrap();
            for (method, leaf) in [(Method::Faithful, 2), (Method::Sah, 4), (Method::Sah, 1)] {
                let b = bvh(&mesh, method, leaf);
                for (deg, (w, h)) in [(0.0, (64, 64)), (37.0, (37, 23)), (180.0, (29, 40))] {
                    let cam = Camera::default_for(&mesh.bounds)
                        .rotated(deg)
                        .raygen(w, h)
                        .unwrap();
                    camera_tiles(&b, &cam, &format!("{name} {method:?} {deg} {w}x{h}"));
                }
            }
        }
    }

    /// Tiles of incoherent rays: random origins around a random soup towards random points
    /// of it, some lanes empty, some with zero direction components, some with a camera in
    /// the soup.
    pub(crate) fn random_soup(seed: u64, n: usize, size: f32, sah: bool) {
        let mesh = soup::soup(seed, n, size);
        let method = if sah { Method::Sah } else { Method::Faithful };
        let b = bvh(&mesh, method, 4);
        let tbs = ALL.map(|l| TileBvh::with_lanes(&b, l));
        let mut rng = soup::Pcg::new(seed ^ 0x711e);
        let c = mesh.bounds.center();
        for k in 0..12 {
            let o = c + rng.unit() * (mesh.bounds.radius() * rng.range(0.0, 3.0));
            let mut tile = Tile::empty(o);
            let valid = if k % 3 == 0 {
                u64::MAX
            } else {
                ((rng.next_u32() as u64) << 32) | rng.next_u32() as u64
            };
            for l in (0..RAYS).filter(|&l| valid & (1 << l) != 0) {
                let to = rng.vec_in(mesh.bounds.min, mesh.bounds.max);
                let mut d = (to - o).normalize();
                if k % 4 == 1 && l % 9 == 2 {
                    d = Vec3::new(0.0, d.y, d.z).normalize();
                }
                tile.set(l, d);
            }
            for tb in &tbs {
                same(tb, &tile, &format!("soup {seed} tile {k}"));
            }
        }
        let cam = Camera::default_for(&mesh.bounds)
            .rotated(seed as f64 % 360.0)
            .raygen(21, 13)
            .unwrap();
        camera_tiles(&b, &cam, &format!("soup {seed} camera"));
    }

    #[test]
    fn tiles_equal_scalar_on_random_soups() {
        for (seed, n, size) in [(1, 1, 0.5), (2, 10, 0.3), (3, 500, 0.2), (4, 3000, 0.05)] {
            random_soup(seed, n, size, false);
            random_soup(seed, n, size, true);
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 24,
            ..Default::default()
        })]
        #[test]
        fn random_soups_in_tiles_equal_scalar(
            seed in 0u64..1_000_000,
            n in 1usize..400,
            size in 0.001f32..1.0,
            sah in proptest::prelude::any::<bool>(),
        ) {
            random_soup(seed, n, size, sah);
        }
    }

    #[test]
    fn watertight_hierarchies_cast_ray_by_ray() {
        let mesh = soup::soup(5, 200, 0.2);
        let params = BuildParams {
            intersect: Intersect::Watertight,
            ..BuildParams::default()
        };
        let b = Bvh::build_with(&mesh, &params);
        let tb = TileBvh::new(&b);
        assert_eq!(tb.lanes(), None);
        assert!(tb.describe().starts_with("scalar"));
        let cam = Camera::default_for(&mesh.bounds).raygen(16, 9).unwrap();
        let mut tile = Tile::empty(cam.eye);
        for l in 0..RAYS {
            tile.set(l, cam.ray((l % SIDE) as u32, (l / SIDE) as u32).d);
        }
        same(&tb, &tile, "watertight");
    }

    #[test]
    fn lanes_are_detected() {
        let l = Lanes::detect();
        assert_eq!(l.supported(), l);
        let mesh = soup::soup(6, 20, 0.2);
        let b = bvh(&mesh, Method::Sah, 4);
        assert!(TileBvh::new(&b).describe().starts_with("tile"));
    }
}
