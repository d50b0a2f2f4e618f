//! `wattcast accuracy`: every configuration's frame against the float64 reference
//! ([`crate::base::reference`]).
//!
//! Metrics per configuration (unit x structure x build x intersection test):
//! - **hit/miss wrong**: share of pixels where the unit hits and the reference misses or the
//!   other way round;
//! - **prim wrong**: share of pixels where both hit but on different primitives, unless the
//!   two hits are a *tie*: `|t_unit - t_ref| <= 2 (B(p_ref) + B(p_unit))`, with `B` the
//!   forward error bound on float32 Möller–Trumbore's `t` ([`crate::base::reference::mt_t_error_bound`],
//!   a `gamma(n)` bound in the style of pbrt). Float32 cannot order two hits whose true
//!   distances differ by less than `B(p_ref) + B(p_unit)`, and the unit's reported `t` may
//!   itself be off by `B(p_unit)`; the factor 2 covers both. Ties are counted separately;
//! - **max/mean rel**: `|t_unit - t_ref| / t_ref` over the pixels where both hit;
//! - **unfinished**: rays a GPU frame left active (0 on the CPU);
//! - **image** ([`ImageError`]): PSNR and SSIM of the frame's head-light shading against the
//!   same shading of the reference's hits ([`reference_grey`]).

use crate::accel::{BuildParams, Built, Kind, Method};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::base::geom::MISS;
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use crate::base::reference::{self, mt_t_error_bound, Hit64, Ray64, Reference};
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::Mesh;
use crate::study::config::{Config, Size, Unit};
use clap::ValueEnum;
use std::time::Instant;

/// How one answer compares with the reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Same primitive (or both miss).
    Agree,
    /// Different primitive, within the float error bound in `t`.
    Tie,
    /// Different primitive beyond the bound.
    WrongPrim,
    /// One hits, the other misses.
    WrongHitMiss,
}

/// Compare a unit's answer `got` (primitive, float32 `t`) for `ray` with the reference.
/// Returns the outcome and, when both hit, the relative distance error.
pub fn judge(
    mesh: &Mesh,
    ray: &Ray64,
    want: Option<Hit64>,
    got: Option<(u32, f32)>,
) -> (Outcome, Option<f64>) {
    match (want, got) {
        (None, None) => (Outcome::Agree, None),
        (Some(_), None) | (None, Some(_)) => (Outcome::WrongHitMiss, None),
        (Some(w), Some((p, t))) => {
            let t = t as f64;
            let rel = if w.t > 0.0 {
                (t - w.t).abs() / w.t
            } else {
                (t - w.t).abs()
            };
            if p == w.prim {
                return (Outcome::Agree, Some(rel));
            }
            let tri = |id: u32| mesh.tris.get(id as usize);
            let bound = match (tri(w.prim), tri(p)) {
                (Some(a), Some(b)) => 2.0 * (mt_t_error_bound(ray, a) + mt_t_error_bound(ray, b)),
                _ => 0.0,
            };
            if (t - w.t).abs() <= bound {
                (Outcome::Tie, Some(rel))
            } else {
                (Outcome::WrongPrim, Some(rel))
            }
        }
    }
}

/// Error metrics of one configuration.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Metrics {
    pub rays: usize,
    pub wrong_hit_miss: usize,
    pub wrong_prim: usize,
    pub ties: usize,
    /// Pixels where both hit (the denominator of the mean relative error).
    pub both_hit: usize,
    pub max_rel: f64,
    pub sum_rel: f64,
    pub unfinished: u64,
    /// Rays judged wrong because an iteration cap left them unfinished
    /// ([`compare_capped`]), whatever their pixel holds.
    pub wrong_unfinished: usize,
}

impl Metrics {
    pub fn add(&mut self, o: Outcome, rel: Option<f64>) {
        self.rays += 1;
        match o {
            Outcome::Agree => {}
            Outcome::Tie => self.ties += 1,
            Outcome::WrongPrim => self.wrong_prim += 1,
            Outcome::WrongHitMiss => self.wrong_hit_miss += 1,
        }
        if let Some(r) = rel {
            self.both_hit += 1;
            self.sum_rel += r;
            if r > self.max_rel || r.is_nan() {
                self.max_rel = r;
            }
        }
    }
    pub fn mean_rel(&self) -> f64 {
        if self.both_hit == 0 {
            0.0
        } else {
            self.sum_rel / self.both_hit as f64
        }
    }
    /// Wrong answers of either kind (ties excluded).
    pub fn wrong(&self) -> usize {
        self.wrong_hit_miss + self.wrong_prim + self.wrong_unfinished
    }
    fn pct(&self, n: usize) -> f64 {
        100.0 * n as f64 / self.rays.max(1) as f64
    }
}

/// The error of a shaded frame's grey levels against the reference's: `NaN` in both until
/// measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageError {
    /// Peak signal-to-noise ratio in dB over 8-bit grey levels, `10 log10(255^2 / MSE)`;
    /// infinite for identical images.
    pub psnr_db: f64,
    /// Mean structural similarity over 8 x 8 windows (`image-compare`'s MSSIM, the
    /// windows weighted by area); 1 for identical images.
    pub ssim: f64,
}

impl Default for ImageError {
    fn default() -> Self {
        ImageError {
            psnr_db: f64::NAN,
            ssim: f64::NAN,
        }
    }
}

/// The reference frame shaded as every unit shades ([`crate::base::output::shade`] of the
/// hit triangle along the pixel's float32 ray direction; a miss is black): one grey level
/// per pixel.
pub fn reference_grey(mesh: &Mesh, cam: &RayGen, want: &Reference) -> Vec<u8> {
    let table = cam.table();
    (0..want.prim.len())
        .map(|k| match mesh.tris.get(want.prim[k] as usize) {
            Some(tri) if want.prim[k] != MISS => {
                let (i, j) = (k as u32 % want.width, k as u32 / want.width);
                crate::base::output::shade(tri, table.dir(i, j))
            }
            _ => 0,
        })
        .collect()
}

/// PSNR and SSIM of `frame`'s shading (its red channel: every unit shades in grey) against
/// `want_grey` ([`reference_grey`] of the same camera).
pub fn image_error(want_grey: &[u8], frame: &Frame) -> Result<ImageError> {
    let got: Vec<u8> = frame.rgba.chunks_exact(4).map(|p| p[0]).collect();
    grey_error(want_grey, got, (frame.width, frame.height))
}

/// PSNR and SSIM of the grey levels `got` against `want_grey`, both `w x h`.
pub fn grey_error(want_grey: &[u8], got: Vec<u8>, (w, h): (u32, u32)) -> Result<ImageError> {
    if got.len() != want_grey.len() || got.len() != (w as usize) * (h as usize) {
        return Err(Error::other(format!(
            "image error: a {w}x{h} frame against {} reference pixels",
            want_grey.len()
        )));
    }
    let sq: f64 = got
        .iter()
        .zip(want_grey)
        .map(|(&a, &b)| (a as f64 - b as f64).powi(2))
        .sum();
    let mse = sq / got.len().max(1) as f64;
    let psnr_db = 10.0 * (255.0f64 * 255.0 / mse).log10();
    let img = |v: Vec<u8>| image::GrayImage::from_raw(w, h, v);
    let (Some(a), Some(b)) = (img(want_grey.to_vec()), img(got)) else {
        return Err(Error::other(format!(
            "image error: {w}x{h} is not an image"
        )));
    };
    // image-compare clips the windows at the right and bottom edges to the frame and
    // weights each window's SSIM by its area.
    let ssim =
        image_compare::gray_similarity_structure(&image_compare::Algorithm::MSSIMSimple, &a, &b)
            .map_err(|e| Error::other(format!("image error: {e}")))?
            .score;
    Ok(ImageError { psnr_db, ssim })
}

/// Compare a frame with the reference frame (same camera, same size).
pub fn compare(mesh: &Mesh, cam: &RayGen, want: &Reference, frame: &Frame) -> Result<Metrics> {
    compare_capped(mesh, cam, want, frame, &[])
}

/// [`compare`] of a frame whose iteration cap left the rays of `unfinished_px` (pixel
/// indices, ascending) active: those count as wrong ([`Metrics::wrong_unfinished`])
/// whatever their pixel holds, and add no distance error; the others are judged as by
/// [`compare`].
pub fn compare_capped(
    mesh: &Mesh,
    cam: &RayGen,
    want: &Reference,
    frame: &Frame,
    unfinished_px: &[u32],
) -> Result<Metrics> {
    if frame.width != want.width || frame.height != want.height {
        return Err(Error::other(format!(
            "accuracy: frame {}x{} against reference {}x{}",
            frame.width, frame.height, want.width, want.height
        )));
    }
    let mut m = Metrics::default();
    let w = want.width;
    let mut cut = unfinished_px.iter().peekable();
    for k in 0..want.prim.len() {
        if cut.next_if(|&&p| p as usize == k).is_some() {
            m.rays += 1;
            m.wrong_unfinished += 1;
            continue;
        }
        let ray = Ray64::from_ray(&cam.ray(k as u32 % w, k as u32 / w));
        let r = (want.prim[k] != MISS).then(|| Hit64 {
            t: want.t[k],
            prim: want.prim[k],
        });
        let g = (frame.prim[k] != MISS).then(|| (frame.prim[k], frame.depth[k]));
        let (o, rel) = judge(mesh, &ray, r, g);
        m.add(o, rel);
    }
    Ok(m)
}

/// How a frame `got` agrees with a frame `want` of the same rays: the rule by which the GPU
/// "agrees with the CPU" in every GPU test, on any GPU. Pixel by pixel:
/// - **same**: both miss, or both hit the same primitive `p` at distances within
///   `2 B(p)` of each other (`B` = [`mt_t_error_bound`] of the pixel's ray: float32 gives
///   each `t` to within `B`);
/// - **same surface**: both hit, different primitives with the same three vertices, within
///   that bound (the scanned models hold duplicated faces, which no rounding can order:
///   the dragon has some hundreds), counted as the same;
/// - **tie**: both hit, different primitives, within `2 (B(a) + B(b))`: the accuracy
///   command's tie, with `want` in the reference's place (float32 cannot order them);
/// - **differs**: anything else (a hit against a miss, or hits beyond the bound).
///
/// `bit_equal` counts the pixels whose primitive and depth bits are `want`'s: all of them
/// where the renderer is [`crate::gpu::context::GlInfo::bit_exact`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Agreement {
    pub pixels: usize,
    pub same: usize,
    pub same_surface: usize,
    pub ties: usize,
    pub differs: usize,
    pub bit_equal: usize,
}

impl Agreement {
    /// The share of pixels that are the same (the same surface included).
    pub fn share(&self) -> f64 {
        (self.same + self.same_surface) as f64 / self.pixels.max(1) as f64
    }

    /// The share of pixels bit for bit equal.
    pub fn bit_share(&self) -> f64 {
        self.bit_equal as f64 / self.pixels.max(1) as f64
    }
}

impl std::fmt::Display for Agreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} of {} pixels the same ({:.4}%; {} of them duplicated faces), {} ties, {} differ, {} bit for bit",
            self.same + self.same_surface,
            self.pixels,
            100.0 * self.share(),
            self.same_surface,
            self.ties,
            self.differs,
            self.bit_equal
        )
    }
}

/// Whether triangles `a` and `b` of `mesh` have the same three vertices (in any order).
fn same_vertices(mesh: &Mesh, a: u32, b: u32) -> bool {
    match (mesh.tris.get(a as usize), mesh.tris.get(b as usize)) {
        (Some(x), Some(y)) => x.v.iter().all(|v| y.v.contains(v)),
        _ => false,
    }
}

/// One ray's verdict under the rule of [`Agreement`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    Same,
    SameSurface,
    Tie,
    Differs,
}

/// The verdict on `got` against `want` (primitive, float32 `t`) for `ray` on `mesh` (the
/// rule of [`Agreement`]).
pub fn verdict(
    mesh: &Mesh,
    ray: &Ray64,
    want: Option<(u32, f32)>,
    got: Option<(u32, f32)>,
) -> Verdict {
    let bound = |id: u32| {
        mesh.tris
            .get(id as usize)
            .map_or(0.0, |t| mt_t_error_bound(ray, t))
    };
    match (want, got) {
        (None, None) => Verdict::Same,
        (Some((p, tp)), Some((q, tq))) => {
            let gap = (tp as f64 - tq as f64).abs();
            if p == q && gap <= 2.0 * bound(p) {
                Verdict::Same
            } else if p != q && gap <= 2.0 * (bound(p) + bound(q)) {
                match same_vertices(mesh, p, q) {
                    true => Verdict::SameSurface,
                    false => Verdict::Tie,
                }
            } else {
                Verdict::Differs
            }
        }
        _ => Verdict::Differs,
    }
}

/// [`Agreement`] of `got` with `want`, both frames of `cam`'s rays on `mesh`.
pub fn agreement(mesh: &Mesh, cam: &RayGen, want: &Frame, got: &Frame) -> Result<Agreement> {
    if (want.width, want.height) != (got.width, got.height) {
        return Err(Error::other(format!(
            "agreement: frame {}x{} against {}x{}",
            got.width, got.height, want.width, want.height
        )));
    }
    let mut a = Agreement {
        pixels: want.prim.len(),
        ..Default::default()
    };
    let w = want.width;
    let hit = |f: &Frame, k: usize| (f.prim[k] != MISS).then(|| (f.prim[k], f.depth[k]));
    for k in 0..want.prim.len() {
        let (p, q) = (hit(want, k), hit(got, k));
        let bits = |h: Option<(u32, f32)>| h.map(|(p, t)| (p, t.to_bits()));
        a.bit_equal += (bits(p) == bits(q)) as usize;
        let ray = Ray64::from_ray(&cam.ray(k as u32 % w, k as u32 / w));
        match verdict(mesh, &ray, p, q) {
            Verdict::Same => a.same += 1,
            Verdict::SameSurface => a.same_surface += 1,
            Verdict::Tie => a.ties += 1,
            Verdict::Differs => a.differs += 1,
        }
    }
    Ok(a)
}

/// The filter options of `wattcast accuracy` and `wattcast stress`: `all` (`None`, the
/// default) or one value each.
///
/// The fields are spelled `std::option::Option` on purpose: clap then parses `all` into
/// `None` with the value parser instead of reading a plain `Option` as "may be left out".
#[derive(clap::Args, Clone, Debug, Default, PartialEq, Eq)]
pub struct Filters {
    /// all, cpu or gpu.
    #[arg(long, default_value = "all", value_parser = unit_filter)]
    pub unit: std::option::Option<Unit>,
    /// all, naive, grid, kd or bvh.
    #[arg(long, default_value = "all", value_parser = structure_filter)]
    pub structure: std::option::Option<Kind>,
    /// all, faithful or sah.
    #[arg(long, default_value = "all", value_parser = build_filter)]
    pub build: std::option::Option<Method>,
    /// all, mt or watertight.
    #[arg(long, default_value = "all", value_parser = intersect_filter)]
    pub intersect: std::option::Option<Intersect>,
}

impl Filters {
    /// The CPU configurations only.
    pub fn cpu() -> Filters {
        Filters {
            unit: Some(Unit::Cpu),
            ..Default::default()
        }
    }

    /// Whether every filter takes this configuration.
    pub fn takes(&self, unit: Unit, kind: Kind, method: Method, intersect: Intersect) -> bool {
        self.unit.is_none_or(|u| u == unit)
            && self.structure.is_none_or(|k| k == kind)
            && self.build.is_none_or(|m| m == method)
            && self.intersect.is_none_or(|i| i == intersect)
    }
}

/// `all` (`None`) or one of `of` by its command-line name (aliases included), for clap.
fn one_of<T: ValueEnum + Copy>(s: &str, of: &[T]) -> std::result::Result<Option<T>, String> {
    if s == "all" {
        return Ok(None);
    }
    let names: Vec<_> = of.iter().filter_map(|v| v.to_possible_value()).collect();
    of.iter()
        .zip(&names)
        .find(|(_, p)| p.matches(s, false))
        .map(|(v, _)| Some(*v))
        .ok_or_else(|| {
            let all: Vec<&str> = names.iter().map(|p| p.get_name()).collect();
            format!("unknown '{s}' (all, {})", all.join(", "))
        })
}

/// `--unit`: the ray-casting units only (the raster baseline casts no rays).
fn unit_filter(s: &str) -> std::result::Result<Option<Unit>, String> {
    one_of(s, &[Unit::Cpu, Unit::Gpu])
}

fn structure_filter(s: &str) -> std::result::Result<Option<Kind>, String> {
    one_of(s, Kind::value_variants())
}

fn build_filter(s: &str) -> std::result::Result<Option<Method>, String> {
    one_of(s, Method::value_variants())
}

fn intersect_filter(s: &str) -> std::result::Result<Option<Intersect>, String> {
    one_of(s, Intersect::value_variants())
}

/// `wattcast accuracy`.
#[derive(clap::Args, Debug, Clone)]
pub struct AccuracyArgs {
    /// GPU: which EGL device and OpenGL API (--gpu-device, --require-hardware, --gl).
    #[command(flatten)]
    pub device: crate::study::config::DeviceArgs,
    /// GPU: the pipeline of the GPU rows (--gpu-pipeline, --gpu-tiles).
    #[command(flatten)]
    pub pipeline: crate::study::config::PipelineArgs,
    /// A built-in scene or an .obj/.ply file.
    #[arg(long, default_value = "bunny")]
    pub scene: String,
    /// Image size WxH (or N for NxN).
    #[arg(long, default_value = "512x512")]
    pub size: Size,
    #[command(flatten)]
    pub only: Filters,
    /// Frame number: the default view turned this many degrees about the up axis.
    #[arg(long, default_value_t = 0)]
    pub frame: u32,
    /// Naive casters run only when triangles x pixels is at most this.
    #[arg(long, default_value_t = 4e9)]
    pub naive_limit: f64,
    /// CPU threads (default: one per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
}

/// One configuration of the table: a unit and structure, its build and its test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Variant {
    pub config: Config,
    pub method: Method,
    pub intersect: Intersect,
}

impl Variant {
    fn kind(self) -> Kind {
        self.config.kind().expect("accuracy variants cast rays")
    }

    fn params(self) -> BuildParams {
        BuildParams {
            method: self.method,
            intersect: self.intersect,
            ..Default::default()
        }
    }
}

/// The variants `only` takes, in the table's order: CPU then GPU, each by test, structure
/// and build (SAH builds exist for kd and bvh only).
pub fn variants(only: &Filters) -> Vec<Variant> {
    let mut v = Vec::new();
    for unit in [Unit::Cpu, Unit::Gpu] {
        for intersect in Intersect::ALL {
            for kind in Kind::ALL {
                for &method in Method::value_variants() {
                    let applies =
                        method == Method::Faithful || matches!(kind, Kind::Kd | Kind::Bvh);
                    if applies && only.takes(unit, kind, method, intersect) {
                        v.push(Variant {
                            config: Config::new(unit, kind),
                            method,
                            intersect,
                        });
                    }
                }
            }
        }
    }
    v
}

/// One row of the table.
#[derive(Clone, Debug)]
pub struct Row {
    pub variant: Variant,
    pub metrics: Metrics,
    pub ms: f64,
}

/// A run in progress: the scene, its reference frame, the rows and the notes so far.
struct Study<'a> {
    mesh: &'a Mesh,
    cam: &'a RayGen,
    want: &'a Reference,
    naive_limit: f64,
    /// The GPU rows' pipeline and the fragment pipeline's tiles per side.
    pipeline: (crate::gpu::GpuPipeline, u32),
    rows: Vec<Row>,
    notes: String,
}

impl Study<'_> {
    /// Triangles x pixels: the naive caster's ray-triangle tests.
    fn naive_cost(&self) -> f64 {
        self.mesh.active.len() as f64 * (self.cam.width as f64 * self.cam.height as f64)
    }

    /// Whether `v` is a naive caster over `--naive-limit` (noted as skipped).
    fn skips(&mut self, v: Variant) -> bool {
        let cost = self.naive_cost();
        if v.kind() != Kind::Naive || cost <= self.naive_limit {
            return false;
        }
        let (t, limit) = (v.intersect.name(), self.naive_limit);
        self.notes.push_str(&match v.config.unit() {
            Unit::Cpu => format!(
                "cpu naive {t}: skipped: {} triangles x {} pixels = {cost:.2e} tests exceeds --naive-limit {limit:.1e}\n",
                self.mesh.active.len(),
                self.cam.width * self.cam.height,
            ),
            _ => format!("gpu naive {t}: skipped: {cost:.2e} tests exceeds --naive-limit {limit:.1e}\n"),
        });
        true
    }

    /// The row of `v` from its frame.
    fn push(&mut self, variant: Variant, frame: &Frame, ms: f64, unfinished: u64) -> Result<()> {
        let mut metrics = compare(self.mesh, self.cam, self.want, frame)?;
        metrics.unfinished = unfinished;
        self.rows.push(Row {
            variant,
            metrics,
            ms,
        });
        Ok(())
    }

    fn cpu(&mut self, variants: &[Variant], pool: &rayon::ThreadPool) -> Result<()> {
        for &v in variants {
            if self.skips(v) {
                continue;
            }
            let built = Built::new(v.kind(), self.mesh, &v.params());
            let f = crate::cpu::render(built.accel(), &self.mesh.tris, self.cam, pool);
            self.push(v, &f.frame, f.trace_ms, 0)?;
        }
        Ok(())
    }

    /// The GPU rows, in one GL session (none, with a note, where it does not open).
    fn gpu(&mut self, variants: &[Variant]) -> Result<()> {
        let mut sess = match GpuSession::open() {
            Ok(s) => s,
            Err(e) => {
                self.notes
                    .push_str(&format!("gpu: UNAVAILABLE: {e}: no gpu rows\n"));
                return Ok(());
            }
        };
        let (pipeline, tiles) = self.pipeline;
        let tiled = match tiles {
            1 => String::new(),
            t => format!(" in {t}x{t} tiles"),
        };
        self.notes.push_str(&format!(
            "gpu: {}, {} pipeline{tiled}\n",
            sess.renderer(),
            pipeline.name()
        ));
        for &v in variants {
            if self.skips(v) {
                continue;
            }
            let opts = GpuOptions {
                intersect: v.intersect,
                pipeline,
                tiles,
                ..Default::default()
            };
            let built = Built::new(v.kind(), self.mesh, &v.params());
            match sess.render(self.mesh, GpuTarget::from(&built), self.cam, &opts) {
                Ok(f) => self.push(v, &f.frame, f.wall_ms, f.unfinished)?,
                Err(e) => self.notes.push_str(&format!(
                    "gpu {} {} {}: failed: {e}\n",
                    v.kind().name(),
                    v.method.name(),
                    v.intersect.name()
                )),
            }
        }
        Ok(())
    }
}

/// Run every selected configuration and return the table rows and the notes (the
/// reference, skips and failures).
pub fn run(args: &AccuracyArgs) -> Result<(Vec<Row>, String)> {
    let pipeline = args.pipeline.one(false)?;
    let mesh = crate::scene::resolve(&args.scene)?;
    let (w, h) = args.size.pair();
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(args.frame as f64)
        .raygen(w, h)?;
    let pool = crate::cpu::pool(args.threads)?;
    let t0 = Instant::now();
    let want = pool.install(|| reference::render(mesh.tris.clone(), &mesh.active, &cam));
    let mut study = Study {
        mesh: &mesh,
        cam: &cam,
        want: &want,
        naive_limit: args.naive_limit,
        pipeline,
        rows: Vec::new(),
        notes: format!(
            "reference: float64 BVH, {} of {} pixels hit, {:.0} ms\n",
            want.hits(),
            want.prim.len(),
            t0.elapsed().as_secs_f64() * 1e3
        ),
    };
    let (cpu, gpu): (Vec<Variant>, Vec<Variant>) = variants(&args.only)
        .into_iter()
        .partition(|v| v.config.unit() == Unit::Cpu);
    study.cpu(&cpu, &pool)?;
    if args.only.unit.is_none_or(|u| u == Unit::Gpu) {
        study.gpu(&gpu)?;
    }
    Ok((study.rows, study.notes))
}

/// Format the table.
pub fn table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<4} {:<7} {:<9} {:<10} {:>9} {:>11} {:>9} {:>7} {:>10} {:>10} {:>10} {:>9}\n",
        "unit",
        "struct",
        "build",
        "intersect",
        "rays",
        "hit/miss %",
        "prim %",
        "ties",
        "max rel",
        "mean rel",
        "unfinished",
        "ms"
    );
    for r in rows {
        let m = &r.metrics;
        s.push_str(&format!(
            "{:<4} {:<7} {:<9} {:<10} {:>9} {:>11.4} {:>9.4} {:>7} {:>10.2e} {:>10.2e} {:>10} {:>9.1}\n",
            r.variant.config.unit().name(),
            r.variant.config.structure(),
            r.variant.method.name(),
            r.variant.intersect.name(),
            m.rays,
            m.pct(m.wrong_hit_miss),
            m.pct(m.wrong_prim),
            m.ties,
            m.max_rel,
            m.mean_rel(),
            m.unfinished,
            r.ms
        ));
    }
    s
}

/// `wattcast accuracy`: print the table for every selected configuration.
pub fn accuracy(args: &AccuracyArgs) -> Result<()> {
    args.device.apply();
    let mesh_name = args.scene.clone();
    let (rows, notes) = run(args)?;
    println!("accuracy: scene {mesh_name}, {} (against the float64 reference; ties: different primitive within the float32 error bound on t)", args.size);
    print!("{notes}");
    print!("{}", table(&rows));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    fn grey(w: u32, h: u32, g: &[u8]) -> Frame {
        let n = (w * h) as usize;
        Frame {
            width: w,
            height: h,
            prim: vec![MISS; n],
            depth: vec![f32::INFINITY; n],
            cost: vec![0; n],
            rgba: g.iter().flat_map(|&v| [v, v, v, 255]).collect(),
        }
    }

    #[test]
    fn image_error_is_psnr_and_ssim_of_the_grey_levels() {
        let want: Vec<u8> = (0..100).map(|k| (k * 2) as u8).collect();
        let same = image_error(&want, &grey(10, 10, &want)).unwrap();
        assert_eq!((same.psnr_db, same.ssim), (f64::INFINITY, 1.0));
        // One pixel of 100 off by 255: MSE 255^2 / 100, PSNR 20 dB.
        let mut off = vec![0u8; 100];
        off[37] = 255;
        let e = image_error(&[0u8; 100], &grey(10, 10, &off)).unwrap();
        assert!((e.psnr_db - 20.0).abs() < 1e-12, "{e:?}");
        assert!(e.ssim < 1.0, "{e:?}");
        assert!(image_error(&want, &grey(5, 10, &want[..50])).is_err());
        assert!(ImageError::default().psnr_db.is_nan());
    }

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        only: Filters,
    }

    fn parse(args: &[&str]) -> std::result::Result<Filters, clap::Error> {
        Cli::try_parse_from(std::iter::once("x").chain(args.iter().copied())).map(|c| c.only)
    }

    #[test]
    fn filters_take_all_or_one_value() {
        assert_eq!(parse(&[]).unwrap(), Filters::default());
        assert_eq!(parse(&["--unit", "all"]).unwrap(), Filters::default());
        let f = parse(&["--unit", "gpu", "--intersect", "wt", "--build", "sah"]).unwrap();
        let want = Filters {
            unit: Some(Unit::Gpu),
            structure: None,
            build: Some(Method::Sah),
            intersect: Some(Intersect::Watertight),
        };
        assert_eq!(f, want);
        for bad in [
            ["--unit", "raster"],
            ["--structure", "octree"],
            ["--build", "fast"],
        ] {
            let e = parse(&bad).unwrap_err().to_string();
            assert!(e.contains(bad[0]) && e.contains(bad[1]), "{e}");
        }
    }

    #[test]
    fn variants_follow_the_filters_and_the_builds_that_exist() {
        let all = variants(&Filters::default());
        // naive, grid, kd, kd-sah, bvh, bvh-sah, by unit and test.
        assert_eq!(all.len(), 2 * 2 * 6);
        assert!(all[..12].iter().all(|v| v.config.unit() == Unit::Cpu));
        let sah = Filters {
            build: Some(Method::Sah),
            ..Filters::cpu()
        };
        assert!(variants(&sah)
            .iter()
            .all(|v| matches!(v.config, Config::Cpu(Kind::Kd | Kind::Bvh))));
    }
}
