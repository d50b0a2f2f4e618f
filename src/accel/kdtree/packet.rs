//! Eight-ray packets through a [`KdTree`] (`--cpu-traversal packet --structure kd`), each
//! lane taking exactly the steps the thesis' scalar traversal takes for its ray.
//!
//! The scalar traversal ([`KdTree`]'s `intersect`) keeps per ray an interval
//! `[tmin, tmax]` and a stack of far children with their intervals. Here every lane keeps
//! its own interval and the packet shares one stack whose entries carry a lane mask and the
//! lanes' intervals. At an inner node each active lane makes the scalar decision with the
//! scalar arithmetic (`tsplit = (split - o) * (1 / d)`): near only (case C: `tsplit > tmax`
//! or `tsplit <= 0`), far only (case A: `tsplit < tmin`), or both (case B: near with
//! `tmax = tsplit`, far pushed with `[tsplit, tmax]`). The packet enters the near child with
//! the C and B lanes and pushes the far child with the A lanes (their interval unchanged)
//! and the B lanes; when no lane needs the near child it goes straight to the far one.
//! A lane taking case A thus visits the far child after the packet's near subtree instead of
//! at once, but it is inactive in between, so the nodes it visits, in order, are its scalar
//! ones. After a leaf a lane whose closest hit is within the leaf's `tmax` is finished (the
//! scalar early exit), and a popped entry finishes the lanes whose hit is nearer than their
//! entry distance (the scalar check on popping; for a case-A lane it never fires, as its hit
//! is not nearer than its unchanged `tmin`). The near child is the one holding the origin,
//! the same for every lane unless the origin lies on the split plane itself; there the
//! packet is abandoned and all eight rays are cast by the scalar traversal, as they are for
//! any lane with a zero direction component, a tree built for `--intersect watertight`, or
//! a CPU without AVX2.
//!
//! Each lane's nodes and triangle tests being its scalar ones, so are its hit and its work
//! counters (both checked in `tests/fast_cpu.rs`).

use crate::accel::bvh::packet::PStack;
use crate::accel::bvh::packet::{avx2, cast_scalar, describe, PTri, Packet, PacketHits, LANES};
use crate::accel::kdtree::KdTree;
use crate::base::intersect::Intersect;

/// A [`KdTree`] with its leaves' triangle references laid out for the packet test.
pub struct KdPackets<'a> {
    kd: &'a KdTree,
    refs: Vec<PTri>,
    fast: bool,
}

impl<'a> KdPackets<'a> {
    pub fn new(kd: &'a KdTree) -> KdPackets<'a> {
        KdPackets {
            kd,
            refs: kd
                .leaf_tris
                .iter()
                .map(|&id| PTri::new(&kd.tris[id as usize], id))
                .collect(),
            fast: kd.intersect == Intersect::Mt && avx2(),
        }
    }

    pub fn tree(&self) -> &KdTree {
        self.kd
    }

    /// What casts the packets: `packet`, or why every ray goes through the scalar path.
    pub fn describe(&self) -> &'static str {
        describe(self.fast, self.kd.intersect)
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
        cast_scalar(self.kd, p)
    }

    /// `None` when a lane has a zero or subnormal direction component, or the origin lies
    /// on a split plane that the lanes cross in different directions (the caller then casts
    /// the rays one by one).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn trace_avx2(&self, p: &Packet) -> Option<PacketHits> {
        use crate::accel::bvh::packet::mt8;
        use std::arch::x86_64::*;
        let kd = self.kd;
        let mut out = PacketHits::default();
        if p.valid == 0 || kd.nodes.is_empty() {
            return Some(out);
        }
        let o = p.o;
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
        let zero = _mm256_setzero_ps();
        let lane_bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let valid = _mm256_castsi256_ps(_mm256_cmpeq_epi32(
            _mm256_and_si256(_mm256_set1_epi32(p.valid as i32), lane_bits),
            lane_bits,
        ));
        if !crate::accel::bvh::packet::regular(valid, inv) {
            return None;
        }
        // The root box, as `ray_box(ray, bounds, 0, inf)` (no lane is axis-parallel).
        let b = &kd.bounds;
        let slab = |lo: f32, hi: f32, o: f32, inv: __m256| {
            let a = _mm256_mul_ps(_mm256_set1_ps(lo - o), inv);
            let c = _mm256_mul_ps(_mm256_set1_ps(hi - o), inv);
            (_mm256_min_ps(a, c), _mm256_max_ps(a, c))
        };
        let (nx, fx) = slab(b.min.x, b.max.x, o.x, inv[0]);
        let (ny, fy) = slab(b.min.y, b.max.y, o.y, inv[1]);
        let (nz, fz) = slab(b.min.z, b.max.z, o.z, inv[2]);
        let mut tmin = _mm256_max_ps(_mm256_max_ps(_mm256_max_ps(zero, nx), ny), nz);
        let mut tmax = _mm256_min_ps(
            _mm256_min_ps(_mm256_min_ps(_mm256_set1_ps(f32::INFINITY), fx), fy),
            fz,
        );
        let mut act = _mm256_and_ps(valid, _mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmax));
        let mut tb = _mm256_set1_ps(f32::INFINITY);
        let mut pb = _mm256_set1_epi32(crate::base::geom::MISS as i32);
        let miss = pb;
        let mut cn = _mm256_setzero_si256();
        let mut ct = _mm256_setzero_si256();
        // Lanes still casting (not finished by an early exit).
        let mut live = act;
        let mut stack: PStack<KdEntry> = PStack::new();
        let mut i = 0usize;
        if _mm256_movemask_ps(act) != 0 {
            loop {
                let node = *kd.nodes.get_unchecked(i);
                let ones = _mm256_and_si256(_mm256_castps_si256(act), _mm256_set1_epi32(1));
                cn = _mm256_add_epi32(cn, ones);
                if !node.is_leaf() {
                    let a = node.axis as usize;
                    let (oa, split) = (o[a], node.split);
                    let below = if oa == split {
                        // The side each lane moves into: must be the same for all.
                        let neg = _mm256_movemask_ps(_mm256_and_ps(
                            act,
                            _mm256_cmp_ps::<_CMP_LE_OQ>(d[a], zero),
                        ));
                        let all = _mm256_movemask_ps(act);
                        if neg != 0 && neg != all {
                            return None;
                        }
                        neg != 0
                    } else {
                        oa < split
                    };
                    let (near, far) = if below {
                        (node.index as usize, node.index as usize + 1)
                    } else {
                        (node.index as usize + 1, node.index as usize)
                    };
                    let ts = _mm256_mul_ps(_mm256_set1_ps(split - oa), inv[a]);
                    let case_c = _mm256_or_ps(
                        _mm256_cmp_ps::<_CMP_GT_OQ>(ts, tmax),
                        _mm256_cmp_ps::<_CMP_LE_OQ>(ts, zero),
                    );
                    let case_a = _mm256_andnot_ps(case_c, _mm256_cmp_ps::<_CMP_LT_OQ>(ts, tmin));
                    let case_b = _mm256_andnot_ps(_mm256_or_ps(case_c, case_a), act);
                    let near_m = _mm256_and_ps(act, _mm256_or_ps(case_c, case_b));
                    let far_m = _mm256_and_ps(act, _mm256_or_ps(case_a, case_b));
                    if _mm256_movemask_ps(near_m) == 0 {
                        // Every lane takes case A: straight to the far child.
                        i = far;
                        continue;
                    }
                    if _mm256_movemask_ps(far_m) != 0 {
                        let mut e = KdEntry {
                            node: far as u32,
                            mask: [0.0; LANES],
                            t0: [0.0; LANES],
                            t1: [0.0; LANES],
                        };
                        _mm256_storeu_ps(e.mask.as_mut_ptr(), far_m);
                        _mm256_storeu_ps(e.t0.as_mut_ptr(), _mm256_blendv_ps(tmin, ts, case_b));
                        _mm256_storeu_ps(e.t1.as_mut_ptr(), tmax);
                        stack.push(e);
                    }
                    tmax = _mm256_blendv_ps(tmax, ts, case_b);
                    act = near_m;
                    i = near;
                    continue;
                }
                // A leaf: its triangles for the active lanes.
                let first = node.index as usize;
                for tri in self.refs.get_unchecked(first..first + node.count as usize) {
                    ct = _mm256_add_epi32(ct, ones);
                    (tb, pb) = mt8(o, tri, d, act, tb, pb);
                }
                // Early exit: a hit within the leaf's interval finishes the lane.
                let hit = _mm256_andnot_ps(
                    _mm256_castsi256_ps(_mm256_cmpeq_epi32(pb, miss)),
                    _mm256_cmp_ps::<_CMP_LE_OQ>(tb, tmax),
                );
                live = _mm256_andnot_ps(_mm256_and_ps(act, hit), live);
                // Pop the next far child holding a live lane whose hit is not nearer than its
                // entry.
                let mut next = None;
                while let Some(e) = stack.pop() {
                    let t0 = _mm256_loadu_ps(e.t0.as_ptr());
                    let m = _mm256_and_ps(_mm256_loadu_ps(e.mask.as_ptr()), live);
                    let nearer = _mm256_andnot_ps(
                        _mm256_castsi256_ps(_mm256_cmpeq_epi32(pb, miss)),
                        _mm256_cmp_ps::<_CMP_LT_OQ>(tb, t0),
                    );
                    live = _mm256_andnot_ps(_mm256_and_ps(m, nearer), live);
                    let m = _mm256_andnot_ps(nearer, m);
                    if _mm256_movemask_ps(m) != 0 {
                        tmin = _mm256_blendv_ps(tmin, t0, m);
                        tmax = _mm256_blendv_ps(tmax, _mm256_loadu_ps(e.t1.as_ptr()), m);
                        next = Some((e.node as usize, m));
                        break;
                    }
                }
                match next {
                    Some((n, m)) => {
                        i = n;
                        act = m;
                    }
                    None => break,
                }
            }
        }
        _mm256_storeu_ps(out.t.as_mut_ptr(), tb);
        _mm256_storeu_si256(out.prim.as_mut_ptr() as *mut __m256i, pb);
        _mm256_storeu_si256(out.nodes.as_mut_ptr() as *mut __m256i, cn);
        _mm256_storeu_si256(out.tri_tests.as_mut_ptr() as *mut __m256i, ct);
        Some(out)
    }
}

/// A pending far child: its lanes and their intervals.
#[derive(Clone, Copy)]
struct KdEntry {
    node: u32,
    mask: [f32; LANES],
    t0: [f32; LANES],
    t1: [f32; LANES],
}
