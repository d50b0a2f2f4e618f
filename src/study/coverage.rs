//! `wattcast coverage`: frame cost against screen coverage, skipping on and off.
//!
//! The claim under test (the improved mode's skipping, `CpuOptions::skipping` and
//! `GpuOptions::scissor`): a frame costs in proportion to the part of the screen the scene
//! covers, because no ray is cast outside the scene's screen rectangle.
//!
//! The camera stays where the default view puts it and only the field of view widens:
//! `tan(fov / 2)` grows by each `--widen` factor `s`, so the scene's rectangle covers about
//! `1 / s²` of what it covered. Two ways to do that (`--hold`):
//! - `rays` (the default): the frame grows with the view, `s` times as many pixels along
//!   each axis (rounded so that the frame grows by an even number of pixels). The pixels
//!   of the original frame then sit in its middle with the same rays, bit for bit up to
//!   float64 rounding of the pixel positions, and their neighbours are the same, so the
//!   rays that reach the scene, their order and their coherence are unchanged: only the
//!   pixels outside the rectangle are added. With skipping the frame cost should not move
//!   while the coverage falls as `1 / s²`.
//! - `size`: the frame keeps its size, so the scene's rectangle holds `1 / s²` as many
//!   pixels: a coarser sample of the same rays from the same eye. The work per ray stays
//!   the same only in expectation; eight-ray packets and SIMD fragment blocks lose
//!   coherence as the scene's image shrinks, which this mode shows.
//!
//! In both, `vs_proportional` is `(ms / ms at the first factor) / (pixels in the
//! rectangle / pixels in it at the first factor)`: 1 is exactly proportional to the
//! rectangle, i.e. to the screen coverage times the frame's pixels. Moving the camera away
//! instead would change what each ray does (a smaller, farther scene is traversed
//! differently), so that experiment would not isolate the skipping.
//!
//! Three modes per unit and factor:
//! - `skip`: the improved mode (CPU packets where the structure has them, GPU scissor);
//! - `no-skip`: the same caster with skipping off, every pixel cast;
//! - `faithful`: the thesis' caster (`--faithful`: scalar CPU traversal; GPU thesis
//!   passes with the thesis' settings), which skips nothing either.
//!
//! Each cost is the fastest frame of `--rounds` rounds over the factors in turn, each round
//! casting `--frames` frames per factor after one unmeasured frame (so that a slow spell of
//! a shared machine falls on every factor alike): the CPU's `trace_ms`, the GPU's wall
//! time of its passes (read-back excluded). The rows of one scene, unit and mode are written
//! to the CSV as soon as they are measured, so an interrupted run keeps what it finished.

use super::config::{at_least_one, Size, Unit};
use crate::accel::{BuildParams, Built, Kind, Method};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::cpu::{self, CpuCaster, CpuOptions, Traversal};
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::{self, Mesh};
use std::fmt;
use std::io::Write;
use std::path::PathBuf;

/// How a row casts: skipping on, skipping off, or the thesis' caster.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    Skip,
    NoSkip,
    Faithful,
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::Skip => "skip",
            Mode::NoSkip => "no-skip",
            Mode::Faithful => "faithful",
        })
    }
}

/// What stays fixed while the view widens.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Hold {
    /// The frame grows with the view, so the scene's rays stay the same.
    Rays,
    /// The frame keeps its size, so the scene's image shrinks.
    Size,
}

/// `wattcast coverage`.
#[derive(clap::Args, Debug, Clone)]
pub struct CoverageArgs {
    /// GPU: which EGL device and OpenGL API (--gpu-device, --require-hardware, --gl).
    #[command(flatten)]
    pub device: crate::study::config::DeviceArgs,
    /// GPU: the pipeline of the skip and no-skip modes (--gpu-pipeline, --gpu-tiles); the
    /// faithful mode is the thesis' fragment pipeline and one quad.
    #[command(flatten)]
    pub pipeline: crate::study::config::PipelineArgs,
    /// Scenes, comma-separated: built-in names or .obj/.ply paths; "all" is the five
    /// built-in scenes.
    #[arg(long, default_value = "all")]
    pub scenes: String,
    /// Units, comma-separated: cpu, gpu.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "cpu,gpu")]
    pub units: Vec<Unit>,
    /// The structure.
    #[arg(long, value_enum, default_value_t = Kind::Bvh)]
    pub structure: Kind,
    /// Build: faithful or sah (bvh and kd).
    #[arg(long, value_enum, default_value_t = Method::Faithful)]
    pub build: Method,
    /// Image size: N for NxN, or WxH.
    #[arg(long, default_value = "1024")]
    pub size: Size,
    /// Factors by which tan(fov / 2) grows from the default view, comma-separated (the
    /// first is the reference; coverage falls about as 1 / factor²).
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, std::f64::consts::SQRT_2, 2.0])]
    pub widen: Vec<f64>,
    /// Modes, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "skip,no-skip,faithful"
    )]
    pub modes: Vec<Mode>,
    /// What stays fixed while the view widens.
    #[arg(long, value_enum, default_value_t = Hold::Rays)]
    pub hold: Hold,
    /// Timed frames per row and round (the fastest is kept), after one unmeasured frame.
    #[arg(long, default_value_t = 5, value_parser = at_least_one::<u32>)]
    pub frames: u32,
    /// Rounds over the factors in turn; each row keeps its fastest frame of all rounds.
    #[arg(long, default_value_t = 3, value_parser = at_least_one::<u32>)]
    pub rounds: u32,
    /// CPU threads (default: one per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
    /// How far from proportional a `skip` row may be and still count as proportional.
    #[arg(long, default_value_t = 0.10)]
    pub tolerance: f64,
    /// CSV written row by row.
    #[arg(long, default_value = "coverage.csv")]
    pub csv: PathBuf,
}

/// One measured row.
#[derive(Clone, Debug)]
pub struct Row {
    pub scene: String,
    pub unit: Unit,
    pub mode: Mode,
    pub widen: f64,
    pub fov: f64,
    pub width: u32,
    pub height: u32,
    /// The scene's screen rectangle as a fraction of the frame.
    pub coverage: f64,
    /// Pixels in the scene's screen rectangle.
    pub rect_px: u64,
    /// Rays cast.
    pub rays: u64,
    /// Fastest frame, milliseconds.
    pub ms: f64,
    /// `ms` over the same mode's `ms` at the first factor.
    pub rel_cost: f64,
    /// `rect_px` over its value at the first factor.
    pub rel_rect: f64,
    /// `rel_cost / rel_rect`: 1 is exactly proportional.
    pub vs_proportional: f64,
    /// The traversal and settings that ran.
    pub caster: String,
    /// The GL renderer (GPU rows).
    pub renderer: String,
}

const HEADER: &str = "scene,unit,mode,widen,width,height,fov_deg,coverage,rect_px,rays,ms,rel_cost,rel_rect,vs_proportional,caster,renderer";

impl Row {
    fn csv(&self) -> String {
        format!(
            "{},{},{},{:.4},{},{},{:.3},{:.5},{},{},{:.3},{:.4},{:.4},{:.4},{},\"{}\"",
            self.scene,
            self.unit.name(),
            self.mode,
            self.widen,
            self.width,
            self.height,
            self.fov,
            self.coverage,
            self.rect_px,
            self.rays,
            self.ms,
            self.rel_cost,
            self.rel_rect,
            self.vs_proportional,
            self.caster,
            self.renderer.replace('"', "'"),
        )
    }
}

/// The default view of `mesh` with tan(fov / 2) multiplied by `s` (the vertical field of
/// view: the horizontal one follows the frame's aspect).
pub fn widened(mesh: &Mesh, s: f64) -> Camera {
    let c = Camera::default_for(&mesh.bounds);
    let half = (c.fov.to_radians() * 0.5).tan() * s;
    Camera {
        fov: (2.0 * half.atan()).to_degrees(),
        ..c
    }
}

/// The scene's screen rectangle as a fraction of the frame, and its pixel count.
fn coverage(mesh: &Mesh, cam: &RayGen) -> (f64, u64) {
    let px = cam
        .screen_rect(&mesh.bounds)
        .map_or(0, |(i0, j0, i1, j1)| (i1 - i0) as u64 * (j1 - j0) as u64);
    (px as f64 / (cam.width as f64 * cam.height as f64), px)
}

/// Run the sweep: every row is printed and appended to the CSV as it is measured.
pub fn coverage_cmd(a: &CoverageArgs) -> Result<()> {
    a.device.apply();
    let rows = run(a)?;
    summarize(&rows, a.tolerance);
    Ok(())
}

/// One view of the sweep: its factor, field of view, camera and the scene's rectangle.
struct View {
    widen: f64,
    fov: f64,
    cam: RayGen,
    coverage: f64,
    rect_px: u64,
}

/// One measurement: the fastest frame (ms), the rays cast, the caster and the renderer.
type Measured = (f64, u64, String, String);

/// Every frame of the sweep worked out (and checked) before anything runs: (factor,
/// width, height) per `--widen` factor.
fn frames_of(a: &CoverageArgs) -> Result<Vec<(f64, u32, u32)>> {
    let (w, h) = a.size.pair();
    if a.widen.is_empty() || a.widen.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(Error::input(format!(
            "--widen: factors must be positive numbers, got {:?}",
            a.widen
        )));
    }
    let mut frames = Vec::new();
    for &f in &a.widen {
        let (fw, fh, s) = match a.hold {
            Hold::Rays => grown(f, w, h)?,
            Hold::Size => (w, h, f),
        };
        let half = (Camera::DEFAULT_FOV.to_radians() * 0.5).tan() * s;
        if (2.0 * half.atan()).to_degrees() >= 179.0 {
            return Err(Error::input(format!(
                "--widen: {f} widens the view past 179 degrees"
            )));
        }
        frames.push((s, fw, fh));
    }
    Ok(frames)
}

/// `--hold rays`: `w` x `h` grown by an even number of pixels along each axis, by the same
/// factor, about `f`; the frame and the factor it really grew by.
fn grown(f: f64, w: u32, h: u32) -> Result<(u32, u32, f64)> {
    let fh = h + 2 * ((f - 1.0) * h as f64 / 2.0).round().max(0.0) as u32;
    let s = fh as f64 / h as f64;
    let fw = w as f64 * s;
    if f < 1.0 || fw.fract() != 0.0 || (fw as u32 - w) % 2 != 0 {
        return Err(Error::input(format!(
            "--widen {f} with --hold rays: needs a factor of at least 1 that grows {w}x{h} by an even number of pixels along both axes (use --hold size)"
        )));
    }
    Ok((fw as u32, fh, s))
}

/// What the sweep runs on and writes to.
struct Sweep<'a> {
    a: &'a CoverageArgs,
    pool: rayon::ThreadPool,
    gpu: Option<GpuSession>,
    csv: std::fs::File,
    rows: Vec<Row>,
}

impl Sweep<'_> {
    /// The fastest CPU frame of `view` in `mode`.
    fn cpu(&self, mesh: &Mesh, built: &Built, mode: Mode, cam: &RayGen) -> Measured {
        let traversal = if mode == Mode::Faithful {
            Traversal::Scalar
        } else {
            Traversal::Packet
        };
        let c = CpuCaster::new(built, traversal);
        let caster = c.caster();
        let opts = if mode == Mode::Skip {
            CpuOptions::skipping(mesh.bounds)
        } else {
            CpuOptions::faithful()
        };
        let frame = || cpu::render_frame(caster, &mesh.tris, cam, &self.pool, &opts);
        frame();
        let f = cpu::fastest(self.a.frames, frame);
        let what = format!(
            "{} {} threads",
            c.describe(),
            self.pool.current_num_threads()
        );
        (f.trace_ms, f.counters.rays, what, String::new())
    }

    /// The fastest GPU frame of `view` in `mode`.
    fn gpu(&mut self, mesh: &Mesh, built: &Built, mode: Mode, v: &View) -> Result<Measured> {
        let opts = match mode {
            Mode::Skip => GpuOptions {
                shade: false,
                ..GpuOptions::improved()
            },
            Mode::NoSkip => GpuOptions {
                shade: false,
                scissor: false,
                ..GpuOptions::improved()
            },
            Mode::Faithful => GpuOptions::default(),
        };
        let opts = match mode {
            Mode::Faithful => opts,
            _ => self.a.pipeline.apply(opts, false)?,
        };
        let g = self.gpu.as_mut().expect("a GPU session");
        g.render(mesh, GpuTarget::from(built), &v.cam, &opts)?;
        let mut fastest = f64::INFINITY;
        for _ in 0..self.a.frames {
            let f = g.render(mesh, GpuTarget::from(built), &v.cam, &opts)?;
            fastest = fastest.min(f.wall_ms);
        }
        let rays = if opts.scissor {
            v.rect_px
        } else {
            v.cam.width as u64 * v.cam.height as u64
        };
        let on = |b: bool| if b { "on" } else { "off" };
        let what = format!(
            "{} pipeline, {} iters/pass, scissor {}, shading {}",
            opts.pipeline.name(),
            opts.iters_per_pass,
            on(opts.scissor),
            on(opts.shade)
        );
        Ok((fastest, rays, what, g.renderer()))
    }

    /// Rounds over every view in turn, each keeping the fastest of its frames, so that a
    /// slow spell of the machine falls on every view alike.
    fn measure(
        &mut self,
        mesh: &Mesh,
        built: &Built,
        unit: Unit,
        mode: Mode,
        views: &[View],
    ) -> Result<Vec<Measured>> {
        let mut best: Vec<Option<Measured>> = vec![None; views.len()];
        for _ in 0..self.a.rounds {
            for (k, v) in views.iter().enumerate() {
                let m = match unit {
                    Unit::Cpu => self.cpu(mesh, built, mode, &v.cam),
                    _ => self.gpu(mesh, built, mode, v)?,
                };
                if best[k].as_ref().is_none_or(|b| m.0 < b.0) {
                    best[k] = Some(m);
                }
            }
        }
        Ok(best.into_iter().flatten().collect())
    }

    /// The rows of one scene, unit and mode, each relative to the first view's.
    fn rows(
        &mut self,
        scene: &str,
        unit: Unit,
        mode: Mode,
        views: &[View],
        m: Vec<Measured>,
    ) -> Result<()> {
        let mut first: Option<(f64, u64)> = None;
        for (v, (ms, rays, caster, renderer)) in views.iter().zip(m) {
            let (ms0, rect0) = *first.get_or_insert((ms, v.rect_px));
            let rel_cost = ms / ms0;
            let rel_rect = if rect0 > 0 {
                v.rect_px as f64 / rect0 as f64
            } else {
                f64::NAN
            };
            self.emit(Row {
                scene: scene.to_string(),
                unit,
                mode,
                widen: v.widen,
                width: v.cam.width,
                height: v.cam.height,
                fov: v.fov,
                coverage: v.coverage,
                rect_px: v.rect_px,
                rays,
                ms,
                rel_cost,
                rel_rect,
                vs_proportional: rel_cost / rel_rect,
                caster,
                renderer,
            })?;
        }
        Ok(())
    }

    /// Print `row`, append it to the CSV and keep it.
    fn emit(&mut self, row: Row) -> Result<()> {
        println!(
            "{:<8} {:<4} {:<8} {:>6.3} {:>9} {:>8.4} {:>9} {:>9.2} {:>8.3} {:>8.3} {:>7.3}  {}",
            row.scene,
            row.unit.name(),
            row.mode,
            row.widen,
            format!("{}x{}", row.width, row.height),
            row.coverage,
            row.rays,
            row.ms,
            row.rel_cost,
            row.rel_rect,
            row.vs_proportional,
            row.caster
        );
        let path = &self.a.csv;
        writeln!(self.csv, "{}", row.csv())
            .and_then(|_| self.csv.flush())
            .map_err(|e| Error::other(format!("{}: cannot write: {e}", path.display())))?;
        self.rows.push(row);
        Ok(())
    }

    /// Every unit and mode over one scene.
    fn scene(
        &mut self,
        name: &str,
        kind: Kind,
        params: &BuildParams,
        frames: &[(f64, u32, u32)],
    ) -> Result<()> {
        let mesh = scene::resolve(name)?;
        let built = self.pool.install(|| Built::try_new(kind, &mesh, params))?;
        // Each view's camera and rectangle, once per scene.
        let mut views = Vec::new();
        for &(widen, w, h) in frames {
            let view = widened(&mesh, widen);
            let cam = view.raygen(w, h)?;
            let (coverage, rect_px) = coverage(&mesh, &cam);
            views.push(View {
                widen,
                fov: view.fov,
                cam,
                coverage,
                rect_px,
            });
        }
        for &unit in &self.a.units {
            if unit == Unit::Gpu && self.gpu.is_none() {
                continue;
            }
            for &mode in &self.a.modes {
                let m = self.measure(&mesh, &built, unit, mode, &views)?;
                self.rows(&mesh.name, unit, mode, &views, m)?;
            }
        }
        Ok(())
    }
}

/// A GL session where the sweep has GPU rows (a loud skip where none can be opened).
fn gpu_session(units: &[Unit]) -> Option<GpuSession> {
    if !units.contains(&Unit::Gpu) {
        return None;
    }
    GpuSession::open()
        .map_err(|e| eprintln!("coverage: GPU ROWS SKIPPED: no GL context could be opened: {e}"))
        .ok()
}

fn print_header() {
    println!(
        "{:<8} {:<4} {:<8} {:>6} {:>9} {:>8} {:>9} {:>9} {:>8} {:>8} {:>7}  caster",
        "scene",
        "unit",
        "mode",
        "widen",
        "frame",
        "coverage",
        "rays",
        "ms",
        "rel.cost",
        "rel.rect",
        "vs prop"
    );
}

/// The sweep itself (also used by the tests).
pub fn run(a: &CoverageArgs) -> Result<Vec<Row>> {
    let params = BuildParams {
        method: a.build,
        ..BuildParams::default()
    };
    crate::accel::check_method(a.structure, &params)?;
    a.pipeline.one(false)?;
    if a.units.contains(&Unit::Raster) {
        return Err(Error::input(
            "--units: the raster baseline has no coverage sweep (cpu, gpu)",
        ));
    }
    let scenes: Vec<String> = if a.scenes.trim() == "all" {
        scene::builtin::NAMES
            .iter()
            .map(|s| s.to_string())
            .collect()
    } else {
        a.scenes
            .split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect()
    };
    let frames = frames_of(a)?;
    let pool = cpu::pool(a.threads)?;
    let gpu = gpu_session(&a.units);
    let mut csv = std::fs::File::create(&a.csv)
        .map_err(|e| Error::input(format!("--csv {}: cannot create: {e}", a.csv.display())))?;
    writeln!(csv, "{HEADER}")
        .map_err(|e| Error::other(format!("{}: cannot write: {e}", a.csv.display())))?;
    print_header();
    let mut sweep = Sweep {
        a,
        pool,
        gpu,
        csv,
        rows: Vec::new(),
    };
    for name in &scenes {
        sweep.scene(name, a.structure, &params, &frames)?;
    }
    if let Some(g) = &sweep.gpu {
        println!("GPU rows ran on: {}", g.renderer());
    }
    println!("rows written to {}", a.csv.display());
    Ok(sweep.rows)
}

/// The `skip` rows past the first factor (coverage below the first's), and how many of
/// them cost within `tol` of proportional.
fn judged(rows: &[Row]) -> Vec<&Row> {
    let mut firsts: Vec<(String, Unit, f64)> = Vec::new();
    for r in rows.iter().filter(|r| r.mode == Mode::Skip) {
        if !firsts.iter().any(|(s, u, _)| *s == r.scene && *u == r.unit) {
            firsts.push((r.scene.clone(), r.unit, r.coverage));
        }
    }
    rows.iter()
        .filter(|r| {
            r.mode == Mode::Skip
                && firsts
                    .iter()
                    .any(|(s, u, c)| *s == r.scene && *u == r.unit && r.coverage < *c)
        })
        .collect()
}

/// Of the judged `skip` rows, how many cost within `tol` of proportional, and how many.
pub fn proportional(rows: &[Row], tol: f64) -> (usize, usize) {
    let judged = judged(rows);
    let ok = judged
        .iter()
        .filter(|r| (r.vs_proportional - 1.0).abs() <= tol)
        .count();
    (ok, judged.len())
}

fn summarize(rows: &[Row], tol: f64) {
    for unit in [Unit::Cpu, Unit::Gpu] {
        let these: Vec<Row> = rows.iter().filter(|r| r.unit == unit).cloned().collect();
        let unit = unit.name();
        if these.is_empty() {
            continue;
        }
        let (ok, n) = proportional(&these, tol);
        let worst =
            judged(&these)
                .iter()
                .map(|r| r.vs_proportional)
                .fold(None, |w: Option<f64>, v| {
                    Some(w.map_or(v, |w| {
                        if (v - 1.0).abs() > (w - 1.0).abs() {
                            v
                        } else {
                            w
                        }
                    }))
                });
        println!(
            "{unit}: skip: {ok} of {n} wider views cost within {:.0}% of proportional to the scene's rectangle{}",
            tol * 100.0,
            worst.map_or(String::new(), |w| format!(" (furthest: {w:.3}x)"))
        );
        for mode in [Mode::NoSkip, Mode::Faithful] {
            let r: Vec<f64> = these
                .iter()
                .filter(|r| r.mode == mode && r.widen > 1.0)
                .map(|r| r.vs_proportional)
                .collect();
            if let (Some(lo), Some(hi)) = (
                r.iter().cloned().reduce(f64::min),
                r.iter().cloned().reduce(f64::max),
            ) {
                println!(
                    "{unit}: {mode}: the wider views cost {lo:.2}x to {hi:.2}x of proportional to the scene's rectangle"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With `--hold rays` the original frame's pixels sit in the middle of the grown one
    /// with the same rays: every direction equal, or within one float32 ulp where the
    /// float64 pixel positions round differently.
    #[test]
    fn grown_frame_keeps_the_rays_of_the_original() {
        let mesh = scene::resolve("bunny").unwrap();
        let (w, h) = (64u32, 48u32);
        let small = widened(&mesh, 1.0).raygen(w, h).unwrap();
        let (gw, gh) = (96u32, 72u32);
        let big = widened(&mesh, gh as f64 / h as f64).raygen(gw, gh).unwrap();
        let (di, dj) = ((gw - w) / 2, (gh - h) / 2);
        let mut same = 0;
        for j in 0..h {
            for i in 0..w {
                let a = small.ray(i, j).d;
                let b = big.ray(i + di, j + dj).d;
                if a == b {
                    same += 1;
                }
                for k in 0..3 {
                    let ulps = (a[k].to_bits() as i64 - b[k].to_bits() as i64).abs();
                    assert!(ulps <= 1, "pixel ({i}, {j}): {a:?} against {b:?}");
                }
            }
        }
        assert!(
            same as f64 >= 0.99 * (w * h) as f64,
            "{same} of {} equal",
            w * h
        );
        assert_eq!(small.eye, big.eye);
    }
}
