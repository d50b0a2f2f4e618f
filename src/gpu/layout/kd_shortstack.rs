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
//! The nodes (`KD_FLAG`, `KD_NODE`, `KDS_NODE0`, `KDS_NODE1`) are integers in the node
//! texels' [`IndexCoding`](crate::gpu::layout::texels::IndexCoding); the distances floats.
//!
//! ## One loop iteration: one node visit or one triangle test
//!
//! - inner node: as Kd-restart (Figure 4-7's cases), except that where the segment is split
//!   the far child is pushed with the old `tMax` before the ray goes on to the near child
//!   with `tMax` = the split;
//! - end of a leaf: a hit no further than the leaf's `tMax`, or a leaf reaching the box exit,
//!   finishes the ray; otherwise pop: `tMin` = the leaf's `tMax`, node and `tMax` from the
//!   top entry; with the stack empty, restart from the root over `[tMax, box exit]`.

use super::kd::{KdPack, KdState, KD_FINISHED, KD_TRAVERSE};
use crate::base::geom::{Hit, Ray};
use crate::base::intersect::Intersect;
use crate::gpu::layout::texels::{in_passes, TexLayout, CHANNELS};

/// State 1 channels.
pub const KDS_NODE0: usize = 0;
pub const KDS_TMAX0: usize = 1;
pub const KDS_NODE1: usize = 2;
pub const KDS_TMAX1: usize = 3;
/// The node of an empty stack entry.
pub const KDS_EMPTY: i32 = -1;
/// Entries the stack holds.
pub const KDS_DEPTH: usize = 2;

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define KDS_NODE0 {}\n#define KDS_TMAX0 {}\n#define KDS_NODE1 {}\n#define KDS_TMAX1 {}\n#define KDS_EMPTY {}\n",
        CHANNELS[KDS_NODE0], CHANNELS[KDS_TMAX0], CHANNELS[KDS_NODE1], CHANNELS[KDS_TMAX1], KDS_EMPTY
    )
}

/// The short stack of one ray (state texture 1, its nodes decoded): `(node, tMax)`, top
/// first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShortStack {
    pub entries: [(i32, f32); KDS_DEPTH],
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
    /// `glsl/trace_kd_shortstack.frag` runs it (with the thesis' tests); returns the
    /// iterations used.
    pub fn trace_short_stack(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut KdState,
        stack: &mut ShortStack,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        if st.first_pass {
            *stack = ShortStack::default();
        }
        let Some((t_exit, mut w)) = self.resume(layout, ray, Intersect::Mt, st) else {
            return 0;
        };
        // (node, tMax), top first.
        let mut entries = stack.entries;
        let mut it = 0;
        while it < iters && w.node >= 0 {
            it += 1;
            // Push the far child of a split segment (the bottom entry falls off).
            let push = |far, t_max| entries = [(far, t_max), entries[0]];
            if w.step(self, layout, ray, w.t_max, best, push) {
                // Step: end of a leaf: finish, pop, or restart past it.
                w.flag = KD_TRAVERSE;
                if matches!(best, Some(h) if h.t <= w.t_max) || w.t_max >= t_exit {
                    w.node = KD_FINISHED;
                } else if entries[0].0 >= 0 {
                    w.t_min = w.t_max;
                    (w.node, w.t_max) = entries[0];
                    entries = [entries[1], (KDS_EMPTY, entries[1].1)];
                } else {
                    w.restart(t_exit);
                }
            }
        }
        w.store(st);
        stack.entries = entries;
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
