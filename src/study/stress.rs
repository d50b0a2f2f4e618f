//! `wattcast stress`: a catalogue of adversarial cases for the structures and the two
//! intersection tests, each with its construction, the failure it exposes and its expected
//! outcome, marked "must" (for all configurations, for the watertight ones, or for the
//! Möller–Trumbore ones) or "report".
//!
//! Configurations: unit x structure x build x intersection test.
//! - CPU: `naive`, `grid`, `kd`, `bvh` (faithful builds) and `kd` / `bvh` with the SAH
//!   build, each with `mt` (the thesis' Möller–Trumbore) and `watertight` (every structure
//!   honours [`BuildParams::intersect`]: the watertight test and conservative traversal
//!   decisions, see [`crate::accel`]). The naive casters test every triangle when triangles x
//!   rays is small; above that they take their candidates from the float64 reference BVH,
//!   whose conservative boxes cull no triangle the ray touches (same answers, affordable on
//!   the big quads).
//! - CPU Kd-restart (case 12, `mt`, faithful tree): the stackless restart traversal the GPU
//!   runs ([`KdRule::Restart`], a must configuration like the others) and three literal
//!   readings of the thesis' rules ([`KdRule`]), reported to show what each gets wrong.
//! - GPU: `naive`, `grid`, `kd`, `bvh` (faithful builds) x `mt` / `watertight`, the case's
//!   rays through the traversal shaders (one GL session for the run; when it cannot open the
//!   GPU rows are reported as unavailable, an error with `WATTCAST_REQUIRE_GPU=1`).
//!
//! A case's answer per ray is wrong when (check `reference`) it disagrees with the float64
//! reference beyond a tie ([`crate::study::accuracy::judge`]), (check `all-hit`) it misses, or
//! (check `no-hit`) it hits; a hit at a non-finite or non-positive `t` is always wrong. Every
//! (case, configuration) runs under a time budget: rays not cast when it runs out are
//! "unfinished" and fail the row, as are rays a Kd-restart traversal stopped for not
//! advancing, and rays a GPU frame left active; a panic in a traversal counts as a wrong
//! answer.

use crate::accel::{self, kdtree::KdTree, Accel, BuildParams, Counters, Kind, Method};
use crate::base::error::{Error, Result};
use crate::base::geom::{keep_closer, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{moller_trumbore, ray_box, Intersect};
use crate::base::reference::{mt64, Hit64, Ray64, RefBvh};
use crate::scene::soup::Pcg;
use crate::scene::Mesh;
use crate::study::accuracy::{judge, Outcome};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// What a case demands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Must {
    /// Every configuration must pass.
    All,
    /// The watertight configurations must pass; the others are reported.
    Watertight,
    /// Every Möller–Trumbore configuration must pass; the watertight test is reported
    /// (pbrt's conservative t bound rejects some true hits, see the case).
    MtOnly,
    /// Reported only.
    Report,
}

/// How a ray's answer is judged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    Reference,
    AllHit,
    NoHit,
}

/// One adversarial case.
pub struct Case {
    pub name: String,
    pub construction: String,
    pub exposes: &'static str,
    pub expected: &'static str,
    pub must: Must,
    pub check: Check,
    pub mesh: Mesh,
    pub rays: Vec<Ray>,
}

/// The unit a configuration runs on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    Cpu,
    Gpu,
}

impl Unit {
    pub fn name(self) -> &'static str {
        match self {
            Unit::Cpu => "cpu",
            Unit::Gpu => "gpu",
        }
    }
    fn parse(s: &str) -> Result<Unit> {
        match s {
            "cpu" => Ok(Unit::Cpu),
            "gpu" => Ok(Unit::Gpu),
            _ => Err(Error::input(format!(
                "--unit: unknown unit '{s}' (all, cpu, gpu)"
            ))),
        }
    }
}

/// A CPU Kd-restart traversal (Foley and Sugerman 2005, the thesis' GPU traversal, section
/// 4.2.3) over the faithful tree, with the thesis' rules read one way or another (case 12).
///
/// The thesis gives the rules in words (section 4.2.2): "If tSplit is the smallest of the
/// three values (A), only the farthest node is traversed. If tSplit is the largest (C), the
/// closest node is traversed. If tSplit is between tMin and tMax (B), both"; "if a
/// ray-triangle intersection results in a positive hit in the closest node, then traversal
/// of the far node can be skipped"; and for the restart (4.2.3) "the ray position is
/// incremented" and the traversal restarts from the root.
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

/// One configuration: unit x structure x build x intersection test (and, for the CPU
/// Kd-restart rows of case 12, the restart rule).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Config {
    pub unit: Unit,
    pub kind: Kind,
    pub method: Method,
    pub intersect: Intersect,
    /// `Some`: a CPU Kd-restart traversal with this rule instead of the Kd-tree's own.
    pub kd_rule: Option<KdRule>,
}

impl Config {
    /// Every configuration, CPU first.
    pub fn all() -> Vec<Config> {
        let mut v = Vec::new();
        let cpu = [
            (Kind::Naive, Method::Faithful),
            (Kind::Grid, Method::Faithful),
            (Kind::Kd, Method::Faithful),
            (Kind::Bvh, Method::Faithful),
            (Kind::Kd, Method::Sah),
            (Kind::Bvh, Method::Sah),
        ];
        for intersect in Intersect::ALL {
            for (kind, method) in cpu {
                v.push(Config {
                    unit: Unit::Cpu,
                    kind,
                    method,
                    intersect,
                    kd_rule: None,
                });
            }
        }
        for rule in KdRule::ALL {
            v.push(Config {
                unit: Unit::Cpu,
                kind: Kind::Kd,
                method: Method::Faithful,
                intersect: Intersect::Mt,
                kd_rule: Some(rule),
            });
        }
        for intersect in Intersect::ALL {
            for kind in Kind::ALL {
                v.push(Config {
                    unit: Unit::Gpu,
                    kind,
                    method: Method::Faithful,
                    intersect,
                    kd_rule: None,
                });
            }
        }
        v
    }

    /// The structure column: the structure's name, or the Kd-restart rule's.
    pub fn structure(&self) -> &'static str {
        self.kd_rule.map_or(self.kind.name(), KdRule::name)
    }

    /// `unit/structure/build/test`, e.g. `cpu/bvh/sah/watertight`.
    pub fn name(&self) -> String {
        format!(
            "{}/{}/{}/{}",
            self.unit.name(),
            self.structure(),
            self.method.name(),
            self.intersect.name()
        )
    }

    /// A literal reading of the thesis' Kd rules: reported, never a must.
    pub fn literal(&self) -> bool {
        matches!(self.kd_rule, Some(r) if r != KdRule::Restart)
    }

    /// Whether `must` makes this configuration's row a must.
    pub fn must(&self, must: Must) -> bool {
        !self.literal()
            && match must {
                Must::All => true,
                Must::Watertight => self.intersect == Intersect::Watertight,
                Must::MtOnly => self.intersect == Intersect::Mt,
                Must::Report => false,
            }
    }
}

/// Which configurations and cases a run includes (`None`: all).
#[derive(Clone, Debug, Default)]
pub struct Selection {
    /// Cases whose name contains this.
    pub case: Option<String>,
    pub unit: Option<Unit>,
    /// The Kd-restart rows count as `kd`.
    pub structure: Option<Kind>,
    pub build: Option<Method>,
    pub intersect: Option<Intersect>,
}

impl Selection {
    /// The CPU configurations only (what the test suite runs where no GPU is wanted).
    pub fn cpu() -> Selection {
        Selection {
            unit: Some(Unit::Cpu),
            ..Default::default()
        }
    }

    pub fn takes(&self, c: &Config) -> bool {
        self.unit.is_none_or(|u| u == c.unit)
            && self.structure.is_none_or(|k| k == c.kind)
            && self.build.is_none_or(|m| m == c.method)
            && self.intersect.is_none_or(|i| i == c.intersect)
    }

    pub fn configs(&self) -> Vec<Config> {
        Config::all()
            .into_iter()
            .filter(|c| self.takes(c))
            .collect()
    }
}

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub case: String,
    pub config: Config,
    pub rays: usize,
    pub wrong: usize,
    pub unfinished: usize,
    /// "pass", "FAIL" (a must case failed) or "report".
    pub verdict: &'static str,
    pub must: bool,
    pub ms: f64,
}

// ---------------------------------------------------------------- constructions

fn mesh(name: &str, tris: Vec<Triangle>) -> Mesh {
    Mesh::new(name, format!("stress case {name}"), tris).expect("stress meshes have area")
}

/// `2 n^2` triangles tiling the square `offset + [0, size]^2` in the z = offset.z plane,
/// with every shared vertex computed once (so shared edges are bit-identical).
fn quad(n: usize, offset: Vec3, size: f32) -> (Vec<Triangle>, Vec<Vec3>) {
    let mut v = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let f = |k: usize| k as f32 / n as f32 * size;
            v.push(offset + Vec3::new(f(i), f(j), 0.0));
        }
    }
    let at = |i: usize, j: usize| v[j * (n + 1) + i];
    let mut t = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            t.push(Triangle::new(at(i, j), at(i + 1, j), at(i + 1, j + 1)));
            t.push(Triangle::new(at(i, j), at(i + 1, j + 1), at(i, j + 1)));
        }
    }
    (t, v)
}

/// Rays at interior vertices, interior edge midpoints and random interior edge points of
/// the quad (at most `cap` of each kind), half perpendicular and half oblique.
fn quad_rays(n: usize, offset: Vec3, size: f32, cap: usize, seed: u64) -> Vec<Ray> {
    let mut r = Pcg::new(seed);
    let p = |x: f32, y: f32| offset + Vec3::new(x / n as f32 * size, y / n as f32 * size, 0.0);
    let mut pts = Vec::new();
    let sample = |r: &mut Pcg, k: usize| -> Vec<usize> {
        if k <= cap {
            (0..k).collect()
        } else {
            (0..cap).map(|_| r.next_u32() as usize % k).collect()
        }
    };
    let m = n - 1; // interior vertex lines 1..n-1
    for s in sample(&mut r, m * m) {
        pts.push(p((s % m + 1) as f32, (s / m + 1) as f32));
    }
    // Interior edges: horizontal (i + t, j) with 1 <= j <= n-1, vertical, diagonal.
    let e = n * m;
    for s in sample(&mut r, e) {
        pts.push(p((s % n) as f32 + 0.5, (s / n + 1) as f32));
        pts.push(p((s / n + 1) as f32, (s % n) as f32 + 0.5));
    }
    for s in sample(&mut r, n * n) {
        let (i, j) = ((s % n) as f32, (s / n) as f32);
        pts.push(p(i + 0.5, j + 0.5));
        let u = r.f32();
        pts.push(p(i + u, j + u));
        let u = r.f32();
        pts.push(p(i + u, (s / n + 1).min(n - 1).max(1) as f32));
    }
    let h = size;
    pts.iter()
        .enumerate()
        .map(|(k, &q)| {
            if k % 2 == 0 {
                Ray::new(q + Vec3::new(0.0, 0.0, h), Vec3::new(0.0, 0.0, -1.0))
            } else {
                let mut d = r.unit();
                d.z = -d.z.abs() - 0.5;
                let d = d.normalize();
                Ray::new(q - d * h, d)
            }
        })
        .collect()
}

fn sphere(stacks: usize, slices: usize) -> (Vec<Triangle>, Vec<Vec3>) {
    let mut v = vec![Vec3::new(0.0, 0.0, 1.0)];
    for i in 1..stacks {
        let th = std::f32::consts::PI * i as f32 / stacks as f32;
        for j in 0..slices {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / slices as f32;
            v.push(Vec3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    v.push(Vec3::new(0.0, 0.0, -1.0));
    let ring = |i: usize, j: usize| 1 + (i - 1) * slices + j % slices;
    let last = v.len() - 1;
    let mut t = Vec::new();
    for j in 0..slices {
        t.push(Triangle::new(v[0], v[ring(1, j)], v[ring(1, j + 1)]));
        t.push(Triangle::new(
            v[last],
            v[ring(stacks - 1, j + 1)],
            v[ring(stacks - 1, j)],
        ));
    }
    for i in 1..stacks - 1 {
        for j in 0..slices {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j + 1),
                ring(i + 1, j),
            );
            t.push(Triangle::new(v[a], v[b], v[c]));
            t.push(Triangle::new(v[a], v[c], v[d]));
        }
    }
    (t, v)
}

fn tiny_tri(c: Vec3, n: Vec3, s: f32) -> Triangle {
    let a = n.any_orthonormal_vector();
    let b = n.cross(a);
    Triangle::new(c + a * s, c - a * s * 0.5 + b * s, c - a * s * 0.5 - b * s)
}

fn point_in(r: &mut Pcg, t: &Triangle) -> Vec3 {
    let (mut u, mut v) = (r.f32(), r.f32());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    t.v[0] + (t.v[1] - t.v[0]) * u + (t.v[2] - t.v[0]) * v
}

/// Rays from random directions (from distance `dist`) at random points of random triangles.
fn aimed(r: &mut Pcg, tris: &[Triangle], n: usize, dist: f32) -> Vec<Ray> {
    (0..n)
        .map(|_| {
            let t = &tris[r.next_u32() as usize % tris.len()];
            let p = point_in(r, t);
            let d = r.unit();
            Ray::new(p - d * dist, d)
        })
        .collect()
}

fn scaled(m: &Mesh, rays: &[Ray], s: f32) -> (Vec<Triangle>, Vec<Ray>) {
    let tris = m
        .tris
        .iter()
        .map(|t| Triangle::new(t.v[0] * s, t.v[1] * s, t.v[2] * s))
        .collect();
    let rays = rays.iter().map(|r| Ray::new(r.o * s, r.d)).collect();
    (tris, rays)
}

/// Axis-parallel rays (one or two zero components, +0.0 and -0.0) from origins on the
/// planes `k / 8` of every axis.
fn axis_rays(r: &mut Pcg, n: usize) -> Vec<Ray> {
    let z = [0.0f32, -0.0];
    (0..n)
        .map(|k| {
            let mut o = r.vec_in(Vec3::splat(-0.1), Vec3::splat(1.1));
            let a = k % 3;
            o[a] = (r.next_u32() % 9) as f32 / 8.0;
            if k % 5 == 0 {
                o[(a + 1) % 3] = (r.next_u32() % 9) as f32 / 8.0;
            }
            let s = if r.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
            let mut d = Vec3::new(z[k % 2], z[(k / 2) % 2], z[(k / 4) % 2]);
            let b = (k / 3) % 3;
            d[b] = s;
            if k % 7 == 0 {
                d[(b + 1) % 3] = if r.next_u32() % 2 == 0 { 1.0 } else { -1.0 };
            }
            // Pull the origin out of the scene along -d so that the ray crosses it.
            let d = d.normalize();
            Ray::new(o - d * 1.5, d)
        })
        .collect()
}

/// The catalogue. `full` uses the sizes (N up to 1024, 10^4 copies, long fuzz);
/// the default sizes fit the test suite.
pub fn catalogue(full: bool) -> Vec<Case> {
    let mut cases = Vec::new();
    let mut rng = Pcg::new(0x5eed);
    let cap = if full { 20_000 } else { 1500 };
    let ns: &[usize] = if full { &[64, 256, 1024] } else { &[16, 64] };
    for &n in ns {
        let (t, _) = quad(n, Vec3::ZERO, 1.0);
        cases.push(Case {
            name: format!("quad-{n}"),
            construction: format!("{} triangles tiling [0,1]^2 at z = 0; rays through interior vertices, edge midpoints and random edge points, perpendicular and oblique", 2 * n * n),
            exposes: "cracks along shared edges and at shared vertices (non-watertight test)",
            expected: "watertight: every ray hits; Möller–Trumbore: misses reported",
            must: Must::Watertight,
            check: Check::AllHit,
            rays: quad_rays(n, Vec3::ZERO, 1.0, cap, n as u64),
            mesh: mesh(&format!("quad-{n}"), t),
        });
    }
    for &n in ns.iter().take(2) {
        let off = Vec3::new(148376.0, 1234.0, -223423.0);
        let (t, _) = quad(n, off, 1024.0);
        cases.push(Case {
            name: format!("quad-far-{n}"),
            construction: format!("quad-{n} of side 1024 moved to (148376, 1234, -223423)"),
            exposes: "cracks from the loss of precision far from the origin",
            expected: "watertight: every ray hits",
            must: Must::Watertight,
            check: Check::AllHit,
            rays: quad_rays(n, off, 1024.0, cap, 7 + n as u64),
            mesh: mesh(&format!("quad-far-{n}"), t),
        });
    }
    {
        let (t, v) = sphere(if full { 64 } else { 24 }, if full { 128 } else { 48 });
        let mut rays = Vec::new();
        let n = if full { 20_000 } else { 3000 };
        for k in 0..n {
            let o = if k % 2 == 0 {
                Vec3::ZERO
            } else {
                rng.unit() * 0.5 * rng.f32()
            };
            let d = if k % 3 == 0 {
                (v[rng.next_u32() as usize % v.len()] - o).normalize()
            } else {
                rng.unit()
            };
            rays.push(Ray::new(o, d));
        }
        cases.push(Case {
            name: "sphere-inside".into(),
            construction: format!("closed UV sphere of {} triangles with shared vertices; rays from the centre and random interior points, random and aimed at vertices", t.len()),
            exposes: "escape through cracks of a closed mesh",
            expected: "every ray hits something",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("sphere-inside", t),
        });
    }
    {
        let (o, z1) = (Vec3::ZERO, Vec3::Z);
        let t = vec![
            Triangle::new(o, z1, Vec3::X + Vec3::Z * 0.5),
            Triangle::new(o, Vec3::Y + Vec3::Z * 0.5, z1),
        ];
        let mut rays = Vec::new();
        for k in 0..2000 {
            let p = Vec3::new(0.0, 0.0, 0.05 + 0.9 * rng.f32());
            // Directions in the xy plane from inside the fold (angles 0..90 degrees, with
            // grazing angles near 0 and 90) and from the outside quadrant.
            let e = 10f32.powf(-6.0 * rng.f32());
            let a = match k % 4 {
                0 => e,
                1 => std::f32::consts::FRAC_PI_2 - e,
                2 => std::f32::consts::FRAC_PI_2 * rng.f32(),
                _ => std::f32::consts::PI + std::f32::consts::FRAC_PI_2 * rng.f32(),
            };
            let dir_from = Vec3::new(a.cos(), a.sin(), 0.2 * (rng.f32() - 0.5)).normalize();
            rays.push(Ray::new(p + dir_from * 2.0, -dir_from));
        }
        cases.push(Case {
            name: "fold-graze".into(),
            construction: "two triangles folded at 90 degrees along the z axis; rays aimed at the shared edge, grazing either face and from outside the fold".into(),
            exposes: "cracks along a non-planar shared edge at grazing angles",
            expected: "every ray hits one of the two",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("fold-graze", t),
        });
    }
    {
        let m = crate::scene::soup::soup(11, 300, 0.25);
        let rays = axis_rays(&mut rng, if full { 50_000 } else { 4000 });
        cases.push(Case {
            name: "axis-parallel".into(),
            construction: "300-triangle soup in [0,1]^3; rays with one or two zero direction components (+0.0 and -0.0), origins on the planes k/8 (grid, slab and split planes)".into(),
            exposes: "NaN from 0 * inf in the slab test and the DDA, hangs, wrong side of a split plane",
            expected: "no NaN, no hang, the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: m,
        });
    }
    {
        // 4 x 4 x 4 voxels of size 1 (47 triangles: Havran's rule gives 4 segments).
        let mut t = vec![
            Triangle::new(
                Vec3::ZERO,
                Vec3::new(0.01, 0.0, 0.0),
                Vec3::new(0.0, 0.01, 0.0),
            ),
            Triangle::new(
                Vec3::splat(4.0),
                Vec3::new(3.99, 4.0, 4.0),
                Vec3::new(4.0, 3.99, 4.0),
            ),
        ];
        let mut rays = Vec::new();
        let d2 = Vec3::new(1.0, 1.0, 0.0).normalize();
        let d3 = Vec3::ONE.normalize();
        for x in 1..4 {
            for y in 1..4 {
                for c in [1, 2] {
                    let p = Vec3::new(x as f32, y as f32, c as f32 + 0.5);
                    t.push(tiny_tri(p + d2 * 0.07, d2, 0.02));
                    rays.push(Ray::new(p - Vec3::new(0.5, 0.5, 0.0), d2));
                }
                for z in 1..4 {
                    let p = Vec3::new(x as f32, y as f32, z as f32);
                    t.push(tiny_tri(p + d3 * 0.05, d3, 0.02));
                    rays.push(Ray::new(p - Vec3::splat(0.5), d3));
                }
            }
        }
        cases.push(Case {
            name: "diagonal-dda".into(),
            construction: "a 4^3 grid of unit voxels; rays along (1,1,0) through voxel edges and (1,1,1) through voxel corners, each aimed at a tiny triangle just inside the diagonal neighbour voxel".into(),
            exposes: "a 3D-DDA that skips the diagonal neighbour when the ray crosses two or three planes at once",
            expected: "every ray finds its triangle",
            must: Must::All,
            check: Check::AllHit,
            rays,
            mesh: mesh("diagonal-dda", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::scene::soup::soup(12, 120, 0.2).tris.to_vec();
        t.push(Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ));
        t.push(Triangle::new(
            Vec3::ONE,
            Vec3::new(0.99, 1.0, 1.0),
            Vec3::new(1.0, 0.99, 1.0),
        ));
        for k in 1..8 {
            let s = k as f32 / 8.0;
            let (a, b) = (0.1 + 0.1 * (k % 3) as f32, 0.6 + 0.1 * (k % 2) as f32);
            t.push(Triangle::new(
                Vec3::new(s, a, a),
                Vec3::new(s, b, a),
                Vec3::new(s, a, b),
            ));
            t.push(Triangle::new(
                Vec3::new(a, s, a),
                Vec3::new(b, s, a),
                Vec3::new(a, s, b),
            ));
            t.push(Triangle::new(
                Vec3::new(a, a, s),
                Vec3::new(b, a, s),
                Vec3::new(a, b, s),
            ));
        }
        let mut rays = crate::scene::soup::rays(13, if full { 50_000 } else { 3000 });
        rays.extend(axis_rays(&mut rng, if full { 20_000 } else { 2000 }));
        cases.push(Case {
            name: "planes-on-splits".into(),
            construction: "axis-aligned triangles exactly on the planes k/8 of each axis of [0,1]^3 (grid planes, the Kd-tree's spatial-median planes) among a soup; random and axis-parallel rays".into(),
            exposes: "triangles on a cell or split plane listed on one side only",
            expected: "every structure gives the reference's answer",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("planes-on-splits", t),
        });
    }
    {
        let q = vec![
            Triangle::new(
                Vec3::new(0.0, 0.0, 0.5),
                Vec3::new(1.0, 0.0, 0.5),
                Vec3::new(1.0, 1.0, 0.5),
            ),
            Triangle::new(
                Vec3::new(0.0, 0.0, 0.5),
                Vec3::new(1.0, 1.0, 0.5),
                Vec3::new(0.0, 1.0, 0.5),
            ),
        ];
        let mut rays = Vec::new();
        for k in 0..2000 {
            let p = Vec3::new(0.02 + 0.96 * rng.f32(), 0.02 + 0.96 * rng.f32(), 0.5);
            let d = if k % 2 == 0 {
                Vec3::new(0.0, 0.0, -1.0)
            } else {
                let mut d = rng.unit();
                d.z = -d.z.abs() - 0.2;
                d.normalize()
            };
            rays.push(Ray::new(p - d, d));
        }
        let one = vec![q[0]];
        let rays1: Vec<Ray> = aimed(&mut rng, &one, 1000, 1.0);
        cases.push(Case {
            name: "flat-quad".into(),
            construction: "one axis-aligned quad (2 triangles, zero-thickness root box); perpendicular and oblique rays at interior points".into(),
            exposes: "a zero-extent axis: division by zero in grid voxel sizes, empty slab intervals",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("flat-quad", q),
        });
        cases.push(Case {
            name: "single-triangle".into(),
            construction: "the single triangle; rays at random points of it from random directions"
                .into(),
            exposes: "a root that is a leaf; one-triangle grids",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays: rays1,
            mesh: mesh("single-triangle", one),
        });
    }
    {
        let mut t = Vec::new();
        for k in 0..200 {
            let c = rng.vec_in(Vec3::ZERO, Vec3::ONE);
            let a = rng.unit();
            let w = rng.unit().cross(a).normalize() * 1e-6;
            t.push(Triangle::new(
                c - a * 0.5,
                c + a * 0.5,
                c + w + a * (k as f32 / 400.0),
            ));
        }
        let rays = aimed(&mut rng, &t, if full { 20_000 } else { 2000 }, 2.0);
        cases.push(Case {
            name: "slivers".into(),
            construction:
                "200 slivers of length 1 and width 1e-6 (aspect 1e6); rays at random points of them"
                    .into(),
            exposes: "tiny determinants and barycentric rounding",
            expected: "the reference's primitive (differences reported)",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("slivers", t),
        });
    }
    for (off, must) in [(1e2f32, Must::All), (1e4f32, Must::Report)] {
        let mut t = Vec::new();
        for _ in 0..300 {
            let c = Vec3::splat(off) + rng.vec_in(Vec3::ZERO, Vec3::splat(0.05));
            t.push(tiny_tri(c, rng.unit(), 1e-4));
        }
        let t: Vec<Triangle> = t.into_iter().filter(|x| !x.is_degenerate()).collect();
        if t.is_empty() {
            continue;
        }
        let kept = t.len();
        let rays = aimed(&mut rng, &t, 2000, 0.5);
        cases.push(Case {
            name: format!("tiny-at-{off:e}"),
            construction: format!("300 triangles with edges 1e-4 at offset {off:e} ({kept} keep area in float32); rays at random points of them from 0.5 away"),
            exposes: "vertex quantisation (float32 ulp at 1e4 is 1e-3, ten times the edge)",
            expected: "the reference's primitive (at 1e4 reported: the scene is not representable)",
            must,
            check: Check::Reference,
            rays,
            mesh: mesh(&format!("tiny-at-{off:e}"), t),
        });
    }
    {
        let m = crate::scene::soup::soup(21, 200, 0.3);
        let r = crate::scene::soup::rays(22, if full { 20_000 } else { 1000 });
        // Below about 1e-10 the squared length of every triangle's float32 cross product
        // (fourth power of the scale) underflows and the mesh drops them all as zero-area
        // (such a scale is skipped: there is no scene); above about 1e12 the cubic
        // products of Möller–Trumbore approach float32's 3.4e38. Both ends are reported.
        for s in [1e-12f32, 1e-10, 1e-8, 1e-4, 1.0, 1e4, 1e8, 1e12] {
            let (t, rays) = scaled(&m, &r, s);
            let representable = (1e-8..=1e8).contains(&s);
            let Ok(scene) = Mesh::new(format!("scale-{s:e}"), "stress case", t) else {
                continue; // every triangle's float32 area underflowed: not a scene at all
            };
            cases.push(Case {
                name: format!("scale-{s:e}"),
                construction: format!("200-triangle soup and its rays scaled by {s:e}"),
                exposes: "underflow (products of three coordinates below 1e-38 go subnormal) and overflow (above 3e38) inside Möller–Trumbore",
                expected: if representable { "the reference's answers" } else { "reported: float32 Möller–Trumbore's cubic products leave the float32 range" },
                must: if representable { Must::All } else { Must::Report },
                check: Check::Reference,
                rays,
                mesh: scene,
            });
        }
    }
    {
        let k = if full { 10_000 } else { 1000 };
        let tri = Triangle::new(
            Vec3::new(0.1, 0.1, 0.5),
            Vec3::new(0.9, 0.2, 0.5),
            Vec3::new(0.5, 0.9, 0.6),
        );
        cases.push(Case {
            name: format!("copies-{k}"),
            construction: format!("{k} copies of one triangle; random rays"),
            exposes: "unbounded build depth or memory when nothing can be split",
            expected: "builds finish; answers agree (exact ties: smallest id)",
            must: Must::All,
            check: Check::Reference,
            rays: crate::scene::soup::rays(31, if full { 20_000 } else { 2000 }),
            mesh: mesh(&format!("copies-{k}"), vec![tri; k]),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::scene::soup::soup(41, 200, 0.2).tris.to_vec();
        t.push(Triangle::new(
            Vec3::ZERO,
            Vec3::new(0.01, 0.0, 0.0),
            Vec3::new(0.0, 0.01, 0.0),
        ));
        t.push(Triangle::new(
            Vec3::ONE,
            Vec3::new(0.99, 1.0, 1.0),
            Vec3::new(1.0, 0.99, 1.0),
        ));
        for (a, s) in [(0usize, 0.5f32), (1, 0.25), (1, 0.75), (2, 0.125), (2, 0.5)] {
            for _ in 0..6 {
                let mut p = [rng.vec_in(Vec3::splat(0.1), Vec3::splat(0.9)); 3];
                for q in p.iter_mut().skip(1) {
                    *q = rng.vec_in(Vec3::splat(0.1), Vec3::splat(0.9));
                }
                for q in &mut p {
                    q[a] = s;
                }
                t.push(Triangle::new(p[0], p[1], p[2]));
            }
        }
        let mut rays = crate::scene::soup::rays(42, if full { 20_000 } else { 2000 });
        // Rays lying in the split planes (tMin = tMax in the Kd-tree's interval logic).
        for k in 0..1000 {
            let (a, s) = [(0usize, 0.5f32), (1, 0.25), (2, 0.5)][k % 3];
            let mut o = rng.vec_in(Vec3::splat(-0.5), Vec3::splat(1.5));
            o[a] = s;
            let mut d = rng.unit();
            d[a] = 0.0;
            rays.push(Ray::new(o, d.normalize()));
        }
        cases.push(Case {
            name: "kd-split-planes".into(),
            construction: "triangles lying in the Kd-tree's first split planes (x = 0.5, y = 0.25, 0.75, z = 0.125, 0.5) among a soup; random rays and rays lying in the planes".into(),
            exposes: "a restart or stack traversal that skips a triangle in the split plane, or loops on tMin = tMax",
            expected: "no hang, the reference's answers on every configuration, the stackless kd-restart included; the kd-lit-* rows report what the thesis' rules, read literally, get wrong (see the notes)",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("kd-split-planes", t),
        });
    }
    {
        let (t, _) = quad(12, Vec3::new(0.0, 0.0, 0.5), 1.0);
        let mut rays = Vec::new();
        for k in 0..2000 {
            let (i, j) = (rng.next_u32() % 12, rng.next_u32() % 12);
            let (u, v) = (0.1 + 0.8 * rng.f32(), 0.1 + 0.8 * rng.f32());
            let (u, v) = if (u - v).abs() < 0.05 {
                (u, 0.05)
            } else {
                (u, v)
            };
            let p = Vec3::new((i as f32 + u) / 12.0, (j as f32 + v) / 12.0, 0.5);
            let d = if k % 3 == 0 {
                Vec3::new(0.0, 0.0, 1.0)
            } else {
                let mut d = rng.unit();
                d.z = d.z.abs() + 0.1;
                d.normalize()
            };
            rays.push(Ray::new(p - d, d));
        }
        cases.push(Case {
            name: "kd-flat-leaves".into(),
            construction: "288 triangles in the plane z = 0.5 (every Kd-tree leaf flat, tMin = tMax on each); rays at cell interiors".into(),
            exposes: "flat leaves skipped when the entry and exit distances are equal",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("kd-flat-leaves", t),
        });
    }
    {
        let m = crate::scene::soup::soup(51, 300, 0.2);
        let mut rays = Vec::new();
        for _ in 0..2000 {
            let t = &m.tris[rng.next_u32() as usize % m.tris.len()];
            rays.push(Ray::new(point_in(&mut rng, t), rng.unit()));
        }
        cases.push(Case {
            name: "start-on-surface".into(),
            construction: "300-triangle soup; rays starting at random points on its triangles, random directions".into(),
            exposes: "self-intersection at t ~ 0",
            expected: "reported: the reference itself may see the origin's triangle at t ~ 1e-17",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: m.clone(),
        });
        let mut away = Vec::new();
        for k in 0..2000 {
            let d = rng.unit();
            let o = Vec3::splat(0.5) + d * (2.0 + rng.f32());
            let d = if k % 4 == 0 {
                // Axis-parallel away from the box.
                let a = d.abs().max_position();
                let mut e = Vec3::ZERO;
                e[a] = d[a].signum();
                e
            } else {
                d
            };
            away.push(Ray::new(o, d));
        }
        let mut bad = vec![
            Ray::new(Vec3::splat(f32::NAN), Vec3::Z),
            Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::new(f32::NAN, 0.0, 1.0)),
            Ray::new(Vec3::new(0.5, 0.5, f32::INFINITY), -Vec3::Z),
            Ray::new(
                Vec3::new(0.5, 0.5, -1.0),
                Vec3::new(f32::INFINITY, 0.0, 1.0),
            ),
            Ray::new(Vec3::new(0.5, 0.5, -1.0), Vec3::ZERO),
        ];
        bad.extend(away);
        cases.push(Case {
            name: "inactive-rays".into(),
            construction: "300-triangle soup; rays starting outside its box and pointing away (empty t interval), NaN, infinite and zero rays".into(),
            exposes: "hangs or NaN-driven indexing on empty intervals and bad input",
            expected: "no hit, no hang, no panic",
            must: Must::All,
            check: Check::NoHit,
            rays: bad,
            mesh: m,
        });
    }
    {
        let (n, nr) = if full { (20_000, 100_000) } else { (500, 4000) };
        cases.push(Case {
            name: "soup-fuzz".into(),
            construction: format!("random soup of {n} triangles, {nr} random rays (seeds 61, 62)"),
            exposes: "any disagreement with the float64 reference (differential fuzzing)",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays: crate::scene::soup::rays(62, nr),
            mesh: crate::scene::soup::soup(61, n, 0.1),
        });
    }
    {
        let slices = 64;
        let mut t = Vec::new();
        let c = Vec3::new(0.5, 0.5, 0.5);
        let rim: Vec<Vec3> = (0..slices)
            .map(|j| {
                let a = 2.0 * std::f32::consts::PI * j as f32 / slices as f32;
                c + Vec3::new(a.cos(), a.sin(), 0.0) * 0.4
            })
            .collect();
        for j in 0..slices {
            t.push(Triangle::new(c, rim[j], rim[(j + 1) % slices]));
        }
        let mut rays = Vec::new();
        for k in 0..2000 {
            let mut d = rng.unit();
            d.z = -d.z.abs() - 0.05;
            let d = d.normalize();
            let p = if k % 2 == 0 {
                c
            } else {
                c + (rim[k % slices] - c) * rng.f32()
            };
            rays.push(Ray::new(p - d, d));
        }
        cases.push(Case {
            name: "fan-vertex".into(),
            construction: "a disc of 64 triangles around one shared vertex; rays through the vertex and along the spokes from random directions".into(),
            exposes: "a hole at a high-valence vertex",
            expected: "every ray hits",
            must: Must::Watertight,
            check: Check::AllHit,
            rays,
            mesh: mesh("fan-vertex", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::scene::soup::soup(71, 100, 0.2).tris.to_vec();
        for _ in 0..50 {
            let a = rng.vec_in(Vec3::ZERO, Vec3::ONE);
            let (e1, e2) = (rng.unit() * 0.2, rng.unit() * 0.2);
            t.push(Triangle::new(a, a + e1, a + e2));
            // A second, overlapping triangle in exactly the same plane (shares two points).
            t.push(Triangle::new(a + e1 * 0.25, a + e1, a + e2));
        }
        let rays = aimed(&mut rng, &t, 3000, 2.0);
        cases.push(Case {
            name: "coplanar-overlap".into(),
            construction: "pairs of overlapping triangles in one plane among a soup; rays at them"
                .into(),
            exposes: "structures that order equal-t hits differently (ties broken by primitive id)",
            expected: "the reference's primitive or a tie",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("coplanar-overlap", t),
        });
    }
    {
        let t = vec![Triangle::new(
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )];
        let mut rays = Vec::new();
        for k in 0..2000 {
            let p = point_in(&mut rng, &t[0]);
            let ang = 10f32.powf(-1.0 - 6.0 * (k as f32 / 2000.0));
            let az = 2.0 * std::f32::consts::PI * rng.f32();
            let d = Vec3::new(ang.cos() * az.cos(), ang.cos() * az.sin(), -ang.sin()).normalize();
            rays.push(Ray::new(p - d * 0.5, d));
        }
        cases.push(Case {
            name: "grazing-plane".into(),
            construction:
                "one triangle; rays at its interior points at angles 1e-1 to 1e-7 rad to its plane"
                    .into(),
            exposes: "determinants near zero at grazing incidence",
            expected: "reported: distance and hit/miss errors against the reference",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("grazing-plane", t),
        });
    }
    {
        let m = crate::scene::soup::soup(81, 300, 0.25);
        let mut rays = Vec::new();
        for k in 0..2000 {
            let mut d = rng.unit();
            let s = if k % 2 == 0 { 1e-40 } else { -1e-40 };
            d[k % 3] = s;
            if k % 5 == 0 {
                d[(k + 1) % 3] = -s;
            }
            let d = d.normalize();
            let o = rng.vec_in(Vec3::splat(0.2), Vec3::splat(0.8)) - d * 2.0;
            rays.push(Ray::new(o, d));
        }
        cases.push(Case {
            name: "subnormal-dir".into(),
            construction: "300-triangle soup; rays with subnormal (+-1e-40) direction components"
                .into(),
            exposes: "reciprocals that overflow to inf and 0 * inf in the slab test",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: m,
        });
    }
    {
        let m = crate::scene::soup::soup(91, 400, 0.2);
        let t: Vec<Triangle> = m
            .tris
            .iter()
            .map(|t| {
                Triangle::new(
                    t.v[0] * Vec3::new(1e4, 1.0, 1.0),
                    t.v[1] * Vec3::new(1e4, 1.0, 1.0),
                    t.v[2] * Vec3::new(1e4, 1.0, 1.0),
                )
            })
            .collect();
        let rays = aimed(&mut rng, &t, 3000, 3.0);
        cases.push(Case {
            name: "long-thin".into(),
            construction: "a 400-triangle soup stretched 1e4 times along x; rays at its triangles".into(),
            exposes: "badly shaped voxels (the grid uses the same segment count on every axis); for the watertight test, pbrt's deltaT bound grows with the triangle's extent along the ray (|z| up to 2000 here) and rejects true hits at t ~ 3",
            expected: "the reference's answers (watertight: misses reported)",
            must: Must::MtOnly,
            check: Check::Reference,
            rays,
            mesh: mesh("long-thin", t),
        });
    }
    {
        let t = vec![Triangle::new(
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        )];
        let mut rays = Vec::new();
        for _ in 0..1000 {
            let p = point_in(&mut rng, &t[0]);
            let a = 2.0 * std::f32::consts::PI * rng.f32();
            let d = Vec3::new(a.cos(), a.sin(), 0.0);
            rays.push(Ray::new(p - d * 2.0, d));
        }
        cases.push(Case {
            name: "edge-on".into(),
            construction: "one triangle in z = 0; rays in its plane through its interior".into(),
            exposes: "a zero determinant (ray in the triangle's plane)",
            expected: "reported: zero-measure hits, the tests call them misses",
            must: Must::Report,
            check: Check::Reference,
            rays,
            mesh: mesh("edge-on", t),
        });
    }
    {
        let mut t: Vec<Triangle> = crate::scene::soup::soup(95, 300, 0.02).tris.to_vec();
        t.push(Triangle::new(
            Vec3::new(-1e6, -1e6, -5.0),
            Vec3::new(1e6, -1e6, -5.0),
            Vec3::new(0.0, 1e6, -5.0),
        ));
        let rays = crate::scene::soup::rays(96, 3000);
        cases.push(Case {
            name: "mixed-scale".into(),
            construction:
                "a 300-triangle soup of small triangles (edges 0.02) beside one triangle 2e6 across"
                    .into(),
            exposes: "one huge triangle swamping the grid and the trees' boxes",
            expected: "the reference's answers",
            must: Must::All,
            check: Check::Reference,
            rays,
            mesh: mesh("mixed-scale", t),
        });
    }
    cases
}

// ---------------------------------------------------------------- running

/// Triangles x rays above which the naive casters take their candidates from the float64
/// BVH instead of scanning every triangle.
pub const NAIVE_SCAN_LIMIT: f64 = 5e7;

/// The closest hit by `test` over every triangle of the case (a linear scan, or the
/// candidates of the float64 BVH when the scan would be too long; see the module docs).
fn naive_closest(case: &Case, bvh: &RefBvh, ray: &Ray, test: Intersect) -> Option<(u32, f32)> {
    let scan = (case.mesh.active.len() as f64 * case.rays.len() as f64) <= NAIVE_SCAN_LIMIT;
    if scan {
        let mut best: Option<(u32, f32)> = None;
        for &id in &case.mesh.active {
            if let Some(t) = test.hit(ray, &case.mesh.tris[id as usize]) {
                if best.is_none_or(|(p, bt)| t < bt || (t == bt && id < p)) {
                    best = Some((id, t));
                }
            }
        }
        best
    } else {
        let r = Ray64::from_ray(ray);
        bvh.closest_by(&r, crate::base::reference::F32_SLACK, |_, tri| {
            test.hit(ray, tri).map(|t| t as f64)
        })
        .map(|h| (h.prim, h.t as f32))
    }
}

/// Restarts in a row that may leave `tMin` where it was (flat leaves, or several leaves
/// meeting at one point of the ray) before a Kd-restart ray counts as stuck.
pub const RESTART_STALL: u32 = 66;
/// Node visits and triangle tests one Kd-restart ray may make before it counts as stuck.
pub const RESTART_GUARD: u64 = 1 << 22;

/// The CPU Kd-restart traversal of `tree` with the rules `rule` reads (see [`KdRule`]) and
/// Möller–Trumbore: the closest hit, or `None` when the ray stopped advancing (more than
/// [`RESTART_STALL`] restarts in a row without `tMin` growing, or [`RESTART_GUARD`] steps).
pub fn kd_restart(tree: &KdTree, ray: &Ray, rule: KdRule) -> Option<Option<Hit>> {
    let Some((t_enter, t_exit)) = ray_box(ray, &tree.bounds, 0.0, f32::INFINITY) else {
        return Some(None);
    };
    // A NaN origin or a zero direction gets the interval (0, inf) from the slab test; the
    // restart would never reach its exit. Such a ray is not cast (the stack traversal ends
    // on its own; the shader needs this guard too).
    if !t_exit.is_finite() {
        return Some(None);
    }
    let (mut tmin, mut tmax) = (t_enter, t_exit);
    let mut best: Option<Hit> = None;
    let (mut node, mut steps, mut stalled) = (0usize, 0u64, 0u32);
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

/// Whether `got` is a wrong answer for `ray` of `case` (`want`: the reference's).
fn is_wrong(case: &Case, ray: &Ray, want: Option<Hit64>, got: Option<(u32, f32)>) -> bool {
    if matches!(got, Some((_, t)) if !t.is_finite() || t <= 0.0) {
        return true;
    }
    match case.check {
        Check::AllHit => got.is_none(),
        Check::NoHit => got.is_some(),
        Check::Reference => {
            let (o, _) = judge(&case.mesh, &Ray64::from_ray(ray), want, got);
            matches!(o, Outcome::WrongPrim | Outcome::WrongHitMiss)
        }
    }
}

/// The row of `case` on `cfg` from per-ray results (`None`: unfinished; `Some(wrong)`).
fn row(case: &Case, cfg: Config, results: &[Option<bool>], start: Instant) -> Row {
    let unfinished = results.iter().filter(|r| r.is_none()).count();
    let wrong = results.iter().filter(|r| **r == Some(true)).count();
    let must = cfg.must(case.must);
    let ok = wrong == 0 && unfinished == 0;
    Row {
        case: case.name.clone(),
        config: cfg,
        rays: case.rays.len(),
        wrong,
        unfinished,
        verdict: match (ok, must) {
            (true, _) => "pass",
            (false, true) => "FAIL",
            (false, false) => "report",
        },
        must,
        ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// Run one case on one CPU configuration within `budget`.
pub fn run_case(
    case: &Case,
    cfg: Config,
    bvh: &RefBvh,
    want: &[Option<Hit64>],
    budget: Duration,
) -> Row {
    assert_eq!(cfg.unit, Unit::Cpu, "run_case runs CPU configurations");
    let start = Instant::now();
    let deadline = start + budget;
    let params = BuildParams {
        method: cfg.method,
        intersect: cfg.intersect,
        ..Default::default()
    };
    let (structure, tree): (Option<Box<dyn Accel>>, Option<KdTree>) = match (cfg.kind, cfg.kd_rule)
    {
        (_, Some(_)) => (None, Some(KdTree::build_with(&case.mesh, &params))),
        (Kind::Naive, None) => (None, None),
        (kind, None) => (Some(accel::build(kind, &case.mesh, &params)), None),
    };
    let results: Vec<Option<bool>> = case
        .rays
        .par_iter()
        .zip(want.par_iter())
        .map(|(ray, w)| {
            if Instant::now() > deadline {
                return None;
            }
            let got = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                match (&structure, &tree, cfg.kd_rule) {
                    (Some(s), _, _) => Some(
                        s.intersect(ray, &mut Counters::default())
                            .map(|h| (h.prim, h.t)),
                    ),
                    (None, Some(t), Some(rule)) => {
                        kd_restart(t, ray, rule).map(|h| h.map(|h| (h.prim, h.t)))
                    }
                    _ => Some(naive_closest(case, bvh, ray, cfg.intersect)),
                }
            }));
            match got {
                Err(_) => Some(true),
                Ok(None) => None,
                Ok(Some(got)) => Some(is_wrong(case, ray, *w, got)),
            }
        })
        .collect();
    row(case, cfg, &results, start)
}

/// The reference answers of a case's rays (float64 Möller–Trumbore through the float64 BVH).
pub fn reference(case: &Case, bvh: &RefBvh) -> Vec<Option<Hit64>> {
    case.rays
        .par_iter()
        .map(|r| {
            let r64 = Ray64::from_ray(r);
            if !r64.o.is_finite() || !r64.d.is_finite() || r64.d == glam::DVec3::ZERO {
                return None;
            }
            bvh.closest_by(&r64, 0.0, |_, tri| mt64(&r64, tri))
        })
        .collect()
}

/// A run's table rows and the notes printed under it.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub rows: Vec<Row>,
    pub notes: Vec<String>,
}

/// Run the selected cases on the selected configurations. GPU configurations need a GL
/// session; where none opens they are left out with a note (an error when the environment
/// sets `WATTCAST_REQUIRE_GPU=1`).
pub fn run_all(cases: &[Case], sel: &Selection, budget: Duration) -> Result<Report> {
    let configs = sel.configs();
    let (cpu, gpu): (Vec<Config>, Vec<Config>) =
        configs.into_iter().partition(|c| c.unit == Unit::Cpu);
    let mut report = Report::default();
    let mut session = None;
    if !gpu.is_empty() {
        match crate::gpu::GpuSession::open() {
            Ok(s) => {
                report.notes.push(format!("gpu: {}", s.renderer()));
                session = Some(s);
            }
            Err(e) => {
                if std::env::var("WATTCAST_REQUIRE_GPU").is_ok_and(|v| v == "1") {
                    return Err(Error::unavailable(format!(
                        "stress: WATTCAST_REQUIRE_GPU=1 but the GPU is unavailable: {e}"
                    )));
                }
                report.notes.push(format!(
                    "GPU UNAVAILABLE: {e}: the {} gpu configurations were not run",
                    gpu.len()
                ));
            }
        }
    }
    for case in cases {
        if sel.case.as_deref().is_some_and(|f| !case.name.contains(f)) {
            continue;
        }
        let bvh = RefBvh::build(case.mesh.tris.clone(), &case.mesh.active);
        let want = reference(case, &bvh);
        for &cfg in &cpu {
            report.rows.push(run_case(case, cfg, &bvh, &want, budget));
        }
        if let Some(sess) = session.as_mut() {
            for &cfg in &gpu {
                let (row, err) = run_gpu_case(sess, case, cfg, &want);
                if let Some(e) = err {
                    report.notes.push(format!(
                        "{}/{}: the gpu failed: {e} (all rays counted unfinished)",
                        case.name,
                        cfg.name()
                    ));
                }
                report.rows.push(row);
            }
        }
    }
    report.notes.extend(notes(&report.rows));
    let slow: Vec<String> = report
        .rows
        .iter()
        .filter(|r| {
            r.config.unit == Unit::Cpu && r.unfinished > 0 && r.ms >= budget.as_secs_f64() * 1e3
        })
        .map(|r| format!("{}/{}", r.case, r.config.name()))
        .collect();
    if !slow.is_empty() {
        report.notes.push(format!(
            "ran out of the {:.0} s budget (their remaining rays are unfinished): {}",
            budget.as_secs_f64(),
            slow.join(", ")
        ));
    }
    Ok(report)
}

/// Run one case on one GPU configuration: its rays through the traversal shaders in one
/// [`crate::gpu::GpuSession::trace_rays`] call (not cut short by the time budget; the GPU's
/// own `--max-passes` bounds it). The row's unfinished count is the rays the GPU left
/// active; a GPU error makes every ray unfinished and is returned for the notes.
pub fn run_gpu_case(
    sess: &mut crate::gpu::GpuSession,
    case: &Case,
    cfg: Config,
    want: &[Option<Hit64>],
) -> (Row, Option<Error>) {
    use crate::accel::{bvh::Bvh, grid::Grid};
    use crate::gpu::{GpuOptions, GpuTarget};
    let start = Instant::now();
    let params = BuildParams {
        method: cfg.method,
        intersect: cfg.intersect,
        ..Default::default()
    };
    let opts = GpuOptions {
        intersect: cfg.intersect,
        ..Default::default()
    };
    let (g, k, b);
    let target = match cfg.kind {
        Kind::Naive => GpuTarget::Naive,
        Kind::Grid => {
            g = Grid::build(&case.mesh, &params);
            GpuTarget::Grid(&g)
        }
        Kind::Kd => {
            k = KdTree::build_with(&case.mesh, &params);
            GpuTarget::Kd(&k)
        }
        Kind::Bvh => {
            b = Bvh::build_with(&case.mesh, &params);
            GpuTarget::Bvh(&b)
        }
    };
    match sess.trace_rays(&case.mesh, target, &case.rays, &opts) {
        Ok(out) => {
            let results: Vec<Option<bool>> = case
                .rays
                .iter()
                .zip(want)
                .zip(&out.hits)
                .map(|((ray, w), h)| Some(is_wrong(case, ray, *w, h.map(|h| (h.prim, h.t)))))
                .collect();
            // The GPU reports how many rays it left active, not which: they are counted
            // unfinished (and their answers, the closest hit found so far, still judged).
            let mut row = row(case, cfg, &results, start);
            row.unfinished = out.unfinished as usize;
            if row.unfinished > 0 && row.verdict == "pass" {
                row.verdict = if row.must { "FAIL" } else { "report" };
            }
            (row, None)
        }
        Err(e) => {
            let results = vec![None; case.rays.len()];
            (row(case, cfg, &results, start), Some(e))
        }
    }
}

/// The notes under the table: the Kd-restart readings (case 12) and where Möller–Trumbore
/// fails what the watertight test must pass.
pub fn notes(rows: &[Row]) -> Vec<String> {
    let mut out = Vec::new();
    // Each Kd-restart reading against the stack traversal on the same tree and test.
    let stack_row = |case: &str| {
        rows.iter().find(|r| {
            r.case == case
                && r.config.unit == Unit::Cpu
                && r.config.kind == Kind::Kd
                && r.config.method == Method::Faithful
                && r.config.intersect == Intersect::Mt
                && r.config.kd_rule.is_none()
        })
    };
    for rule in KdRule::ALL {
        let mine: Vec<&Row> = rows
            .iter()
            .filter(|r| r.config.kd_rule == Some(rule))
            .collect();
        if mine.is_empty() {
            continue;
        }
        let rays: usize = mine.iter().map(|r| r.rays).sum();
        // (case, wrong beyond the stack traversal's, unfinished beyond it)
        let mut worse: Vec<(&str, usize, usize)> = mine
            .iter()
            .map(|r| {
                let (w, u) = stack_row(&r.case).map_or((0, 0), |k| (k.wrong, k.unfinished));
                (
                    r.case.as_str(),
                    r.wrong.saturating_sub(w),
                    r.unfinished.saturating_sub(u),
                )
            })
            .filter(|x| x.1 + x.2 > 0)
            .collect();
        let wrong: usize = worse.iter().map(|x| x.1).sum();
        let unf: usize = worse.iter().map(|x| x.2).sum();
        worse.sort_by_key(|x| std::cmp::Reverse(x.1 + x.2));
        let most: Vec<String> = worse
            .iter()
            .take(4)
            .map(|(c, w, u)| format!("{c} {w}+{u}"))
            .collect();
        out.push(format!(
            "case 12, {}: {wrong} more wrong and {unf} more unfinished than the stack traversal (cpu/kd/faithful/mt) over {rays} rays, in {} of {} cases{}: {}",
            rule.name(),
            worse.len(),
            mine.len(),
            if most.is_empty() {
                String::new()
            } else {
                format!(" (most: {})", most.join(", "))
            },
            rule.explains()
        ));
    }
    // Must-watertight cases: how far the Möller–Trumbore configurations fall short.
    let mut seen: Vec<&str> = Vec::new();
    for r in rows {
        // A Möller–Trumbore row that is not a must where the watertight ones are.
        if r.config.intersect != Intersect::Mt
            || r.config.kd_rule.is_some()
            || r.must
            || r.wrong == 0
        {
            continue;
        }
        let wt_must = rows
            .iter()
            .any(|w| w.case == r.case && w.config.intersect == Intersect::Watertight && w.must);
        if !wt_must || seen.contains(&r.case.as_str()) {
            continue;
        }
        seen.push(&r.case);
        let per: Vec<String> = rows
            .iter()
            .filter(|m| {
                m.case == r.case
                    && m.config.intersect == Intersect::Mt
                    && m.config.kd_rule.is_none()
            })
            .map(|m| {
                format!(
                    "{}/{}{} {:.3}%",
                    m.config.unit.name(),
                    m.config.structure(),
                    if m.config.method == Method::Sah {
                        "-sah"
                    } else {
                        ""
                    },
                    100.0 * m.wrong as f64 / m.rays.max(1) as f64
                )
            })
            .collect();
        out.push(format!(
            "mt misses on watertight-must case {}: {}",
            r.case,
            per.join(", ")
        ));
    }
    out
}

/// Format the table of `rows`.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<20} {:<4} {:<13} {:<8} {:<10} {:>7} {:>7} {:>10} {:<7} {:>8}\n",
        "case",
        "unit",
        "structure",
        "build",
        "intersect",
        "rays",
        "wrong",
        "unfinished",
        "verdict",
        "ms"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<20} {:<4} {:<13} {:<8} {:<10} {:>7} {:>7} {:>10} {:<7} {:>8.1}\n",
            r.case,
            r.config.unit.name(),
            r.config.structure(),
            r.config.method.name(),
            r.config.intersect.name(),
            r.rays,
            r.wrong,
            r.unfinished,
            r.verdict,
            r.ms
        ));
    }
    s
}

/// `wattcast stress`.
#[derive(clap::Args, Debug, Clone)]
pub struct StressArgs {
    /// The full sizes (quads up to N = 1024, longer fuzzing) instead of the quick ones.
    #[arg(long)]
    pub full: bool,
    /// Run only the cases whose name contains this.
    #[arg(long)]
    pub case: Option<String>,
    /// all, cpu or gpu.
    #[arg(long, default_value = "all")]
    pub unit: String,
    /// all, naive, grid, kd (with the Kd-restart rows) or bvh.
    #[arg(long, default_value = "all")]
    pub structure: String,
    /// all, faithful or sah.
    #[arg(long, default_value = "all")]
    pub build: String,
    /// all, mt or watertight.
    #[arg(long, default_value = "all")]
    pub intersect: String,
    /// Seconds each (case, configuration) may run before its remaining rays count as
    /// unfinished.
    #[arg(long, default_value_t = 60.0)]
    pub budget_s: f64,
    /// Print the catalogue (construction, what it exposes, expected outcome) and exit.
    #[arg(long)]
    pub list: bool,
    /// CPU threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

impl StressArgs {
    /// The selection the filters name (`all`: no filter).
    pub fn selection(&self) -> Result<Selection> {
        let opt = |s: &str| (s != "all").then(|| s.to_string());
        Ok(Selection {
            case: self.case.clone(),
            unit: opt(&self.unit).map(|s| Unit::parse(&s)).transpose()?,
            structure: opt(&self.structure)
                .map(|s| {
                    Kind::parse(&s).map_err(|_| {
                        Error::input(format!(
                            "--structure: unknown structure '{s}' (all, naive, grid, kd, bvh)"
                        ))
                    })
                })
                .transpose()?,
            build: opt(&self.build)
                .map(|s| {
                    Method::parse(&s).map_err(|_| {
                        Error::input(format!("--build: unknown build '{s}' (all, faithful, sah)"))
                    })
                })
                .transpose()?,
            intersect: opt(&self.intersect)
                .map(|s| {
                    Intersect::parse(&s).map_err(|_| {
                        Error::input(format!(
                            "--intersect: unknown test '{s}' (all, mt, watertight)"
                        ))
                    })
                })
                .transpose()?,
        })
    }
}

/// `wattcast stress`: print the table; fail (one line) when a "must" case fails.
pub fn stress(args: &StressArgs) -> Result<()> {
    if !(args.budget_s > 0.0 && args.budget_s.is_finite()) {
        return Err(Error::input(
            "--budget-s: must be a positive number of seconds",
        ));
    }
    let sel = args.selection()?;
    if sel.configs().is_empty() {
        return Err(Error::input(
            "stress: the --unit/--structure/--build/--intersect filters leave no configuration (SAH builds exist for kd and bvh on the cpu)",
        ));
    }
    let pool = crate::cpu::pool(args.threads)?;
    let cases = catalogue(args.full);
    if args.list {
        for c in &cases {
            let must = match c.must {
                Must::All => "must (all configurations)",
                Must::Watertight => "must (watertight), report (Möller–Trumbore)",
                Must::MtOnly => "must (Möller–Trumbore), report (watertight)",
                Must::Report => "report",
            };
            println!(
                "{}\n  construction: {}\n  exposes: {}\n  expected: {}\n  {}\n",
                c.name, c.construction, c.exposes, c.expected, must
            );
        }
        return Ok(());
    }
    if let Some(f) = args.case.as_deref() {
        if !cases.iter().any(|c| c.name.contains(f)) {
            return Err(Error::input(format!(
                "--case: no case name contains '{f}' (wattcast stress --list shows them)"
            )));
        }
    }
    let report = pool.install(|| run_all(&cases, &sel, Duration::from_secs_f64(args.budget_s)))?;
    print!("{}", table(&report.rows));
    for n in &report.notes {
        println!("note: {n}");
    }
    summarise(&report.rows)
}

/// `Ok` when every "must" row passed, else one line naming the failures.
pub fn summarise(rows: &[Row]) -> Result<()> {
    let fails: Vec<String> = rows
        .iter()
        .filter(|r| r.verdict == "FAIL")
        .map(|r| {
            format!(
                "{}/{} ({} wrong, {} unfinished)",
                r.case,
                r.config.name(),
                r.wrong,
                r.unfinished
            )
        })
        .collect();
    let reported = rows.iter().filter(|r| r.verdict == "report").count();
    println!(
        "stress: {} rows, {} must rows, {} failed, {} reported differences",
        rows.len(),
        rows.iter().filter(|r| r.must).count(),
        fails.len(),
        reported
    );
    if fails.is_empty() {
        Ok(())
    } else {
        Err(Error::other(format!(
            "stress: {} must cases failed: {}",
            fails.len(),
            fails.join(", ")
        )))
    }
}
