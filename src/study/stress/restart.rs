//! Case 12: the Kd-restart traversal on the CPU (Foley and Sugerman 2005, the thesis' GPU
//! traversal, section 4.2.3) over the faithful tree, as the GPU runs it and as the thesis'
//! words read literally.
//!
//! The thesis gives the rules in words (section 4.2.2): "If tSplit is the smallest of the
//! three values (A), only the farthest node is traversed. If tSplit is the largest (C), the
//! closest node is traversed. If tSplit is between tMin and tMax (B), both"; "if a
//! ray-triangle intersection results in a positive hit in the closest node, then traversal
//! of the far node can be skipped"; and for the restart (4.2.3) "the ray position is
//! incremented" and the traversal restarts from the root.

use crate::accel::kdtree::KdTree;
use crate::base::error::Result;
use crate::base::geom::{keep_closer, Hit, Ray, Triangle};
use crate::base::intersect::{moller_trumbore, ray_box};
use crate::gpu::layout::kd::{self, KdPack, KdState};
use crate::gpu::layout::texels::TexLayout;
use crate::gpu::GpuOptions;

/// How a Kd-restart row reads the thesis' rules.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KdRule {
    /// As the GPU shader runs it (`glsl/trace_kd.frag`, [`crate::gpu::layout::kd`]): near
    /// only when `tSplit > tMax` or `tSplit <= 0` (the plane behind the origin), far only
    /// when `tSplit <= tMin`; a leaf's hit ends the ray when `t <= tMax` of the leaf; else
    /// restart with `tMin` = the leaf's `tMax`.
    Restart,
    /// Case A read literally: "tSplit is the smallest of the three" includes a plane
    /// behind the origin (`tSplit < 0 < tMin`), which sends the ray to the far child, the
    /// side it never enters: the near child's hits are lost.
    LiteralBehind,
    /// Case A read strictly (`tSplit < tMin`), `tSplit == tMin` being case B: after a
    /// restart `tMin` equals the `tSplit` that ended the last leaf, so the descent takes
    /// the near child, the same leaf, again: the ray never advances (stopped by the guard,
    /// counted unfinished).
    LiteralEqual,
    /// The early exit read literally: any hit in the leaf ends the ray, also one beyond the
    /// leaf's `tMax` (a triangle reaching into later nodes), though a nearer triangle may
    /// lie in the next leaf: wrong primitives.
    LiteralExit,
}

impl KdRule {
    pub const ALL: [KdRule; 4] = [
        KdRule::Restart,
        KdRule::LiteralBehind,
        KdRule::LiteralEqual,
        KdRule::LiteralExit,
    ];
    pub fn name(self) -> &'static str {
        match self {
            KdRule::Restart => "kd-restart",
            KdRule::LiteralBehind => "kd-lit-behind",
            KdRule::LiteralEqual => "kd-lit-equal",
            KdRule::LiteralExit => "kd-lit-exit",
        }
    }
    /// What the rule gets wrong, for the notes under the table.
    pub fn explains(self) -> &'static str {
        match self {
            KdRule::Restart => "the restart as shipped on the GPU (far only when tSplit <= tMin, near only when the plane is beyond tMax or behind the origin, early exit only within the leaf's tMax): it must, and does when this reads 0 and 0, answer as the stack traversal",
            KdRule::LiteralBehind => "\"tSplit is the smallest of the three -> far child\" taken literally also when the split plane is behind the origin (tSplit < 0): the ray is sent to the side it never enters and loses the near side's hits",
            KdRule::LiteralEqual => "\"smallest\" read strictly (tSplit < tMin): after a restart tMin equals the tSplit that closed the last leaf, so case B sends the ray into the same leaf again and it never advances (unfinished: stopped by the guard; on the GPU it would run until --max-passes)",
            KdRule::LiteralExit => "\"a positive hit in the closest node ends the traversal\" taken literally: a hit beyond the leaf's tMax (a triangle reaching into later nodes) ends the ray though a nearer triangle lies in the next leaf",
        }
    }
}

/// Restarts in a row that may leave `tMin` where it was (flat leaves, or several leaves
/// meeting at one point of the ray) before a literal reading's ray counts as stuck.
pub const RESTART_STALL: u32 = 66;
/// Node visits and triangle tests one Kd-restart ray may make before it counts as stuck.
pub const RESTART_GUARD: u32 = 1 << 22;

/// A faithful Kd-tree cast with one [`KdRule`] and Möller–Trumbore. [`KdRule::Restart`]
/// runs the GPU traversal itself, through its CPU decoder ([`KdPack::trace`], step for step
/// `glsl/trace_kd.frag`); the literal readings, which nothing else runs, through
/// [`literal`].
pub struct KdRestart {
    tree: KdTree,
    /// The packed tree, for [`KdRule::Restart`].
    pack: Option<KdPack>,
    layout: TexLayout,
    rule: KdRule,
}

impl KdRestart {
    /// The restart over `tree`, built over `tris` (the mesh's triangles); an error where
    /// the tree does not fit the GPU's texel indices.
    pub fn new(tree: KdTree, tris: &[Triangle], rule: KdRule) -> Result<KdRestart> {
        let pack = match rule {
            KdRule::Restart => Some(kd::pack(&tree, tris)?),
            _ => None,
        };
        let layout = TexLayout::new(GpuOptions::default().max_tex_width)?;
        Ok(KdRestart {
            tree,
            pack,
            layout,
            rule,
        })
    }

    /// The closest hit, or `None` when the ray stopped advancing ([`RESTART_GUARD`] steps,
    /// or for a literal reading more than [`RESTART_STALL`] restarts in a row without `tMin`
    /// growing).
    pub fn cast(&self, ray: &Ray) -> Option<Option<Hit>> {
        let Some((t_enter, t_exit)) = ray_box(ray, &self.tree.bounds, 0.0, f32::INFINITY) else {
            return Some(None);
        };
        // A NaN origin or a zero direction gets the interval (0, inf) from the slab test; the
        // restart would never reach its exit. Such a ray is not cast (the stack traversal
        // ends on its own; the GPU does not cast it either).
        if !t_exit.is_finite() {
            return Some(None);
        }
        match &self.pack {
            Some(pack) => {
                let (mut st, mut best) = (KdState::default(), None);
                pack.trace(self.layout, ray, &mut st, &mut best, RESTART_GUARD);
                st.finished().then_some(best)
            }
            None => literal(&self.tree, ray, self.rule, (t_enter, t_exit)),
        }
    }
}

/// The Kd-restart traversal with the thesis' rules read as `rule` says (a literal reading:
/// the shipped rules are the decoder's), over the ray's box interval `t_enter..t_exit`.
fn literal(
    tree: &KdTree,
    ray: &Ray,
    rule: KdRule,
    (t_enter, t_exit): (f32, f32),
) -> Option<Option<Hit>> {
    let (mut tmin, mut tmax) = (t_enter, t_exit);
    let mut best: Option<Hit> = None;
    let (mut node, mut steps, mut stalled) = (0usize, 0u32, 0u32);
    loop {
        steps += 1;
        if steps > RESTART_GUARD {
            return None;
        }
        let n = tree.nodes[node];
        if !n.is_leaf() {
            let a = n.axis as usize;
            let (o, d) = (ray.o[a], ray.d[a]);
            let l = n.index as usize;
            let below = o < n.split || (o == n.split && d <= 0.0);
            let (near, far) = if below { (l, l + 1) } else { (l + 1, l) };
            if ray.parallel[a] {
                node = near;
                continue;
            }
            let ts = (n.split - o) * ray.inv_d[a];
            let behind = ts <= 0.0 && rule != KdRule::LiteralBehind;
            let far_only = if rule == KdRule::LiteralEqual {
                ts < tmin
            } else {
                ts <= tmin
            };
            if ts > tmax || behind {
                node = near; // case C
            } else if far_only {
                node = far; // case A
            } else {
                node = near; // case B: the far side is left to a restart
                tmax = ts;
            }
            continue;
        }
        let first = n.index as usize;
        for &id in &tree.leaf_tris[first..first + n.count as usize] {
            steps += 1;
            if let Some(t) = moller_trumbore(ray, &tree.tris[id as usize]) {
                keep_closer(&mut best, Hit { t, prim: id });
            }
        }
        let done = match rule {
            KdRule::LiteralExit => best.is_some(),
            _ => matches!(best, Some(h) if h.t <= tmax),
        };
        if done || tmax >= t_exit {
            return Some(best);
        }
        // Not advanced (NaN included).
        if tmax.partial_cmp(&tmin) != Some(std::cmp::Ordering::Greater) {
            stalled += 1;
            if stalled > RESTART_STALL {
                return None;
            }
        } else {
            stalled = 0;
        }
        tmin = tmax;
        tmax = t_exit;
        node = 0;
    }
}
