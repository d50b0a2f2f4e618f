//! A binned surface-area-heuristic BVH build (Wald 2007), the better method the thesis names
//! and did not use; built in parallel with rayon. It produces the same depth-first
//! [`BvhNode`] layout as the faithful build, so every traversal (CPU and GPU) runs on it
//! unchanged.
//!
//! At each node the triangles' centroids are put into [`BINS`] bins along each axis of the
//! centroid bounds; the split plane between bins with the least
//! `C_trav + (A_l N_l + A_r N_r) / A C_isect` wins, against the cost `N C_isect` of a leaf
//! (a leaf holds at most `max_leaf` triangles). When every centroid coincides, or below
//! depth [`MAX_SAH_DEPTH`], the node is halved by count instead, which bounds the depth.

use super::{Bvh, BvhNode};
use crate::accel::StructId;
use crate::base::geom::{Aabb, Vec3};
use crate::scene::Mesh;

/// Bins per axis.
pub const BINS: usize = 16;
/// Cost of a node visit relative to one ray–triangle test.
pub const C_TRAV: f32 = 1.0;
pub const C_ISECT: f32 = 1.0;
/// Below this depth the build falls back to halving by count (no pathological depth).
pub const MAX_SAH_DEPTH: usize = 48;
/// Subtrees with at least this many triangles are built on their own rayon task.
const PAR_MIN: usize = 2048;

#[derive(Clone, Copy)]
struct Item {
    id: u32,
    bounds: Aabb,
    centroid: Vec3,
}

impl Item {
    fn new(id: u32, bounds: Aabb) -> Item {
        Item {
            id,
            bounds,
            centroid: bounds.center(),
        }
    }
}

/// A subtree built on its own: nodes with indices local to the subtree, and its prims.
struct Sub {
    nodes: Vec<BvhNode>,
    prims: Vec<u32>,
    depth: usize,
}

pub fn build(mesh: &Mesh, max_leaf: usize) -> Bvh {
    let max_leaf = max_leaf.max(1);
    let mut items: Vec<Item> = mesh
        .active
        .iter()
        .map(|&id| Item::new(id, mesh.tris[id as usize].bounds()))
        .collect();
    let sub = build_sub(&mut items, 0, max_leaf);
    Bvh {
        tris: mesh.tris.clone(),
        nodes: sub.nodes,
        prims: sub.prims,
        depth: sub.depth,
        max_leaf,
        id: StructId::fresh(),
        intersect: Default::default(),
    }
}

fn build_sub(items: &mut [Item], depth: usize, max_leaf: usize) -> Sub {
    let bounds = items.iter().fold(Aabb::EMPTY, |b, it| b.union(&it.bounds));
    let leaf = |items: &[Item]| Sub {
        nodes: vec![BvhNode {
            bounds,
            index: 0,
            count: items.len() as u32,
        }],
        prims: items.iter().map(|it| it.id).collect(),
        depth,
    };
    if items.len() <= 1 {
        return leaf(items);
    }
    let mid = match choose_split(items, &bounds, depth, max_leaf) {
        Some(mid) => mid,
        None => return leaf(items),
    };
    let (l, r) = items.split_at_mut(mid);
    let (left, right) = if l.len() + r.len() >= PAR_MIN {
        rayon::join(
            || build_sub(l, depth + 1, max_leaf),
            || build_sub(r, depth + 1, max_leaf),
        )
    } else {
        (
            build_sub(l, depth + 1, max_leaf),
            build_sub(r, depth + 1, max_leaf),
        )
    };
    // Lay out [node, left subtree, right subtree], shifting the subtrees' local indices.
    let mut nodes = Vec::with_capacity(1 + left.nodes.len() + right.nodes.len());
    let right_at = 1 + left.nodes.len();
    nodes.push(BvhNode {
        bounds,
        index: right_at as u32,
        count: 0,
    });
    let shift = |n: &BvhNode, node_off: usize, prim_off: usize| BvhNode {
        index: n.index + if n.is_leaf() { prim_off } else { node_off } as u32,
        ..*n
    };
    nodes.extend(left.nodes.iter().map(|n| shift(n, 1, 0)));
    nodes.extend(
        right
            .nodes
            .iter()
            .map(|n| shift(n, right_at, left.prims.len())),
    );
    Sub {
        nodes,
        prims: [left.prims, right.prims].concat(),
        depth: left.depth.max(right.depth),
    }
}

/// Sort `items` by centroid along `axis` (ties by id) and return half their count: the split
/// by count.
fn halve(items: &mut [Item], axis: usize) -> usize {
    items.sort_unstable_by(|a, b| {
        a.centroid[axis]
            .total_cmp(&b.centroid[axis])
            .then(a.id.cmp(&b.id))
    });
    items.len() / 2
}

/// Partition `items` by the best SAH split and return the left count, or `None` for a leaf.
fn choose_split(items: &mut [Item], bounds: &Aabb, depth: usize, max_leaf: usize) -> Option<usize> {
    let n = items.len();
    let cb = items.iter().fold(Aabb::EMPTY, |mut b, it| {
        b.grow(it.centroid);
        b
    });
    let ext = cb.extent();
    if depth >= MAX_SAH_DEPTH || ext.max_element() <= 0.0 {
        // Coincident centroids or too deep: halve by count (or stop if small enough).
        if n <= max_leaf {
            return None;
        }
        return Some(halve(items, ext.max_position()));
    }
    let leaf_cost = n as f32 * C_ISECT;
    let parent_area = bounds.surface_area().max(f32::MIN_POSITIVE);
    let mut best = (f32::INFINITY, 0usize, 0usize); // cost, axis, bin boundary
    for axis in 0..3 {
        if ext[axis] <= 0.0 {
            continue;
        }
        let scale = BINS as f32 / ext[axis];
        let bin_of = |c: f32| (((c - cb.min[axis]) * scale) as usize).min(BINS - 1);
        let mut counts = [0usize; BINS];
        let mut boxes = [Aabb::EMPTY; BINS];
        for it in items.iter() {
            let b = bin_of(it.centroid[axis]);
            counts[b] += 1;
            boxes[b] = boxes[b].union(&it.bounds);
        }
        // Sweep from the right, then from the left, for the cost of each boundary.
        let mut right_area = [0f32; BINS];
        let mut right_count = [0usize; BINS];
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for b in (1..BINS).rev() {
            acc = acc.union(&boxes[b]);
            cnt += counts[b];
            right_area[b] = acc.surface_area();
            right_count[b] = cnt;
        }
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for b in 1..BINS {
            acc = acc.union(&boxes[b - 1]);
            cnt += counts[b - 1];
            if cnt == 0 || right_count[b] == 0 {
                continue;
            }
            let cost = C_TRAV
                + (acc.surface_area() * cnt as f32 + right_area[b] * right_count[b] as f32)
                    / parent_area
                    * C_ISECT;
            if cost < best.0 {
                best = (cost, axis, b);
            }
        }
    }
    if n <= max_leaf && leaf_cost <= best.0 {
        return None;
    }
    if !best.0.is_finite() {
        // Every centroid fell into one bin on every axis: halve by count.
        return Some(halve(items, ext.max_position()));
    }
    let (_, axis, boundary) = best;
    let scale = BINS as f32 / ext[axis];
    let mut i = 0;
    let mut j = n;
    // In-place partition: bins below the boundary to the left.
    while i < j {
        let b = (((items[i].centroid[axis] - cb.min[axis]) * scale) as usize).min(BINS - 1);
        if b < boundary {
            i += 1;
        } else {
            j -= 1;
            items.swap(i, j);
        }
    }
    Some(i)
}
