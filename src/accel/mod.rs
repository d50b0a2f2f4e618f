//! Acceleration structures (thesis chapter 4), one file each, behind one trait.
//!
//! | name    | file        | build (faithful)                                   | CPU traversal                 |
//! |---------|-------------|----------------------------------------------------|-------------------------------|
//! | `naive` | `naive.rs`  | none: every ray against every triangle (BasicAS)   | linear scan                   |
//! | `grid`  | `grid/`     | Havran's `cbrt(d n) + 0.5` segments per axis, d = 1 | Amanatides–Woo 3D-DDA         |
//! | `kd`    | `kdtree/`   | spatial median, axis round-robin by depth          | stack, Figure 4-7 cases       |
//! | `bvh`   | `bvh/`      | mean of the box extents, minimum vertex decides     | stack, nearer child first     |
//!
//! Each structure's folder holds its CPU form (`mod.rs`: build and traversal) and, beside it,
//! its GPU form (`gpu.rs`: the texture packing of thesis sections 4.x.3 and a CPU decoder of
//! the packed textures used by the round-trip tests).
//!
//! Every structure reports the same closest hit as [`naive::Naive`] built with the same
//! [`BuildParams::intersect`]: all break exact ties in `t` by the smaller primitive id
//! ([`crate::base::geom::Hit::closer_than`]), and all use the ray–triangle test the build
//! parameters name:
//!
//! - `mt` (the default, the thesis'): [`crate::base::intersect::moller_trumbore`], with the
//!   traversals exactly as the thesis describes them;
//! - `watertight`: [`crate::base::intersect::watertight`] (Woop, Benthin and Wald 2013 with
//!   pbrt-v4's bound on `t`), and the traversals' own float decisions made conservative as
//!   pbrt-v4 makes them: box tests by [`crate::base::intersect::ray_box_conservative`] (exit
//!   distances widened by `1 + 2 gamma(3)`, [`crate::base::intersect::T_WIDEN`]); the grid accepts
//!   a hit up to the voxel's exit times that factor; the Kd-tree widens its near / far / both
//!   decision and its early exit by it.
//!
//! Each structure stores the test at build and dispatches on it once per ray, to a traversal
//! compiled for that test (a `const WT: bool` parameter), so the default path is the thesis'
//! code, unchanged.

/// [`Accel`] for a structure `$ty` named `$name` on the command line, whose `intersect`
/// field names its ray–triangle test and whose `trace::<WT>` is its one-ray traversal
/// compiled for each test (`WT`: watertight); `$stats` gives its [`BuildStats`].
macro_rules! accel {
    ($ty:ty, $name:literal, $stats:expr) => {
        impl $crate::accel::Accel for $ty {
            fn name(&self) -> &'static str {
                $name
            }
            fn intersect(
                &self,
                ray: &$crate::base::geom::Ray,
                c: &mut $crate::accel::Counters,
            ) -> Option<$crate::base::geom::Hit> {
                match self.intersect {
                    $crate::base::intersect::Intersect::Mt => self.trace::<false>(ray, c),
                    $crate::base::intersect::Intersect::Watertight => self.trace::<true>(ray, c),
                }
            }
            fn test(&self) -> $crate::base::intersect::Intersect {
                self.intersect
            }
            fn stats(&self) -> $crate::accel::BuildStats {
                let stats: fn(&$ty) -> $crate::accel::BuildStats = $stats;
                stats(self)
            }
        }
    };
}

pub mod bvh;
pub mod grid;
pub mod kdtree;
pub mod naive;
pub mod packet;
pub(crate) mod simd;
mod stack;

use crate::base::error::{Error, Result};
use crate::base::geom::{Hit, Ray};
use crate::scene::Mesh;
use std::sync::atomic::{AtomicU64, Ordering};

/// A built structure's identity, unique in the process: what the GPU session's cache of
/// uploaded textures keys a structure by, so that a frame does not hash the structure's
/// arrays again. A structure is not changed once built (its arrays are public for reading)
/// and is not cloned.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StructId(u64);

impl StructId {
    /// An identity no structure of this process had before.
    pub(crate) fn fresh() -> StructId {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        StructId(NEXT.fetch_add(1, Ordering::Relaxed))
    }
    pub fn get(self) -> u64 {
        self.0
    }
}

/// Work done while casting: summed over the rays of a frame, or per pixel for cost maps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Rays cast.
    pub rays: u64,
    /// Nodes (Kd-tree, BVH) or voxels (grid) visited.
    pub nodes: u64,
    /// Ray–triangle tests performed.
    pub tri_tests: u64,
}

impl Counters {
    pub fn add(&mut self, o: &Counters) {
        self.rays += o.rays;
        self.nodes += o.nodes;
        self.tri_tests += o.tri_tests;
    }
    /// Work of one ray for a cost map: nodes visited plus triangle tests.
    pub fn work(&self) -> u64 {
        self.nodes + self.tri_tests
    }
}

/// How a structure is built: as the thesis says, or with the surface-area heuristic.
#[derive(
    Clone,
    Copy,
    Debug,
    PartialEq,
    Eq,
    Default,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The thesis' rules (chapter 4): the default, kept reproducible.
    #[default]
    Faithful,
    /// Surface-area heuristic: binned for the BVH, an edge sweep for the Kd-tree.
    Sah,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Faithful => "faithful",
            Method::Sah => "sah",
        }
    }
}

/// Build parameters shared by the structures (each reads the ones it uses).
#[derive(Clone, Debug)]
pub struct BuildParams {
    /// Faithful or SAH.
    pub method: Method,
    /// SAH builds: a node with this many triangles or fewer is always a leaf (BVH: at most).
    pub sah_leaf_size: usize,
    /// Grid: Havran's scene density `d` (the thesis uses 1).
    pub grid_density: f32,
    /// Kd-tree: a node with this many triangles or fewer becomes a leaf (the thesis uses 10).
    pub kd_leaf_size: usize,
    /// Kd-tree: maximum depth; `None` means `round(8 + 1.3 log2 n)` (pbrt's rule), capped at 64.
    pub kd_max_depth: Option<usize>,
    /// The ray–triangle test the traversal uses (the thesis' Möller–Trumbore by default).
    pub intersect: crate::base::intersect::Intersect,
    /// Bytes a build may plan for (`None`: unknown, unchecked); see [`check`].
    pub memory: Option<u64>,
    /// Where [`BuildParams::memory`] comes from, for messages ("--max-memory", "the
    /// machine's memory").
    pub memory_from: &'static str,
}

impl Default for BuildParams {
    fn default() -> Self {
        BuildParams {
            method: Method::Faithful,
            sah_leaf_size: 4,
            grid_density: 1.0,
            kd_leaf_size: 10,
            kd_max_depth: None,
            intersect: crate::base::intersect::Intersect::Mt,
            memory: crate::base::system::memory_budget(None),
            memory_from: "the machine's memory; --max-memory sets less",
        }
    }
}

/// What a build produced, for reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BuildStats {
    /// Nodes (Kd-tree, BVH) or voxels (grid).
    pub nodes: usize,
    /// Leaves (Kd-tree, BVH) or non-empty voxels (grid).
    pub leaves: usize,
    /// Triangle references stored (counts duplicates in the grid and Kd-tree).
    pub refs: usize,
    /// Deepest leaf (trees); 0 otherwise.
    pub depth: usize,
    /// Bytes of the CPU form.
    pub bytes: usize,
}

impl BuildStats {
    /// A tree's figures: `nodes` (`size_of::<N>()` bytes each), of which `is_leaf` picks the
    /// leaves, and `refs` triangle references (4 bytes each) under leaves down to `depth`.
    pub fn tree<N>(nodes: &[N], is_leaf: fn(&N) -> bool, refs: usize, depth: usize) -> BuildStats {
        BuildStats {
            nodes: nodes.len(),
            leaves: nodes.iter().filter(|n| is_leaf(n)).count(),
            refs,
            depth,
            bytes: std::mem::size_of_val(nodes) + refs * 4,
        }
    }
}

/// One acceleration structure: built once over a mesh, then asked for closest hits.
pub trait Accel: Send + Sync {
    /// The structure's name on the command line.
    fn name(&self) -> &'static str;
    /// Closest hit of `ray` with `t` in `(0, inf)`, adding the work done to `c`.
    fn intersect(&self, ray: &Ray, c: &mut Counters) -> Option<Hit>;
    /// The ray–triangle test it was built for (`--intersect`).
    fn test(&self) -> crate::base::intersect::Intersect;
    /// Size and shape of the built structure.
    fn stats(&self) -> BuildStats;
}

/// The structures by command-line name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Naive,
    Grid,
    Kd,
    Bvh,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Naive, Kind::Grid, Kind::Kd, Kind::Bvh];

    /// Every structure with every build it has: the faithful build of each, SAH for the
    /// Kd-tree and the BVH.
    pub const BUILDS: [(Kind, Method); 6] = [
        (Kind::Naive, Method::Faithful),
        (Kind::Grid, Method::Faithful),
        (Kind::Kd, Method::Faithful),
        (Kind::Kd, Method::Sah),
        (Kind::Bvh, Method::Faithful),
        (Kind::Bvh, Method::Sah),
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Naive => "naive",
            Kind::Grid => "grid",
            Kind::Kd => "kd",
            Kind::Bvh => "bvh",
        }
    }
}

/// Check that `params.method` applies to `kind` (SAH builds exist for the BVH and Kd-tree).
pub fn check_method(kind: Kind, params: &BuildParams) -> Result<()> {
    match (kind, params.method) {
        (_, Method::Faithful) | (Kind::Bvh | Kind::Kd, Method::Sah) => Ok(()),
        (k, Method::Sah) => Err(Error::input(format!(
            "there is no SAH build for '{}' (SAH is implemented for bvh and kd)",
            k.name()
        ))),
    }
}

/// The memory a build of `kind` over `n` triangles plans for, at least, and what sets it
/// (for the error that refuses it). The grid's is its voxel count (28 bytes each, for the
/// voxel lists and their offsets), which `--grid-density` can raise without bound; the trees'
/// is what every build holds per triangle (boxes, ids, nodes). The faithful Kd-tree's
/// references can also grow with its depth; its build checks them as it goes.
pub fn estimate(kind: Kind, n: usize, params: &BuildParams) -> (u64, String) {
    let n = n as u64;
    match (kind, params.method) {
        (Kind::Naive, _) => (4 * n, "the naive caster's ids".into()),
        (Kind::Grid, _) => {
            let s = grid::Grid::segments(n as usize, params.grid_density) as u64;
            let voxels = s.saturating_mul(s).saturating_mul(s);
            (
                voxels.saturating_mul(28).saturating_add(8 * n),
                format!(
                    "--grid-density {}: {s}^3 = {voxels} voxels",
                    params.grid_density
                ),
            )
        }
        (Kind::Kd, Method::Faithful) => (48 * n, "the Kd-tree's boxes and ids".into()),
        (Kind::Kd, Method::Sah) => (96 * n, "the SAH Kd-tree's boxes and edges".into()),
        (Kind::Bvh, _) => (112 * n, "the BVH's nodes, boxes and ids".into()),
    }
}

/// Check a build of `kind` over `mesh` before it starts: its method applies
/// ([`check_method`]) and its memory estimate ([`estimate`]) fits [`BuildParams::memory`].
/// Over it, an input error naming the cause, the estimate and the limit.
pub fn check(kind: Kind, mesh: &Mesh, params: &BuildParams) -> Result<()> {
    check_method(kind, params)?;
    let (need, cause) = estimate(kind, mesh.active.len(), params);
    match params.memory {
        Some(limit) if need > limit => Err(over_memory(kind, &cause, need, params)),
        _ => Ok(()),
    }
}

/// The error of a build of `kind` that would need `need` bytes for `cause`.
pub(crate) fn over_memory(kind: Kind, cause: &str, need: u64, params: &BuildParams) -> Error {
    use crate::base::system::bytes_text;
    Error::input(format!(
        "{}: {cause} need about {}, more than the {} the build may use ({})",
        kind.name(),
        bytes_text(need),
        bytes_text(params.memory.unwrap_or(0)),
        params.memory_from
    ))
}

/// One structure of any kind, built: what the commands cast through on either unit. The
/// GPU takes it as `GpuTarget::from(&built)`, the CPU's packet traversal as
/// `cpu::CpuCaster::new(&built, traversal)`.
pub enum Built {
    Naive(naive::Naive),
    Grid(grid::Grid),
    Kd(kdtree::KdTree),
    Bvh(bvh::Bvh),
}

impl Built {
    /// Build `kind` over `mesh` after [`check`]ing it, the faithful Kd-tree within
    /// [`BuildParams::memory`] as it grows: what the commands call on user input.
    pub fn try_new(kind: Kind, mesh: &Mesh, params: &BuildParams) -> Result<Built> {
        check(kind, mesh, params)?;
        Ok(match (kind, params.method) {
            (Kind::Kd, Method::Faithful) => {
                let mut t = kdtree::KdTree::try_build(mesh, params)?;
                t.intersect = params.intersect;
                Built::Kd(t)
            }
            _ => Built::new(kind, mesh, params),
        })
    }

    /// Build `kind` over `mesh`, as [`build`] does (no memory check: for tests and callers
    /// that built the same structure before).
    pub fn new(kind: Kind, mesh: &Mesh, params: &BuildParams) -> Built {
        match kind {
            Kind::Naive => Built::Naive(naive::Naive::build_with(mesh, params)),
            Kind::Grid => Built::Grid(grid::Grid::build(mesh, params)),
            Kind::Kd => Built::Kd(kdtree::KdTree::build_with(mesh, params)),
            Kind::Bvh => Built::Bvh(bvh::Bvh::build_with(mesh, params)),
        }
    }
    pub fn accel(&self) -> &dyn Accel {
        match self {
            Built::Naive(a) => a,
            Built::Grid(a) => a,
            Built::Kd(a) => a,
            Built::Bvh(a) => a,
        }
    }
}

/// Early termination (`--cpu-traversal first-hit`, an approximation): the BVH's and the
/// Kd-tree's traversal ending at the first leaf that holds a hit (their `walk::<_, true>`);
/// the grid and the naive caster stay exact.
pub struct FirstHit<'a>(pub &'a Built);

impl FirstHit<'_> {
    /// Whether this structure terminates early (the BVH and the Kd-tree).
    pub fn applies(&self) -> bool {
        matches!(self.0, Built::Bvh(_) | Built::Kd(_))
    }
}

impl Accel for FirstHit<'_> {
    fn name(&self) -> &'static str {
        self.0.accel().name()
    }
    fn intersect(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        use crate::base::intersect::Intersect::{Mt, Watertight};
        match (self.0, self.test()) {
            (Built::Bvh(b), Mt) => b.walk::<false, true>(ray, c),
            (Built::Bvh(b), Watertight) => b.walk::<true, true>(ray, c),
            (Built::Kd(k), Mt) => k.walk::<false, true>(ray, c),
            (Built::Kd(k), Watertight) => k.walk::<true, true>(ray, c),
            (other, _) => other.accel().intersect(ray, c),
        }
    }
    fn test(&self) -> crate::base::intersect::Intersect {
        self.0.accel().test()
    }
    fn stats(&self) -> BuildStats {
        self.0.accel().stats()
    }
}

/// Build the structure `kind` over `mesh` (an SAH request for a structure without an SAH
/// build is refused earlier by [`check_method`]; here it falls back to the faithful build).
pub fn build(kind: Kind, mesh: &Mesh, params: &BuildParams) -> Box<dyn Accel> {
    match kind {
        Kind::Naive => Box::new(naive::Naive::build_with(mesh, params)),
        Kind::Grid => Box::new(grid::Grid::build(mesh, params)),
        Kind::Kd => Box::new(kdtree::KdTree::build_with(mesh, params)),
        Kind::Bvh => Box::new(bvh::Bvh::build_with(mesh, params)),
    }
}
