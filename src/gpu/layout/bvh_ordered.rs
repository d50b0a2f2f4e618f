//! A second GPU BVH traversal beside the thesis' escape-index walk ([`super::bvh`]):
//! **nearer child first**, still stackless, by threading the tree once per ray-direction
//! octant (after the multiple-threaded BVH of Hachisuka 2015, "Implementing a practical
//! rendering system using GLSL", which threads it per major direction). Each thread is a
//! texel sequence exactly as Figure 4-13 lays it out, walked exactly as Figure 4-14 walks
//! it (a box miss adds the escape offset); what differs is the order of each inner node's
//! two children in the sequence: the one a ray of that octant meets first comes first. A
//! ray picks the thread of its direction's octant and walks it; the resume state is the
//! Figure 4-15 index, so it fits the same one texel. Visiting the nearer child first finds
//! a close hit early, and the box test over `[0, closest hit so far]` then culls more of
//! the farther subtrees. `glsl/trace_bvh_ordered.frag` runs [`BvhWalk::trace`]'s
//! state machine step for step.
//!
//! ## Which child is nearer
//!
//! Decided per inner node from the ray's direction along one axis chosen when packing (the
//! axis along which the two children's box centres lie farthest apart, as pbrt orders by
//! its split axis): the child whose centre is lower along that axis comes first for a ray
//! moving up it (`d >= 0`, so -0 counts as up), the other one for a ray moving down.
//!
//! ## Packing: eight Figure 4-13 sequences, one after the other, in the same three textures
//!
//! | texels                  | what                                                          |
//! |-------------------------|---------------------------------------------------------------|
//! | `o N .. (o + 1) N`      | the tree threaded for octant `o` (N = `u_bvh_count` texels)   |
//!
//! Octant `o` has bit `a` set when the direction is negative (`d < 0`) along axis `a`
//! (bit 0 x, bit 1 y, bit 2 z). Within a sequence every texel is as in Figure 4-13 (inner:
//! box min and `BVH_FLAG` = `BVH_BOX` / box max and `BVH_ESCAPE`; triangle: v0 and
//! `BVH_FLAG` = `BVH_TRI` / v1 and `BVH_PRIM` / v2), with the same channel constants; the
//! escape offset is relative, so it needs no rebasing. Eight times the escape layout's
//! memory: the price of ordering without a stack. The integers are coded as in the escape
//! layout ([`IndexCoding`]: the thesis' floats unless a thread's texels or the triangles
//! reach 2^24); the shaders address texel `o N + i` with GLSL ints, so `8 N` must stay
//! below [`BITS_LIMIT`].
//!
//! ## Resume state: one state texture, as Figure 4-15
//!
//! r (`BVH_NEXT`): the index of the next texel to visit *within the ray's sequence*
//! (0 .. N); the ray is finished when it reaches N. One loop iteration is one texel
//! visited (a box test or a triangle test), as in the escape walk.

use super::bvh::{push_node, subtree_texels, textures, BvhWalk, Sequence};
use crate::accel::bvh::Bvh;
use crate::base::error::{Error, Result};
use crate::base::geom::{Ray, Triangle, Vec3};
use crate::base::intersect::Intersect;
use crate::gpu::layout::texels::{axis_bit, IndexCoding, Texels, BITS_LIMIT};

/// Threads, one per direction octant.
pub const OCTANTS: usize = 8;

/// The octant of direction `d`: bit `a` ([`axis_bit`]) set when `d[a] < 0`.
pub fn octant(d: Vec3) -> usize {
    (0..3)
        .filter(|&a| d[a] < 0.0)
        .map(|a| axis_bit(a) as usize)
        .sum()
}

/// A BVH threaded once per octant, in the three textures of Figure 4-13.
#[derive(Clone, Debug)]
pub struct BvhOrderedPack {
    pub tex: [Texels; 3],
    /// Texels per sequence (`u_bvh_count`).
    pub count: usize,
    /// How the integers are stored.
    pub coding: IndexCoding,
}

/// Each inner node's ordering axis, and whether its left child is the upper one along it
/// (leaves: unused).
fn orders(bvh: &Bvh) -> Vec<(usize, bool)> {
    (0..bvh.nodes.len())
        .map(|i| {
            let node = &bvh.nodes[i];
            if node.is_leaf() {
                return (0, false);
            }
            let (l, r) = (
                &bvh.nodes[i + 1].bounds,
                &bvh.nodes[node.index as usize].bounds,
            );
            let (cl, cr) = (l.min + l.max, r.min + r.max);
            let gap = (cr - cl).abs();
            let axis = if gap.x >= gap.y && gap.x >= gap.z {
                0
            } else if gap.y >= gap.z {
                1
            } else {
                2
            };
            (axis, cl[axis] > cr[axis])
        })
        .collect()
}

/// Pack `bvh` built over `tris` (the mesh's triangles), with the thesis' float indices
/// where they are exact.
pub fn pack(bvh: &Bvh, tris: &[Triangle]) -> Result<BvhOrderedPack> {
    pack_with(bvh, tris, false)
}

/// As [`pack`], with the bit coding of indices even where floats would be exact when
/// `force_bits` is set.
pub fn pack_with(bvh: &Bvh, tris: &[Triangle], force_bits: bool) -> Result<BvhOrderedPack> {
    // Texels per subtree (the escape offsets), whatever the order of the children.
    let size = subtree_texels(bvh);
    let count = size.first().copied().unwrap_or(0);
    if count * OCTANTS >= BITS_LIMIT {
        return Err(Error::unavailable(format!(
            "bvh: {} texels in eight threads are more than a GLSL int addresses (limit {BITS_LIMIT})",
            count * OCTANTS
        )));
    }
    // Escape offsets and the next texel within a thread; primitive ids.
    let coding = IndexCoding::for_max(count.max(tris.len()), force_bits, "bvh")?;
    let order = orders(bvh);
    let mut tex = textures(count * OCTANTS);
    for o in 0..OCTANTS {
        if bvh.nodes.is_empty() {
            break;
        }
        // Depth-first, the nearer child for octant `o` first.
        let mut todo = vec![0usize];
        while let Some(i) = todo.pop() {
            push_node(&mut tex, bvh, i, tris, (size[i], coding))?;
            let node = &bvh.nodes[i];
            if !node.is_leaf() {
                let (axis, swap) = order[i];
                let up = o >> axis & 1 == 0;
                let (first, second) = if up != swap {
                    (i + 1, node.index as usize)
                } else {
                    (node.index as usize, i + 1)
                };
                todo.push(second);
                todo.push(first);
            }
        }
        debug_assert_eq!(tex[0].len(), (o + 1) * count);
    }
    Ok(BvhOrderedPack { tex, count, coding })
}

impl BvhWalk for BvhOrderedPack {
    /// The thread of `ray`'s octant, walked with the thesis' tests (the shader's box test is
    /// the branch-free `ray_box_hit`, the same answer).
    fn sequence(&self, ray: &Ray) -> Sequence<'_> {
        Sequence {
            tex: &self.tex,
            base: (octant(ray.d) * self.count) as u32,
            count: self.count,
            coding: self.coding,
            intersect: Intersect::Mt,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::bvh::{BVH_BOX, BVH_ESCAPE, BVH_FLAG};
    use super::*;
    use crate::gpu::layout::texels::TexLayout;
    use crate::gpu::testkit;

    #[test]
    fn every_thread_is_a_figure_4_13_sequence_of_the_same_tree() {
        for mesh in testkit::meshes() {
            let bvh = Bvh::build(&mesh);
            let p = pack(&bvh, &mesh.tris).unwrap();
            let e = super::super::bvh::pack(&bvh, &mesh.tris).unwrap();
            assert_eq!(p.count, e.count());
            assert_eq!(p.tex[0].len(), OCTANTS * e.count());
            // Octant 0 (all directions up) with every left child lower is the escape
            // layout itself; in general each thread holds the same texels in another order.
            for o in 0..OCTANTS {
                let key =
                    |t: &[Texels; 3], k: usize| [0, 1, 2].map(|x| t[x].data[k].map(f32::to_bits));
                let mut a: Vec<_> = (0..p.count).map(|k| key(&p.tex, o * p.count + k)).collect();
                let mut b: Vec<_> = (0..p.count).map(|k| key(&e.tex, k)).collect();
                a.sort_unstable();
                b.sort_unstable();
                assert_eq!(a, b, "{} octant {o}", mesh.name);
                if p.count > 0 && p.tex[0].data[o * p.count][BVH_FLAG] == BVH_BOX {
                    assert_eq!(p.tex[1].data[o * p.count][BVH_ESCAPE] as usize, p.count);
                }
            }
        }
    }

    #[test]
    fn ordering_costs_fewer_iterations_than_the_escape_walk() {
        // A cost check, not a correctness one: the point of ordering, on the bunny's
        // primary rays.
        let mesh = &testkit::meshes()[0];
        let bvh = Bvh::build(mesh);
        let o = pack(&bvh, &mesh.tris).unwrap();
        let e = super::super::bvh::pack(&bvh, &mesh.tris).unwrap();
        let l = TexLayout::new(4096).unwrap();
        let g = crate::base::camera::Camera::default_for(&mesh.bounds)
            .raygen(32, 32)
            .unwrap();
        let (mut co, mut ce) = (0u64, 0u64);
        for j in 0..32 {
            for i in 0..32 {
                let ray = g.ray(i, j);
                let (ho, ko) = o.intersect(l, &ray, u32::MAX);
                let (he, ke) = e.intersect(l, &ray, u32::MAX);
                assert_eq!(ho, he);
                co += ko;
                ce += ke;
            }
        }
        assert!(co < ce, "ordered {co} vs escape {ce} iterations");
    }
}
