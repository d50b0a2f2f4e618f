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
//! the farther subtrees. `glsl/trace_bvh_ordered.frag` runs [`BvhOrderedPack::trace`]'s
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
//! memory: the price of ordering without a stack.
//!
//! ## Resume state: one state texture, as Figure 4-15
//!
//! r (`BVH_NEXT`): the index of the next texel to visit *within the ray's sequence*
//! (0 .. N); the ray is finished when it reaches N. One loop iteration is one texel
//! visited (a box test or a triangle test), as in the escape walk.

use super::bvh::{BvhState, BVH_BOX, BVH_ESCAPE, BVH_FLAG, BVH_PRIM, BVH_TRI};
use crate::accel::bvh::Bvh;
use crate::base::error::{Error, Result};
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{moller_trumbore, ray_box};
use crate::gpu::layout::texels::{in_passes, index_f32, TexLayout, Texels, INDEX_LIMIT};

/// Threads, one per direction octant.
pub const OCTANTS: usize = 8;

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!("#define BVH_OCTANTS {OCTANTS}\n")
}

/// The octant of direction `d`: bit `a` set when `d[a] < 0`.
pub fn octant(d: Vec3) -> usize {
    (d.x < 0.0) as usize | ((d.y < 0.0) as usize) << 1 | ((d.z < 0.0) as usize) << 2
}

/// A BVH threaded once per octant, in the three textures of Figure 4-13.
#[derive(Clone, Debug)]
pub struct BvhOrderedPack {
    pub tex: [Texels; 3],
    /// Texels per sequence (`u_bvh_count`).
    pub count: usize,
}

/// Pack `bvh` built over `tris` (the mesh's triangles).
pub fn pack(bvh: &Bvh, tris: &[Triangle]) -> Result<BvhOrderedPack> {
    let n = bvh.nodes.len();
    // Texels per subtree (the escape offsets), whatever the order of the children.
    let mut size = vec![0usize; n];
    for i in (0..n).rev() {
        let node = &bvh.nodes[i];
        size[i] = if node.is_leaf() {
            node.count as usize
        } else {
            1 + size[i + 1] + size[node.index as usize]
        };
    }
    let count = size.first().copied().unwrap_or(0);
    if count * OCTANTS >= INDEX_LIMIT {
        return Err(Error::unavailable(format!(
            "bvh: {} texels in eight threads are more than a float32 index can address exactly (2^24 = {INDEX_LIMIT})",
            count * OCTANTS
        )));
    }
    // Each inner node's ordering axis, and whether its left child is the upper one.
    let order: Vec<(usize, bool)> = (0..n)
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
        .collect();
    let mut tex = [
        Texels::with_capacity(count * OCTANTS),
        Texels::with_capacity(count * OCTANTS),
        Texels::with_capacity(count * OCTANTS),
    ];
    for o in 0..OCTANTS {
        if n == 0 {
            break;
        }
        // Depth-first, the nearer child for octant `o` first.
        let mut todo = vec![0usize];
        while let Some(i) = todo.pop() {
            let node = &bvh.nodes[i];
            if node.is_leaf() {
                for &id in &bvh.prims[node.index as usize..(node.index + node.count) as usize] {
                    let t = &tris[id as usize];
                    let mut a = [t.v[0].x, t.v[0].y, t.v[0].z, 0.0];
                    let mut b = [t.v[1].x, t.v[1].y, t.v[1].z, 0.0];
                    a[BVH_FLAG] = BVH_TRI;
                    b[BVH_PRIM] = index_f32(id as usize, "bvh primitive id")?;
                    tex[0].push(a);
                    tex[1].push(b);
                    tex[2].push([t.v[2].x, t.v[2].y, t.v[2].z, 0.0]);
                }
            } else {
                let (lo, hi) = (node.bounds.min, node.bounds.max);
                let mut a = [lo.x, lo.y, lo.z, 0.0];
                let mut b = [hi.x, hi.y, hi.z, 0.0];
                a[BVH_FLAG] = BVH_BOX;
                b[BVH_ESCAPE] = index_f32(size[i], "bvh escape offset")?;
                tex[0].push(a);
                tex[1].push(b);
                tex[2].push([0.0; 4]);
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
    Ok(BvhOrderedPack { tex, count })
}

impl BvhOrderedPack {
    /// One traversal pass of at most `iters` loop iterations, exactly as the shader runs it;
    /// returns the iterations used. The ray is finished when `st.next` reaches the count.
    pub fn trace(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut BvhState,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        let count = self.count as i32;
        let base = (octant(ray.d) * self.count) as i32;
        let mut i = st.next as i32;
        let mut it = 0;
        while it < iters && i < count {
            it += 1;
            let a = self.tex[0].fetch(layout, (base + i) as u32);
            let b = self.tex[1].fetch(layout, (base + i) as u32);
            if a[BVH_FLAG] == BVH_BOX {
                // Step: test the box; enter it, or jump past the subtree.
                let bx = Aabb::new(Vec3::new(a[0], a[1], a[2]), Vec3::new(b[0], b[1], b[2]));
                let far = best.map_or(f32::INFINITY, |h| h.t);
                if ray_box(ray, &bx, 0.0, far).is_some() {
                    i += 1;
                } else {
                    i += b[BVH_ESCAPE] as i32;
                }
            } else {
                // Step: intersect the inline triangle.
                let c = self.tex[2].fetch(layout, (base + i) as u32);
                let tri = Triangle::new(
                    Vec3::new(a[0], a[1], a[2]),
                    Vec3::new(b[0], b[1], b[2]),
                    Vec3::new(c[0], c[1], c[2]),
                );
                if let Some(t) = moller_trumbore(ray, &tri) {
                    keep_closer(
                        best,
                        Hit {
                            t,
                            prim: b[BVH_PRIM] as u32,
                        },
                    );
                }
                i += 1;
            }
        }
        st.next = i as f32;
        it
    }

    /// The closest hit and the iteration count, in passes of `iters` iterations.
    pub fn intersect(&self, layout: TexLayout, ray: &Ray, iters: u32) -> (Option<Hit>, u64) {
        in_passes(
            |st, best| self.trace(layout, ray, st, best, iters),
            |st: &BvhState| st.next as usize >= self.count,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::testkit;

    #[test]
    fn decoder_matches_the_cpu_bvh() {
        testkit::check_decoder(
            &testkit::bvh_builds(),
            &[4096, 3],
            testkit::Cost::Unchecked,
            |mesh, params| {
                let bvh = Bvh::build_with(mesh, params);
                let p = pack(&bvh, &mesh.tris).unwrap();
                (bvh, p)
            },
            |p, l, ray| p.intersect(l, ray, u32::MAX),
        );
    }

    #[test]
    fn resuming_gives_the_same_answer_and_cost() {
        testkit::check_resume(
            |mesh| pack(&Bvh::build(mesh), &mesh.tris).unwrap(),
            |p, l, ray, iters| p.intersect(l, ray, iters),
        );
    }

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
