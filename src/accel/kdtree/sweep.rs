//! The sweep of [`super::fast_build`] eight events at a time with AVX2, the same planes,
//! counts, float32 costs and ties as [`super::sah`]'s scalar `sweep`, which it falls back to
//! on a CPU without AVX2 and on the axes it does not handle.
//!
//! Within a run of equal positions [`super::fast_build`] orders the ends before the starts,
//! so each run's counts can be read at one of its events without a segmented sum: at its
//! first start, the starts before it (all below the plane) and the ends up to it (all of the
//! run's, not above the plane); in a run without starts, at its last event. An axis with a
//! flat event (a triangle lying across it counts on both sides, which breaks that order), or
//! with `-0.0` and `0.0` in one run (which the sort orders apart), or with a cost that is
//! not finite (whose ties the scalar rule resolves differently), goes to the scalar sweep.
//!
//! [`classify_blocks`] computes a split's side bits eight events at a time the same way.

use super::fast_build::Ev;
use super::sah::{self, AxisCost};

/// [`sah::sweep`] over `edges` (sorted, ends before starts at equal positions).
pub(super) fn sweep(
    edges: &[Ev],
    n: usize,
    axis: usize,
    model: &AxisCost,
    best: &mut Option<(usize, f32, f32)>,
) {
    #[cfg(target_arch = "x86_64")]
    if crate::accel::packet::avx2() {
        // SAFETY: this CPU has AVX2.
        if let Some(found) = unsafe { avx2::first_min(edges, n, model) } {
            if let Some((pos, cost)) = found {
                if best.is_none_or(|b| cost < b.2) {
                    *best = Some((axis, pos, cost));
                }
            }
            return;
        }
    }
    sah::sweep(edges, n, axis, model, best)
}

/// [`super::fast_build`]'s classification of the events `edges` against the plane at
/// `split` (each event's side bits OR-ed into `sides` at its triangle), eight events at a
/// time where the CPU has AVX2: the triangles counted below and above, and how many of the
/// first events were done (the rest are the caller's).
pub(super) fn classify_blocks(edges: &[Ev], split: f32, sides: &mut [u8]) -> ([usize; 2], usize) {
    #[cfg(target_arch = "x86_64")]
    if crate::accel::packet::avx2() {
        // SAFETY: this CPU has AVX2.
        return unsafe { avx2::classify(edges, split, sides) };
    }
    ([0, 0], 0)
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::fast_build::Ev;
    use super::super::sah::{AxisCost, Edge, C_ISECT, C_TRAV, EMPTY_BONUS, END, FLAT, START};
    use std::arch::x86_64::*;

    /// [`super::classify_blocks`]: the side bits of eight events at a time (below: a start
    /// before the plane or a flat event not after it, bit 1; above: an end after it or a
    /// flat event not before it, bit 2, the same float32 comparisons as the scalar
    /// classification), OR-ed into `sides` one by one.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn classify(
        edges: &[Ev],
        split: f32,
        sides: &mut [u8],
    ) -> ([usize; 2], usize) {
        let plane = _mm256_set1_ps(split);
        let (mut nb, mut na) = (0, 0);
        let mut k = 0;
        let (mut bits, mut tris) = ([0u32; 8], [0u32; 8]);
        while k + 8 <= edges.len() {
            // SAFETY: events k..k + 8 are in `edges`.
            let (pos, code) = load(edges.as_ptr().add(k));
            let kind = _mm256_and_si256(code, _mm256_set1_epi32(3));
            let start =
                _mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(START as i32)));
            let end = _mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(END as i32)));
            let flat =
                _mm256_castsi256_ps(_mm256_cmpeq_epi32(kind, _mm256_set1_epi32(FLAT as i32)));
            let below = _mm256_or_ps(
                _mm256_and_ps(start, _mm256_cmp_ps::<_CMP_LT_OQ>(pos, plane)),
                _mm256_and_ps(flat, _mm256_cmp_ps::<_CMP_LE_OQ>(pos, plane)),
            );
            let above = _mm256_or_ps(
                _mm256_and_ps(end, _mm256_cmp_ps::<_CMP_GT_OQ>(pos, plane)),
                _mm256_and_ps(flat, _mm256_cmp_ps::<_CMP_GE_OQ>(pos, plane)),
            );
            nb += _mm256_movemask_ps(below).count_ones() as usize;
            na += _mm256_movemask_ps(above).count_ones() as usize;
            let side = _mm256_or_si256(
                _mm256_and_si256(_mm256_castps_si256(below), _mm256_set1_epi32(1)),
                _mm256_and_si256(_mm256_castps_si256(above), _mm256_set1_epi32(2)),
            );
            _mm256_storeu_si256(bits.as_mut_ptr() as *mut __m256i, side);
            _mm256_storeu_si256(
                tris.as_mut_ptr() as *mut __m256i,
                _mm256_srli_epi32::<2>(code),
            );
            for (&t, &b) in tris.iter().zip(&bits) {
                sides[t as usize] |= b as u8;
            }
            k += 8;
        }
        ([nb, na], k)
    }

    /// What the sweep carries from one block of eight events to the next.
    struct State {
        /// Triangles below the next event (starts passed), in every lane.
        below: __m256i,
        /// Triangles not yet ended before the next event, in every lane.
        above: __m256i,
        /// The previous block's last position and start mask in lane 0 (lanes rotated).
        prev_pos: __m256,
        prev_start: __m256i,
        /// Each lane's cheapest candidate so far and its event's index.
        best: __m256,
        best_at: __m256i,
        /// The first event's index of the block in every lane, plus the lane.
        at: __m256i,
    }

    /// The plane model broadcast to the lanes.
    struct Model {
        lo: __m256,
        hi: __m256,
        face: __m256,
        side: __m256,
        inv_total: __m256,
    }

    /// The first cheapest plane `(position, cost)` of the sweep over `edges`, `Some(None)`
    /// when no plane is inside the box, `None` when the axis is one for the scalar sweep
    /// (see the module's doc).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn first_min(
        edges: &[Ev],
        n: usize,
        m: &AxisCost,
    ) -> Option<Option<(f32, f32)>> {
        let model = Model {
            lo: _mm256_set1_ps(m.lo),
            hi: _mm256_set1_ps(m.hi),
            face: _mm256_set1_ps(m.face),
            side: _mm256_set1_ps(m.side),
            inv_total: _mm256_set1_ps(m.inv_total),
        };
        let mut st = State {
            below: _mm256_setzero_si256(),
            above: _mm256_set1_epi32(n as i32),
            prev_pos: _mm256_set1_ps(f32::NAN),
            prev_start: _mm256_setzero_si256(),
            best: _mm256_set1_ps(f32::INFINITY),
            best_at: _mm256_setzero_si256(),
            at: _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        };
        let len = edges.len();
        let mut k = 0;
        while k + 8 <= len {
            let next = edges.get(k + 8).map_or(f32::NAN, |e| e.pos());
            // SAFETY: events k..k + 8 are in `edges`.
            let (pos, code) = load(edges.as_ptr().add(k));
            if !block(pos, code, next, &model, &mut st) {
                return None;
            }
            k += 8;
        }
        if k < len {
            // SAFETY: events k..len are in `edges`.
            let (pos, code) = load_tail(edges.as_ptr().add(k), len - k);
            if !block(pos, code, f32::NAN, &model, &mut st) {
                return None;
            }
        }
        Some(reduce(edges, &st))
    }

    /// The positions and codes of the eight events at `p`.
    ///
    /// # Safety
    /// `p` must point to eight events; the CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load(p: *const Ev) -> (__m256, __m256i) {
        let v0 = _mm256_loadu_ps(p as *const f32);
        let v1 = _mm256_loadu_ps((p as *const f32).add(8));
        deinterleave(v0, v1)
    }

    /// [`load`] of the last `r < 8` events, padded with ends at no position (never a plane,
    /// never in a run).
    ///
    /// # Safety
    /// `p` must point to `r` events; the CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn load_tail(p: *const Ev, r: usize) -> (__m256, __m256i) {
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let words = _mm256_set1_epi32(2 * r as i32);
        let m0 = _mm256_cmpgt_epi32(words, lanes);
        let m1 = _mm256_cmpgt_epi32(words, _mm256_add_epi32(lanes, _mm256_set1_epi32(8)));
        // Masked loads read nothing past the events.
        let v0 = _mm256_maskload_ps(p as *const f32, m0);
        let v1 = _mm256_maskload_ps((p as *const f32).add(8), m1);
        let (pos, code) = deinterleave(v0, v1);
        let valid = _mm256_cmpgt_epi32(_mm256_set1_epi32(r as i32), lanes);
        let pos = _mm256_blendv_ps(_mm256_set1_ps(f32::NAN), pos, _mm256_castsi256_ps(valid));
        let code = _mm256_blendv_epi8(_mm256_set1_epi32(END as i32), code, valid);
        (pos, code)
    }

    /// Events `[p0 c0 p1 c1 .. p3 c3]`, `[p4 c4 .. p7 c7]` as positions and codes.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn deinterleave(v0: __m256, v1: __m256) -> (__m256, __m256i) {
        // Lanes [p0 p1 p4 p5 | p2 p3 p6 p7], put in order by 64-bit pairs.
        let pos = _mm256_castpd_ps(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(
            _mm256_shuffle_ps::<0b10_00_10_00>(v0, v1),
        )));
        let code = _mm256_castpd_si256(_mm256_permute4x64_pd::<0b11_01_10_00>(_mm256_castps_pd(
            _mm256_shuffle_ps::<0b11_01_11_01>(v0, v1),
        )));
        (pos, code)
    }

    /// The first of the lanes' cheapest candidates, in event order.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn reduce(edges: &[Ev], st: &State) -> Option<(f32, f32)> {
        // The least cost in every lane (no NaN: those axes went to the scalar sweep).
        let mut min = _mm256_min_ps(st.best, _mm256_permute2f128_ps::<1>(st.best, st.best));
        min = _mm256_min_ps(min, _mm256_permute_ps::<0b01_00_11_10>(min));
        min = _mm256_min_ps(min, _mm256_permute_ps::<0b10_11_00_01>(min));
        let cost = _mm256_cvtss_f32(min);
        if cost == f32::INFINITY {
            return None;
        }
        // The least event index among the lanes of that cost.
        let tied = _mm256_cmp_ps::<_CMP_EQ_OQ>(st.best, min);
        let at = _mm256_blendv_epi8(_mm256_set1_epi32(-1), st.best_at, _mm256_castps_si256(tied));
        let mut first = _mm256_min_epu32(at, _mm256_permute2x128_si256::<1>(at, at));
        first = _mm256_min_epu32(first, _mm256_shuffle_epi32::<0b01_00_11_10>(first));
        first = _mm256_min_epu32(first, _mm256_shuffle_epi32::<0b10_11_00_01>(first));
        let first = _mm256_cvtsi256_si32(first) as u32 as usize;
        Some((edges[first].pos(), cost))
    }

    /// Sweep eight events (`next`: the position after them, NaN at the end), false where
    /// the axis is one for the scalar sweep.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn block(pos: __m256, code: __m256i, next: f32, m: &Model, st: &mut State) -> bool {
        let kind = _mm256_and_si256(code, _mm256_set1_epi32(3));
        let start = _mm256_cmpeq_epi32(kind, _mm256_set1_epi32(START as i32));
        let end = _mm256_cmpeq_epi32(kind, _mm256_set1_epi32(END as i32));

        // The previous and next lanes' positions, and the previous lanes' start masks.
        let rot = _mm256_setr_epi32(7, 0, 1, 2, 3, 4, 5, 6);
        let pos_rot = _mm256_permutevar8x32_ps(pos, rot);
        let start_rot = _mm256_permutevar8x32_epi32(start, rot);
        let prev_pos = _mm256_blend_ps::<1>(pos_rot, st.prev_pos);
        let prev_start = _mm256_blend_epi32::<1>(start_rot, st.prev_start);
        let next_pos = _mm256_blend_ps::<0x80>(
            _mm256_permutevar8x32_ps(pos, _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 7)),
            _mm256_set1_ps(next),
        );
        st.prev_pos = pos_rot;
        st.prev_start = start_rot;
        let same = _mm256_cmp_ps::<_CMP_EQ_OQ>(pos, prev_pos);
        let same_bits = _mm256_cmpeq_epi32(_mm256_castps_si256(pos), _mm256_castps_si256(prev_pos));
        // A flat event, or -0.0 next to 0.0: the scalar sweep's.
        let flat = _mm256_andnot_si256(_mm256_or_si256(start, end), _mm256_cmpeq_epi32(kind, kind));
        let mixed = _mm256_andnot_si256(same_bits, _mm256_castps_si256(same));
        if _mm256_testz_si256(_mm256_or_si256(flat, mixed), _mm256_or_si256(flat, mixed)) == 0 {
            // A pad lane is an end, so `flat` is false there, and `same` is false at NaN.
            return false;
        }

        // Starts up to each lane (negated: the masks are -1), then the counts before it.
        let mut s = start;
        s = _mm256_add_epi32(s, _mm256_bslli_epi128::<4>(s));
        s = _mm256_add_epi32(s, _mm256_bslli_epi128::<8>(s));
        let low = _mm256_shuffle_epi32::<0xFF>(s);
        s = _mm256_add_epi32(s, _mm256_permute2x128_si256::<0x08>(low, low));
        let below_incl = _mm256_sub_epi32(st.below, s);
        // Below a plane at a start: the starts before it.
        let nb = _mm256_add_epi32(below_incl, start);
        // Above a plane at lane l: `above` less the ends up to it, (l + 1) less the starts.
        let lane1 = _mm256_setr_epi32(1, 2, 3, 4, 5, 6, 7, 8);
        let na = _mm256_sub_epi32(_mm256_sub_epi32(st.above, lane1), s);
        let last = _mm256_set1_epi32(7);
        st.below = _mm256_permutevar8x32_epi32(below_incl, last);
        st.above = _mm256_permutevar8x32_epi32(na, last);

        // A run's plane: at its first start, or at its last event when it has none.
        let first_start = _mm256_andnot_si256(
            _mm256_and_si256(prev_start, _mm256_castps_si256(same)),
            start,
        );
        let run_end = _mm256_castps_si256(_mm256_cmp_ps::<_CMP_NEQ_UQ>(pos, next_pos));
        let plane = _mm256_or_si256(first_start, _mm256_andnot_si256(start, run_end));
        let inside = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(pos, m.lo),
            _mm256_cmp_ps::<_CMP_LT_OQ>(pos, m.hi),
        );
        let plane = _mm256_and_ps(_mm256_castsi256_ps(plane), inside);

        let cost = cost(pos, nb, na, m);
        let cost = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), cost, plane);
        // A plane of infinite or NaN cost: the scalar sweep's.
        let odd = _mm256_and_ps(
            plane,
            _mm256_cmp_ps::<_CMP_NLT_UQ>(cost, _mm256_set1_ps(f32::INFINITY)),
        );
        if _mm256_testz_ps(odd, odd) == 0 {
            return false;
        }
        let better = _mm256_cmp_ps::<_CMP_LT_OQ>(cost, st.best);
        st.best = _mm256_blendv_ps(st.best, cost, better);
        st.best_at = _mm256_castps_si256(_mm256_blendv_ps(
            _mm256_castsi256_ps(st.best_at),
            _mm256_castsi256_ps(st.at),
            better,
        ));
        st.at = _mm256_add_epi32(st.at, _mm256_set1_epi32(8));
        true
    }

    /// [`AxisCost::cost`] lane by lane: the same float32 operations in the same order.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn cost(pos: __m256, nb: __m256i, na: __m256i, m: &Model) -> __m256 {
        let two = _mm256_set1_ps(2.0);
        let below_area = _mm256_mul_ps(
            two,
            _mm256_add_ps(m.face, _mm256_mul_ps(_mm256_sub_ps(pos, m.lo), m.side)),
        );
        let above_area = _mm256_mul_ps(
            two,
            _mm256_add_ps(m.face, _mm256_mul_ps(_mm256_sub_ps(m.hi, pos), m.side)),
        );
        let pb = _mm256_mul_ps(below_area, m.inv_total);
        let pa = _mm256_mul_ps(above_area, m.inv_total);
        let zero = _mm256_setzero_si256();
        let empty = _mm256_or_si256(_mm256_cmpeq_epi32(nb, zero), _mm256_cmpeq_epi32(na, zero));
        let weight = _mm256_blendv_ps(
            _mm256_set1_ps(C_ISECT * (1.0 - 0.0)),
            _mm256_set1_ps(C_ISECT * (1.0 - EMPTY_BONUS)),
            _mm256_castsi256_ps(empty),
        );
        let sum = _mm256_add_ps(
            _mm256_mul_ps(pb, _mm256_cvtepi32_ps(nb)),
            _mm256_mul_ps(pa, _mm256_cvtepi32_ps(na)),
        );
        _mm256_add_ps(_mm256_set1_ps(C_TRAV), _mm256_mul_ps(weight, sum))
    }
}

#[cfg(test)]
mod tests {
    use super::super::fast_build::{sort_key, Ev};
    use super::super::sah::{self, AxisCost, END, FLAT, START};
    use super::sweep;
    use crate::base::geom::{Aabb, Vec3};

    /// The bits of a sweep's result, so that `-0.0` and `0.0` differ.
    fn bits(best: Option<(usize, f32, f32)>) -> Option<(usize, u32, u32)> {
        best.map(|(a, p, c)| (a, p.to_bits(), c.to_bits()))
    }

    /// This sweep (eight events at a time where the CPU has AVX2) against the scalar one on
    /// lists with many equal positions, `-0.0` beside `0.0`, with and without flat events,
    /// and with and without a plane found on an earlier axis.
    #[test]
    fn same_plane_as_the_scalar_sweep() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move |m: usize| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % m as u64) as usize
        };
        let at = [-1.0f32, -0.5, -0.0, 0.0, 0.25, 0.5, 0.75, 1.0, 2.0];
        for round in 0..3000 {
            let n = 1 + next(40);
            let mut ev = Vec::new();
            for k in 0..n {
                let (a, b) = (at[next(at.len())], at[next(at.len())]);
                let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
                let code = (k as u32) << 2;
                if lo == hi && round % 2 == 0 {
                    ev.push(Ev::new(lo, code | FLAT as u32));
                } else {
                    ev.push(Ev::new(lo, code | START as u32));
                    ev.push(Ev::new(
                        if lo == hi { hi + 0.125 } else { hi },
                        code | END as u32,
                    ));
                }
            }
            ev.sort_by_key(sort_key);
            let (lo, hi) = (at[next(4)], at[4 + next(5)]);
            let bounds = Aabb::new(Vec3::new(lo, -1.0, -2.0), Vec3::new(hi, 1.0, 0.5));
            let model = AxisCost::new(&bounds, 0).unwrap();
            let earlier = [None, Some((2, 0.5, 40.0 + next(80) as f32))][round / 2 % 2];
            let (mut a, mut b) = (earlier, earlier);
            sweep(&ev, n, 0, &model, &mut a);
            sah::sweep(&ev, n, 0, &model, &mut b);
            assert_eq!(bits(a), bits(b), "round {round}");
        }
    }
}
