//! A second GPU Kd-tree traversal beside the thesis' Kd-restart ([`super::kd`]): Kd-restart
//! with a **short stack** (Horn, Sugerman, Houston and Hanrahan 2007, "Interactive k-D tree
//! GPU raytracing"). Where the ray's segment is split at a node, the far child is pushed
//! with the segment's end; after a leaf without a close enough hit the ray pops the nearest
//! pushed child instead of descending again from the root. The stack holds two entries
//! (all one resume texel holds); pushing onto a full stack drops the bottom (farthest)
//! entry, and popping an empty stack restarts from the root as Kd-restart does, so the
//! answers are the same with any stack depth, and only the work differs.
//! `glsl/trace_kd_shortstack.frag` runs the state machine of [`KdPack::trace_short_stack`]
//! step for step.
//!
//! ## Packing
//!
//! The node texels of Figure 4-8 and the triangle textures, unchanged ([`super::kd`]).
//!
//! ## Resume state: two state textures (Figure 4-9's, plus the stack)
//!
//! | texture  | r                                   | g                         | b                   | a                   |
//! |----------|-------------------------------------|---------------------------|---------------------|---------------------|
//! | state 0  | `KD_FLAG` (as Figure 4-9)           | `KD_NODE` (as Figure 4-9) | `KD_TMIN`           | `KD_TMAX`           |
//! | state 1  | `KDS_NODE0`: top entry's node, or `KDS_EMPTY` (-1) | `KDS_TMAX0`: its segment end | `KDS_NODE1`: the entry below, or -1 | `KDS_TMAX1` |
//!
//! ## One loop iteration: one node visit or one triangle test
//!
//! - inner node: as Kd-restart (Figure 4-7's cases), except that where the segment is split
//!   the far child is pushed with the old `tMax` before the ray goes on to the near child
//!   with `tMax` = the split;
//! - end of a leaf: a hit no further than the leaf's `tMax`, or a leaf reaching the box exit,
//!   finishes the ray; otherwise pop: `tMin` = the leaf's `tMax`, node and `tMax` from the
//!   top entry; with the stack empty, restart from the root over `[tMax, box exit]`.

use super::kd::{KdPack, KdState, KD_FINISHED, KD_INDEX, KD_SPLIT, KD_TRAVERSE, KD_TYPE};
use crate::base::geom::{keep_closer, Aabb, Hit, Ray};
use crate::base::intersect::{moller_trumbore, ray_box};
use crate::gpu::layout::texels::{in_passes, TexLayout, CHANNELS};

/// State 1 channels.
pub const KDS_NODE0: usize = 0;
pub const KDS_TMAX0: usize = 1;
pub const KDS_NODE1: usize = 2;
pub const KDS_TMAX1: usize = 3;
/// The node of an empty stack entry.
pub const KDS_EMPTY: f32 = -1.0;
/// Entries the stack holds.
pub const KDS_DEPTH: usize = 2;

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define KDS_NODE0 {}\n#define KDS_TMAX0 {}\n#define KDS_NODE1 {}\n#define KDS_TMAX1 {}\n#define KDS_EMPTY {:.1}\n",
        CHANNELS[KDS_NODE0], CHANNELS[KDS_TMAX0], CHANNELS[KDS_NODE1], CHANNELS[KDS_TMAX1], KDS_EMPTY
    )
}

/// The short stack of one ray (state texture 1): `(node, tMax)`, top first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShortStack {
    pub entries: [(f32, f32); KDS_DEPTH],
}

impl Default for ShortStack {
    fn default() -> Self {
        ShortStack {
            entries: [(KDS_EMPTY, 0.0); KDS_DEPTH],
        }
    }
}

impl KdPack {
    /// One short-stack traversal pass of at most `iters` loop iterations, exactly as
    /// `glsl/trace_kd_shortstack.frag` runs it; returns the iterations used.
    pub fn trace_short_stack(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut KdState,
        stack: &mut ShortStack,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        let bx = ray_box(ray, &Aabb::new(self.min, self.max), 0.0, f32::INFINITY);
        let t_exit = bx.map_or(0.0, |b| b.1);
        if st.first_pass {
            st.first_pass = false;
            *stack = ShortStack::default();
            match bx {
                None => {
                    st.node = KD_FINISHED;
                    return 0;
                }
                Some((t0, t1)) => {
                    st.flag = KD_TRAVERSE;
                    st.node = 0.0;
                    st.t_min = t0;
                    st.t_max = t1;
                }
            }
        }
        let mut node = st.node as i32;
        let mut flag = st.flag as i32;
        let (mut t_min, mut t_max) = (st.t_min, st.t_max);
        let [(mut n0, mut m0), (mut n1, mut m1)] = stack.entries.map(|(n, m)| (n as i32, m));
        // The current leaf's triangles, when resuming inside a leaf.
        let (mut first, mut count) = (0i32, 0i32);
        if node >= 0 && flag >= 0 {
            let t = self.nodes.fetch(layout, node as u32);
            first = t[KD_INDEX] as i32;
            count = t[KD_TYPE] as i32;
        }
        let mut it = 0;
        while it < iters && node >= 0 {
            it += 1;
            let mut leaf_done = false;
            if flag < 0 {
                // Step: visit a node.
                let t = self.nodes.fetch(layout, node as u32);
                if t[KD_TYPE] < 0.0 {
                    let a = (-t[KD_TYPE]) as usize - 2;
                    let split = t[KD_SPLIT];
                    let left = t[KD_INDEX] as i32;
                    let (o, d) = (ray.o[a], ray.d[a]);
                    let below = o < split || (o == split && d <= 0.0);
                    let (near, far) = if below {
                        (left, left + 1)
                    } else {
                        (left + 1, left)
                    };
                    if ray.parallel[a] {
                        node = near;
                    } else {
                        let t_split = (split - o) * ray.inv_d[a];
                        if t_split > t_max || t_split <= 0.0 {
                            node = near;
                        } else if t_split <= t_min {
                            node = far;
                        } else {
                            // Push the far child (the bottom entry falls off).
                            (n1, m1) = (n0, m0);
                            (n0, m0) = (far, t_max);
                            node = near;
                            t_max = t_split;
                        }
                    }
                } else {
                    first = t[KD_INDEX] as i32;
                    count = t[KD_TYPE] as i32;
                    flag = 0;
                    leaf_done = count == 0;
                }
            } else {
                // Step: test the leaf's next triangle.
                let (tri, prim) = self.tris.fetch(layout, (first + flag) as u32);
                if let Some(t) = moller_trumbore(ray, &tri) {
                    keep_closer(best, Hit { t, prim });
                }
                flag += 1;
                leaf_done = flag >= count;
            }
            if leaf_done {
                // Step: end of a leaf: finish, pop, or restart past it.
                flag = KD_TRAVERSE as i32;
                if matches!(best, Some(h) if h.t <= t_max) || t_max >= t_exit {
                    node = KD_FINISHED as i32;
                } else if n0 >= 0 {
                    t_min = t_max;
                    node = n0;
                    t_max = m0;
                    (n0, m0) = (n1, m1);
                    n1 = KDS_EMPTY as i32;
                } else {
                    t_min = t_max;
                    t_max = t_exit;
                    node = 0;
                }
            }
        }
        st.flag = flag as f32;
        st.node = node as f32;
        st.t_min = t_min;
        st.t_max = t_max;
        stack.entries = [(n0 as f32, m0), (n1 as f32, m1)];
        it
    }

    /// The closest hit and the iteration count of the short-stack walk, in passes of
    /// `iters` iterations.
    pub fn intersect_short_stack(
        &self,
        layout: TexLayout,
        ray: &Ray,
        iters: u32,
    ) -> (Option<Hit>, u64) {
        in_passes(
            |(st, stack): &mut (KdState, ShortStack), best| {
                self.trace_short_stack(layout, ray, st, stack, best, iters)
            },
            |(st, _)| st.finished(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::super::kd::pack;
    use super::*;
    use crate::accel::kdtree::KdTree;
    use crate::accel::BuildParams;
    use crate::gpu::testkit;

    #[test]
    fn decoder_matches_the_cpu_kd_tree() {
        testkit::check_decoder(
            &testkit::kd_builds(),
            &[4096, 3],
            testkit::Cost::Unchecked,
            |mesh, params| {
                let tree = KdTree::build_with(mesh, params);
                let p = pack(&tree, &mesh.tris).unwrap();
                (tree, p)
            },
            |p, l, ray| p.intersect_short_stack(l, ray, u32::MAX),
        );
    }

    #[test]
    fn resuming_gives_the_same_answer_and_cost() {
        testkit::check_resume(
            |mesh| pack(&KdTree::build(mesh, &BuildParams::default()), &mesh.tris).unwrap(),
            |p, l, ray, iters| p.intersect_short_stack(l, ray, iters),
        );
    }

    #[test]
    fn the_short_stack_saves_iterations_over_kd_restart() {
        // Same answers as Kd-restart, never more work per ray, and less in total.
        let mesh = &testkit::meshes()[0];
        let tree = KdTree::build(mesh, &BuildParams::default());
        let p = pack(&tree, &mesh.tris).unwrap();
        let l = TexLayout::new(4096).unwrap();
        let (mut restart, mut short) = (0u64, 0u64);
        for ray in testkit::rays(mesh) {
            let (hr, cr) = p.intersect(l, &ray, u32::MAX);
            let (hs, cs) = p.intersect_short_stack(l, &ray, u32::MAX);
            assert!(
                testkit::agree(mesh, &ray, hr, hs),
                "{ray:?}: {hr:?} vs {hs:?}"
            );
            assert!(cs <= cr, "{ray:?}: {cs} > {cr} iterations");
            restart += cr;
            short += cs;
        }
        assert!(short < restart, "short stack {short} vs restart {restart}");
    }
}
