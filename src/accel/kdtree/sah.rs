//! An SAH Kd-tree build (after pbrt: Havran's cost model with an empty-space bonus), the
//! better method the thesis names in section 4.2.1 and did not use; subtrees are built in
//! parallel with rayon. It writes the same [`KdNode`] layout as the faithful build
//! (children side by side, right = left + 1), so every traversal, CPU and GPU, runs on it.
//!
//! At each node the candidate planes are the bounding-box faces of its triangles along
//! each axis; an edge sweep counts the triangles below and above every plane, and the plane
//! with the least `C_trav + (1 - b_empty) (A_below N_below + A_above N_above) / A C_isect`
//! wins against the leaf cost `N C_isect`. A split that costs more than a leaf is allowed
//! [`BAD_REFINES`] times along a path, as in pbrt, before the node becomes a leaf.

use super::{KdNode, KdTree, LEAF};
use crate::accel::StructId;
use crate::base::geom::Aabb;
use crate::scene::Mesh;

pub const C_TRAV: f32 = 1.0;
pub const C_ISECT: f32 = 80.0;
pub const EMPTY_BONUS: f32 = 0.5;
pub const BAD_REFINES: u32 = 3;
/// Subtrees with at least this many triangles are built on their own rayon task.
const PAR_MIN: usize = 1024;
const START: u8 = 0;
const END: u8 = 1;
const FLAT: u8 = 2;

struct Sub {
    nodes: Vec<KdNode>,
    leaf_tris: Vec<u32>,
    depth: usize,
}

pub fn build(mesh: &Mesh, max_leaf: usize, max_depth: usize) -> KdTree {
    let tb: Vec<Aabb> = mesh.tris.iter().map(|t| t.bounds()).collect();
    let ctx = Ctx {
        tb: &tb,
        max_leaf: max_leaf.max(1),
        max_depth: max_depth.min(64),
    };
    let sub = ctx.node(mesh.bounds, mesh.active.clone(), 0, 0);
    KdTree {
        tris: mesh.tris.clone(),
        bounds: mesh.bounds,
        nodes: sub.nodes,
        leaf_tris: sub.leaf_tris,
        max_depth: ctx.max_depth,
        depth: sub.depth,
        id: StructId::fresh(),
        intersect: Default::default(),
    }
}

struct Ctx<'a> {
    tb: &'a [Aabb],
    max_leaf: usize,
    max_depth: usize,
}

impl Ctx<'_> {
    fn leaf(&self, ids: Vec<u32>, depth: usize) -> Sub {
        Sub {
            nodes: vec![KdNode {
                split: 0.0,
                axis: LEAF,
                index: 0,
                count: ids.len() as u32,
            }],
            leaf_tris: ids,
            depth,
        }
    }

    fn node(&self, bounds: Aabb, ids: Vec<u32>, depth: usize, bad: u32) -> Sub {
        if ids.len() <= self.max_leaf || depth >= self.max_depth {
            return self.leaf(ids, depth);
        }
        let Some((axis, split, cost)) = self.best_plane(&bounds, &ids) else {
            return self.leaf(ids, depth);
        };
        let leaf_cost = C_ISECT * ids.len() as f32;
        let bad = bad + (cost > leaf_cost) as u32;
        if (cost > 4.0 * leaf_cost && ids.len() < 16) || bad >= BAD_REFINES {
            return self.leaf(ids, depth);
        }
        let (mut below, mut above) = (Vec::new(), Vec::new());
        for &id in &ids {
            let (lo, hi) = (
                self.tb[id as usize].min[axis],
                self.tb[id as usize].max[axis],
            );
            // A triangle goes to the side(s) it extends into; one that only touches the
            // plane from one side stays on that side, one lying in the plane goes to both.
            let flat = lo == split && hi == split;
            if lo < split || flat {
                below.push(id);
            }
            if hi > split || flat {
                above.push(id);
            }
        }
        if below.len() == ids.len() && above.len() == ids.len() {
            return self.leaf(ids, depth);
        }
        drop(ids);
        let (mut lb, mut rb) = (bounds, bounds);
        lb.max[axis] = split;
        rb.min[axis] = split;
        let (l, r) = if below.len() + above.len() >= PAR_MIN {
            rayon::join(
                || self.node(lb, below, depth + 1, bad),
                || self.node(rb, above, depth + 1, bad),
            )
        } else {
            (
                self.node(lb, below, depth + 1, bad),
                self.node(rb, above, depth + 1, bad),
            )
        };
        join(axis, split, l, r)
    }

    /// The cheapest plane by the SAH among the triangles' box faces inside the node.
    fn best_plane(&self, bounds: &Aabb, ids: &[u32]) -> Option<(usize, f32, f32)> {
        let ext = bounds.extent();
        let total = bounds.surface_area();
        if total <= 0.0 {
            return None;
        }
        let inv_total = 1.0 / total;
        let n = ids.len();
        let mut best: Option<(usize, f32, f32)> = None;
        let mut edges: Vec<(f32, u8)> = Vec::with_capacity(2 * n);
        for axis in 0..3 {
            if ext[axis] <= 0.0 {
                continue;
            }
            edges.clear();
            for &id in ids {
                let b = &self.tb[id as usize];
                if b.min[axis] == b.max[axis] {
                    edges.push((b.min[axis], FLAT));
                } else {
                    edges.push((b.min[axis], START));
                    edges.push((b.max[axis], END));
                }
            }
            edges.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
            let (o1, o2) = ((axis + 1) % 3, (axis + 2) % 3);
            // Sweep: `n_below` counts triangles with min < pos, `n_above` those with max > pos
            // (flat ones included until their position is passed).
            let (mut n_below, mut n_above) = (0usize, n);
            let mut k = 0;
            while k < edges.len() {
                let pos = edges[k].0;
                let (mut starts, mut ends, mut flats) = (0, 0, 0);
                let mut m = k;
                while m < edges.len() && edges[m].0 == pos {
                    match edges[m].1 {
                        START => starts += 1,
                        END => ends += 1,
                        _ => flats += 1,
                    }
                    m += 1;
                }
                n_above -= ends + flats;
                if pos > bounds.min[axis] && pos < bounds.max[axis] {
                    // Classified as in `node`: triangles lying in the plane go to both sides.
                    let (nb, na) = (n_below + flats, n_above + flats);
                    let below_area =
                        2.0 * (ext[o1] * ext[o2] + (pos - bounds.min[axis]) * (ext[o1] + ext[o2]));
                    let above_area =
                        2.0 * (ext[o1] * ext[o2] + (bounds.max[axis] - pos) * (ext[o1] + ext[o2]));
                    let (pb, pa) = (below_area * inv_total, above_area * inv_total);
                    let bonus = if nb == 0 || na == 0 { EMPTY_BONUS } else { 0.0 };
                    let cost = C_TRAV + C_ISECT * (1.0 - bonus) * (pb * nb as f32 + pa * na as f32);
                    if best.is_none_or(|b| cost < b.2) {
                        best = Some((axis, pos, cost));
                    }
                }
                n_below += starts + flats;
                k = m;
            }
        }
        best
    }
}

/// Lay out `[node, left root, right root, left rest.., right rest..]`, remapping the
/// subtrees' local indices so that every node's children stay side by side.
fn join(axis: usize, split: f32, l: Sub, r: Sub) -> Sub {
    let (nl, nr) = (l.nodes.len(), r.nodes.len());
    // Local index k of the left subtree: 0 -> 1, k >= 1 -> k + 2.
    let map_l = |k: u32| if k == 0 { 1 } else { k + 2 };
    // Local index k of the right subtree: 0 -> 2, k >= 1 -> k + 2 + (nl - 1).
    let map_r = |k: u32| if k == 0 { 2 } else { k + 2 + (nl as u32 - 1) };
    let fix = |n: &KdNode, map: &dyn Fn(u32) -> u32, leaf_off: u32| {
        if n.axis == LEAF {
            KdNode {
                index: n.index + leaf_off,
                ..*n
            }
        } else {
            KdNode {
                index: map(n.index),
                ..*n
            }
        }
    };
    let loff = l.leaf_tris.len() as u32;
    let mut nodes = Vec::with_capacity(1 + nl + nr);
    nodes.push(KdNode {
        split,
        axis: axis as u32,
        index: 1,
        count: 0,
    });
    nodes.push(fix(&l.nodes[0], &map_l, 0));
    nodes.push(fix(&r.nodes[0], &map_r, loff));
    nodes.extend(l.nodes[1..].iter().map(|n| fix(n, &map_l, 0)));
    nodes.extend(r.nodes[1..].iter().map(|n| fix(n, &map_r, loff)));
    let mut leaf_tris = l.leaf_tris;
    leaf_tris.extend_from_slice(&r.leaf_tris);
    Sub {
        nodes,
        leaf_tris,
        depth: l.depth.max(r.depth),
    }
}
