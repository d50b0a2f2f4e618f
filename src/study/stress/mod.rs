//! `wattcast stress`: a catalogue of adversarial cases for the structures and the two
//! intersection tests, each with its construction, the failure it exposes and its expected
//! outcome, marked "must" (for all configurations, for the watertight ones, or for the
//! Möller–Trumbore ones) or "report".
//!
//! The catalogue, by theme: [`cracks`] (shared edges and vertices), [`planes`] (axis-parallel
//! rays, cell and split planes), [`degenerate`] (flat boxes, slivers, copies, overlaps),
//! [`scales`] (tiny, huge and stretched scenes) and [`rays`] (origins on the surface, rays
//! that cannot hit, fuzzing, grazing and edge-on incidence).
//!
//! Configurations ([`Setup`]): unit x structure x build x intersection test.
//! - CPU: `naive`, `grid`, `kd`, `bvh` (faithful builds) and `kd` / `bvh` with the SAH
//!   build, each with `mt` (the thesis' Möller–Trumbore) and `watertight` (every structure
//!   honours [`BuildParams::intersect`]: the watertight test and conservative traversal
//!   decisions, see [`crate::accel`]). The naive casters test every triangle when triangles x
//!   rays is small; above that they take their candidates from the float64 reference BVH,
//!   whose conservative boxes cull no triangle the ray touches (same answers, affordable on
//!   the big quads).
//! - CPU Kd-restart (case 12, `mt`, faithful tree): the stackless restart traversal the GPU
//!   runs ([`KdRule::Restart`], through the GPU traversal's CPU decoder, a must
//!   configuration like the others) and three literal readings of the thesis' rules
//!   ([`KdRule`]), reported to show what each gets wrong.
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

pub mod cracks;
pub mod degenerate;
pub mod planes;
pub mod rays;
pub mod restart;
pub mod scales;
pub mod setup;
pub mod shapes;
pub mod table;

pub use restart::{KdRestart, KdRule, RESTART_GUARD, RESTART_STALL};
pub use setup::{Selection, Setup};
pub use table::{list, notes, summarise, table};

use crate::accel::{BuildParams, Built, Counters, Kind};
use crate::base::error::{Error, Result};
use crate::base::geom::{Ray, Triangle};
use crate::base::intersect::Intersect;
use crate::base::reference::{mt64, Hit64, Ray64, RefBvh, F32_SLACK};
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::soup::Pcg;
use crate::scene::Mesh;
use crate::study::accuracy::{judge, Outcome};
use crate::study::config::Unit;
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

impl Case {
    /// A case over `mesh`, its `rays` in the user's units (moved into the mesh's own when
    /// [`Mesh::new`] rescaled it: exact); [`Case::about`] describes it.
    fn new(name: &str, mesh: Mesh, rays: Vec<Ray>, must: Must, check: Check) -> Case {
        let rays = if mesh.scale == 1.0 {
            rays
        } else {
            let s = (1.0 / mesh.scale) as f32;
            rays.iter().map(|r| Ray::new(r.o * s, r.d)).collect()
        };
        Case {
            name: name.into(),
            construction: String::new(),
            exposes: "",
            expected: "",
            must,
            check,
            mesh,
            rays,
        }
    }

    /// A case over a mesh of `tris` named as the case.
    fn from_tris(
        name: &str,
        tris: Vec<Triangle>,
        rays: Vec<Ray>,
        must: Must,
        check: Check,
    ) -> Case {
        Case::new(name, shapes::mesh(name, tris), rays, must, check)
    }

    /// The case with its construction, the failure it exposes and its expected outcome.
    fn about(
        self,
        construction: impl Into<String>,
        exposes: &'static str,
        expected: &'static str,
    ) -> Case {
        Case {
            construction: construction.into(),
            exposes,
            expected,
            ..self
        }
    }
}

/// What the constructions draw from: the catalogue's one random stream (the cases draw
/// from it in catalogue order, so that order is part of every case's rays) and the sizes.
pub struct Gen {
    pub rng: Pcg,
    /// `--full`: the sizes.
    pub full: bool,
}

impl Gen {
    /// `quick`, or `full` with `--full`.
    pub fn size(&self, quick: usize, full: usize) -> usize {
        if self.full {
            full
        } else {
            quick
        }
    }

    /// The side counts N of the tiled quads.
    pub fn quad_sides(&self) -> &'static [usize] {
        if self.full {
            &[64, 256, 1024]
        } else {
            &[16, 64]
        }
    }
}

/// The constructions in catalogue order (the order of the table, and of the draws from the
/// shared random stream).
const CONSTRUCTIONS: &[fn(&mut Gen) -> Vec<Case>] = &[
    cracks::quads,
    cracks::far_quads,
    cracks::sphere_inside,
    cracks::fold_graze,
    planes::axis_parallel,
    planes::diagonal_dda,
    planes::planes_on_splits,
    degenerate::flat_quad,
    degenerate::single_triangle,
    degenerate::slivers,
    scales::tiny_at,
    scales::scales,
    degenerate::copies,
    planes::kd_split_planes,
    planes::kd_flat_leaves,
    rays::start_on_surface,
    rays::inactive_rays,
    rays::soup_fuzz,
    cracks::fan_vertex,
    degenerate::coplanar_overlap,
    rays::grazing_plane,
    planes::subnormal_dir,
    scales::long_thin,
    rays::edge_on,
    scales::mixed_scale,
];

/// The catalogue. `full` uses the sizes (N up to 1024, 10^4 copies, long fuzz);
/// the default sizes fit the test suite.
pub fn catalogue(full: bool) -> Vec<Case> {
    let mut g = Gen {
        rng: Pcg::new(0x5eed),
        full,
    };
    CONSTRUCTIONS.iter().flat_map(|make| make(&mut g)).collect()
}

// ---------------------------------------------------------------- running

/// Triangles x rays above which the naive casters take their candidates from the float64
/// BVH instead of scanning every triangle.
pub const NAIVE_SCAN_LIMIT: f64 = 5e7;

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub case: String,
    pub setup: Setup,
    pub rays: usize,
    pub wrong: usize,
    pub unfinished: usize,
    /// "pass", "FAIL" (a must case failed) or "report".
    pub verdict: &'static str,
    pub must: bool,
    pub ms: f64,
}

/// A run's table rows and the notes printed under it.
#[derive(Clone, Debug, Default)]
pub struct Report {
    pub rows: Vec<Row>,
    pub notes: Vec<String>,
}

/// How a CPU configuration casts a case's rays.
enum Caster<'a> {
    /// The structure's own traversal (the naive caster's scan included).
    Own(Built),
    /// The naive caster over the float64 BVH's candidates (cases too large to scan).
    Candidates(&'a RefBvh, Intersect),
    /// A Kd-restart reading (case 12).
    Restart(KdRestart),
}

impl<'a> Caster<'a> {
    fn new(case: &Case, cfg: Setup, bvh: &'a RefBvh) -> Result<Caster<'a>> {
        let params = BuildParams {
            method: cfg.method,
            intersect: cfg.intersect,
            ..Default::default()
        };
        let scan = (case.mesh.active.len() as f64 * case.rays.len() as f64) <= NAIVE_SCAN_LIMIT;
        Ok(match cfg.kd_rule {
            Some(rule) => {
                let tree = crate::accel::kdtree::KdTree::build_with(&case.mesh, &params);
                Caster::Restart(KdRestart::new(tree, &case.mesh.tris, rule)?)
            }
            None if cfg.kind() == Kind::Naive && !scan => Caster::Candidates(bvh, cfg.intersect),
            None => Caster::Own(Built::new(cfg.kind(), &case.mesh, &params)),
        })
    }

    /// The closest hit (primitive, `t`), or `None` for a ray that stopped advancing.
    fn cast(&self, ray: &Ray) -> Option<Option<(u32, f32)>> {
        match self {
            Caster::Own(b) => Some(
                b.accel()
                    .intersect(ray, &mut Counters::default())
                    .map(|h| (h.prim, h.t)),
            ),
            Caster::Candidates(bvh, test) => {
                let r = Ray64::from_ray(ray);
                let hit =
                    bvh.closest_by(&r, F32_SLACK, |_, tri| test.hit(ray, tri).map(|t| t as f64));
                Some(hit.map(|h| (h.prim, h.t as f32)))
            }
            Caster::Restart(k) => k.cast(ray).map(|h| h.map(|h| (h.prim, h.t))),
        }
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
fn row(case: &Case, cfg: Setup, results: &[Option<bool>], start: Instant) -> Row {
    let unfinished = results.iter().filter(|r| r.is_none()).count();
    let wrong = results.iter().filter(|r| **r == Some(true)).count();
    let must = cfg.must(case.must);
    let ok = wrong == 0 && unfinished == 0;
    Row {
        case: case.name.clone(),
        setup: cfg,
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

/// Run one case on one CPU configuration within `budget`. A structure that cannot be set
/// up makes every ray unfinished; its error is returned for the notes.
pub fn run_case(
    case: &Case,
    cfg: Setup,
    bvh: &RefBvh,
    want: &[Option<Hit64>],
    budget: Duration,
) -> (Row, Option<Error>) {
    assert_eq!(cfg.unit(), Unit::Cpu, "run_case runs CPU configurations");
    let start = Instant::now();
    let deadline = start + budget;
    let caster = match Caster::new(case, cfg, bvh) {
        Ok(c) => c,
        Err(e) => return (row(case, cfg, &vec![None; case.rays.len()], start), Some(e)),
    };
    let results: Vec<Option<bool>> = case
        .rays
        .par_iter()
        .zip(want.par_iter())
        .map(|(ray, w)| {
            if Instant::now() > deadline {
                return None;
            }
            let got = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| caster.cast(ray)));
            match got {
                Err(_) => Some(true),
                Ok(None) => None,
                Ok(Some(got)) => Some(is_wrong(case, ray, *w, got)),
            }
        })
        .collect();
    (row(case, cfg, &results, start), None)
}

/// Run one case on one GPU configuration: its rays through the traversal shaders in one
/// [`GpuSession::trace_rays`] call (not cut short by the time budget; the GPU's own
/// `--max-passes` bounds it). The row's unfinished count is the rays the GPU left active; a
/// GPU error makes every ray unfinished and is returned for the notes.
pub fn run_gpu_case(
    sess: &mut GpuSession,
    case: &Case,
    cfg: Setup,
    want: &[Option<Hit64>],
    (pipeline, tiles): (crate::gpu::GpuPipeline, u32),
) -> (Row, Option<Error>) {
    let start = Instant::now();
    let params = BuildParams {
        method: cfg.method,
        intersect: cfg.intersect,
        ..Default::default()
    };
    let opts = GpuOptions {
        intersect: cfg.intersect,
        pipeline,
        tiles,
        ..Default::default()
    };
    let built = Built::new(cfg.kind(), &case.mesh, &params);
    match sess.trace_rays(&case.mesh, GpuTarget::from(&built), &case.rays, &opts) {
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
        Err(e) => (row(case, cfg, &vec![None; case.rays.len()], start), Some(e)),
    }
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

/// The GL session for `gpu` configurations (none for none), or the note that it did not
/// open; an error when it does not and the environment sets `WATTCAST_REQUIRE_GPU=1`.
fn open_gpu(gpu: usize) -> Result<(Option<GpuSession>, Option<String>)> {
    if gpu == 0 {
        return Ok((None, None));
    }
    match GpuSession::open() {
        Ok(s) => {
            let note = format!("gpu: {}", s.renderer());
            Ok((Some(s), Some(note)))
        }
        Err(e) if std::env::var("WATTCAST_REQUIRE_GPU").is_ok_and(|v| v == "1") => {
            Err(Error::unavailable(format!(
                "stress: WATTCAST_REQUIRE_GPU=1 but the GPU is unavailable: {e}"
            )))
        }
        Err(e) => Ok((
            None,
            Some(format!(
                "GPU UNAVAILABLE: {e}: the {gpu} gpu configurations were not run"
            )),
        )),
    }
}

/// The note naming the CPU rows that ran out of `budget`, if any.
fn budget_note(rows: &[Row], budget: Duration) -> Option<String> {
    let slow: Vec<String> = rows
        .iter()
        .filter(|r| {
            r.setup.unit() == Unit::Cpu && r.unfinished > 0 && r.ms >= budget.as_secs_f64() * 1e3
        })
        .map(|r| format!("{}/{}", r.case, r.setup.name()))
        .collect();
    (!slow.is_empty()).then(|| {
        format!(
            "ran out of the {:.0} s budget (their remaining rays are unfinished): {}",
            budget.as_secs_f64(),
            slow.join(", ")
        )
    })
}

/// Run the selected cases on the selected configurations. GPU configurations need a GL
/// session; where none opens they are left out with a note (an error when the environment
/// sets `WATTCAST_REQUIRE_GPU=1`).
pub fn run_all(cases: &[Case], sel: &Selection, budget: Duration) -> Result<Report> {
    let (cpu, gpu): (Vec<Setup>, Vec<Setup>) = sel
        .configs()
        .into_iter()
        .partition(|c| c.unit() == Unit::Cpu);
    let mut report = Report::default();
    let pipeline = sel.pipeline.one(false)?;
    let (mut session, note) = open_gpu(gpu.len())?;
    report
        .notes
        .extend(note.map(|n| match (&session, pipeline) {
            (None, _) => n,
            (Some(_), (p, 1)) => format!("{n}, {} pipeline", p.name()),
            (Some(_), (p, t)) => format!("{n}, {} pipeline in {t}x{t} tiles", p.name()),
        }));
    for case in cases.iter().filter(|c| sel.takes_case(c)) {
        let bvh = RefBvh::build(case.mesh.tris.clone(), &case.mesh.active);
        let want = reference(case, &bvh);
        let mut push = |(row, err): (Row, Option<Error>)| {
            if let Some(e) = err {
                report.notes.push(format!(
                    "{}/{}: the {} failed: {e} (all rays counted unfinished)",
                    case.name,
                    row.setup.name(),
                    row.setup.unit().name()
                ));
            }
            report.rows.push(row);
        };
        for &cfg in &cpu {
            push(run_case(case, cfg, &bvh, &want, budget));
        }
        if let Some(sess) = session.as_mut() {
            for &cfg in &gpu {
                push(run_gpu_case(sess, case, cfg, &want, pipeline));
            }
        }
    }
    report.notes.extend(notes(&report.rows));
    report.notes.extend(budget_note(&report.rows, budget));
    Ok(report)
}

// ---------------------------------------------------------------- the command

/// A finite time above 0 s, for clap (`--budget-s`).
fn positive_seconds(s: &str) -> std::result::Result<Duration, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x > 0.0 => {
            Duration::try_from_secs_f64(x).map_err(|_| format!("'{s}' is too large"))
        }
        _ => Err(format!("'{s}' is not a positive number of seconds")),
    }
}

/// `wattcast stress`.
#[derive(clap::Args, Debug, Clone)]
#[command(mut_arg("structure", |a| a.help("all, naive, grid, kd (with the Kd-restart rows) or bvh")))]
pub struct StressArgs {
    /// GPU: which EGL device and OpenGL API (--gpu-device, --require-hardware, --gl).
    #[command(flatten)]
    pub device: crate::study::config::DeviceArgs,
    /// The full sizes (quads up to N = 1024, longer fuzzing) instead of the quick ones.
    #[arg(long)]
    pub full: bool,
    #[command(flatten)]
    pub select: Selection,
    /// Seconds each (case, configuration) may run before its remaining rays count as
    /// unfinished.
    #[arg(long = "budget-s", value_name = "BUDGET_S", default_value = "60", value_parser = positive_seconds)]
    pub budget: Duration,
    /// Print the catalogue (construction, what it exposes, expected outcome) and exit.
    #[arg(long)]
    pub list: bool,
    /// CPU threads (default: one per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
}

/// `wattcast stress`: print the table; fail (one line) when a "must" case fails.
pub fn stress(args: &StressArgs) -> Result<()> {
    args.device.apply();
    let sel = &args.select;
    sel.pipeline.one(false)?;
    if sel.configs().is_empty() {
        return Err(Error::input(
            "stress: the --unit/--structure/--build/--intersect filters leave no configuration (SAH builds exist for kd and bvh on the cpu)",
        ));
    }
    let pool = crate::cpu::pool(args.threads)?;
    let cases = catalogue(args.full);
    if args.list {
        print!("{}", list(&cases));
        return Ok(());
    }
    if let Some(f) = sel.case.as_deref() {
        if !cases.iter().any(|c| sel.takes_case(c)) {
            return Err(Error::input(format!(
                "--case: no case name contains '{f}' (wattcast stress --list shows them)"
            )));
        }
    }
    let report = pool.install(|| run_all(&cases, sel, args.budget))?;
    print!("{}", table(&report.rows));
    for n in &report.notes {
        println!("note: {n}");
    }
    summarise(&report.rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: StressArgs,
    }

    #[test]
    fn options_parse_into_typed_values() {
        let a = Cli::try_parse_from([
            "x",
            "--budget-s",
            "2.5",
            "--structure",
            "kd",
            "--case",
            "quad",
        ])
        .unwrap()
        .args;
        assert_eq!(a.budget, Duration::from_millis(2500));
        assert_eq!(a.select.only.structure, Some(Kind::Kd));
        assert_eq!(a.select.case.as_deref(), Some("quad"));
        assert_eq!(
            Cli::try_parse_from(["x"]).unwrap().args.budget,
            Duration::from_secs(60)
        );
        for bad in ["0", "-1", "nan", "inf", "1e300"] {
            assert!(
                Cli::try_parse_from(["x", "--budget-s", bad]).is_err(),
                "{bad}"
            );
        }
    }

    #[test]
    fn catalogue_names_are_unique_and_in_order() {
        let cases = catalogue(false);
        let names: Vec<&str> = cases.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(&names[..3], ["quad-16", "quad-64", "quad-far-16"]);
        assert_eq!(names.last(), Some(&"mixed-scale"));
        let mut sorted = names.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), names.len());
    }
}
