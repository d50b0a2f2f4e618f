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
pub(super) const START: u8 = 0;
pub(super) const END: u8 = 1;
pub(super) const FLAT: u8 = 2;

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
        let n = ids.len();
        let mut best: Option<(usize, f32, f32)> = None;
        let mut edges: Vec<(f32, u8)> = Vec::with_capacity(2 * n);
        for axis in 0..3 {
            let Some(model) = AxisCost::new(bounds, axis) else {
                continue;
            };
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
            sweep(&edges, n, axis, &model, &mut best);
        }
        best
    }
}

/// An edge event of the sweep: a triangle's box face, [`START`], [`END`] or [`FLAT`].
pub(super) trait Edge {
    fn pos(&self) -> f32;
    fn kind(&self) -> u8;
}

impl Edge for (f32, u8) {
    fn pos(&self) -> f32 {
        self.0
    }
    fn kind(&self) -> u8 {
        self.1
    }
}

/// The sweep over one axis' events of `n` triangles, sorted by position: `n_below` counts
/// the triangles with min < pos, `n_above` those with max > pos (flat ones included until
/// their position is passed); each plane inside the box replaces `best` where strictly
/// cheaper (so the first cheapest wins).
pub(super) fn sweep<E: Edge>(
    edges: &[E],
    n: usize,
    axis: usize,
    model: &AxisCost,
    best: &mut Option<(usize, f32, f32)>,
) {
    let (mut n_below, mut n_above) = (0usize, n);
    let mut k = 0;
    while k < edges.len() {
        let pos = edges[k].pos();
        let (mut starts, mut ends, mut flats) = (0, 0, 0);
        // Branch-free counts: the kinds come in no predictable order.
        for e in edges[k..].iter().take_while(|e| e.pos() == pos) {
            let kind = e.kind();
            starts += (kind == START) as usize;
            ends += (kind == END) as usize;
            flats += (kind == FLAT) as usize;
        }
        k += starts + ends + flats;
        n_above -= ends + flats;
        if model.inside(pos) {
            // Classified as in `node`: triangles lying in the plane go to both sides.
            let cost = model.cost(pos, n_below + flats, n_above + flats);
            if best.is_none_or(|b| cost < b.2) {
                *best = Some((axis, pos, cost));
            }
        }
        n_below += starts + flats;
    }
}

/// The SAH cost of planes across one axis of a node's box (shared with
/// [`super::fast_build`], so that both builds compute every cost with the same float32
/// operations).
pub(super) struct AxisCost {
    pub(super) lo: f32,
    pub(super) hi: f32,
    /// The area of the box's face across the axis and the perimeter factor beside it.
    pub(super) face: f32,
    pub(super) side: f32,
    pub(super) inv_total: f32,
}

impl AxisCost {
    /// `None` where the box is flat along `axis` or has no area.
    pub(super) fn new(bounds: &Aabb, axis: usize) -> Option<AxisCost> {
        let ext = bounds.extent();
        let total = bounds.surface_area();
        if total <= 0.0 || ext[axis] <= 0.0 {
            return None;
        }
        let (o1, o2) = ((axis + 1) % 3, (axis + 2) % 3);
        Some(AxisCost {
            lo: bounds.min[axis],
            hi: bounds.max[axis],
            face: ext[o1] * ext[o2],
            side: ext[o1] + ext[o2],
            inv_total: 1.0 / total,
        })
    }

    /// Whether a plane at `pos` lies strictly inside the box (a candidate).
    #[inline(always)]
    pub(super) fn inside(&self, pos: f32) -> bool {
        pos > self.lo && pos < self.hi
    }

    /// `C_trav + (1 - b_empty) (A_below N_below + A_above N_above) / A C_isect` for the
    /// plane at `pos` with `nb` triangles below and `na` above.
    #[inline(always)]
    pub(super) fn cost(&self, pos: f32, nb: usize, na: usize) -> f32 {
        let below_area = 2.0 * (self.face + (pos - self.lo) * self.side);
        let above_area = 2.0 * (self.face + (self.hi - pos) * self.side);
        let (pb, pa) = (below_area * self.inv_total, above_area * self.inv_total);
        let bonus = if nb == 0 || na == 0 { EMPTY_BONUS } else { 0.0 };
        C_TRAV + C_ISECT * (1.0 - bonus) * (pb * nb as f32 + pa * na as f32)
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
