//! Eight-ray packets through a [`Bvh`] for coherent primary rays (`--cpu-traversal packet`),
//! beside the thesis' one-ray traversal and giving the same answer ray for ray (the packet,
//! the triangle layout and the fallback are in [`crate::accel::packet`]).
//!
//! The packet walks the hierarchy as one: at an inner node both children's boxes are tested
//! for every lane still active (AVX2, eight lanes at once); a child is entered with the
//! lanes whose slab interval `[0, best t]` is not empty, the nearer child (by the smallest
//! entry distance of its lanes) first, the other pushed with its lanes and their entry
//! distances; a popped node keeps only the lanes whose entry is not beyond their own closest
//! hit (the scalar traversal's Figure 4-12 rule, per lane). A leaf's triangles are tested
//! for the active lanes with Möller–Trumbore.
//!
//! **Same answer.** Every floating-point operation a lane performs is the scalar code's, in
//! the same order and without fused multiply-adds: the slab distances
//! `(side - o) / d` as `(side - o) * (1 / d)`, the per-axis near and far sides picked by
//! the sign of the direction (here as the min and max of the two products, which is the
//! same value: the products are ordered as `1 / d` is signed, and no NaN arises), and
//! [`crate::base::intersect::moller_trumbore`]'s vector form, `s = o - v0` and `q = s x e1`
//! being shared by the eight lanes because the origin is. A lane's hit is the least
//! `(t, prim id)` ([`crate::base::geom::Hit::closer_than`]) over the triangles tested for
//! it, as in the scalar traversal; both test every triangle whose box the ray's slab
//! interval up to its closest hit reaches, so they agree (checked against the scalar
//! traversal and the naive caster in `tests/fast_cpu.rs`). Where a lane cannot take this
//! path the whole packet is cast ray by ray through [`Bvh::intersect`](crate::accel::Accel::intersect),
//! the thesis' own code: a direction component that is zero or subnormal (the slab test's
//! careful path), a hierarchy built for `--intersect watertight`, or a CPU without AVX2.
//!
//! **Work counters** are kept per lane as the scalar traversal keeps them: two box tests per
//! inner node and one test per triangle, counted for the lanes active there.

use crate::accel::bvh::{Bvh, BvhNode};
use crate::accel::packet::simd::{Best, Lanes};
use crate::accel::packet::{PTri, Packet, PacketHits, LANES};
use crate::accel::stack::Stack;
use std::arch::x86_64::*;

/// A pending node: its lanes (all-ones or zero per lane) and their entry distances.
#[derive(Clone, Copy)]
struct Entry {
    node: u32,
    mask: [f32; LANES],
    te: [f32; LANES],
}

/// The packet's hits; `None` when a lane has a zero or subnormal direction component
/// (`Ray::any_parallel`: the slab test's careful path), which the scalar traversal then
/// casts.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn trace(bvh: &Bvh, tris: &[PTri], p: &Packet) -> Option<PacketHits> {
    let nodes = &bvh.nodes;
    if nodes.is_empty() || p.valid == 0 {
        return Some(PacketHits::default());
    }
    let lanes = Lanes::load(p)?;
    let mut best = Best::new();
    let mut stack: Stack<Entry> = Stack::new();
    let (mut i, mut act) = (0usize, lanes.valid);
    loop {
        let node = nodes.get_unchecked(i);
        if node.count == 0 {
            // Step: test both children, enter the nearer, push the farther.
            best.visit(act, 2);
            if let Some(next) = children(nodes, i, &lanes, act, &best, &mut stack) {
                (i, act) = next;
                continue;
            }
        } else {
            // Step: the leaf's triangles for the active lanes.
            let first = node.index as usize;
            best.leaf(
                &lanes,
                tris.get_unchecked(first..first + node.count as usize),
                act,
            );
        }
        // Step: pop the next node with a lane whose entry is not beyond its closest hit.
        match pop(&mut stack, best.t) {
            Some(next) => (i, act) = next,
            None => return Some(best.hits()),
        }
    }
}

/// The children of inner node `i` for the lanes of `act`: the child to enter next with
/// its lanes (the other pushed when both are hit), or `None` when no lane hits either.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn children(
    nodes: &[BvhNode],
    i: usize,
    lanes: &Lanes,
    act: __m256,
    best: &Best,
    stack: &mut Stack<Entry>,
) -> Option<(usize, __m256)> {
    let (l, r) = (i + 1, nodes.get_unchecked(i).index as usize);
    let slab = |n: usize| {
        let (t0, t1) = lanes.slab(&nodes.get_unchecked(n).bounds, best.t);
        (_mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(t0, t1), act), t0)
    };
    let ((hl, tl), (hr, tr)) = (slab(l), slab(r));
    match (_mm256_movemask_ps(hl) != 0, _mm256_movemask_ps(hr) != 0) {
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
            Some((near, nm))
        }
        (true, false) => Some((l, hl)),
        (false, true) => Some((r, hr)),
        (false, false) => None,
    }
}

/// The least entry distance over the lanes of `m`.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn least(t: __m256, m: __m256) -> f32 {
    let v = _mm256_blendv_ps(_mm256_set1_ps(f32::INFINITY), t, m);
    let v = _mm_min_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let v = _mm_min_ps(v, _mm_movehl_ps(v, v));
    let v = _mm_min_ss(v, _mm_shuffle_ps::<1>(v, v));
    _mm_cvtss_f32(v)
}

/// The next pending node that holds a lane whose entry is not beyond its closest hit
/// `tb`, with those lanes; `None` when the stack runs out.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pop(stack: &mut Stack<Entry>, tb: __m256) -> Option<(usize, __m256)> {
    while let Some(e) = stack.pop() {
        let m = _mm256_and_ps(
            _mm256_loadu_ps(e.mask.as_ptr()),
            _mm256_cmp_ps::<_CMP_LE_OQ>(_mm256_loadu_ps(e.te.as_ptr()), tb),
        );
        if _mm256_movemask_ps(m) != 0 {
            return Some((e.node as usize, m));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use crate::accel::bvh::Bvh;
    use crate::accel::packet::{Packet, PacketBvh, LANES};
    use crate::accel::{BuildParams, Method};
    use crate::base::geom::Vec3;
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
