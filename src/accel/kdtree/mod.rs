//! Kd-tree (thesis section 4.2), built and traversed as the thesis says.

pub mod fast_build;
#[cfg(target_arch = "x86_64")]
pub(crate) mod packet;
pub mod sah;
mod sweep;

use super::{BuildParams, BuildStats, Counters, Kind, Method, StructId};
use crate::base::error::Result;
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle};
use crate::base::intersect::{hit_by, ray_box, ray_box_conservative, Intersect, T_WIDEN};
use crate::scene::Mesh;
use std::sync::Arc;

/// One node, 16 bytes. Children are stored side by side (right = left + 1), as in the GPU
/// layout of Figure 4-8; the root is node 0.
///
/// - inner node (`axis` 0, 1, 2 = X, Y, Z): split plane at `split`, left child `index`
///   (the half below the plane), right child `index + 1`;
/// - leaf (`axis == LEAF`): its triangles are `leaf_tris[index .. index + count]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KdNode {
    pub split: f32,
    pub axis: u32,
    pub index: u32,
    pub count: u32,
}

pub const LEAF: u32 = 3;
const _: () = assert!(std::mem::size_of::<KdNode>() == 16);

impl KdNode {
    pub fn is_leaf(&self) -> bool {
        self.axis == LEAF
    }
}

pub struct KdTree {
    pub(crate) tris: Arc<[Triangle]>,
    /// The scene's bounding box: the root node's volume.
    pub bounds: Aabb,
    pub nodes: Vec<KdNode>,
    /// Primitive ids, leaf after leaf (spanning triangles appear in every leaf they touch).
    pub leaf_tris: Vec<u32>,
    pub max_depth: usize,
    depth: usize,
    /// The ray–triangle test (`--intersect`); watertight also makes the traversal's own
    /// decisions conservative (see its traversal, `KdTree::trace`).
    pub intersect: Intersect,
    /// This structure's identity ([`StructId`]).
    pub(crate) id: StructId,
}

impl KdTree {
    /// This structure's identity, unique in the process.
    pub fn id(&self) -> StructId {
        self.id
    }

    /// The default maximum depth: `round(8 + 1.3 log2 n)` (pbrt's rule), at most 64.
    pub fn default_max_depth(n: usize) -> usize {
        ((8.0 + 1.3 * (n.max(1) as f64).log2()).round() as usize).min(64)
    }

    /// The build `params.method` names: the thesis' ([`KdTree::build`]) or [`sah::build`].
    /// The tree keeps `params.intersect`.
    pub fn build_with(mesh: &Mesh, params: &BuildParams) -> KdTree {
        let mut tree = match params.method {
            Method::Faithful => Self::build(mesh, params),
            // The same tree as `sah::build`, built in O(n log n) (tested in `fast_build`).
            Method::Sah => fast_build::build(
                mesh,
                params.sah_leaf_size,
                params
                    .kd_max_depth
                    .unwrap_or_else(|| Self::default_max_depth(mesh.active.len())),
            ),
        };
        tree.intersect = params.intersect;
        tree
    }

    /// Build as section 4.2.1 says: each node's box is split in equal halves, the axis chosen
    /// by depth (X at the root, then Y, Z, X, ...); a node with `kd_leaf_size` (10) or fewer
    /// triangles, or at the maximum depth, is a leaf; a triangle whose bounding box reaches
    /// into both halves goes into both children (one touching the plane counts as reaching
    /// it). One rule is added to keep builds bounded: a split that leaves every triangle in
    /// both children (coincident or stacked triangles) makes the node a leaf instead.
    pub fn build(mesh: &Mesh, params: &BuildParams) -> KdTree {
        let unlimited = BuildParams {
            memory: None,
            ..params.clone()
        };
        match Self::try_build(mesh, &unlimited) {
            Ok(t) => t,
            Err(_) => unreachable!("a build without a memory limit does not fail"),
        }
    }

    /// [`KdTree::build`] within [`BuildParams::memory`]: the nodes, the leaves' references
    /// and the triangle lists of the nodes still to split are counted as they grow, and a
    /// build that passes the limit stops with an input error naming its depth and leaf size.
    pub fn try_build(mesh: &Mesh, params: &BuildParams) -> Result<KdTree> {
        let max_depth = params
            .kd_max_depth
            .unwrap_or_else(|| Self::default_max_depth(mesh.active.len()))
            .min(64);
        let leaf_size = params.kd_leaf_size.max(1);
        let tb: Vec<Aabb> = mesh.tris.iter().map(|t| t.bounds()).collect();
        let mut nodes = vec![KdNode {
            split: 0.0,
            axis: LEAF,
            index: 0,
            count: 0,
        }];
        let mut leaf_tris = Vec::new();
        let mut depth_max = 0;
        // Task: node slot to fill, its box, its triangles, its depth.
        let mut tasks = vec![(0usize, mesh.bounds, mesh.active.clone(), 0usize)];
        // Ids held by `tasks`, and the bytes the build holds beyond its fixed arrays.
        let mut pending = mesh.active.len();
        let limit = params.memory.unwrap_or(u64::MAX);
        let fixed = super::estimate(Kind::Kd, mesh.active.len(), params).0;
        while let Some((slot, bounds, ids, depth)) = tasks.pop() {
            pending -= ids.len();
            let held = 16 * nodes.len() + 4 * (leaf_tris.len() + pending + 2 * ids.len());
            if fixed.saturating_add(held as u64) > limit {
                let cause = format!(
                    "at depth {depth} (--kd-max-depth {max_depth}, --kd-leaf-size {leaf_size}) its {} nodes and {} references",
                    nodes.len(),
                    leaf_tris.len() + pending + ids.len()
                );
                return Err(super::over_memory(
                    Kind::Kd,
                    &cause,
                    fixed + held as u64,
                    params,
                ));
            }
            depth_max = depth_max.max(depth);
            let mut make_leaf = ids.len() <= leaf_size || depth >= max_depth;
            let axis = depth % 3;
            let split = (bounds.min[axis] + bounds.max[axis]) * 0.5;
            let (mut left, mut right) = (Vec::new(), Vec::new());
            if !make_leaf {
                for &id in &ids {
                    let b = &tb[id as usize];
                    if b.min[axis] <= split {
                        left.push(id);
                    }
                    if b.max[axis] >= split {
                        right.push(id);
                    }
                }
                make_leaf = left.len() == ids.len() && right.len() == ids.len();
            }
            if make_leaf {
                nodes[slot] = KdNode {
                    split: 0.0,
                    axis: LEAF,
                    index: leaf_tris.len() as u32,
                    count: ids.len() as u32,
                };
                leaf_tris.extend_from_slice(&ids);
                continue;
            }
            let l = nodes.len();
            nodes.push(nodes[slot]);
            nodes.push(nodes[slot]);
            nodes[slot] = KdNode {
                split,
                axis: axis as u32,
                index: l as u32,
                count: 0,
            };
            let (mut lb, mut rb) = (bounds, bounds);
            lb.max[axis] = split;
            rb.min[axis] = split;
            pending += left.len() + right.len();
            tasks.push((l + 1, rb, right, depth + 1));
            tasks.push((l, lb, left, depth + 1));
        }
        Ok(KdTree {
            tris: mesh.tris.clone(),
            bounds: mesh.bounds,
            nodes,
            leaf_tris,
            max_depth,
            depth: depth_max,
            id: StructId::fresh(),
            intersect: params.intersect,
        })
    }
}

impl KdTree {
    /// Stack traversal with the three cases of Figure 4-7 (tMin, tSplit, tMax), its test
    /// chosen at compile time (`WT`): only the far child (A), both, near first with the far
    /// one pushed (B), or only the near child (C). A hit found in a leaf ends the traversal
    /// when it lies within that leaf's interval (the thesis' early exit on a hit in the near
    /// child); a hit beyond it (a triangle reaching into later nodes) is kept and checked
    /// again as nodes are popped.
    ///
    /// With `--intersect watertight` the triangles are tested with
    /// [`crate::base::intersect::watertight`], the root box with [`ray_box_conservative`],
    /// and every float decision is widened by [`T_WIDEN`] (pbrt-v4's `1 + 2 gamma(3)`)
    /// towards visiting more: near only when `tSplit > tMax W`, far only when
    /// `tSplit W < tMin` (a ray crossing the split plane within rounding of a node's entry or
    /// exit visits both children, so a hit on the plane, listed on one side only, is not
    /// lost), and a leaf's hit ends the traversal when `t <= tMax W`.
    #[inline(always)]
    fn trace<const WT: bool>(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        self.walk::<WT, false>(ray, c)
    }

    /// The traversal ([`Self::trace`]); with `FIRST`, early termination (`--cpu-traversal
    /// first-hit`, an approximation, [`crate::accel::FirstHit`]): front to back, it ends at
    /// the first leaf that holds a hit even where the hit lies beyond the leaf (a triangle
    /// reaching into later nodes, which may hold a closer one).
    #[inline(always)]
    pub(crate) fn walk<const WT: bool, const FIRST: bool>(
        &self,
        ray: &Ray,
        c: &mut Counters,
    ) -> Option<Hit> {
        c.rays += 1;
        let (mut tmin, mut tmax) = if WT {
            ray_box_conservative(ray, &self.bounds, 0.0, f32::INFINITY)?
        } else {
            ray_box(ray, &self.bounds, 0.0, f32::INFINITY)?
        };
        // The widening of the float decisions (1 in the thesis' mode).
        let w = if WT { T_WIDEN } else { 1.0 };
        let mut best: Option<Hit> = None;
        let mut stack = [(0u32, 0f32, 0f32); 65];
        let mut sp = 0usize;
        let mut i = 0usize;
        loop {
            c.nodes += 1;
            let node = self.nodes[i];
            if !node.is_leaf() {
                let a = node.axis as usize;
                let (o, d) = (ray.o[a], ray.d[a]);
                // The near child holds the origin (or, on the plane, the side it moves into).
                let below = o < node.split || (o == node.split && d <= 0.0);
                let (near, far) = if below {
                    (node.index as usize, node.index as usize + 1)
                } else {
                    (node.index as usize + 1, node.index as usize)
                };
                if ray.parallel[a] {
                    i = near;
                    continue;
                }
                let tsplit = (node.split - o) * ray.inv_d[a];
                if tsplit > tmax * w || tsplit <= 0.0 {
                    i = near; // case C
                } else if tsplit * w < tmin {
                    i = far; // case A
                } else {
                    // Case B. Watertight: `tsplit` may lie within rounding outside
                    // [tmin, tmax]; clamped, the stack stays ordered by entry distance.
                    let ts = if WT {
                        tsplit.max(tmin).min(tmax)
                    } else {
                        tsplit
                    };
                    stack[sp] = (far as u32, ts, tmax);
                    sp += 1;
                    i = near;
                    tmax = ts;
                }
                continue;
            }
            // Step: intersect the leaf's triangles.
            let first = node.index as usize;
            for &id in &self.leaf_tris[first..first + node.count as usize] {
                c.tri_tests += 1;
                if let Some(t) = hit_by::<WT>(ray, &self.tris[id as usize]) {
                    keep_closer(&mut best, Hit { t, prim: id });
                }
            }
            if matches!(best, Some(h) if FIRST || h.t <= tmax * w) {
                return best;
            }
            // Step: pop the next far child.
            if sp == 0 {
                return best;
            }
            sp -= 1;
            let (n, t0, t1) = stack[sp];
            if matches!(best, Some(h) if h.t < t0) {
                return best;
            }
            i = n as usize;
            tmin = t0;
            tmax = t1;
        }
    }
}

accel!(KdTree, "kd", |k| BuildStats::tree(
    &k.nodes,
    KdNode::is_leaf,
    k.leaf_tris.len(),
    k.depth
));
