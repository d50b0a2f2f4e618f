//! `wattcast tradeoff`: run time against error (issue 5).
//!
//! For each scene and image size, every configuration is measured in one run, from the
//! default camera: seconds per frame and its error against the float64 reference
//! ([`crate::base::reference`], metrics of [`crate::study::accuracy`]). The configurations are every
//! knob that can trade one for the other:
//!
//! - unit (CPU, GPU) x structure (naive, grid, kd, bvh) x build (faithful; sah for kd and
//!   bvh) x ray–triangle test (`mt`, `watertight`);
//! - on the GPU, the loop iterations per traversal pass (`--iters-per-pass`, default 64,
//!   256 and 2560);
//! - float32 against float64 on the CPU: the float64 reference caster itself is timed as a
//!   configuration (structure `reference`, precision `f64`; its error is measured by
//!   comparing a timed frame with the frame the others are judged against, so it is zero
//!   unless the reference were not deterministic).
//! - an approximation, early termination on the CPU (`--no-first-hit` leaves it out): the
//!   BVH and the Kd-tree, each build, Möller–Trumbore, ending at the first leaf with a hit;
//! - an approximation on the GPU, iteration caps (`--no-capped` leaves them out): one
//!   traversal pass (`--no-resume`, as the thesis measured) at each `--iters-per-pass`
//!   below the largest, Möller–Trumbore, its unfinished rays counted as wrong;
//! - an approximation, reduced resolution with upscaling (`--upscale`, default 2 and 4):
//!   the BVH (SAH, Möller–Trumbore) on each unit cast at 1/N of the width and height and
//!   filled to the full frame ([`crate::base::upscale`]), the fill counted in its time;
//! - an approximation on the CPU, adaptive sampling (`--adaptive`, default blocks of 4 and
//!   8, each `--adaptive-agree` rule; `--no-adaptive` leaves it out): the same BVH, blocks
//!   filled from their corners where they agree ([`crate::cpu::adaptive`]);
//! - reduced-precision vertices on each unit (`--vertices`, default unorm16 and f16;
//!   `--no-vertices` leaves them out): the same BVH built over vertices stored in 16 bits
//!   and decoded ([`crate::scene::quantize`]); measured for their error only
//!   ([`Approx::timed`]);
//! - on the GPU in OpenGL ES, the same BVH's intersection tests in `mediump`
//!   (`--no-mediump` leaves it out), only where a probe finds the renderer's mediump
//!   narrower than float32 ([`GpuSession::mediump_applies`]; otherwise the run says why).
//!
//! Seconds per frame are the median of `--frames` frames after one warm-up frame (the
//! warm-up's answers are the ones judged: every frame of a configuration is the same
//! camera). CPU frames count the trace only (not the build, reported apart); GPU frames
//! count the traversal passes to a `glFinish` (textures are uploaded before the warm-up).
//! Exact frames cast every pixel (no screen-rectangle skipping), as the reference does.
//!
//! Errors, each against the float64 reference: the wrong-pixel share (wrong hit/miss plus
//! wrong primitive, ties within the float32 bound excluded), the distance error (max and
//! mean relative where both hit), and the image error of the head-light shading (PSNR and
//! SSIM, [`crate::study::accuracy::image_error`]).
//!
//! Output in `--out`: `tradeoff.csv` (one row per configuration and scene and size, every
//! error above) and, per scene and size, `tradeoff-<scene>-<W>x<H>.png`: a scatter of
//! seconds per frame (log x) against the `--error` axis (`prim`, `depth` or `image`, log y;
//! an error of 0 is drawn at a floor the legend states), with the Pareto front of that
//! error (no other configuration both as fast and as accurate, one strictly better) drawn
//! as a line and labelled. The table and the "fastest configuration within" each budget
//! of [`BUDGETS`] go to standard output.

use crate::accel::{Accel, BuildParams, Built, FirstHit, Kind, Method};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use crate::base::reference::{Ray64, RefBvh, Reference};
use crate::base::upscale::{self, Filter};
use crate::cpu::adaptive::{Adaptive, Agree};
use crate::gpu::{FloatPrecision, GpuOptions, GpuPipeline, GpuSession, GpuTarget};
use crate::scene::quantize::{quantized, VertexFormat};
use crate::scene::{builtin, Mesh};
use crate::study::accuracy::{
    compare_capped, grey_error, image_error, reference_grey, ImageError, Metrics,
};
use crate::study::config::{at_least_one, Size, Unit};
use crate::study::results::atomic_write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `wattcast tradeoff`.
#[derive(clap::Args, Debug, Clone)]
pub struct TradeoffArgs {
    /// GPU: which EGL device and OpenGL API (--gpu-device, --require-hardware, --gl).
    #[command(flatten)]
    pub device: crate::study::config::DeviceArgs,
    /// GPU: the pipeline of the GPU rows (--gpu-pipeline, --gpu-tiles).
    #[command(flatten)]
    pub pipeline: crate::study::config::PipelineArgs,
    /// Scenes: built-in names or .obj/.ply files, space- or comma-separated (default:
    /// every built-in scene).
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub scene: Vec<String>,
    /// Image sizes WxH (default 256x256; with --quick 64x64).
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub size: Vec<Size>,
    /// Output directory for tradeoff.csv and the plots.
    #[arg(long, default_value = "tradeoff")]
    pub out: PathBuf,
    /// Units, comma-separated: cpu, gpu, or all (the float64 reference always runs:
    /// everything is judged against it).
    #[arg(long = "unit", value_delimiter = ',', default_value = "all", value_parser = parse_units)]
    pub units: Vec<Vec<Unit>>,
    /// Timed frames per configuration after one warm-up frame (default 5; with --quick 1).
    #[arg(long, value_parser = at_least_one::<usize>)]
    pub frames: Option<usize>,
    /// GPU loop iterations per traversal pass to try.
    #[arg(long, num_args = 1.., value_delimiter = ',', default_values_t = [64u32, 256, 2560], value_parser = at_least_one::<u32>)]
    pub iters_per_pass: Vec<u32>,
    /// CPU threads (default: one per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
    /// Naive casters run only when triangles x pixels is at most this (both units).
    #[arg(long, default_value_t = 1e9)]
    pub naive_limit: f64,
    /// Reduced resolution with upscaling (`render --upscale N`): the BVH (SAH,
    /// Möller–Trumbore) on each unit is also measured cast at 1/N of the width and height
    /// and filled to the full frame, for each N here (the fill counts in its time); 1 adds
    /// no such row.
    #[arg(long, num_args = 1.., value_delimiter = ',', default_values_t = [2u32, 4], value_parser = clap::value_parser!(u32).range(1..=16))]
    pub upscale: Vec<u32>,
    /// The filters of the upscaled rows (`render --upscale-filter`): nearest, bilinear.
    #[arg(long, num_args = 1.., value_delimiter = ',', value_enum, default_values_t = [Filter::Nearest, Filter::Bilinear])]
    pub upscale_filter: Vec<Filter>,
    /// Leave out the early-termination rows (the CPU BVH and Kd-tree, each build, with
    /// Möller–Trumbore, ending at the first leaf that holds a hit: `render --cpu-traversal
    /// first-hit`).
    #[arg(long)]
    pub no_first_hit: bool,
    /// Leave out the GPU's iteration-cap rows: one traversal pass (`--no-resume`) at each
    /// `--iters-per-pass` below the largest, with Möller–Trumbore, unfinished rays counted
    /// as wrong.
    #[arg(long)]
    pub no_capped: bool,
    /// Adaptive sampling (`render --adaptive B`): the CPU BVH (SAH, Möller–Trumbore) is also
    /// measured sampling blocks of each B here under each --adaptive-agree rule.
    #[arg(long, num_args = 1.., value_delimiter = ',', default_values_t = [4u32, 8], value_parser = clap::value_parser!(u32).range(2..=256))]
    pub adaptive: Vec<u32>,
    /// The agreement rules of the adaptive rows: corners, centre.
    #[arg(long, num_args = 1.., value_delimiter = ',', value_enum, default_values_t = [Agree::Corners, Agree::Centre])]
    pub adaptive_agree: Vec<Agree>,
    /// Leave out the adaptive-sampling rows.
    #[arg(long)]
    pub no_adaptive: bool,
    /// Reduced-precision vertices (`render --vertices`): the BVH (SAH, Möller–Trumbore) on
    /// each unit is also built and measured over the vertices stored in each format here
    /// (unorm16, f16; f32 adds no row).
    #[arg(long, num_args = 1.., value_delimiter = ',', value_enum, default_values_t = [VertexFormat::Unorm16, VertexFormat::F16])]
    pub vertices: Vec<VertexFormat>,
    /// Leave out the reduced-precision vertex rows.
    #[arg(long)]
    pub no_vertices: bool,
    /// Leave out the GPU's mediump rows (`render --gpu-precision mediump`: the BVH, SAH,
    /// Möller–Trumbore with its intersection tests in mediump). They run only in OpenGL ES
    /// (`--gl es`) on a renderer whose mediump arithmetic keeps fewer bits than float32's,
    /// as a probe measures; otherwise the run says why there are none.
    #[arg(long)]
    pub no_mediump: bool,
    /// The plots' error axis: `prim` (wrong hit/miss + wrong primitive share), `depth`
    /// (mean relative distance error where both hit) or `image` (1 - SSIM of the shading).
    #[arg(long = "error", value_enum, default_value_t = ErrorAxis::Prim)]
    pub error_axis: ErrorAxis,
    /// Small and fast: 64x64 unless --size is given, one timed frame unless --frames is.
    #[arg(long)]
    pub quick: bool,
}

/// `--unit`: `all`, or one ray-casting unit (the raster baseline has no primitive ids to
/// judge).
fn parse_units(s: &str) -> std::result::Result<Vec<Unit>, String> {
    match s.trim() {
        "all" => Ok(vec![Unit::Cpu, Unit::Gpu]),
        "cpu" => Ok(vec![Unit::Cpu]),
        "gpu" => Ok(vec![Unit::Gpu]),
        u => Err(format!("unknown unit '{u}' (all, cpu, gpu)")),
    }
}

/// The error a plot draws against time (`--error`); the Pareto front is of that error.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ErrorAxis {
    /// [`Row::error`]: wrong hit/miss plus wrong primitive, as a share of the rays.
    Prim,
    /// The mean relative distance error where both hit.
    Depth,
    /// 1 - SSIM of the shading against the reference's.
    Image,
}

impl ErrorAxis {
    /// `r`'s error on this axis (NaN where not measured).
    pub fn of(self, r: &Row) -> f64 {
        match self {
            ErrorAxis::Prim => r.error(),
            ErrorAxis::Depth => r.metrics.mean_rel(),
            ErrorAxis::Image => 1.0 - r.image.ssim,
        }
    }

    fn desc(self) -> &'static str {
        match self {
            ErrorAxis::Prim => "wrong hit/miss + wrong primitive share (log scale)",
            ErrorAxis::Depth => "mean relative distance error (log scale)",
            ErrorAxis::Image => "1 - SSIM of the shading (log scale)",
        }
    }

    /// Where an error of 0 is drawn: for `prim`, [`error_floor`] of the rays; otherwise
    /// the power of ten at or below a tenth of the smallest positive error (1e-9 if none).
    fn floor(self, g: &[&Row], rays: usize) -> f64 {
        if self == ErrorAxis::Prim {
            return error_floor(rays);
        }
        let least = g
            .iter()
            .map(|r| self.of(r))
            .filter(|v| *v > 0.0 && v.is_finite())
            .fold(f64::INFINITY, f64::min);
        if least.is_finite() {
            10f64.powf((least / 10.0).log10().floor())
        } else {
            1e-9
        }
    }
}

/// The approximation a row measures, if any.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Approx {
    /// Every pixel cast, every ray to its closest hit.
    Exact,
    /// Cast at 1/N of the width and height and upscaled ([`crate::base::upscale`]) with
    /// the filter.
    Upscale(u32, Filter),
    /// Early termination: the first leaf with a hit ends the traversal ([`FirstHit`]).
    FirstHit,
    /// GPU: one traversal pass at the row's iteration cap (`--no-resume`), its unfinished
    /// rays counted as wrong.
    OnePass,
    /// CPU: adaptive sampling ([`crate::cpu::adaptive`]).
    Adaptive(Adaptive),
    /// Vertices stored in 16 bits ([`crate::scene::quantize`]), the structure built over
    /// them.
    Vertices(VertexFormat),
    /// GPU: the intersection tests in `mediump` ([`FloatPrecision::Mediump`]).
    Mediump,
}

impl Approx {
    /// Whether the row's time is what the approximation costs. Not for
    /// [`Approx::Vertices`]: the vertices are decoded to float32 before the build, so the
    /// row's time is a float32 structure's (over moved vertices), and its difference from
    /// the exact row's is noise. Such rows are measured for their error and never chosen
    /// as fastest nor put on the Pareto front.
    pub fn timed(self) -> bool {
        !matches!(self, Approx::Vertices(_))
    }

    /// The factor of `--upscale` (1 for a frame that casts every pixel) and its filter.
    fn upscale(self) -> (u32, Filter) {
        match self {
            Approx::Upscale(n, f) => (n, f),
            _ => (1, Filter::Nearest),
        }
    }

    /// What the label adds: "", " up2", " first-hit", " one-pass".
    fn suffix(self) -> String {
        match self {
            Approx::Exact => String::new(),
            Approx::Upscale(n, Filter::Nearest) => format!(" up{n}"),
            Approx::Upscale(n, f) => format!(" up{n} {}", f.name()),
            Approx::FirstHit => " first-hit".to_string(),
            Approx::OnePass => " one-pass".to_string(),
            Approx::Adaptive(a) => format!(" adapt{} {}", a.block, a.agree.name()),
            Approx::Vertices(f) => format!(" {}", f.name()),
            Approx::Mediump => " mediump".to_string(),
        }
    }
}

/// What cast a row's rays: the float64 reference, or a structure on a unit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Caster {
    /// The float64 reference BVH (its own median build, Möller–Trumbore in float64).
    Reference,
    Structure {
        kind: Kind,
        build: Method,
        intersect: Intersect,
    },
}

/// One measured configuration.
#[derive(Clone, Debug)]
pub struct Row {
    pub scene: String,
    pub width: u32,
    pub height: u32,
    pub unit: Unit,
    pub caster: Caster,
    /// GPU loop iterations per traversal pass.
    pub iters: Option<u32>,
    /// GPU rows: the pipeline (`--gpu-pipeline`) and the fragment pipeline's tiles per side
    /// (`--gpu-tiles`).
    pub gpu_pipeline: Option<(GpuPipeline, u32)>,
    /// The GL renderer string (GPU rows); empty on the CPU.
    pub renderer: String,
    /// CPU threads (CPU rows).
    pub threads: Option<usize>,
    /// Median seconds per frame.
    pub seconds: f64,
    /// Timed frames behind the median.
    pub frames: usize,
    /// Seconds to build the structure (0 for the naive casters).
    pub build_s: f64,
    /// Exact, or the approximation the row measures.
    pub approx: Approx,
    pub metrics: Metrics,
    /// The shaded frame against the reference's shading.
    pub image: ImageError,
}

impl Row {
    /// The error of the plot and of "fastest within E": wrong hit/miss decisions plus wrong
    /// primitives (ties excluded), as a share of the rays.
    pub fn error(&self) -> f64 {
        self.metrics.wrong() as f64 / self.metrics.rays.max(1) as f64
    }

    /// `naive`, `grid`, `kd`, `bvh`, or `reference` (the float64 caster).
    pub fn structure(&self) -> &'static str {
        match self.caster {
            Caster::Reference => "reference",
            Caster::Structure { kind, .. } => kind.name(),
        }
    }

    /// `faithful`, `sah`, or `median` (the reference's own BVH build).
    pub fn build(&self) -> &'static str {
        match self.caster {
            Caster::Reference => "median",
            Caster::Structure { build, .. } => build.name(),
        }
    }

    pub fn intersect(&self) -> Intersect {
        match self.caster {
            Caster::Reference => Intersect::Mt,
            Caster::Structure { intersect, .. } => intersect,
        }
    }

    /// `f32` (every unit) or `f64` (the reference).
    pub fn precision(&self) -> &'static str {
        match self.caster {
            Caster::Reference => "f64",
            Caster::Structure { .. } => "f32",
        }
    }

    /// "cpu bvh sah mt", "gpu kd faithful watertight i64", "cpu reference f64".
    pub fn label(&self) -> String {
        let unit = self.unit.name();
        if self.caster == Caster::Reference {
            return format!("{unit} {} f64", self.structure());
        }
        let mut s = format!(
            "{unit} {} {} {}",
            self.structure(),
            self.build(),
            self.intersect().name()
        );
        if let Some(i) = self.iters {
            s.push_str(&format!(" i{i}"));
        }
        match self.gpu_pipeline {
            Some((GpuPipeline::Compute, _)) => s.push_str(" compute"),
            Some((GpuPipeline::Fragment, t)) if t > 1 => s.push_str(&format!(" tiles{t}")),
            _ => {}
        }
        s.push_str(&self.approx.suffix());
        s
    }

    fn share(&self, n: usize) -> f64 {
        n as f64 / self.metrics.rays.max(1) as f64
    }
}

/// One line of `tradeoff.csv` (the column names are the field names).
#[derive(serde::Serialize)]
struct CsvRow<'a> {
    scene: &'a str,
    size: String,
    unit: &'a str,
    structure: &'a str,
    build: &'a str,
    intersect: &'a str,
    precision: &'a str,
    iters: String,
    /// GPU: `fragment` or `compute` ("" on the CPU).
    gpu_pipeline: &'static str,
    /// GPU, fragment pipeline: the quad's tiles per side ("" elsewhere).
    gpu_tiles: String,
    renderer: &'a str,
    threads: String,
    seconds_per_frame: f64,
    frames: usize,
    build_s: f64,
    upscale: u32,
    /// The upscaling filter (nearest, bilinear), or "" for a frame cast at full size.
    upscale_filter: &'static str,
    termination: &'static str,
    /// Adaptive sampling's block size and rule ("4 corners"), or "".
    adaptive: String,
    /// How the vertices were stored: f32, unorm16 or f16.
    vertices: &'static str,
    /// GPU: the intersection tests' precision, highp or mediump ("" on the CPU).
    gpu_precision: &'static str,
    resume: &'static str,
    rays: usize,
    error_share: f64,
    wrong_hit_miss_share: f64,
    wrong_prim_share: f64,
    ties: usize,
    max_rel_dist_err: f64,
    mean_rel_dist_err: f64,
    psnr_db: f64,
    ssim: f64,
    unfinished: u64,
    wrong_unfinished_share: f64,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Indices of the points on the Pareto front of `(seconds, error)`, both minimised: a point
/// is on it when no other point is at least as good in both and strictly better in one.
/// Returned fastest first. NaN points are never on it.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&k| !points[k].0.is_nan() && !points[k].1.is_nan())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for k in order {
        // Sorted by time then error: a point is dominated exactly when an earlier point
        // (no slower) has an error no larger.
        if points[k].1 < best {
            best = points[k].1;
            front.push(k);
        }
    }
    front
}

/// An error budget of the "fastest configuration within" lines.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Budget {
    /// [`Row::error`] (wrong pixels' share) at most this.
    Wrong(f64),
    /// PSNR of the shading at least this many dB.
    Psnr(f64),
}

impl Budget {
    fn admits(self, r: &Row) -> bool {
        match self {
            Budget::Wrong(e) => r.error() <= e,
            Budget::Psnr(db) => r.image.psnr_db >= db,
        }
    }

    /// "error 0 (no wrong pixel)", "error 0.01%", "PSNR >= 40 dB".
    fn name(self) -> String {
        match self {
            Budget::Wrong(0.0) => "error 0 (no wrong pixel)".to_string(),
            Budget::Wrong(e) => format!("error {}%", 100.0 * e),
            Budget::Psnr(db) => format!("PSNR >= {db} dB"),
        }
    }
}

/// The budgets of the "fastest configuration within" lines: 0, 0.01%, 0.1% and 1% wrong
/// pixels, and a shading within 40 and 30 dB PSNR of the reference's.
pub const BUDGETS: [Budget; 6] = [
    Budget::Wrong(0.0),
    Budget::Wrong(1e-4),
    Budget::Wrong(1e-3),
    Budget::Wrong(1e-2),
    Budget::Psnr(40.0),
    Budget::Psnr(30.0),
];

/// The fastest row within budget `b` (of the rows whose time is their approximation's,
/// [`Approx::timed`]).
pub fn fastest_within(rows: &[&Row], b: Budget) -> Option<usize> {
    (0..rows.len())
        .filter(|&k| b.admits(rows[k]) && rows[k].approx.timed())
        .min_by(|&a, &b| rows[a].seconds.total_cmp(&rows[b].seconds))
}

/// The float64 reference frame from a built [`RefBvh`] (the same answers as
/// [`crate::base::reference::render`], with the build left out of the timing).
fn reference_frame(bvh: &RefBvh, cam: &RayGen, pool: &rayon::ThreadPool) -> Reference {
    use rayon::prelude::*;
    let (w, h) = (cam.width, cam.height);
    let hits: Vec<_> = pool.install(|| {
        (0..w * h)
            .into_par_iter()
            .map(|k| bvh.closest(&Ray64::from_ray(&cam.ray(k % w, k / w))))
            .collect()
    });
    Reference {
        width: w,
        height: h,
        prim: hits
            .iter()
            .map(|h| h.map_or(crate::base::geom::MISS, |h| h.prim))
            .collect(),
        t: hits
            .iter()
            .map(|h| h.map_or(f64::INFINITY, |h| h.t))
            .collect(),
    }
}

/// Metrics of a float64 frame against the reference frame: the same rules as
/// [`crate::study::accuracy::judge`], in float64 (a different primitive counts as wrong: there is
/// no float32 rounding to excuse it).
fn compare64(want: &Reference, got: &Reference) -> Metrics {
    use crate::study::accuracy::Outcome;
    let mut m = Metrics::default();
    for k in 0..want.prim.len() {
        let (wp, gp) = (want.prim[k], got.prim[k]);
        let miss = crate::base::geom::MISS;
        match (wp == miss, gp == miss) {
            (true, true) => m.add(Outcome::Agree, None),
            (true, false) | (false, true) => m.add(Outcome::WrongHitMiss, None),
            (false, false) => {
                let rel = (got.t[k] - want.t[k]).abs() / want.t[k].abs().max(f64::MIN_POSITIVE);
                let o = if wp == gp {
                    Outcome::Agree
                } else {
                    Outcome::WrongPrim
                };
                m.add(o, Some(rel));
            }
        }
    }
    m
}

/// The GPU session, or why there is none.
enum Gpu {
    /// The session, its renderer, and whether mediump rows are measured.
    Open(Box<GpuSession>, String, bool),
    Unavailable(String),
    NotAsked,
}

/// The measurements of one scene at one size.
struct Case<'a> {
    mesh: &'a Mesh,
    cam: RayGen,
    want: Reference,
    /// The reference's shading ([`reference_grey`]).
    grey: Vec<u8>,
    frames: usize,
}

/// The float64 reference of `mesh` seen by `cam`, built once: its warm-up frame is what
/// every configuration is judged by (the case returned), and its timed frames its row
/// (`r`, filled in).
fn reference_case<'a>(
    mesh: &'a Mesh,
    cam: RayGen,
    frames: usize,
    pool: &rayon::ThreadPool,
    mut r: Row,
) -> Result<(Row, Case<'a>)> {
    let t0 = Instant::now();
    let bvh = RefBvh::build(mesh.tris.clone(), &mesh.active);
    let ref_build = t0.elapsed().as_secs_f64();
    let want = reference_frame(&bvh, &cam, pool);
    let mut times = Vec::with_capacity(frames);
    let mut last = None;
    for _ in 0..frames {
        let t = Instant::now();
        let f = reference_frame(&bvh, &cam, pool);
        times.push(t.elapsed().as_secs_f64());
        last = Some(f);
    }
    r.threads = Some(pool.current_num_threads());
    r.seconds = median(&mut times);
    r.build_s = ref_build;
    let last = last.as_ref().unwrap_or(&want);
    r.metrics = compare64(&want, last);
    let grey = reference_grey(mesh, &cam, &want);
    let timed_grey = reference_grey(mesh, &cam, last);
    r.image = grey_error(&grey, timed_grey, (cam.width, cam.height))?;
    let case = Case {
        mesh,
        cam,
        want,
        grey,
        frames,
    };
    Ok((r, case))
}

/// Measure every configuration of `mesh` at `w x h`; `log` gets one line per skipped
/// configuration or failure.
#[allow(clippy::too_many_arguments)]
fn measure(
    mesh: &Mesh,
    (w, h): (u32, u32),
    args: &TradeoffArgs,
    frames: usize,
    units: &[Unit],
    pool: &rayon::ThreadPool,
    gpu: &mut Gpu,
    log: &mut dyn FnMut(String),
) -> Result<Vec<Row>> {
    let cam = Camera::default_for(&mesh.bounds).raygen(w, h)?;
    let threads = pool.current_num_threads();
    let mut rows = Vec::new();
    let mut gpu_rows = Vec::new();
    let row = |unit, caster| Row {
        scene: mesh.name.clone(),
        width: w,
        height: h,
        unit,
        caster,
        iters: None,
        gpu_pipeline: None,
        renderer: String::new(),
        threads: None,
        seconds: f64::NAN,
        frames,
        build_s: 0.0,
        approx: Approx::Exact,
        metrics: Metrics::default(),
        image: ImageError::default(),
    };

    let (r, case) = reference_case(mesh, cam, frames, pool, row(Unit::Cpu, Caster::Reference))?;
    rows.push(r);

    let naive_cost = mesh.active.len() as f64 * w as f64 * h as f64;
    for (kind, method) in Kind::BUILDS {
        if kind == Kind::Naive && naive_cost > args.naive_limit {
            log(format!(
                "{} {w}x{h}: naive casters skipped: {} triangles x {} pixels = {naive_cost:.2e} tests per frame exceeds --naive-limit {:.1e}",
                mesh.name,
                mesh.active.len(),
                w * h,
                args.naive_limit
            ));
            continue;
        }
        for test in Intersect::ALL {
            let params = BuildParams {
                method,
                intersect: test,
                ..Default::default()
            };
            let t = Instant::now();
            let built = pool.install(|| Built::new(kind, mesh, &params));
            let build_s = t.elapsed().as_secs_f64();
            let caster = Caster::Structure {
                kind,
                build: method,
                intersect: test,
            };
            if units.contains(&Unit::Cpu) {
                let mut r = row(Unit::Cpu, caster);
                (r.threads, r.build_s) = (Some(threads), build_s);
                rows.extend(cpu_rows_of(&case, &built, &r, args, pool)?);
            }
            if let Gpu::Open(sess, renderer, mediump) = gpu {
                let mut g = row(Unit::Gpu, caster);
                (g.renderer, g.build_s) = (renderer.clone(), build_s);
                g.gpu_pipeline = Some(args.pipeline.one(false)?);
                let jobs = gpu_jobs(&g, &built, args, *mediump);
                gpu_rows.extend(gpu_rows_of(
                    &case,
                    (mesh, &built),
                    sess,
                    &g,
                    &jobs,
                    pool,
                    log,
                ));
            }
        }
    }
    rows.extend(vertex_rows(&case, args, units, pool, gpu, &row, log)?);
    rows.append(&mut gpu_rows);
    Ok(rows)
}

/// The rows of [`UPSCALED`]'s structure built over each `--vertices` format, on each unit.
fn vertex_rows(
    case: &Case,
    args: &TradeoffArgs,
    units: &[Unit],
    pool: &rayon::ThreadPool,
    gpu: &mut Gpu,
    row: &dyn Fn(Unit, Caster) -> Row,
    log: &mut dyn FnMut(String),
) -> Result<Vec<Row>> {
    let formats = args
        .vertices
        .iter()
        .filter(|f| !args.no_vertices && **f != VertexFormat::F32);
    let (kind, build, intersect) = UPSCALED;
    let caster = Caster::from(UPSCALED);
    let params = BuildParams {
        method: build,
        intersect,
        ..Default::default()
    };
    let mut rows = Vec::new();
    for &format in formats {
        // A scene beyond half floats' range has no f16 rows; the run goes on.
        let mesh = match quantized(case.mesh, format) {
            Ok(m) => m,
            Err(e) => {
                let (w, h) = (case.cam.width, case.cam.height);
                log(format!(
                    "{} {w}x{h}: no {} rows: {e}",
                    case.mesh.name,
                    format.name()
                ));
                continue;
            }
        };
        let t = Instant::now();
        let built = pool.install(|| Built::new(kind, &mesh, &params));
        let build_s = t.elapsed().as_secs_f64();
        if units.contains(&Unit::Cpu) {
            let mut r = row(Unit::Cpu, caster);
            (r.threads, r.build_s, r.approx) = (
                Some(pool.current_num_threads()),
                build_s,
                Approx::Vertices(format),
            );
            r.set(timed(
                case,
                Approx::Exact.upscale(),
                pool,
                &mut cpu_cast(&mesh, built.accel(), pool),
            )?);
            rows.push(r);
        }
        if let Gpu::Open(sess, renderer, _) = gpu {
            let mut g = row(Unit::Gpu, caster);
            (g.renderer, g.build_s) = (renderer.clone(), build_s);
            g.gpu_pipeline = Some(args.pipeline.one(false)?);
            // At the largest --iters-per-pass, as the other approximations.
            let jobs = [(largest_iters(args), Approx::Vertices(format))];
            rows.extend(gpu_rows_of(
                case,
                (&mesh, &built),
                sess,
                &g,
                &jobs,
                pool,
                log,
            ));
        }
    }
    Ok(rows)
}

/// The approximations measured with a structure besides its exact frame: early
/// termination for the BVH and the Kd-tree with Möller–Trumbore on the CPU (unless
/// `--no-first-hit`), and each `--upscale` factor above 1 for [`UPSCALED`] on each unit.
fn approximations(r: &Row, built: &Built, args: &TradeoffArgs) -> Vec<Approx> {
    let mt = r.intersect() == Intersect::Mt;
    let early = r.unit == Unit::Cpu && mt && !args.no_first_hit && FirstHit(built).applies();
    let upscaled = match r.caster {
        Caster::Structure {
            kind,
            build,
            intersect,
        } => (kind, build, intersect) == UPSCALED,
        Caster::Reference => false,
    };
    let factors = args.upscale.iter().filter(|&&f| upscaled && f > 1);
    let adaptive = upscaled && r.unit == Unit::Cpu && !args.no_adaptive;
    let blocks = args.adaptive.iter().filter(|_| adaptive);
    let sampled = blocks.flat_map(|&block| {
        args.adaptive_agree
            .iter()
            .map(move |&agree| Approx::Adaptive(Adaptive { block, agree }))
    });
    early
        .then_some(Approx::FirstHit)
        .into_iter()
        .chain(factors.flat_map(|&n| {
            args.upscale_filter
                .iter()
                .map(move |&f| Approx::Upscale(n, f))
        }))
        .chain(sampled)
        .collect()
}

/// The CPU rows of one built structure (`r`, its row to fill in): the exact frame, then
/// its [`approximations`].
fn cpu_rows_of(
    case: &Case,
    built: &Built,
    r: &Row,
    args: &TradeoffArgs,
    pool: &rayon::ThreadPool,
) -> Result<Vec<Row>> {
    let early = FirstHit(built);
    let mut rows = Vec::new();
    for approx in std::iter::once(Approx::Exact).chain(approximations(r, built, args)) {
        let a: &dyn Accel = match approx {
            Approx::FirstHit => &early,
            _ => built.accel(),
        };
        let mut row = r.clone();
        row.approx = approx;
        let m = match approx {
            Approx::Adaptive(ad) => timed(
                case,
                Approx::Exact.upscale(),
                pool,
                &mut adaptive_cast(case, a, pool, ad),
            ),
            _ => timed(
                case,
                approx.upscale(),
                pool,
                &mut cpu_cast(case.mesh, a, pool),
            ),
        };
        row.set(m?);
        rows.push(row);
    }
    Ok(rows)
}

/// The largest `--iters-per-pass`: the GPU's approximations run there.
fn largest_iters(args: &TradeoffArgs) -> u32 {
    args.iters_per_pass.iter().copied().max().unwrap_or(2560)
}

/// What the GPU measures of one built structure (`g`, its row): one frame per
/// `--iters-per-pass`, the passes resumed until every ray finishes; with Möller–Trumbore,
/// unless `--no-capped`, one per value below the largest with a single pass
/// (`--no-resume`, the thesis' measurement), its unfinished rays counted as wrong; its
/// [`approximations`] at the largest value, and for [`UPSCALED`] the mediump tests where
/// `mediump` (they apply here).
fn gpu_jobs(g: &Row, built: &Built, args: &TradeoffArgs, mediump: bool) -> Vec<(u32, Approx)> {
    let largest = largest_iters(args);
    let capped = !args.no_capped && g.intersect() == Intersect::Mt;
    let mut jobs = Vec::new();
    for &iters in &args.iters_per_pass {
        jobs.push((iters, Approx::Exact));
        if capped && iters < largest {
            jobs.push((iters, Approx::OnePass));
        }
    }
    let mut approx = approximations(g, built, args);
    if mediump && g.caster == UPSCALED.into() {
        approx.push(Approx::Mediump);
    }
    jobs.extend(approx.into_iter().map(|a| (largest, a)));
    jobs
}

/// The GPU rows of `built`, a structure over `mesh` (`g`, its row to fill in): one per job
/// of [`gpu_jobs`] (iterations per pass and approximation).
fn gpu_rows_of(
    case: &Case,
    (mesh, built): (&Mesh, &Built),
    sess: &mut GpuSession,
    g: &Row,
    jobs: &[(u32, Approx)],
    pool: &rayon::ThreadPool,
    log: &mut dyn FnMut(String),
) -> Vec<Row> {
    let mut rows = Vec::new();
    for &(iters, approx) in jobs {
        let opts = GpuOptions {
            iters_per_pass: iters,
            intersect: g.intersect(),
            resume: approx != Approx::OnePass,
            precision: match approx {
                Approx::Mediump => FloatPrecision::Mediump,
                _ => FloatPrecision::Highp,
            },
            pipeline: g.gpu_pipeline.map_or_else(Default::default, |p| p.0),
            tiles: g.gpu_pipeline.map_or(1, |p| p.1),
            ..Default::default()
        };
        let mut cast = gpu_cast(mesh, built, sess, &opts);
        let mut r = g.clone();
        (r.iters, r.approx) = (Some(iters), approx);
        match timed(case, approx.upscale(), pool, &mut cast) {
            Ok(m) => {
                r.set(m);
                rows.push(r);
            }
            Err(e) => log(format!(
                "{} {}x{}: {}: failed: {e}",
                case.mesh.name,
                case.cam.width,
                case.cam.height,
                r.label()
            )),
        }
    }
    rows
}

/// The configuration measured with upscaling (`--upscale`): the BVH, SAH, Möller–Trumbore.
const UPSCALED: (Kind, Method, Intersect) = (Kind::Bvh, Method::Sah, Intersect::Mt);

impl From<(Kind, Method, Intersect)> for Caster {
    fn from((kind, build, intersect): (Kind, Method, Intersect)) -> Caster {
        Caster::Structure {
            kind,
            build,
            intersect,
        }
    }
}

/// Casts one frame of a camera: the frame, its seconds and the pixels of its unfinished
/// rays (ascending).
type Cast<'a> = dyn FnMut(&RayGen) -> Result<(Frame, f64, Vec<u32>)> + 'a;

/// What one configuration measured: seconds per frame (median), and the judged frame's
/// metrics and image error.
struct Measured {
    seconds: f64,
    metrics: Metrics,
    image: ImageError,
}

impl Row {
    fn set(&mut self, m: Measured) {
        (self.seconds, self.metrics, self.image) = (m.seconds, m.metrics, m.image);
    }
}

/// Frames cast by `cast` (frame, seconds, unfinished rays) of the case's camera or, for
/// `up` above 1, at 1/`up` of its size and filled to it ([`upscale::fill`], counted in the
/// time): a warm-up frame (judged), then the median of the timed frames.
fn timed(
    c: &Case,
    (up, filter): (u32, Filter),
    pool: &rayon::ThreadPool,
    cast: &mut Cast,
) -> Result<Measured> {
    let (lw, lh) = upscale::low_size(&c.cam, up);
    let low = c.cam.resized(lw, lh).unwrap_or(c.cam);
    let fill = |f: Frame| match up {
        1 => f,
        _ => pool.install(|| upscale::fill(&f, &c.cam, &c.mesh.tris, filter)),
    };
    let (frame, _, cut) = cast(&low)?;
    let full = fill(frame);
    // Unfinished rays count as wrong on the frame they were cast on (the low frame's are
    // only counted: their pixels are not the full frame's).
    let cut_here: &[u32] = if up == 1 { &cut } else { &[] };
    let mut metrics = compare_capped(c.mesh, &c.cam, &c.want, &full, cut_here)?;
    metrics.unfinished = cut.len() as u64;
    let image = image_error(&c.grey, &full)?;
    let mut times = Vec::with_capacity(c.frames);
    for _ in 0..c.frames {
        let (frame, s, _) = cast(&low)?;
        let t = Instant::now();
        fill(frame);
        times.push(s + t.elapsed().as_secs_f64());
    }
    Ok(Measured {
        seconds: median(&mut times),
        metrics,
        image,
    })
}

/// A CPU frame of `mesh` (shaded with its triangles): the trace's time (not the build's).
fn cpu_cast<'a>(
    mesh: &'a Mesh,
    a: &'a dyn Accel,
    pool: &'a rayon::ThreadPool,
) -> impl FnMut(&RayGen) -> Result<(Frame, f64, Vec<u32>)> + 'a {
    move |cam| {
        let f = crate::cpu::render(a, &mesh.tris, cam, pool);
        Ok((f.frame, f.trace_ms * 1e-3, Vec::new()))
    }
}

/// A CPU frame sampled adaptively with `ad`.
fn adaptive_cast<'a>(
    c: &'a Case,
    a: &'a dyn Accel,
    pool: &'a rayon::ThreadPool,
    ad: Adaptive,
) -> impl FnMut(&RayGen) -> Result<(Frame, f64, Vec<u32>)> + 'a {
    move |cam| {
        let f = crate::cpu::adaptive::render(a, &c.mesh.tris, cam, pool, ad);
        Ok((f.frame, f.trace_ms * 1e-3, Vec::new()))
    }
}

/// A GPU frame of `mesh` with `b` built over it: the wall time of the passes to a
/// `glFinish`.
fn gpu_cast<'a>(
    mesh: &'a Mesh,
    b: &'a Built,
    sess: &'a mut GpuSession,
    opts: &'a GpuOptions,
) -> impl FnMut(&RayGen) -> Result<(Frame, f64, Vec<u32>)> + 'a {
    move |cam| {
        let g = sess.render(mesh, GpuTarget::from(b), cam, opts)?;
        Ok((g.frame, g.wall_ms * 1e-3, g.unfinished_px))
    }
}

/// The whole measurement: every scene x size x configuration (what [`tradeoff`] writes).
pub fn run(args: &TradeoffArgs, log: &mut dyn FnMut(String)) -> Result<Vec<Row>> {
    args.pipeline.one(false)?;
    let mut units: Vec<Unit> = args.units.concat();
    units.dedup();
    let scenes: Vec<String> = if args.scene.is_empty() {
        builtin::NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        args.scene.clone()
    };
    let sizes: Vec<(u32, u32)> = if args.size.is_empty() {
        vec![if args.quick { (64, 64) } else { (256, 256) }]
    } else {
        args.size.iter().map(|s| s.pair()).collect()
    };
    let frames = args.frames.unwrap_or(if args.quick { 1 } else { 5 });
    if args.naive_limit.is_nan() || args.naive_limit < 0.0 {
        return Err(Error::input(format!(
            "--naive-limit: {} is not a non-negative number",
            args.naive_limit
        )));
    }
    let pool = crate::cpu::pool(args.threads)?;
    // Every scene is loaded before anything is measured, so that a bad path fails at once.
    let meshes: Vec<Mesh> = scenes
        .iter()
        .map(|s| crate::scene::resolve(s))
        .collect::<Result<_>>()?;
    let mut gpu = if units.contains(&Unit::Gpu) {
        match GpuSession::open() {
            Ok(mut s) => {
                let r = s.renderer();
                let mediump = !args.no_mediump && mediump_rows(&mut s, log);
                Gpu::Open(Box::new(s), r, mediump)
            }
            Err(e) => Gpu::Unavailable(e.to_string()),
        }
    } else {
        Gpu::NotAsked
    };
    if let Gpu::Unavailable(why) = &gpu {
        if std::env::var("WATTCAST_REQUIRE_GPU").is_ok_and(|v| v == "1") {
            return Err(Error::Unavailable(format!(
                "tradeoff: WATTCAST_REQUIRE_GPU=1 but no GL context could be opened: {why}"
            )));
        }
        log(format!(
            "tradeoff: GPU ROWS SKIPPED: no GL context could be opened: {why}"
        ));
    }
    let mut rows = Vec::new();
    for mesh in &meshes {
        for &size in &sizes {
            rows.extend(measure(
                mesh, size, args, frames, &units, &pool, &mut gpu, log,
            )?);
        }
    }
    Ok(rows)
}

/// Whether the GPU's mediump rows are measured in `sess`; where not, `log` says why (no
/// row is shown for a tradeoff the renderer cannot make).
fn mediump_rows(sess: &mut GpuSession, log: &mut dyn FnMut(String)) -> bool {
    match sess.mediump_applies() {
        Ok(bits) => {
            log(format!(
                "tradeoff: mediump rows: {} computes mediump with {bits} mantissa bits (measured by glsl/probe_mediump.frag)",
                sess.renderer()
            ));
            true
        }
        Err(why) => {
            log(format!("tradeoff: no mediump rows: {why}"));
            false
        }
    }
}

/// Write `rows` as CSV.
pub fn write_csv(rows: &[Row], path: &Path) -> Result<()> {
    let err = |e: &dyn std::fmt::Display| Error::other(format!("{}: {e}", path.display()));
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        let m = &r.metrics;
        w.serialize(CsvRow {
            scene: &r.scene,
            size: format!("{}x{}", r.width, r.height),
            unit: r.unit.name(),
            structure: r.structure(),
            build: r.build(),
            intersect: r.intersect().name(),
            precision: r.precision(),
            iters: r.iters.map(|i| i.to_string()).unwrap_or_default(),
            gpu_pipeline: r.gpu_pipeline.map_or("", |p| p.0.name()),
            gpu_tiles: match r.gpu_pipeline {
                Some((GpuPipeline::Fragment, t)) => t.to_string(),
                _ => String::new(),
            },
            renderer: &r.renderer,
            threads: r.threads.map(|i| i.to_string()).unwrap_or_default(),
            seconds_per_frame: r.seconds,
            frames: r.frames,
            build_s: r.build_s,
            upscale: r.approx.upscale().0,
            upscale_filter: match r.approx {
                Approx::Upscale(_, f) => f.name(),
                _ => "",
            },
            termination: match r.approx {
                Approx::FirstHit => "first-hit",
                _ => "closest",
            },
            adaptive: match r.approx {
                Approx::Adaptive(a) => format!("{} {}", a.block, a.agree.name()),
                _ => String::new(),
            },
            vertices: match r.approx {
                Approx::Vertices(f) => f.name(),
                _ => VertexFormat::F32.name(),
            },
            gpu_precision: match (r.unit, r.approx) {
                (Unit::Cpu, _) => "",
                (_, Approx::Mediump) => FloatPrecision::Mediump.name(),
                _ => FloatPrecision::Highp.name(),
            },
            resume: match (r.unit, r.approx) {
                (Unit::Cpu, _) => "",
                (_, Approx::OnePass) => "no",
                _ => "yes",
            },
            rays: m.rays,
            error_share: r.error(),
            wrong_hit_miss_share: r.share(m.wrong_hit_miss),
            wrong_prim_share: r.share(m.wrong_prim),
            ties: m.ties,
            max_rel_dist_err: m.max_rel,
            mean_rel_dist_err: m.mean_rel(),
            psnr_db: r.image.psnr_db,
            ssim: r.image.ssim,
            unfinished: m.unfinished,
            wrong_unfinished_share: r.share(m.wrong_unfinished),
        })
        .map_err(|e| err(&e))?;
    }
    let bytes = w.into_inner().map_err(|e| err(&e))?;
    atomic_write(path, &bytes)
}

/// The printed table (rows as given).
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<9} {:>9} {:<34} {:>12} {:>10} {:>10} {:>10} {:>9} {:>9} {:>8} {:>7} {:>10}\n",
        "scene",
        "size",
        "configuration",
        "s/frame",
        "error %",
        "hit/miss %",
        "prim %",
        "max rel",
        "mean rel",
        "PSNR dB",
        "SSIM",
        "unfinished"
    );
    for r in rows {
        let m = &r.metrics;
        s.push_str(&format!(
            "{:<9} {:>9} {:<34} {:>12.6} {:>10.4} {:>10.4} {:>10.4} {:>9.1e} {:>9.1e} {:>8.1} {:>7.4} {:>10}\n",
            r.scene,
            format!("{}x{}", r.width, r.height),
            r.label(),
            r.seconds,
            100.0 * r.error(),
            100.0 * r.share(m.wrong_hit_miss),
            100.0 * r.share(m.wrong_prim),
            m.max_rel,
            m.mean_rel(),
            r.image.psnr_db,
            r.image.ssim,
            m.unfinished
        ));
    }
    s
}

/// The rows of each (scene, size), in order of first appearance.
fn groups(rows: &[Row]) -> Vec<Vec<&Row>> {
    let mut out: Vec<Vec<&Row>> = Vec::new();
    for r in rows {
        match out
            .iter_mut()
            .find(|g| g[0].scene == r.scene && g[0].width == r.width && g[0].height == r.height)
        {
            Some(g) => g.push(r),
            None => out.push(vec![r]),
        }
    }
    out
}

/// "fastest configuration within error E" lines, per scene and size.
pub fn fastest_lines(rows: &[Row]) -> String {
    let mut s = String::new();
    for g in groups(rows) {
        for b in BUDGETS {
            let what = match fastest_within(&g, b) {
                Some(k) => {
                    let r = g[k];
                    format!(
                        "{} at {:.6} s/frame (error {:.4}%: {} wrong of {} rays; PSNR {:.1} dB, SSIM {:.4})",
                        r.label(),
                        r.seconds,
                        100.0 * r.error(),
                        r.metrics.wrong(),
                        r.metrics.rays,
                        r.image.psnr_db,
                        r.image.ssim
                    )
                }
                None => "none".to_string(),
            };
            s.push_str(&format!(
                "{} {}x{}: fastest configuration within {}: {what}\n",
                g[0].scene,
                g[0].width,
                g[0].height,
                b.name()
            ));
        }
    }
    s
}

/// A file-name-safe form of a scene name.
fn file_part(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// The plot file of one scene and size.
pub fn plot_name(scene: &str, w: u32, h: u32) -> String {
    format!("tradeoff-{}-{w}x{h}.png", file_part(scene))
}

/// The error share at which a zero error is drawn: the power of ten at or below half of
/// one pixel's share.
pub fn error_floor(rays: usize) -> f64 {
    10f64.powf((0.5 / rays.max(1) as f64).log10().floor())
}

const PLOT_W: u32 = 1100;
/// Pixel size of the tick labels.
const TICK_FONT: u32 = 14;
const PLOT_H: u32 = 720;

/// Tick values of a log axis over `lo..hi` that is `axis_px` pixels long, for labels
/// `label_px` pixels long along it: the richest of the sets {1}, {1, 2, 5} and {1, ..., 9}
/// times the powers of ten whose nearest two ticks inside the range lie at least
/// `label_px` apart (so that no two labels overlap), the decades when none does.
pub fn log_ticks(lo: f64, hi: f64, axis_px: f64, label_px: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let px = |a: f64, b: f64| (b / a).log10() / (hi / lo).log10() * axis_px;
    let sets: [&[f64]; 3] = [
        &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
        &[1.0, 2.0, 5.0],
        &[1.0],
    ];
    let ticks = |m: &[f64]| -> Vec<f64> {
        let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        (d0..=d1)
            .flat_map(|d| m.iter().map(move |k| k * 10f64.powi(d)))
            .filter(|&v| v >= lo && v <= hi)
            .collect()
    };
    for m in sets {
        let t = ticks(m);
        let apart = t.windows(2).all(|w| px(w[0], w[1]) >= label_px);
        if apart && (t.len() >= 2 || m.len() == 1) {
            return t;
        }
    }
    ticks(&[1.0])
}

/// A tick label: `2e-3`, or `1.5e-3` for a value that is not a whole multiple.
fn tick_label(v: &f64) -> String {
    let short = format!("{v:.0e}");
    if short
        .parse::<f64>()
        .is_ok_and(|s| (s - v).abs() <= 1e-9 * v.abs())
    {
        short
    } else {
        format!("{v:.1e}")
    }
}

/// Pixels a tick label of `chars` characters takes at `size` pixels (sans-serif digits are
/// about 0.6 em wide), with a gap.
fn label_px(chars: usize, size: u32) -> f64 {
    chars as f64 * size as f64 * 0.6 + 12.0
}

/// Draw one scene and size's scatter into `root`.
fn draw<DB: plotters::prelude::DrawingBackend>(
    root: &plotters::prelude::DrawingArea<DB, plotters::coord::Shift>,
    g: &[&Row],
    axis: ErrorAxis,
) -> std::result::Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let rays = g.iter().map(|r| r.metrics.rays).max().unwrap_or(1);
    let floor = axis.floor(g, rays);
    let y = |r: &Row| {
        let v = axis.of(r);
        if v.is_nan() {
            v
        } else {
            v.max(floor)
        }
    };
    let xs: Vec<f64> = g
        .iter()
        .map(|r| r.seconds)
        .filter(|s| s.is_finite() && *s > 0.0)
        .collect();
    let x_lo = xs.iter().cloned().fold(f64::INFINITY, f64::min);
    let x_hi = xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let (x_lo, x_hi) = if x_lo.is_finite() {
        (x_lo / 2.0, x_hi * 2.0)
    } else {
        (1e-3, 1.0)
    };
    let y_hi = g
        .iter()
        .map(|r| y(r))
        .filter(|v| v.is_finite())
        .fold(floor * 10.0, f64::max)
        * 3.0;
    let renderer = g
        .iter()
        .find(|r| !r.renderer.is_empty())
        .map(|r| r.renderer.clone());
    let threads = g.iter().find_map(|r| r.threads);
    let title = format!(
        "{} {}x{}: seconds per frame against error (float64 reference)",
        g[0].scene, g[0].width, g[0].height
    );
    // Ticks whose labels cannot overlap, from the plotting area's size in pixels (at most
    // the root's less the margins, the label areas and the caption's line).
    let (w, h) = root.dim_in_pixel();
    let (margin, x_area, y_area, caption) = (16, 48, 80, 22);
    let w_px = w.saturating_sub(2 * margin + y_area) as f64;
    let h_px = h.saturating_sub(2 * margin + x_area + 2 * caption) as f64;
    let x_ticks = log_ticks(x_lo, x_hi, w_px, label_px(7, TICK_FONT));
    let y_ticks = log_ticks(floor / 2.0, y_hi, h_px, TICK_FONT as f64 + 6.0);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", caption))
        .margin(margin)
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(
            (x_lo..x_hi).log_scale().with_key_points(x_ticks),
            (floor / 2.0..y_hi).log_scale().with_key_points(y_ticks),
        )
        .map_err(|x| e(&x))?;
    chart
        .configure_mesh()
        .x_desc("seconds per frame (median, log scale)")
        .y_desc(axis.desc())
        .x_label_formatter(&tick_label)
        .y_label_formatter(&tick_label)
        .label_style(("sans-serif", TICK_FONT))
        .light_line_style(WHITE)
        .draw()
        .map_err(|x| e(&x))?;
    let cpu_c = RGBColor(0, 90, 200);
    let gpu_c = RGBColor(230, 110, 0);
    let ref_c = BLACK;
    // 0: CPU float32, 1: GPU float32, 2: the float64 reference.
    let class = |r: &Row| match (r.caster, r.unit) {
        (Caster::Reference, _) => 2,
        (_, Unit::Gpu) => 1,
        _ => 0,
    };
    let finite: Vec<&Row> = g
        .iter()
        .copied()
        .filter(|r| r.seconds.is_finite() && r.seconds > 0.0 && !y(r).is_nan())
        .collect();
    let gpu_name = format!("GPU float32 ({})", renderer.as_deref().unwrap_or(""));
    let classes = [
        ("CPU float32".to_string(), cpu_c),
        (gpu_name, gpu_c),
        ("CPU float64 reference".to_string(), ref_c),
    ];
    // Points: circles for Möller–Trumbore, triangles for the watertight test.
    for (n, (name, c)) in classes.iter().enumerate() {
        let c = *c;
        let of = |test: Intersect| -> Vec<(f64, f64)> {
            finite
                .iter()
                .filter(|r| class(r) == n && r.intersect() == test)
                .map(|r| (r.seconds, y(r)))
                .collect()
        };
        let (mt, wt) = (of(Intersect::Mt), of(Intersect::Watertight));
        if mt.is_empty() && wt.is_empty() {
            continue;
        }
        chart
            .draw_series(mt.iter().map(|&p| Circle::new(p, 5, c.stroke_width(2))))
            .map_err(|x| e(&x))?
            .label(name.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, c.stroke_width(2)));
        chart
            .draw_series(
                wt.iter()
                    .map(|&p| TriangleMarker::new(p, 6, c.stroke_width(2))),
            )
            .map_err(|x| e(&x))?;
    }
    draw_front(&mut chart, &finite, &y)?;
    let zero = match axis {
        ErrorAxis::Prim => format!(
            "error 0 drawn at {floor:.0e} ({rays} rays; one wrong ray = {:.1e})",
            1.0 / rays.max(1) as f64
        ),
        _ => format!("error 0 drawn at {floor:.0e}"),
    };
    draw_notes(&mut chart, &zero, threads)?;
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

/// The chart of one scene and size: seconds against error, both on log axes.
type Chart<'a, DB> = plotters::prelude::ChartContext<
    'a,
    DB,
    plotters::prelude::Cartesian2d<
        plotters::coord::combinators::WithKeyPoints<plotters::coord::combinators::LogCoord<f64>>,
        plotters::coord::combinators::WithKeyPoints<plotters::coord::combinators::LogCoord<f64>>,
    >,
>;

/// The Pareto front, fastest first, as a step line with each point labelled.
fn draw_front<'a, DB: plotters::prelude::DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    finite: &[&Row],
    y: &dyn Fn(&Row) -> f64,
) -> std::result::Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    // Rows whose time is not their approximation's are drawn, but never on the front.
    let pts: Vec<(f64, f64)> = finite
        .iter()
        .map(|r| match r.approx.timed() {
            true => (r.seconds, y(r)),
            false => (f64::NAN, f64::NAN),
        })
        .collect();
    let front = pareto_front(&pts);
    let mut line = Vec::new();
    for (n, &k) in front.iter().enumerate() {
        let p = (finite[k].seconds, y(finite[k]));
        if n > 0 {
            line.push((p.0, line.last().map_or(p.1, |q: &(f64, f64)| q.1)));
        }
        line.push(p);
    }
    let red = RGBColor(200, 0, 0);
    chart
        .draw_series(LineSeries::new(line, red.stroke_width(2)))
        .map_err(|x| e(&x))?
        .label("Pareto front (nothing both faster and more accurate)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
    for &k in &front {
        let r = finite[k];
        let p = (r.seconds, y(r));
        chart
            .draw_series(std::iter::once(Circle::new(p, 7, red.stroke_width(2))))
            .map_err(|x| e(&x))?;
        let label = EmptyElement::at(p)
            + Text::new(
                r.label(),
                (9, -16),
                ("sans-serif", 13).into_font().color(&red),
            );
        chart
            .draw_series(std::iter::once(label))
            .map_err(|x| e(&x))?;
    }
    Ok(())
}

/// Legend-only entries for the marker shapes and the error floor, then the legend.
fn draw_notes<'a, DB: plotters::prelude::DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    zero: &str,
    threads: Option<usize>,
) -> std::result::Result<(), String> {
    use plotters::prelude::*;
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let grey = RGBColor(90, 90, 90);
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(|x| e(&x))?
        .label("circle: Möller–Trumbore, triangle: watertight test")
        .legend(move |(x, y)| TriangleMarker::new((x + 10, y), 6, grey.stroke_width(2)));
    chart
        .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())
        .map_err(|x| e(&x))?
        .label(format!(
            "{zero}{}",
            threads.map_or(String::new(), |t| format!("; CPU: {t} threads"))
        ))
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|x| e(&x))?;
    Ok(())
}

/// Draw the plot of every (scene, size) into `dir`; returns the files written.
pub fn write_plots(rows: &[Row], dir: &Path, axis: ErrorAxis) -> Result<Vec<PathBuf>> {
    super::figures::register_fonts();
    let mut written = Vec::new();
    for g in groups(rows) {
        let path = dir.join(plot_name(&g[0].scene, g[0].width, g[0].height));
        let fail = |m: String| Error::other(format!("{}: {m}", path.display()));
        let mut buf = vec![0u8; (PLOT_W * PLOT_H * 3) as usize];
        {
            use plotters::prelude::*;
            let root = BitMapBackend::with_buffer(&mut buf, (PLOT_W, PLOT_H)).into_drawing_area();
            draw(&root, &g, axis).map_err(fail)?;
        }
        let mut png = Vec::new();
        {
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new(&mut png)
                .write_image(&buf, PLOT_W, PLOT_H, image::ExtendedColorType::Rgb8)
                .map_err(|m| fail(m.to_string()))?;
        }
        atomic_write(&path, &png)?;
        written.push(path);
    }
    Ok(written)
}

/// `wattcast tradeoff`.
pub fn tradeoff(args: &TradeoffArgs) -> Result<()> {
    args.device.apply();
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Error::input(format!("--out: cannot create {}: {e}", args.out.display())))?;
    let rows = run(args, &mut |line| eprintln!("{line}"))?;
    let csv = args.out.join("tradeoff.csv");
    write_csv(&rows, &csv)?;
    let plots = write_plots(&rows, &args.out, args.error_axis)?;
    println!("tradeoff: every configuration against the float64 reference; error = wrong hit/miss + wrong primitive (ties within the float32 error bound excluded) + rays an iteration cap left unfinished");
    print!("{}", table(&rows));
    print!("{}", fastest_lines(&rows));
    println!("wrote {}", csv.display());
    for p in plots {
        println!("wrote {}", p.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_the_undominated() {
        // (time, error)
        let p = [
            (1.0, 0.5),
            (2.0, 0.5), // dominated by 0
            (2.0, 0.1),
            (3.0, 0.0),
            (4.0, 0.0), // dominated by 3
            (0.5, 0.9),
            (f64::NAN, 0.0),
        ];
        assert_eq!(pareto_front(&p), vec![5, 0, 2, 3]);
        assert_eq!(pareto_front(&[]), Vec::<usize>::new());
        // Equal points: the first in sort order only.
        assert_eq!(pareto_front(&[(1.0, 1.0), (1.0, 1.0)]).len(), 1);
    }

    #[test]
    fn median_and_floor() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&mut []).is_nan());
        assert_eq!(error_floor(65536), 1e-6);
        assert_eq!(error_floor(1024 * 1024), 1e-7);
        assert!(error_floor(1) <= 0.5);
    }

    #[test]
    fn log_ticks_thin_out_to_fit() {
        // A factor of 4 across 1000 pixels: every digit fits.
        let t = log_ticks(0.05, 0.2, 1000.0, 70.0);
        let labels: Vec<String> = t.iter().map(tick_label).collect();
        assert_eq!(
            labels,
            ["5e-2", "6e-2", "7e-2", "8e-2", "9e-2", "1e-1", "2e-1"]
        );
        // Three decades: 1, 2, 5 per decade.
        let t = log_ticks(1e-3, 1.0, 1000.0, 70.0);
        assert_eq!(
            t,
            vec![1e-3, 2e-3, 5e-3, 1e-2, 2e-2, 5e-2, 1e-1, 2e-1, 5e-1, 1.0]
        );
        // Ten decades in 300 pixels: the decades alone.
        let t = log_ticks(1e-9, 10.0, 300.0, 20.0);
        assert!(t.iter().all(|v| tick_label(v).starts_with("1e")), "{t:?}");
        assert!(log_ticks(0.0, 1.0, 100.0, 10.0).is_empty());
        assert_eq!(tick_label(&2e-3), "2e-3");
        assert_eq!(tick_label(&0.15), "1.5e-1");
    }

    /// The rows of a plot: `(seconds, wrong rays)` of 65536 rays each.
    fn rows(points: &[(f64, usize)]) -> Vec<Row> {
        let kinds = [Kind::Naive, Kind::Grid, Kind::Kd, Kind::Bvh];
        points
            .iter()
            .enumerate()
            .map(|(k, &(seconds, wrong))| Row {
                scene: "bunny".into(),
                width: 256,
                height: 256,
                unit: if k % 2 == 0 { Unit::Cpu } else { Unit::Gpu },
                caster: Caster::Structure {
                    kind: kinds[k % 4],
                    build: Method::Faithful,
                    intersect: Intersect::Mt,
                },
                iters: None,
                gpu_pipeline: None,
                renderer: "llvmpipe".into(),
                threads: Some(2),
                seconds,
                frames: 3,
                build_s: 0.0,
                approx: Approx::Exact,
                image: ImageError::default(),
                metrics: Metrics {
                    rays: 65536,
                    wrong_prim: wrong,
                    ..Default::default()
                },
            })
            .collect()
    }

    /// A row whose time is not its approximation's (vertices decoded to float32) is never
    /// the fastest within a budget, however fast it was measured.
    #[test]
    fn untimed_rows_are_never_the_fastest() {
        let mut r = rows(&[(0.010, 0), (0.001, 0)]);
        r[1].approx = Approx::Vertices(VertexFormat::Unorm16);
        let refs: Vec<&Row> = r.iter().collect();
        assert_eq!(fastest_within(&refs, Budget::Wrong(0.0)), Some(0));
        r[1].approx = Approx::Exact;
        let refs: Vec<&Row> = r.iter().collect();
        assert_eq!(fastest_within(&refs, Budget::Wrong(0.0)), Some(1));
    }

    /// The tick labels of an SVG plot: `(x, y, text)` of every `<text>` that is a number.
    fn tick_labels(svg: &str) -> Vec<(f64, f64, String)> {
        let attr = |tag: &str, name: &str| -> Option<f64> {
            let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
            tag[at..].split('"').next()?.parse().ok()
        };
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let (tag, rest) = t.split_once('>')?;
                let text = rest.split("</text>").next()?.trim().to_string();
                text.parse::<f64>().ok()?;
                Some((attr(tag, "x")?, attr(tag, "y")?, text))
            })
            .collect()
    }

    /// No two tick labels of the same axis overlap: along the x axis (labels on one row)
    /// their estimated widths, along the y axis (labels in one column) their height.
    #[test]
    fn plot_tick_labels_do_not_overlap() {
        crate::study::figures::register_fonts();
        let cases: [&[(f64, usize)]; 3] = [
            &[
                (1.2e-3, 0),
                (4e-3, 0),
                (2.5e-2, 3),
                (8.5e-2, 0),
                (9.5e-2, 40),
            ],
            &[(0.31, 0), (0.33, 0), (0.35, 2)],
            &[(1e-4, 0), (3e-1, 6000), (2.0, 0)],
        ];
        for points in cases {
            let g = rows(points);
            let g: Vec<&Row> = g.iter().collect();
            let mut svg = String::new();
            {
                use plotters::prelude::*;
                let root = SVGBackend::with_string(&mut svg, (PLOT_W, PLOT_H)).into_drawing_area();
                draw(&root, &g, ErrorAxis::Prim).unwrap();
            }
            let labels = tick_labels(&svg);
            let row = |y: f64| {
                let mut v: Vec<&(f64, f64, String)> =
                    labels.iter().filter(|l| (l.1 - y).abs() < 0.5).collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            };
            let bottom = labels.iter().map(|l| l.1).fold(0.0, f64::max);
            let xs = row(bottom);
            assert!(xs.len() >= 2, "{points:?}: x tick labels {xs:?}");
            for w in xs.windows(2) {
                let need = (w[0].2.len() + w[1].2.len()) as f64 / 2.0 * TICK_FONT as f64 * 0.6;
                assert!(
                    w[1].0 - w[0].0 >= need,
                    "{points:?}: x labels overlap: {w:?}"
                );
            }
            let left = labels.iter().map(|l| l.0).fold(f64::INFINITY, f64::min);
            let mut ys: Vec<&(f64, f64, String)> =
                labels.iter().filter(|l| (l.0 - left).abs() < 0.5).collect();
            ys.sort_by(|a, b| a.1.total_cmp(&b.1));
            assert!(ys.len() >= 2, "{points:?}: y tick labels {ys:?}");
            for w in ys.windows(2) {
                assert!(
                    w[1].1 - w[0].1 >= TICK_FONT as f64,
                    "{points:?}: y labels overlap: {w:?}"
                );
            }
        }
    }

    #[test]
    fn compare64_counts_disagreements() {
        let want = Reference {
            width: 4,
            height: 1,
            prim: vec![0, 1, crate::base::geom::MISS, 2],
            t: vec![1.0, 2.0, f64::INFINITY, 4.0],
        };
        let m = compare64(&want, &want);
        assert_eq!((m.rays, m.wrong(), m.max_rel), (4, 0, 0.0));
        let mut got = want.clone();
        got.prim[1] = 5;
        got.prim[2] = 3;
        got.t[2] = 1.0;
        got.t[3] = 4.4;
        let m = compare64(&want, &got);
        assert_eq!((m.wrong_prim, m.wrong_hit_miss), (1, 1));
        assert!((m.max_rel - 0.1).abs() < 1e-12);
    }
}
