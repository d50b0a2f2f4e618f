//! Eight-ray packets through a [`KdTree`] (`--cpu-traversal packet --structure kd`), each
//! lane taking exactly the steps the thesis' scalar traversal takes for its ray (the packet,
//! the triangle layout and the fallback are in [`crate::accel::packet`]).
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

use crate::accel::kdtree::{KdNode, KdTree};
use crate::accel::packet::simd::{Best, Lanes};
use crate::accel::packet::{PTri, Packet, PacketHits, LANES};
use crate::accel::stack::Stack;
use std::arch::x86_64::*;

/// A pending far child: its lanes and their intervals.
#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    mask: [f32; LANES],
    t0: [f32; LANES],
    t1: [f32; LANES],
}

/// Each lane's interval `[tmin, tmax]` in the current node, the lanes active there
/// (`act`) and the lanes still casting (`live`: not finished by an early exit).
struct Walk {
    tmin: __m256,
    tmax: __m256,
    act: __m256,
    live: __m256,
}

/// The packet's hits; `None` when a lane has a zero or subnormal direction component,
/// or the origin lies on a split plane that the lanes cross in different directions
/// (the caller then casts the rays one by one).
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn trace(kd: &KdTree, refs: &[PTri], p: &Packet) -> Option<PacketHits> {
    if p.valid == 0 || kd.nodes.is_empty() {
        return Some(PacketHits::default());
    }
    let lanes = Lanes::load(p)?;
    let mut best = Best::new();
    // The root box, as `ray_box(ray, bounds, 0, inf)` (no lane is axis-parallel).
    let (tmin, tmax) = lanes.slab(&kd.bounds, _mm256_set1_ps(f32::INFINITY));
    let act = _mm256_and_ps(lanes.valid, _mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmax));
    let mut w = Walk {
        tmin,
        tmax,
        act,
        live: act,
    };
    let mut stack: Stack<Entry> = Stack::new();
    let mut i = 0usize;
    if _mm256_movemask_ps(act) != 0 {
        loop {
            let node = *kd.nodes.get_unchecked(i);
            best.visit(w.act, 1);
            if !node.is_leaf() {
                // Step: the Figure 4-7 case of every active lane.
                i = w.inner(&lanes, &node, &mut stack)?;
                continue;
            }
            // Step: the leaf's triangles for the active lanes, then the early exit.
            let first = node.index as usize;
            best.leaf(
                &lanes,
                refs.get_unchecked(first..first + node.count as usize),
                w.act,
            );
            w.live = _mm256_andnot_ps(_mm256_and_ps(w.act, w.hit_inside(&best)), w.live);
            // Step: pop the next far child.
            match w.pop(&mut stack, &best) {
                Some(n) => i = n,
                None => break,
            }
        }
    }
    Some(best.hits())
}

impl Walk {
    /// At inner node `node`: the child to visit next, pushing the far child with the
    /// lanes that need it; `None` when the origin lies on the split plane and the lanes
    /// move to different sides of it.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn inner(
        &mut self,
        lanes: &Lanes,
        node: &KdNode,
        stack: &mut Stack<Entry>,
    ) -> Option<usize> {
        let a = node.axis as usize;
        let (oa, split) = (lanes.o[a], node.split);
        let zero = _mm256_setzero_ps();
        let below = if oa == split {
            // The side each lane moves into: must be the same for all.
            let neg = _mm256_movemask_ps(_mm256_and_ps(
                self.act,
                _mm256_cmp_ps::<_CMP_LE_OQ>(lanes.d[a], zero),
            ));
            if neg != 0 && neg != _mm256_movemask_ps(self.act) {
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
        let ts = _mm256_mul_ps(_mm256_set1_ps(split - oa), lanes.inv[a]);
        let case_c = _mm256_or_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(ts, self.tmax),
            _mm256_cmp_ps::<_CMP_LE_OQ>(ts, zero),
        );
        let case_a = _mm256_andnot_ps(case_c, _mm256_cmp_ps::<_CMP_LT_OQ>(ts, self.tmin));
        let case_b = _mm256_andnot_ps(_mm256_or_ps(case_c, case_a), self.act);
        let near_m = _mm256_and_ps(self.act, _mm256_or_ps(case_c, case_b));
        let far_m = _mm256_and_ps(self.act, _mm256_or_ps(case_a, case_b));
        if _mm256_movemask_ps(near_m) == 0 {
            // Every lane takes case A: straight to the far child.
            return Some(far);
        }
        if _mm256_movemask_ps(far_m) != 0 {
            let mut e = Entry {
                node: far as u32,
                mask: [0.0; LANES],
                t0: [0.0; LANES],
                t1: [0.0; LANES],
            };
            _mm256_storeu_ps(e.mask.as_mut_ptr(), far_m);
            _mm256_storeu_ps(e.t0.as_mut_ptr(), _mm256_blendv_ps(self.tmin, ts, case_b));
            _mm256_storeu_ps(e.t1.as_mut_ptr(), self.tmax);
            stack.push(e);
        }
        self.tmax = _mm256_blendv_ps(self.tmax, ts, case_b);
        self.act = near_m;
        Some(near)
    }

    /// The lanes whose closest hit lies within the current interval (a hit there
    /// finishes the lane: the scalar early exit).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn hit_inside(&self, best: &Best) -> __m256 {
        best.found(_mm256_cmp_ps::<_CMP_LE_OQ>(best.t, self.tmax))
    }

    /// Pop the next far child holding a live lane whose hit is not nearer than its
    /// entry, entering it with those lanes and their intervals; a popped lane whose hit
    /// is nearer is finished. `None` when the stack runs out.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn pop(&mut self, stack: &mut Stack<Entry>, best: &Best) -> Option<usize> {
        while let Some(e) = stack.pop() {
            let t0 = _mm256_loadu_ps(e.t0.as_ptr());
            let m = _mm256_and_ps(_mm256_loadu_ps(e.mask.as_ptr()), self.live);
            let nearer = best.found(_mm256_cmp_ps::<_CMP_LT_OQ>(best.t, t0));
            self.live = _mm256_andnot_ps(_mm256_and_ps(m, nearer), self.live);
            let m = _mm256_andnot_ps(nearer, m);
            if _mm256_movemask_ps(m) != 0 {
                self.tmin = _mm256_blendv_ps(self.tmin, t0, m);
                self.tmax = _mm256_blendv_ps(self.tmax, _mm256_loadu_ps(e.t1.as_ptr()), m);
                self.act = m;
                return Some(e.node as usize);
            }
        }
        None
    }
}
