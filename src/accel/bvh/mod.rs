//! Bounding volume hierarchy (thesis section 4.3), built and traversed as the thesis says.
//!
//! **Build (4.3.1)**: top-down. A node's triangles are split at the mean of its bounding box
//! extents (the midpoint of the box) along an axis chosen round-robin by depth (X at the
//! root); each triangle goes to the side of its minimum vertex on that axis. When every
//! triangle lands on one side the next axis is tried, at most two more times; failing that
//! the triangles are divided evenly (first half, second half, in their current order). A node
//! with one or two triangles is a leaf. At most 2N - 1 nodes are preallocated.
//!
//! **CPU traversal (4.3.2)**: a stack; at an inner node both children are tested with the
//! Woo slab test, the nearer (by entry distance) is visited first and the other pushed with
//! its entry distance; a popped node whose entry lies beyond the closest hit found so far is
//! skipped (Figure 4-12), so traversal stops once the closest hit is nearer than every
//! pending node.

pub mod fast_build;
#[cfg(target_arch = "x86_64")]
pub(crate) mod packet;
pub mod sah;
pub mod tile;
pub mod wide;

use super::stack::Stack;
use super::{BuildParams, BuildStats, Counters, Method, StructId};
use crate::base::geom::{Aabb, Hit, Ray, Triangle, MISS};
use crate::base::intersect::{
    hit_by, nearer_first, pop_reached, ray_box, ray_box_conservative, Intersect,
};
use crate::scene::Mesh;
use std::sync::Arc;

/// One node, 32 bytes, in depth-first order (the root is node 0).
///
/// - inner node (`count == 0`): the left child is the next node (`self + 1`), the right
///   child is node `index`;
/// - leaf (`count` = 1 or 2): its triangles are `prims[index .. index + count]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvhNode {
    pub bounds: Aabb,
    pub index: u32,
    pub count: u32,
}

const _: () = assert!(std::mem::size_of::<BvhNode>() == 32);

impl BvhNode {
    pub fn is_leaf(&self) -> bool {
        self.count > 0
    }
}

pub struct Bvh {
    pub(crate) tris: Arc<[Triangle]>,
    /// Nodes in depth-first order, left subtree before right.
    pub nodes: Vec<BvhNode>,
    /// Primitive ids in leaf order.
    pub prims: Vec<u32>,
    depth: usize,
    /// Most triangles a leaf may hold: 2 for the thesis' build, `--sah-leaf-size` for SAH.
    pub max_leaf: usize,
    /// The ray–triangle test (`--intersect`); watertight also tests the boxes with
    /// [`ray_box_conservative`].
    pub intersect: Intersect,
    /// This structure's identity ([`StructId`]).
    pub(crate) id: StructId,
}

/// A triangle while building: its id, bounds and the minimum vertex that decides its side.
#[derive(Clone, Copy)]
struct Item {
    id: u32,
    bounds: Aabb,
}

impl Bvh {
    /// This structure's identity, unique in the process.
    pub fn id(&self) -> StructId {
        self.id
    }

    /// The build `params.method` names: the thesis' or [`sah::build`].
    /// The hierarchy keeps `params.intersect`.
    pub fn build_with(mesh: &Mesh, params: &BuildParams) -> Bvh {
        let mut bvh = match params.method {
            Method::Faithful => Self::build(mesh),
            // The same hierarchy as `sah::build`, built faster (tested in `fast_build`).
            Method::Sah => fast_build::build(mesh, params.sah_leaf_size),
        };
        bvh.intersect = params.intersect;
        bvh
    }

    /// The thesis' build (section 4.3.1).
    pub fn build(mesh: &Mesh) -> Bvh {
        let mut items: Vec<Item> = mesh
            .active
            .iter()
            .map(|&id| Item {
                id,
                bounds: mesh.tris[id as usize].bounds(),
            })
            .collect();
        let n = items.len();
        let mut nodes: Vec<BvhNode> = Vec::with_capacity(2 * n.max(1) - 1);
        let mut prims: Vec<u32> = Vec::with_capacity(n);
        let mut depth_max = 0;

        // Depth-first with an explicit stack (no recursion, so pathological inputs cannot
        // overflow the call stack). A task is a range of `items`, its depth, and the parent
        // whose right-child index must be patched when the task becomes a node.
        struct Task {
            start: usize,
            end: usize,
            depth: usize,
            patch: Option<usize>,
        }
        let mut tasks = vec![Task {
            start: 0,
            end: n,
            depth: 0,
            patch: None,
        }];
        while let Some(Task {
            start,
            end,
            depth,
            patch,
        }) = tasks.pop()
        {
            let me = nodes.len();
            if let Some(p) = patch {
                nodes[p].index = me as u32;
            }
            depth_max = depth_max.max(depth);
            let part = &mut items[start..end];
            let bounds = part.iter().fold(Aabb::EMPTY, |b, it| b.union(&it.bounds));
            if part.len() <= 2 {
                nodes.push(BvhNode {
                    bounds,
                    index: prims.len() as u32,
                    count: part.len() as u32,
                });
                prims.extend(part.iter().map(|it| it.id));
                continue;
            }
            let mid = split(part, &bounds, depth % 3);
            nodes.push(BvhNode {
                bounds,
                index: 0,
                count: 0,
            });
            // Right first on the stack so that the left child is the next node.
            tasks.push(Task {
                start: start + mid,
                end,
                depth: depth + 1,
                patch: Some(me),
            });
            tasks.push(Task {
                start,
                end: start + mid,
                depth: depth + 1,
                patch: None,
            });
        }
        Bvh {
            tris: mesh.tris.clone(),
            nodes,
            prims,
            depth: depth_max,
            max_leaf: 2,
            id: StructId::fresh(),
            intersect: Intersect::Mt,
        }
    }
}

/// Partition `part` by the thesis' rule and return the size of the left side (never 0 or
/// `part.len()`): split at the midpoint of `bounds` along `axis`, a triangle going left
/// when its minimum vertex lies below the split; if one side is empty try the next axis, at
/// most twice more; else halve the list.
fn split(part: &mut [Item], bounds: &Aabb, axis: usize) -> usize {
    for k in 0..3 {
        let a = (axis + k) % 3;
        let pos = (bounds.min[a] + bounds.max[a]) * 0.5;
        // Stable partition keeps file order within each side, so builds are deterministic.
        let (mut left, mut right): (Vec<Item>, Vec<Item>) =
            part.iter().partition(|it| it.bounds.min[a] < pos);
        let nl = left.len();
        if nl > 0 && nl < part.len() {
            left.append(&mut right);
            part.copy_from_slice(&left);
            return nl;
        }
    }
    part.len() / 2
}

impl Bvh {
    /// The traversal of section 4.3.2, its tests chosen at compile time (`WT`). With
    /// `--intersect watertight` the triangles are tested with
    /// [`crate::base::intersect::watertight`] and the children's boxes with
    /// [`ray_box_conservative`] (exit distances widened by pbrt-v4's `1 + 2 gamma(3)`), so
    /// that rounding never culls a box holding a hit.
    #[inline(always)]
    fn trace<const WT: bool>(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        self.walk::<WT, false>(ray, c)
    }

    /// The traversal ([`Self::trace`]); with `FIRST`, early termination (`--cpu-traversal
    /// first-hit`, an approximation, [`crate::accel::FirstHit`]): nearer child first, it
    /// ends at the first leaf that holds a hit (the closer of its triangles' hits). Exact
    /// where no two boxes along the ray overlap; otherwise a farther triangle may be
    /// returned.
    #[inline(always)]
    pub(crate) fn walk<const WT: bool, const FIRST: bool>(
        &self,
        ray: &Ray,
        c: &mut Counters,
    ) -> Option<Hit> {
        c.rays += 1;
        // The root's own box is not tested: an inner node tests its children's boxes, and a
        // root that is a leaf (a one- or two-triangle scene) costs only its triangle tests,
        // as the thesis observes for the Single Triangle (section 6.1.1).
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = Hit {
            t: f32::INFINITY,
            prim: MISS,
        };
        let mut stack: Stack<(u32, f32)> = Stack::new();
        let mut i = 0usize;
        loop {
            let node = &self.nodes[i];
            if node.is_leaf() {
                // Step: intersect the leaf's one or two triangles.
                let first = node.index as usize;
                for &id in &self.prims[first..first + node.count as usize] {
                    c.tri_tests += 1;
                    if let Some(t) = hit_by::<WT>(ray, &self.tris[id as usize]) {
                        if (Hit { t, prim: id }).closer_than(best.t, best.prim) {
                            best = Hit { t, prim: id };
                        }
                    }
                }
                if FIRST && best.prim != MISS {
                    return Some(best);
                }
            } else {
                // Step: test both children, visit the nearer, push the farther.
                let (l, r) = (i + 1, node.index as usize);
                c.nodes += 2;
                let (hl, hr) = if WT {
                    (
                        ray_box_conservative(ray, &self.nodes[l].bounds, 0.0, best.t),
                        ray_box_conservative(ray, &self.nodes[r].bounds, 0.0, best.t),
                    )
                } else {
                    (
                        ray_box(ray, &self.nodes[l].bounds, 0.0, best.t),
                        ray_box(ray, &self.nodes[r].bounds, 0.0, best.t),
                    )
                };
                let entry = |h: Option<(f32, f32)>| h.map(|(t0, _)| t0);
                if let Some((near, far)) = nearer_first((l, entry(hl)), (r, entry(hr))) {
                    if let Some(far) = far {
                        stack.push(far);
                    }
                    i = near;
                    continue;
                }
            }
            // Step: pop the next pending node whose entry is not beyond the closest hit.
            match pop_reached(|| stack.pop(), best.t) {
                Some(n) => i = n,
                None => return (best.prim != MISS).then_some(best),
            }
        }
    }
}

accel!(Bvh, "bvh", |b| BuildStats::tree(
    &b.nodes,
    BvhNode::is_leaf,
    b.prims.len(),
    b.depth
));

impl Bvh {
    /// Check the structure's invariants: depth-first layout, children inside their parent's
    /// box, every active triangle in exactly one leaf of one or two, at most 2N - 1 nodes.
    pub fn validate(&self, mesh: &Mesh) -> Result<(), String> {
        if self.nodes.len() > 2 * mesh.active.len() - 1 {
            return Err(format!(
                "{} nodes for {} triangles",
                self.nodes.len(),
                mesh.active.len()
            ));
        }
        let mut seen = vec![0u8; mesh.tris.len()];
        for (k, n) in self.nodes.iter().enumerate() {
            if n.is_leaf() {
                if n.count as usize > self.max_leaf {
                    return Err(format!("leaf {k} holds {} triangles", n.count));
                }
                for &id in &self.prims[n.index as usize..(n.index + n.count) as usize] {
                    seen[id as usize] += 1;
                    let b = mesh.tris[id as usize].bounds();
                    if b.union(&n.bounds) != n.bounds {
                        return Err(format!("triangle {id} sticks out of leaf {k}"));
                    }
                }
            } else {
                let (l, r) = (k + 1, n.index as usize);
                if r <= l || r >= self.nodes.len() {
                    return Err(format!("node {k}: right child {r} out of order"));
                }
                for c in [l, r] {
                    if self.nodes[c].bounds.union(&n.bounds) != n.bounds {
                        return Err(format!("node {c} sticks out of its parent {k}"));
                    }
                }
            }
        }
        for &id in &mesh.active {
            if seen[id as usize] != 1 {
                return Err(format!("triangle {id} is in {} leaves", seen[id as usize]));
            }
        }
        Ok(())
    }
}
