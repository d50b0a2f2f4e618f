//! The SAH Kd-tree of [`super::sah`], built in O(n log n): the same tree node for node and
//! leaf list for leaf list (tested below against [`super::sah::build`]), with the edge
//! events sorted once at the root (after Wald and Havran 2006) instead of at every node.
//!
//! Every decision is [`super::sah`]'s, computed with the same float32 operations: the
//! candidate planes (the triangles' unclipped box faces), the sweep that counts the
//! triangles below and above each plane with equal positions taken together, the cost and
//! its ties (the first cheapest, axis by axis, position by position), the classification
//! and the leaf rules. What changes is the bookkeeping:
//!
//! - each node holds its triangles' edge events per axis already sorted, so the sweep is a
//!   linear pass ([`super::sweep`], eight events at a time); a split partitions the three
//!   lists stably into its children's, which stay sorted, and since the boxes are not
//!   clipped a child's events are its parent's; a child that the leaf rules make a leaf
//!   before any sweep (by its count or its depth) gets its triangles only;
//! - a triangle is named in the events by its index in the node's own list (global ids
//!   ascending, as [`super::sah`]'s lists are), so classification reads a small array of
//!   the node's, not the scene's triangle boxes;
//! - subtrees below [`PAR_MIN`] triangles are built depth-first on one stack of lists (a
//!   node's children are written above its own lists and overwritten once built) with
//!   scratch arrays reused from node to node, so they allocate nothing per node, and are
//!   written straight into one node array in the final layout; the levels built in
//!   parallel are assembled once at the end (in parallel too), instead of every level
//!   copying its children's arrays;
//! - the levels split in parallel write the child below's lists over their node's own (each
//!   axis' events within that axis' range, so a node's three ranges need not touch) and
//!   allocate only the child above's; large lists are allocated zeroed and untouched, with
//!   huge pages asked for, so that no pass fills them before they are written;
//! - a large node sweeps and splits its three axes on their own rayon tasks;
//! - the root's events are sorted by a radix sort, three axes at once.

use super::sah::{AxisCost, Edge, BAD_REFINES, C_ISECT, END, FLAT, START};
use super::sweep::{classify_blocks, sweep};
use super::{KdNode, KdTree, LEAF};
use crate::accel::StructId;
use crate::base::geom::Aabb;
use crate::scene::Mesh;
use rayon::prelude::*;
use std::ops::Range;

/// Nodes with at least this many triangles split their children on their own rayon tasks.
pub const PAR_MIN: usize = 16384;
/// Nodes with at least this many events sweep and split their three axes on their own
/// rayon tasks.
const PAR_AXES: usize = 1 << 16;
/// Event codes hold a triangle's index in its node's list above two bits of kind.
const MAX_TRIS: usize = 1 << 30;

/// An edge event: a triangle's box face on one axis, its position's bits in the low half
/// and `code = local index << 2 | kind` in the high half, so that an event is moved with
/// one 64-bit load and store. In memory (x86 is little-endian) the position comes first
/// and the code second: [`super::sweep`] loads eight at a time.
#[derive(Clone, Copy)]
#[repr(transparent)]
pub(super) struct Ev(u64);

const BLANK: Ev = Ev(0);

impl Ev {
    pub(super) fn new(pos: f32, code: u32) -> Ev {
        Ev(pos.to_bits() as u64 | (code as u64) << 32)
    }

    fn code(self) -> u32 {
        (self.0 >> 32) as u32
    }

    fn local(self) -> usize {
        (self.code() >> 2) as usize
    }

    /// This event with its triangle's local index `local` (any bits above 30 are lost).
    fn renumbered(self, local: u32) -> Ev {
        Ev(self.0 & ((1 << 34) - 1) | (local as u64) << 34)
    }
}

impl Edge for Ev {
    fn pos(&self) -> f32 {
        f32::from_bits(self.0 as u32)
    }
    fn kind(&self) -> u8 {
        (self.code() & 3) as u8
    }
}

/// Triangle lists (global ids, ascending) and event lists (each sorted by position) of
/// nodes, which name their parts by [`Node`]'s ranges.
#[derive(Default)]
struct Store {
    ids: Vec<u32>,
    ev: Vec<Ev>,
}

/// A node to build: its box and its lists' ranges in a [`Store`].
struct Node {
    bounds: Aabb,
    ids: Range<usize>,
    /// The X, Y and Z events, one after another.
    ev: [Range<usize>; 3],
}

impl Node {
    fn len(&self) -> usize {
        self.ids.len()
    }

    /// Its events on the three axes.
    fn events(&self) -> usize {
        self.ev.iter().map(|r| r.len()).sum()
    }
}

/// The arrays of a split, reused from node to node: each triangle's sides and its index in
/// each child's list.
#[derive(Default)]
struct Scratch {
    sides: Vec<u8>,
    local: Vec<[u32; 2]>,
}

/// A plane chosen by [`Ctx::decide`]: its axis and position, the refinements that cost more
/// than a leaf so far, and the triangles on each side.
struct Split {
    axis: usize,
    pos: f32,
    bad: u32,
    counts: [usize; 2],
}

/// Where [`partition_lists`] writes a child's lists, each with one spare slot for its branch-free
/// writes; `events` is false for a child without events (a leaf by the rules).
struct Out<'a> {
    ids: &'a mut [u32],
    ev: &'a mut [Ev],
    events: bool,
}

/// What [`partition_lists`] wrote of a child: its triangles and its events on each axis.
#[derive(Clone, Copy)]
struct Written {
    ids: usize,
    ev: [usize; 3],
}

impl Written {
    /// The child's node, its lists written at `ids` and `ev` on in its store.
    fn node(self, bounds: Aabb, ids: usize, ev: usize) -> Node {
        let [x, y, z] = self.ev;
        Node {
            bounds,
            ids: ids..ids + self.ids,
            ev: [ev..ev + x, ev + x..ev + x + y, ev + x + y..ev + x + y + z],
        }
    }
}

/// A subtree in the final layout with indices local to it (its root is node 0).
#[derive(Default)]
struct Seq {
    nodes: Vec<KdNode>,
    leaf_tris: Vec<u32>,
    depth: usize,
}

/// What [`Ctx::seq`] works with: its stack of lists, its scratch arrays and its subtree.
struct Work {
    st: Store,
    scratch: Scratch,
    seq: Seq,
}

/// The upper levels, built in parallel, assembled once at the end.
enum Part {
    Seq(Seq),
    Join(usize, f32, Box<Part>, Box<Part>),
}

/// The same tree as [`super::sah::build`]`(mesh, max_leaf, max_depth)`.
pub fn build(mesh: &Mesh, max_leaf: usize, max_depth: usize) -> KdTree {
    if mesh.active.len() >= MAX_TRIS {
        // More triangles than an event can name: the same tree, built the slow way.
        return super::sah::build(mesh, max_leaf, max_depth);
    }
    let ctx = Ctx {
        max_leaf: max_leaf.max(1),
        max_depth: max_depth.min(64),
    };
    let (store, node) = root(mesh);
    let part = ctx.part(store, node, 0, 0);
    let (n, l) = size(&part);
    let mut nodes = zeroed_nodes(1 + n);
    let mut leaf_tris = zeroed_u32(l);
    let (root, rest) = nodes.split_at_mut(1);
    let depth = place(part, &mut root[0], rest, 1, &mut leaf_tris, 0);
    KdTree {
        tris: mesh.tris.clone(),
        bounds: mesh.bounds,
        nodes,
        leaf_tris,
        max_depth: ctx.max_depth,
        depth,
        id: StructId::fresh(),
        intersect: Default::default(),
    }
}

/// The root: every active triangle, its events sorted once per axis.
fn root(mesh: &Mesh) -> (Store, Node) {
    let ids = mesh.active.clone();
    let bounds = |k: usize| mesh.tris[ids[k] as usize].bounds();
    // Each axis' events: two per triangle less one per triangle flat on it.
    let flats = (0..ids.len())
        .into_par_iter()
        .map(|k| {
            let b = bounds(k);
            [0, 1, 2].map(|a| (b.min[a] == b.max[a]) as usize)
        })
        .reduce(|| [0; 3], |x, y| [x[0] + y[0], x[1] + y[1], x[2] + y[2]]);
    let [nx, ny, nz] = flats.map(|f| 2 * ids.len() - f);
    let mut ev = zeroed_events(nx + ny + nz);
    let (x, yz) = ev.split_at_mut(nx);
    let (y, z) = yz.split_at_mut(ny);
    let sort = |axis: usize, out: &mut [Ev]| {
        radix_sort(
            ids.len(),
            |k| {
                let b = bounds(k);
                (b.min[axis], b.max[axis])
            },
            out,
        )
    };
    rayon::join(|| sort(0, x), || rayon::join(|| sort(1, y), || sort(2, z)));
    let node = Node {
        bounds: mesh.bounds,
        ids: 0..ids.len(),
        ev: [0..nx, nx..nx + ny, nx + ny..nx + ny + nz],
    };
    (Store { ids, ev }, node)
}

/// Call `f` with the events of the boxes `(lo, hi)` of triangles `0..n` on one axis, in
/// triangle order.
fn for_events(n: usize, range: impl Fn(usize) -> (f32, f32), mut f: impl FnMut(Ev)) {
    for k in 0..n {
        let code = (k as u32) << 2;
        let (lo, hi) = range(k);
        if lo == hi {
            f(Ev::new(lo, code | FLAT as u32));
        } else {
            f(Ev::new(lo, code | START as u32));
            f(Ev::new(hi, code | END as u32));
        }
    }
}

/// The root's order: by position (as `f32::total_cmp`), the starts after the other events
/// of their position (the order [`super::sweep`] counts in; children keep it).
pub(super) fn sort_key(e: &Ev) -> u64 {
    let bits = e.0 as u32;
    // `total_cmp`'s key: negative numbers' magnitude bits flipped, then the sign.
    let total = (bits ^ ((((bits as i32) >> 31) as u32) >> 1)) ^ (1 << 31);
    (total as u64) << 1 | (e.kind() == START) as u64
}

/// The events of the boxes `range(k)` of triangles `0..n` on one axis, sorted by
/// [`sort_key`] into `out` (as long): a least significant digit radix sort of the key's 33
/// bits, 11 a pass, whose first pass reads the boxes (the three axes are sorted at once,
/// one thread each).
fn radix_sort(n: usize, range: impl Fn(usize) -> (f32, f32), out: &mut [Ev]) {
    const BITS: u32 = 11;
    const DIGITS: usize = 1 << BITS;
    let digit = |e: &Ev, pass: u32| (sort_key(e) >> (pass * BITS)) as usize & (DIGITS - 1);
    let mut counts = vec![[0usize; DIGITS]; 3];
    for_events(n, &range, |e| {
        for (pass, c) in counts.iter_mut().enumerate() {
            c[digit(&e, pass as u32)] += 1;
        }
    });
    // A pass where every key has the same digit keeps the order: skipped.
    let passes: Vec<u32> = (0..3)
        .filter(|&p| !counts[p as usize].contains(&out.len()))
        .collect();
    for c in &mut counts {
        // Each digit's first slot.
        let mut sum = 0;
        for slot in c.iter_mut() {
            (*slot, sum) = (sum, sum + *slot);
        }
    }
    let Some((&first, rest)) = passes.split_first() else {
        let mut k = 0;
        for_events(n, &range, |e| {
            out[k] = e;
            k += 1;
        });
        return;
    };
    // The passes alternate between `tmp` and `out`, the last one writing `out`.
    let mut tmp = zeroed_events(if rest.is_empty() { 0 } else { out.len() });
    let (mut src, mut dst): (&mut [Ev], &mut [Ev]) = match rest.len() % 2 {
        0 => (&mut tmp, out),
        _ => (out, &mut tmp),
    };
    let c = &mut counts[first as usize];
    for_events(n, &range, |e| {
        let d = digit(&e, first);
        dst[c[d]] = e;
        c[d] += 1;
    });
    for &pass in rest {
        (src, dst) = (dst, src);
        let c = &mut counts[pass as usize];
        for e in src.iter() {
            let d = digit(e, pass);
            dst[c[d]] = *e;
            c[d] += 1;
        }
    }
}

fn leaf_node(index: u32, count: u32) -> KdNode {
    KdNode {
        split: 0.0,
        axis: LEAF,
        index,
        count,
    }
}

fn inner(axis: usize, split: f32, left: usize) -> KdNode {
    KdNode {
        split,
        axis: axis as u32,
        index: left as u32,
        count: 0,
    }
}

struct Ctx {
    max_leaf: usize,
    max_depth: usize,
}

impl Ctx {
    /// Whether a node of `n` triangles at `depth` is a leaf before any sweep.
    fn small(&self, n: usize, depth: usize) -> bool {
        n <= self.max_leaf || depth >= self.max_depth
    }

    /// [`super::sah`]'s rules: the plane to split `nd` at (with `scratch.sides`
    /// classified), or `None` for a leaf: when small, deep, without a plane, too costly,
    /// or when the plane leaves every triangle on both sides.
    fn decide(
        &self,
        st: &Store,
        nd: &Node,
        (depth, bad): (usize, u32),
        scratch: &mut Scratch,
    ) -> Option<Split> {
        let n = nd.len();
        if self.small(n, depth) {
            return None;
        }
        let (axis, pos, cost) = best_plane(st, nd)?;
        let leaf_cost = C_ISECT * n as f32;
        let bad = bad + (cost > leaf_cost) as u32;
        if (cost > 4.0 * leaf_cost && n < 16) || bad >= BAD_REFINES {
            return None;
        }
        let counts = classify(&st.ev[nd.ev[axis].clone()], n, pos, &mut scratch.sides);
        (counts[0] < n || counts[1] < n).then_some(Split {
            axis,
            pos,
            bad,
            counts,
        })
    }

    /// Which children of a node at `depth` split as `s` need their events.
    fn events(&self, s: &Split, depth: usize) -> [bool; 2] {
        s.counts.map(|c| !self.small(c, depth + 1))
    }

    /// A subtree: split in parallel down to [`PAR_MIN`] triangles, then built in sequence
    /// with `st` as its stack.
    fn part(&self, st: Store, nd: Node, depth: usize, bad: u32) -> Part {
        let mut seq = Seq::default();
        seq.nodes.push(leaf_node(0, 0));
        let mut scratch = Scratch::default();
        if nd.len() < PAR_MIN {
            let top = (st.ids.len(), st.ev.len());
            let mut work = Work { st, scratch, seq };
            self.seq(&mut work, top, nd, (depth, bad), 0);
            return Part::Seq(work.seq);
        }
        let Some(s) = self.decide(&st, &nd, (depth, bad), &mut scratch) else {
            leaf(&st, &nd, depth, 0, &mut seq);
            return Part::Seq(seq);
        };
        let events = self.events(&s, depth);
        let (sb, below, sa, above) = split_in_place(st, &nd, &s, events, &mut scratch);
        let (l, r) = rayon::join(
            || self.part(sb, below, depth + 1, s.bad),
            || self.part(sa, above, depth + 1, s.bad),
        );
        Part::Join(s.axis, s.pos, Box::new(l), Box::new(r))
    }

    /// Build `nd` into `w.seq.nodes[slot]`, its children's pair appended, then the left
    /// subtree's rest, then the right's (the layout of [`super::sah`]'s `join`). The
    /// children's lists are written on `w.st` from `top` on (`nd`'s lie below it), and the
    /// space is reused once they are built.
    fn seq(
        &self,
        w: &mut Work,
        top: (usize, usize),
        nd: Node,
        (depth, bad): (usize, u32),
        slot: usize,
    ) {
        let Some(s) = self.decide(&w.st, &nd, (depth, bad), &mut w.scratch) else {
            return leaf(&w.st, &nd, depth, slot, &mut w.seq);
        };
        let events = self.events(&s, depth);
        let (below, above, top) = split_on_stack(&mut w.st, top, &nd, &s, events, &mut w.scratch);
        let c = w.seq.nodes.len();
        w.seq.nodes[slot] = inner(s.axis, s.pos, c);
        w.seq.nodes.extend([leaf_node(0, 0); 2]);
        self.seq(w, top, below, (depth + 1, s.bad), c);
        self.seq(w, top, above, (depth + 1, s.bad), c + 1);
    }
}

/// The children's event list sizes at most: two events per axis of each triangle, and
/// at most the parent's `e`; plus the spare slot.
fn room(e: usize, n: usize) -> usize {
    e.min(6 * n) + 1
}

/// The boxes below and above the plane at `pos` on `axis`.
fn child_bounds(bounds: &Aabb, axis: usize, pos: f32) -> [Aabb; 2] {
    let (mut lb, mut ub) = (*bounds, *bounds);
    lb.max[axis] = pos;
    ub.min[axis] = pos;
    [lb, ub]
}

/// Split `nd` as `s` says into children written on `st` from `top` on: below's lists,
/// then above's, each with room for all it may hold; the top above them is returned.
fn split_on_stack(
    st: &mut Store,
    top: (usize, usize),
    nd: &Node,
    s: &Split,
    events: [bool; 2],
    scratch: &mut Scratch,
) -> (Node, Node, (usize, usize)) {
    let e = nd.events();
    let ids_room = s.counts.map(|c| c + 1);
    let ev_room = [0, 1].map(|k| if events[k] { room(e, s.counts[k]) } else { 0 });
    let end = (
        top.0 + ids_room[0] + ids_room[1],
        top.1 + ev_room[0] + ev_room[1],
    );
    if st.ids.len() < end.0 {
        st.ids.resize(end.0, 0);
    }
    if st.ev.len() < end.1 {
        st.ev.resize(end.1, BLANK);
    }
    let (ids, ids_up) = st.ids.split_at_mut(top.0);
    let (ev, ev_up) = st.ev.split_at_mut(top.1);
    let (ids_b, ids_a) = ids_up.split_at_mut(ids_room[0]);
    let (ev_b, ev_a) = ev_up.split_at_mut(ev_room[0]);
    let outs = [
        Out {
            ids: ids_b,
            ev: ev_b,
            events: events[0],
        },
        Out {
            ids: ids_a,
            ev: ev_a,
            events: events[1],
        },
    ];
    let [wb, wa] = partition_lists(ids, ev, nd, scratch, outs);
    let [lb, ub] = child_bounds(&nd.bounds, s.axis, s.pos);
    let below = wb.node(lb, top.0, top.1);
    let above = wa.node(ub, top.0 + ids_room[0], top.1 + ev_room[0]);
    (below, above, end)
}

/// Split `nd`, the whole of `st` (its lists each start where their range does), as `s`
/// says, for [`Ctx::part`]: the child below is written over `nd`'s own lists and keeps
/// `st`, so that the large upper levels fault in and zero only the fresh store of the
/// child above. Each axis' events stay in their own range (the child below's start where
/// `nd`'s do, the child above's in a slot per axis), so that the axes of a large node can
/// be split on their own rayon tasks.
fn split_in_place(
    mut st: Store,
    nd: &Node,
    s: &Split,
    events: [bool; 2],
    scratch: &mut Scratch,
) -> (Store, Node, Store, Node) {
    let mut up = Store {
        ids: zeroed_u32(s.counts[1] + 1),
        ev: Vec::new(),
    };
    let [nb, na] = split_ids_in_place(&mut st.ids, nd.ids.clone(), scratch, &mut up.ids);
    // Room for the child above's events on each axis, with a spare slot.
    let room = nd.ev.clone().map(|r| match events[1] {
        true => r.len().min(2 * na) + 1,
        false => 0,
    });
    up.ev = zeroed_events(room.iter().sum());
    let [(bx, ax), (by, ay), (bz, az)] =
        split_axes_in_place(&mut st.ev, nd, &scratch.local, &mut up.ev, room, events);
    let [ux, uy] = [room[0], room[0] + room[1]];
    let [lb, ub] = child_bounds(&nd.bounds, s.axis, s.pos);
    let [rx, ry, rz] = nd.ev.clone();
    let below = Node {
        bounds: lb,
        ids: nd.ids.start..nd.ids.start + nb,
        ev: [
            rx.start..rx.start + bx,
            ry.start..ry.start + by,
            rz.start..rz.start + bz,
        ],
    };
    let above = Node {
        bounds: ub,
        ids: 0..na,
        ev: [0..ax, ux..ux + ay, uy..uy + az],
    };
    // The stores end where their nodes' lists do ([`Ctx::seq`] stacks children above).
    st.ids.truncate(below.ids.end);
    st.ev.truncate(below.ev[2].end);
    up.ids.truncate(na);
    up.ev.truncate(above.ev[2].end);
    (st, below, up, above)
}

/// [`split_axis_in_place`] of `nd`'s three axes in `ev`, the child above's into `up` in
/// slots of `room` events per axis, on three rayon tasks for a large node. Returns the
/// counts written per axis.
fn split_axes_in_place(
    ev: &mut [Ev],
    nd: &Node,
    local: &[[u32; 2]],
    up: &mut [Ev],
    room: [usize; 3],
    events: [bool; 2],
) -> [(usize, usize); 3] {
    let [rx, ry, rz] = nd.ev.clone();
    // The ranges are in axis order and apart, as is every node's.
    let (head, z) = ev.split_at_mut(rz.start);
    let (head, y) = head.split_at_mut(ry.start);
    let x = &mut head[rx.start..];
    let (ux, uyz) = up.split_at_mut(room[0]);
    let (uy, uz) = uyz.split_at_mut(room[1]);
    let mut jobs = [
        (&mut x[..rx.len()], ux),
        (&mut y[..ry.len()], uy),
        (&mut z[..rz.len()], uz),
    ];
    let split = |(b, a): &mut (&mut [Ev], &mut [Ev])| split_axis_in_place(b, local, a, events);
    if nd.events() < PAR_AXES {
        return jobs.each_mut().map(split);
    }
    let [jx, jy, jz] = &mut jobs;
    let (x, (y, z)) = rayon::join(|| split(jx), || rayon::join(|| split(jy), || split(jz)));
    [x, y, z]
}

/// [`partition_lists`]' triangle pass in place: the child below's ids over `ids[range]`
/// (a triangle's slot below is never after its own), the child above's into `above`
/// (one spare slot), `scratch.local` filled. Returns the children's counts.
fn split_ids_in_place(
    ids: &mut [u32],
    range: Range<usize>,
    scratch: &mut Scratch,
    above: &mut [u32],
) -> [usize; 2] {
    let Scratch { sides, local } = scratch;
    let ids = &mut ids[range];
    let (mut nb, mut na) = (0, 0);
    local.clear();
    for k in 0..ids.len() {
        let (id, s) = (ids[k], sides[k]);
        let (b, a) = (s & BELOW != 0, s & ABOVE != 0);
        ids[nb] = id;
        above[na] = id;
        local.push([
            if b { nb as u32 } else { u32::MAX },
            if a { na as u32 } else { u32::MAX },
        ]);
        nb += b as usize;
        na += a as usize;
    }
    [nb, na]
}

/// [`split_both`] of one axis' events in place: the child below's over `own` (an event's
/// slot below is never after its own, so nothing is overwritten before it is read), the
/// child above's into `above`; a child whose `events` is false gets none. Returns the
/// counts written.
fn split_axis_in_place(
    own: &mut [Ev],
    local: &[[u32; 2]],
    above: &mut [Ev],
    events: [bool; 2],
) -> (usize, usize) {
    let (mut nb, mut na) = (0, 0);
    match events {
        [true, true] => {
            for k in 0..own.len() {
                // The events ahead are not yet overwritten (the writes are at most at `k`).
                prefetch(local, own.get(k + AHEAD).map_or(usize::MAX, |e| e.local()));
                let e = own[k];
                let [lb, la] = local[e.local()];
                own[nb] = e.renumbered(lb);
                above[na] = e.renumbered(la);
                nb += (lb != u32::MAX) as usize;
                na += (la != u32::MAX) as usize;
            }
        }
        [true, false] => {
            for k in 0..own.len() {
                prefetch(local, own.get(k + AHEAD).map_or(usize::MAX, |e| e.local()));
                let e = own[k];
                let lb = local[e.local()][0];
                own[nb] = e.renumbered(lb);
                nb += (lb != u32::MAX) as usize;
            }
        }
        [false, true] => na = split_one(own, local, 1, above),
        [false, false] => {}
    }
    (nb, na)
}

/// `n` placeholder nodes (all zero: leaves of no triangles), allocated as
/// [`zeroed_events`] are, to be overwritten.
fn zeroed_nodes(n: usize) -> Vec<KdNode> {
    let mut v = std::mem::ManuallyDrop::new(vec![[0u32; 4]; n]);
    huge_pages(&v);
    // SAFETY: `KdNode` is `repr(C)` of four 4-byte fields (size 16, alignment 4, as
    // `[u32; 4]`), any bits are valid for each, and the allocation is handed over whole.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr() as *mut KdNode, v.len(), v.capacity()) }
}

/// `n` zeros as [`zeroed_events`] are allocated.
fn zeroed_u32(n: usize) -> Vec<u32> {
    let v = vec![0; n];
    huge_pages(&v);
    v
}

/// Ask Linux to back the whole 2 MiB pages of a large allocation not yet touched with huge
/// pages: the upper levels' lists are written once or twice each, and with 4 KiB pages the
/// page faults cost about as much as the writes. Only advice: it changes no contents.
fn huge_pages<T>(v: &[T]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let bytes = std::mem::size_of_val(v);
        if bytes < 4 * HUGE {
            return;
        }
        let start = v.as_ptr() as usize;
        let (lo, hi) = (start.next_multiple_of(HUGE), (start + bytes) / HUGE * HUGE);
        // SAFETY: `lo..hi` lies inside `v`'s allocation, and the advice changes no contents.
        unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
    }
}

/// How many events ahead the large nodes' passes ask for their triangles' entries.
const AHEAD: usize = 16;

/// Ask the cache for `slice[k]` (if there is one) ahead of its use: in a large node the
/// events' triangles come in no order, and their entries are far apart.
#[inline(always)]
fn prefetch<T>(slice: &[T], k: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(p) = slice.get(k) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: x86_64 has SSE, and a prefetch reads nothing (`p` is valid anyway).
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p as *const T as *const i8) };
    }
}

/// `n` zero events (`Ev(0)`), allocated zeroed (for large lists the kernel's fresh pages,
/// with no pass writing them, and [`huge_pages`]), to be overwritten.
fn zeroed_events(n: usize) -> Vec<Ev> {
    let mut v = std::mem::ManuallyDrop::new(vec![0u64; n]);
    huge_pages(&v);
    // SAFETY: `Ev` is `repr(transparent)` over `u64` (same size, alignment and valid
    // values), and the vector's allocation is handed over whole, not freed.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr() as *mut Ev, v.len(), v.capacity()) }
}

fn leaf(st: &Store, nd: &Node, depth: usize, slot: usize, seq: &mut Seq) {
    seq.nodes[slot] = leaf_node(seq.leaf_tris.len() as u32, nd.len() as u32);
    seq.leaf_tris.extend_from_slice(&st.ids[nd.ids.clone()]);
    seq.depth = seq.depth.max(depth);
}

/// The nodes `part` adds after its root, and its leaf references.
fn size(part: &Part) -> (usize, usize) {
    match part {
        Part::Join(_, _, l, r) => {
            let ((ln, ll), (rn, rl)) = (size(l), size(r));
            (2 + ln + rn, ll + rl)
        }
        Part::Seq(s) => (s.nodes.len() - 1, s.leaf_tris.len()),
    }
}

/// Write `part` in the final layout (as [`Ctx::seq`] would have), in parallel: its root
/// into `root`, the rest into `rest` (node `base` on), its leaf lists into `leaves`
/// (reference `leaf_off` on). Returns its depth.
fn place(
    part: Part,
    root: &mut KdNode,
    rest: &mut [KdNode],
    base: usize,
    leaves: &mut [u32],
    leaf_off: usize,
) -> usize {
    match part {
        Part::Join(axis, split, l, r) => {
            *root = inner(axis, split, base);
            let (pair, rest) = rest.split_at_mut(2);
            let (lroot, rroot) = pair.split_at_mut(1);
            let (ln, ll) = size(&l);
            let (lrest, rrest) = rest.split_at_mut(ln);
            let (lleaves, rleaves) = leaves.split_at_mut(ll);
            let (dl, dr) = rayon::join(
                || place(*l, &mut lroot[0], lrest, base + 2, lleaves, leaf_off),
                || {
                    place(
                        *r,
                        &mut rroot[0],
                        rrest,
                        base + 2 + ln,
                        rleaves,
                        leaf_off + ll,
                    )
                },
            );
            dl.max(dr)
        }
        Part::Seq(s) => {
            let (base, leaf_off) = (base as u32, leaf_off as u32);
            *root = relocate(&s.nodes[0], base, leaf_off);
            for (to, n) in rest.iter_mut().zip(&s.nodes[1..]) {
                *to = relocate(n, base, leaf_off);
            }
            leaves.copy_from_slice(&s.leaf_tris);
            s.depth
        }
    }
}

/// A node of a [`Seq`] placed with its local node k >= 1 at `base + k - 1` (local node 0
/// goes to the slot its parent reserved) and its leaf lists at `leaf_off` on.
fn relocate(n: &KdNode, base: u32, leaf_off: u32) -> KdNode {
    let index = match n.axis {
        LEAF => n.index + leaf_off,
        _ => base + n.index - 1,
    };
    KdNode { index, ..*n }
}

/// The cheapest plane by the SAH among the triangles' box faces inside the node: the sweep
/// of [`super::sah`]'s `best_plane`, over lists already sorted. A large node sweeps its
/// axes on their own rayon tasks.
fn best_plane(st: &Store, nd: &Node) -> Option<(usize, f32, f32)> {
    let in_turn = || {
        let mut best = None;
        for axis in 0..3 {
            sweep_axis(st, nd, axis, &mut best);
        }
        best
    };
    if nd.events() < PAR_AXES {
        return in_turn();
    }
    let one = |axis: usize| {
        let mut best = None;
        sweep_axis(st, nd, axis, &mut best);
        best
    };
    let (x, (y, z)) = rayon::join(|| one(0), || rayon::join(|| one(1), || one(2)));
    merge_axes([x, y, z]).unwrap_or_else(in_turn)
}

/// The planes of the axes' sweeps, each from no plane, as one sweep over the axes in order
/// would have chosen (the first of the least cost); `None` where an axis' first candidate
/// cost NaN, for which the running sweep's choice may differ (it would have kept comparing
/// that axis' later candidates with the earlier axes' plane).
fn merge_axes(found: [Option<(usize, f32, f32)>; 3]) -> Option<Option<(usize, f32, f32)>> {
    let mut best: Option<(usize, f32, f32)> = None;
    for f in found.into_iter().flatten() {
        if f.2.is_nan() {
            return None;
        }
        if best.is_none_or(|b| f.2 < b.2) {
            best = Some(f);
        }
    }
    Some(best)
}

/// [`super::sweep`] of `nd`'s events on `axis` into `best`.
fn sweep_axis(st: &Store, nd: &Node, axis: usize, best: &mut Option<(usize, f32, f32)>) {
    if let Some(model) = AxisCost::new(&nd.bounds, axis) {
        sweep(&st.ev[nd.ev[axis].clone()], nd.len(), axis, &model, best);
    }
}

const BELOW: u8 = 1;
const ABOVE: u8 = 2;

/// Each triangle's sides of the plane at `split` into `sides`, from its events on the
/// split axis: below when its box starts below the plane, above when it ends above, both
/// when it lies in it (as [`super::sah`] classifies a triangle by its box). Returns the
/// triangles below and above.
fn classify(edges: &[Ev], n: usize, split: f32, sides: &mut Vec<u8>) -> [usize; 2] {
    sides.clear();
    sides.resize(n, 0);
    // Eight at a time where the CPU allows, the rest one by one.
    let ([nb, na], done) = classify_blocks(edges, split, sides);
    let [rb, ra] = classify_each(&edges[done..], split, sides);
    [nb + rb, na + ra]
}

/// [`classify`] event by event.
fn classify_each(edges: &[Ev], split: f32, sides: &mut [u8]) -> [usize; 2] {
    // A triangle has one event that can put it below (its start or its flat event) and one
    // that can put it above, so the sides are counted by events.
    let (mut nb, mut na) = (0, 0);
    for e in edges {
        // Branch-free: the kinds come in no predictable order.
        let kind = e.kind();
        let pos = e.pos();
        let below = ((kind == START) & (pos < split)) | ((kind == FLAT) & (pos <= split));
        let above = ((kind == END) & (pos > split)) | ((kind == FLAT) & (pos >= split));
        sides[e.local()] |= (below as u8 * BELOW) | (above as u8 * ABOVE);
        nb += below as usize;
        na += above as usize;
    }
    [nb, na]
}

/// The children of `nd` (`scratch.sides` classified): their lists written to `out` (stable,
/// so still sorted), each triangle renumbered in its child's list.
fn partition_lists(
    ids: &[u32],
    ev: &[Ev],
    nd: &Node,
    scratch: &mut Scratch,
    out: [Out; 2],
) -> [Written; 2] {
    let Scratch { sides, local } = scratch;
    let [below, above] = out;
    let (mut nb, mut na) = (0, 0);
    local.clear();
    // Branch-free, as in `split_both`.
    for (&id, &s) in ids[nd.ids.clone()].iter().zip(sides.iter()) {
        let (b, a) = (s & BELOW != 0, s & ABOVE != 0);
        below.ids[nb] = id;
        above.ids[na] = id;
        local.push([
            if b { nb as u32 } else { u32::MAX },
            if a { na as u32 } else { u32::MAX },
        ]);
        nb += b as usize;
        na += a as usize;
    }
    let mut w = [
        Written {
            ids: nb,
            ev: [0; 3],
        },
        Written {
            ids: na,
            ev: [0; 3],
        },
    ];
    let (mut eb, mut ea) = (0, 0);
    for (a, range) in nd.ev.iter().enumerate() {
        let edges = &ev[range.clone()];
        let (b, c) = match (below.events, above.events) {
            (true, true) => split_both(edges, local, &mut below.ev[eb..], &mut above.ev[ea..]),
            (true, false) => (split_one(edges, local, 0, &mut below.ev[eb..]), 0),
            (false, true) => (0, split_one(edges, local, 1, &mut above.ev[ea..])),
            (false, false) => (0, 0),
        };
        (w[0].ev[a], w[1].ev[a]) = (b, c);
        (eb, ea) = (eb + b, ea + c);
    }
    w
}

/// Write each event of `edges` to the side(s) its triangle belongs to, renumbered; the
/// counts written. Branch-free: every event is written to both sides, and a side's end
/// moves on only where the triangle belongs to it (one spare slot takes the last write).
fn split_both(edges: &[Ev], local: &[[u32; 2]], b: &mut [Ev], a: &mut [Ev]) -> (usize, usize) {
    let (mut nb, mut na) = (0, 0);
    for e in edges {
        let [lb, la] = local[e.local()];
        b[nb] = e.renumbered(lb);
        a[na] = e.renumbered(la);
        nb += (lb != u32::MAX) as usize;
        na += (la != u32::MAX) as usize;
    }
    (nb, na)
}

/// [`split_both`] for side `side` alone (the other child needs no events).
fn split_one(edges: &[Ev], local: &[[u32; 2]], side: usize, out: &mut [Ev]) -> usize {
    let mut n = 0;
    for e in edges {
        let l = local[e.local()][side];
        out[n] = e.renumbered(l);
        n += (l != u32::MAX) as usize;
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::{Triangle, Vec3};

    fn same(mesh: &Mesh, leaf: usize, depth: usize) {
        let a = super::super::sah::build(mesh, leaf, depth);
        let b = build(mesh, leaf, depth);
        assert_eq!(a.nodes.len(), b.nodes.len(), "{}: node count", mesh.name);
        assert!(a.nodes == b.nodes, "{}: nodes differ", mesh.name);
        assert_eq!(a.leaf_tris, b.leaf_tris, "{}: leaf lists differ", mesh.name);
        assert_eq!(a.depth, b.depth, "{}: depth", mesh.name);
    }

    #[test]
    fn same_tree_as_sah_on_the_builtin_scenes() {
        for name in ["triangle", "toys", "bunny", "complex"] {
            let mesh = crate::scene::builtin::load(name).unwrap().unwrap();
            let depth = KdTree::default_max_depth(mesh.active.len());
            for leaf in [1, 4] {
                same(&mesh, leaf, depth);
            }
            same(&mesh, 1, 6);
        }
    }

    /// Flat and coincident triangles (events of one position, triangles in the plane) and
    /// random soups, including ones large enough to be split in parallel (the largest over
    /// two levels split in place, its axes on their own tasks).
    #[test]
    fn same_tree_as_sah_on_flat_stacked_and_random_soups() {
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let mut tris = Vec::new();
        for k in 0..40 {
            let z = (k % 5) as f32;
            tris.push(Triangle::new(
                v(0.0, 0.0, z),
                v(1.0, 0.0, z),
                v(0.0, 1.0, z),
            ));
            tris.push(Triangle::new(
                v(k as f32, 0.0, 0.0),
                v(k as f32, 1.0, 0.0),
                v(k as f32, 0.0, 1.0),
            ));
        }
        let flat = Mesh::new("flat", "flat and stacked triangles", tris).unwrap();
        same(&flat, 1, 20);
        for (seed, n) in [(1u64, 300usize), (2, 5000), (3, 20000), (4, 60000)] {
            let soup = crate::scene::soup::soup(seed, n, 0.05);
            same(&soup, 2, KdTree::default_max_depth(n));
        }
    }
}
