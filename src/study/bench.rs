//! `wattcast bench`: the matrix of cells (thesis section 5.2).
//!
//! A cell is one scene, one configuration and one viewport size. For each cell the
//! structure is built once (its build time recorded, not counted in the frame figures:
//! "the acceleration structure is only built once prior to the start of testing"), then
//! `--warmup` frames are rendered unmeasured, then frames with the camera turning 1 degree
//! per frame for `--duration` seconds (the thesis: 300) or `--frames N`, whichever ends
//! first, and at least `--min-frames`. The meters are sampled on their own thread during
//! the measured frames and their readings processed after the cell. An idle baseline is
//! taken before and after the run (thesis Figure 5-6).
//!
//! Each cell records each metered domain's joules apart (CPU package, GPU board, whole
//! machine) and is charged with those that cover its unit ([`energy::domain`]): a total
//! where both units are metered, else its own unit's domain, else none, with the reason.
//! A `--duration` cell runs until every meter's counter has updated ten times; a `--frames`
//! cell shorter than that has that meter's energy unavailable, saying why.
//!
//! The naive caster runs only where a frame can finish: where active triangles x pixels is
//! at most `--naive-budget` ray-triangle tests per frame. The default, 2 x 10^7, is about a
//! tenth of a second per frame on two 2020s cores and admits the Single Triangle at every
//! size and no other built-in scene (the thesis ran its BasicAS on the Single Triangle
//! only: on the 11k-triangle Toy Scene it "would not finish ... during the five minute
//! test duration"). Skipped cells are written with the reason.
//!
//! A cell's `s_per_frame`, `fps` and `mrays_per_s` come from its frames' own times, not
//! its wall time (`seconds`, kept beside them): a CPU frame's time is `render_frame`'s
//! trace time (ray table and cast; its buffers allocated before); a GPU or OpenGL frame's
//! is ray generation, the traversal passes and the shading pass into the image (OpenGL:
//! the draw), ended by the GPU: the GPU timer where it timed every frame of the cell, else
//! a `glFinish` (the cell's `frame_clock`). The read-back of a GPU frame to the CPU for
//! the study's checks is timed apart (`readback_ms`) and is in none of these figures, and
//! is done only for the checked frames, `--check-every N` (frame 0 of each cell, then every
//! Nth): hits, loop iterations and unfinished rays are the checked frames'.
//!
//! GPU cells resume unfinished rays in further passes by default (correct images), and
//! record the passes and unfinished rays; `--no-resume` runs one pass only, as the thesis
//! measured, and so reproduces its GPU Kd-tree failures.
//!
//! The thesis' builds and traversals are the defaults; faster ones are options beside them,
//! recorded in settings.json and in every row: `--build sah` (bvh and kd), `--cpu-traversal
//! packet` (bvh and kd), `--gpu-traversal short-stack|ordered|...`, and `--skip` (the CPU
//! casts no ray outside the scene's screen rectangle, the GPU scissors its passes to it).
//! `--gpu-pipeline fragment,compute` runs every GPU configuration once per pipeline, side
//! by side: the configuration keeps its name (`gpu-bvh`) and the row its pipeline
//! (`gpu_pipeline`); a compute cell's id names it (`bunny_gpu-bvh-compute_512x512`), a
//! fragment cell's is the one it had before pipelines were recorded.
//!
//! Every cell is written as it ends: ok, or skipped or failed with its reason. An error
//! loading the scene, building the structure (a build that panics included) or rendering a
//! frame fails the cell, not the run. `--resume DIR` keeps the ok cells and runs the others,
//! the skipped and failed ones again (`--no-retry` keeps those as they are); options given
//! beside it must agree with the run's settings.json, or the input error names those that
//! do not. A cell file that cannot be read is set aside (`ID.json.damaged`, with a warning)
//! and its cell run again. While a process writes the run directory it holds its lock
//! ([`super::lock`]): a second `bench --resume` is told who holds it and exits with status
//! 2, and the lock of a process that died is taken over with a warning. Ctrl-C or SIGTERM
//! stops after the current frame (every written cell kept, the unfinished one run again on
//! resume); each session adds its machine and meters to machine.json.

use super::config::{self, at_least_one, BuildArgs, GpuArgs, Size};
use super::lock::Lock;
use super::results::{
    self, cell_id, config_key, Damaged, Energy, FrameRecord, GlSummary, Idle, Machine, Row, RunDir,
    SampleRecord, Settings, Status,
};
use super::{size_name, Config, THESIS_SIZES};
use crate::accel::{BuildParams, Built, Counters, Kind, Method};
use crate::base::camera::Camera;
use crate::base::error::{Error, Result};
use crate::base::system;
use crate::cpu::{Caster, CpuCaster, CpuOptions, Traversal};
use crate::energy::domain::{self, Domain, Missing, Span};
use crate::energy::{self, model, Meter, MeterChoice, Meters, Roots, Sample, Sampler};
use crate::gpu::{
    BvhTraversal, FrameClockKind, GpuOptions, GpuPipeline, GpuSession, GpuTarget, KdTraversal,
};
use crate::scene::{self, builtin, Mesh};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

/// Naive cells run where active triangles x pixels is at most this (see the module docs).
pub const DEFAULT_NAIVE_BUDGET: u64 = 20_000_000;

/// `--duration` when neither it nor `--frames` is given.
pub const DEFAULT_DURATION_S: f64 = 10.0;

/// `wattcast bench`: run a matrix of cells and write figures, Table 7-1 and the report.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Scenes, comma-separated: built-in names (triangle, toys, dragon, bunny, complex) or
    /// .obj/.ply paths; "all" is the five built-in scenes.
    #[arg(long, default_value = "all")]
    pub scenes: String,
    /// Configurations, comma-separated: cpu-grid, cpu-kd, cpu-bvh, gpu-grid, gpu-kd,
    /// gpu-bvh, opengl, cpu-naive, gpu-naive; "thesis" is the first seven, "all" adds the
    /// naive caster where a frame can finish (--naive-budget).
    #[arg(long, value_delimiter = ',', default_value = "all")]
    pub configs: Vec<ConfigPick>,
    /// Viewport sizes, comma-separated: N for NxN, or WxH.
    #[arg(long, value_delimiter = ',', default_value = "128,256,512,768,1024")]
    pub sizes: Vec<Size>,
    /// Seconds of measured frames per cell (the thesis: 300). Default 10 unless --frames is
    /// given; with both, a cell ends at whichever comes first.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Measured frames per cell.
    #[arg(long, value_parser = at_least_one::<u64>)]
    pub frames: Option<u64>,
    /// At least this many measured frames per cell, whatever --duration says.
    #[arg(long, default_value_t = 1, value_parser = at_least_one::<u64>)]
    pub min_frames: u64,
    /// Unmeasured frames before each cell's measured ones.
    #[arg(long, default_value_t = 1)]
    pub warmup: u64,
    /// Energy meter: auto, rapl, perf, nvml, battery or none.
    #[arg(long, default_value = "auto")]
    pub meter: String,
    /// Meter readings per second (the thesis: 1; it found more than 2 disturbed the run).
    #[arg(long, default_value_t = 1.0)]
    pub sample_hz: f64,
    /// Seconds of idle baseline before and after the run (0: none).
    #[arg(long, default_value_t = 10.0)]
    pub idle: f64,
    /// Subtract the idle baseline's power from the energy in figures, Table 7-1 and the report.
    #[arg(long)]
    pub subtract_idle: bool,
    /// Run directory (default runs/<UTC time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR with the settings saved there: ok cells are kept, the others
    /// run (failed and skipped ones again). Options given beside it must agree with the
    /// saved ones.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// With --resume: keep the failed and skipped cells as they are.
    #[arg(long)]
    pub no_retry: bool,
    /// CPU threads (default: one per core; 1 reproduces the thesis' single core; at most 4
    /// per core).
    #[arg(long, value_parser = config::thread_count)]
    pub threads: Option<usize>,
    /// GPU: loop iterations per traversal pass (the thesis: 256 x 10).
    #[arg(long, default_value_t = 2560, value_parser = at_least_one::<u32>)]
    pub iters_per_pass: u32,
    #[command(flatten)]
    pub gpu: GpuArgs,
    #[command(flatten)]
    pub build: BuildArgs,
    /// Naive cells only where active triangles x pixels is at most this many ray-triangle
    /// tests per frame.
    #[arg(long, default_value_t = DEFAULT_NAIVE_BUDGET)]
    pub naive_budget: u64,
    /// Do not write figures, Table 7-1 and the report at the end (`wattcast figures DIR`
    /// writes them later).
    #[arg(long)]
    pub no_figures: bool,
    /// CPU traversal: scalar (the thesis', one ray at a time, the default), packet (8 rays
    /// at a time through the BVH or Kd-tree, same hits; grid and naive stay scalar), tile
    /// (8 x 8 rays through the BVH, same hits) or first-hit (an approximation, early
    /// termination: its frames are not the thesis' answers).
    #[arg(long, value_enum, default_value_t = Traversal::Scalar)]
    pub cpu_traversal: Traversal,
    /// Skip what cannot hit: the CPU casts no ray outside the scene's screen rectangle and
    /// the GPU scissors its passes to it (same images, less work). Off: the thesis' casters.
    #[arg(long)]
    pub skip: bool,
    /// Check every Nth measured frame of a cell (frame 0 always): GPU and OpenGL frames
    /// are read back to the CPU only then, and the cell's hits, loop iterations and
    /// unfinished rays come from the checked frames. The read-back is timed apart
    /// (`readback_ms`) and never in the frame time; 1 reads back every frame.
    #[arg(long, default_value_t = 10, value_parser = at_least_one::<u64>)]
    pub check_every: u64,
}

/// One value of `--configs`: a configuration, or a group of them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConfigPick {
    /// Every configuration, the naive caster where a frame can finish.
    All,
    /// The thesis' seven.
    Thesis,
    One(Config),
}

impl std::str::FromStr for ConfigPick {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<ConfigPick, String> {
        match s.trim() {
            "all" => Ok(ConfigPick::All),
            "thesis" => Ok(ConfigPick::Thesis),
            c => c.parse().map(ConfigPick::One),
        }
    }
}

impl ConfigPick {
    fn configs(self) -> Vec<Config> {
        match self {
            ConfigPick::All => Config::ALL.to_vec(),
            ConfigPick::Thesis => Config::ALL[..7].to_vec(),
            ConfigPick::One(c) => vec![c],
        }
    }
}

#[derive(clap::Parser)]
struct Defaults {
    #[command(flatten)]
    args: BenchArgs,
}

impl Default for BenchArgs {
    /// The command line's defaults.
    fn default() -> Self {
        <Defaults as clap::Parser>::parse_from(["bench"]).args
    }
}

/// How a run is carried out, beyond its settings.
#[derive(Clone)]
pub struct RunOptions {
    /// `bench`, `reproduce`, `reproduce --quick`: recorded in settings.json.
    pub label: String,
    /// Set to stop after the current frame (Ctrl-C sets it too).
    pub stop: Arc<AtomicBool>,
    /// Where the meters look.
    pub roots: Roots,
    /// How long a meter is watched for movement when opened.
    pub probe: Duration,
    /// Show a progress bar (on a terminal) or a line per cell (otherwise).
    pub progress: bool,
    /// The options given on the command line (clap ids), which a resumed run checks against
    /// its settings.json. `None`, a caller whose arguments are not the user's (`reproduce`
    /// sets its own): nothing is checked, the saved settings run.
    pub given: Option<BTreeSet<String>>,
}

impl RunOptions {
    pub fn new(label: &str) -> RunOptions {
        RunOptions {
            label: label.into(),
            stop: Arc::new(AtomicBool::new(false)),
            roots: Roots::default(),
            probe: Duration::from_millis(300),
            progress: true,
            given: None,
        }
    }
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub dir: PathBuf,
    /// Cells in the matrix.
    pub planned: usize,
    /// Cells found finished when the run started (resume).
    pub already_done: usize,
    /// Cells written by this run (ok, skipped or failed).
    pub written: usize,
    /// Cells of the matrix failed or skipped at the end (a resume runs them again).
    pub failed: usize,
    pub skipped: usize,
    pub interrupted: bool,
    /// Whether figures, Table 7-1 and the report were written.
    pub figures: bool,
    pub seconds: f64,
}

static CTRL_C: AtomicBool = AtomicBool::new(false);
static HANDLER: OnceLock<bool> = OnceLock::new();

/// Install the handler of Ctrl-C, SIGTERM and SIGHUP once: the first stops after the
/// current frame, a second one ends the process at once (files are written atomically, so
/// nothing is torn; the run's lock is then taken over by the next writer).
pub fn install_ctrl_c() {
    HANDLER.get_or_init(|| {
        ctrlc::set_handler(|| {
            if CTRL_C.swap(true, Ordering::SeqCst) {
                let _ = writeln!(std::io::stderr(), "\nwattcast: stopped at once");
                std::process::exit(130);
            }
            let _ = writeln!(
                std::io::stderr(),
                "\nwattcast: stopping after this frame (Ctrl-C or SIGTERM again to stop at once)"
            );
        })
        .is_ok()
    });
}

fn stopping(stop: &AtomicBool) -> bool {
    stop.load(Ordering::SeqCst) || CTRL_C.load(Ordering::SeqCst)
}

/// The entry point of `wattcast bench`.
pub fn bench(args: &BenchArgs) -> Result<()> {
    install_ctrl_c();
    args.gpu.device.apply();
    let opts = RunOptions {
        given: given_on_command_line(),
        ..RunOptions::new("bench")
    };
    let out = run(args, &opts)?;
    finish_message(&out)
}

/// The bench options given on this process' command line (clap ids), read from it again so
/// that a resumed run tells an option given from its default; `None` where the command line
/// is not `wattcast bench ...`.
fn given_on_command_line() -> Option<BTreeSet<String>> {
    use clap::parser::ValueSource;
    let args: Vec<std::ffi::OsString> = std::env::args_os().skip(1).collect();
    if args.first().and_then(|a| a.to_str()) != Some("bench") {
        return None;
    }
    let m = <Defaults as clap::CommandFactory>::command()
        .try_get_matches_from(args)
        .ok()?;
    Some(
        m.ids()
            .filter(|id| m.value_source(id.as_str()) == Some(ValueSource::CommandLine))
            .map(|id| id.to_string())
            .collect(),
    )
}

/// Print where the results are, or how to resume; an interrupted run is an error (exit 1).
pub fn finish_message(out: &Outcome) -> Result<()> {
    if out.interrupted {
        return Err(Error::other(format!(
            "interrupted: {} of {} cells finished in {}; continue with: wattcast bench --resume {}",
            out.already_done + out.written,
            out.planned,
            out.dir.display(),
            out.dir.display()
        )));
    }
    let unfinished = if out.failed + out.skipped > 0 {
        format!(
            "; {} failed, {} skipped (wattcast bench --resume {} runs them again)",
            out.failed,
            out.skipped,
            out.dir.display()
        )
    } else {
        String::new()
    };
    println!(
        "{} cells in {} ({} run now, {:.0} s{unfinished}): results.csv{}",
        out.planned,
        out.dir.display(),
        out.written,
        out.seconds,
        if out.figures {
            ", figures/, table7-1.csv, report.md"
        } else {
            " (figures with: wattcast figures DIR)"
        }
    );
    Ok(())
}

/// Resolve and check the settings of `args`.
pub fn settings_from(args: &BenchArgs, label: &str) -> Result<Settings> {
    let scenes: Vec<String> = if args.scenes.trim() == "all" {
        builtin::NAMES.iter().map(|s| s.to_string()).collect()
    } else {
        let v: Vec<String> = args
            .scenes
            .split(',')
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect();
        for s in &v {
            if !builtin::NAMES.contains(&s.as_str()) && !Path::new(s).is_file() {
                return Err(Error::input(format!(
                    "--scenes: '{s}' is neither a built-in scene ({}) nor a file",
                    builtin::NAMES.join(", ")
                )));
            }
        }
        v
    };
    if scenes.is_empty() {
        return Err(Error::input("--scenes: no scene given"));
    }
    let mut configs: Vec<Config> = Vec::new();
    for c in args.configs.iter().flat_map(|p| p.configs()) {
        if !configs.contains(&c) {
            configs.push(c);
        }
    }
    if configs.is_empty() {
        return Err(Error::input("--configs: no configuration given"));
    }
    let mut sizes = Vec::new();
    for s in &args.sizes {
        if !sizes.contains(&[s.w, s.h]) {
            sizes.push([s.w, s.h]);
        }
    }
    if sizes.is_empty() {
        return Err(Error::input("--sizes: no size given"));
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(Error::input(format!(
                "--duration: {d} is not a positive number of seconds"
            )));
        }
    }
    MeterChoice::parse(&args.meter)?;
    if !(args.sample_hz.is_finite() && args.sample_hz > 0.0 && args.sample_hz <= 100.0) {
        return Err(Error::input(format!(
            "--sample-hz: {} is not between 0 and 100 readings per second",
            args.sample_hz
        )));
    }
    if !(args.idle.is_finite() && args.idle >= 0.0) {
        return Err(Error::input(format!(
            "--idle: {} is not a number of seconds",
            args.idle
        )));
    }
    let gpu_traversal: Vec<String> = args
        .gpu
        .gpu_traversal
        .iter()
        .map(|t| config::traversal_name(*t))
        .collect();
    let duration_s = match (args.duration, args.frames) {
        (None, None) => Some(DEFAULT_DURATION_S),
        (d, _) => d,
    };
    Ok(Settings {
        label: label.into(),
        scenes,
        configs,
        sizes,
        duration_s,
        frames: args.frames,
        min_frames: args.min_frames,
        warmup: args.warmup,
        meter: args.meter.clone(),
        sample_hz: args.sample_hz,
        idle_s: args.idle,
        subtract_idle: args.subtract_idle,
        threads: args.threads,
        gpu_resume: !args.gpu.no_resume,
        iters_per_pass: args.iters_per_pass,
        max_passes: args.gpu.max_passes,
        query_lag: args.gpu.query_lag,
        max_tex_width: args.gpu.max_tex_width,
        grid_density: args.build.grid_density,
        kd_leaf_size: args.build.kd_leaf_size,
        kd_max_depth: args.build.kd_max_depth,
        naive_budget: args.naive_budget,
        figures: !args.no_figures,
        created: results::now(),
        build: args.build.build,
        sah_leaf_size: args.build.sah_leaf_size,
        intersect: args.build.intersect,
        max_memory: args.build.max_memory,
        cpu_traversal: args.cpu_traversal,
        gpu_traversal: gpu_traversal.join(","),
        skip: args.skip,
        check_every: args.check_every,
        gpu_pipeline: args.gpu.pipeline.pipelines()?,
        gpu_tiles: args.gpu.pipeline.gpu_tiles,
    })
}

/// `--gpu-traversal` for a whole matrix, with `wattcast render`'s parser: each value must
/// be a traversal of the Kd-tree or of the BVH (the other structure's cells keep the
/// thesis' traversal).
fn gpu_traversals(s: &str) -> Result<(KdTraversal, BvhTraversal)> {
    use clap::ValueEnum;
    let list = s
        .split(',')
        .map(|n| {
            super::config::GpuTraversal::from_str(n.trim(), false).map_err(|_| {
                Error::input(format!(
                    "--gpu-traversal: unknown traversal '{n}' (thesis, restart, short-stack, escape, ordered)"
                ))
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(super::config::gpu_traversals(&list))
}

/// One cell of the matrix.
#[derive(Clone, Debug, PartialEq)]
pub struct CellSpec {
    /// The scene as given.
    pub scene: String,
    pub config: Config,
    /// A GPU configuration's pipeline (`None` on the CPU and OpenGL).
    pub pipeline: Option<GpuPipeline>,
    pub size: (u32, u32),
}

impl CellSpec {
    /// The cell's id ([`cell_id`]).
    pub fn id(&self) -> String {
        let (w, h) = self.size;
        cell_id(&scene_key(&self.scene), &self.key(), w, h)
    }

    /// `gpu-bvh`, `gpu-bvh-compute` ([`config_key`]).
    fn key(&self) -> String {
        config_key(self.config, self.pipeline)
    }
}

/// The cells of a run in the order they run: scene, configuration, pipeline (each of
/// `--gpu-pipeline` for a GPU configuration), size.
pub fn plan(s: &Settings) -> Result<Vec<CellSpec>> {
    let mut v = Vec::new();
    for scene in &s.scenes {
        for &config in &s.configs {
            let pipelines: Vec<Option<GpuPipeline>> = match config {
                Config::Gpu(_) => s.gpu_pipeline.iter().copied().map(Some).collect(),
                _ => vec![None],
            };
            for pipeline in pipelines {
                for &[w, h] in &s.sizes {
                    v.push(CellSpec {
                        scene: scene.clone(),
                        config,
                        pipeline,
                        size: (w, h),
                    });
                }
            }
        }
    }
    Ok(v)
}

fn scene_key(scene: &str) -> String {
    // The name a mesh will carry: the built-in name, or the file stem.
    if builtin::NAMES.contains(&scene) {
        scene.to_string()
    } else {
        Path::new(scene)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| scene.to_string())
    }
}

/// The cell ids of a run's matrix, in run order.
pub fn planned_ids(s: &Settings) -> Result<Vec<String>> {
    Ok(plan(s)?.iter().map(CellSpec::id).collect())
}

/// A structure of the scene being run, with its build time in milliseconds, or why it
/// could not be built.
type BuildEntry = (Kind, std::result::Result<(Built, f64), String>);

/// The scene being run: as given, its mesh (or why it did not load), its structures.
struct SceneCache {
    spec: String,
    mesh: std::result::Result<Mesh, String>,
    builds: Vec<BuildEntry>,
}

struct Ctx {
    settings: Settings,
    dir: RunDir,
    meters: Vec<Box<dyn Meter>>,
    /// What every meter said when it was opened.
    meter_status: Vec<energy::MeterStatus>,
    meter_label: String,
    why_no_meter: String,
    /// The shortest cell the meters' counters allow ([`domain::min_cell_seconds`]).
    meter_min_s: f64,
    gpu: Option<GpuSession>,
    /// The GL renderer is a software one: GPU cells run on the CPU package.
    gpu_software: bool,
    gpu_reason: Option<String>,
    renderer: String,
    cpu_label: String,
    pool: rayon::ThreadPool,
    params: BuildParams,
    cpu_traversal: Traversal,
    kd_traversal: KdTraversal,
    bvh_traversal: BvhTraversal,
    stop: Arc<AtomicBool>,
}

/// What a cell casts through: its structure (the GPU's target, the sizes) and, on the CPU,
/// the caster over it (the structure itself, or its packet layout).
#[derive(Clone, Copy)]
struct Through<'a> {
    built: Option<&'a Built>,
    caster: Option<Caster<'a>>,
}

/// How a cell's frames are cast, from the settings.
struct FrameOpts {
    gpu: GpuOptions,
    cpu: CpuOptions,
}

/// Run (or continue) a bench. `wattcast bench` and `wattcast reproduce` call this.
pub fn run(args: &BenchArgs, opts: &RunOptions) -> Result<Outcome> {
    let started = Instant::now();
    let (settings, dir, _lock) = open_run(args, opts)?;
    let cells = plan(&settings)?;
    let order = planned_ids(&settings)?;
    // Damaged cell files are set aside here, so that their cells run again.
    let found = dir.read_cells(Damaged::SetAside)?;
    let keep: BTreeSet<String> = found
        .iter()
        .filter(|r| r.ok() || args.no_retry)
        .map(|r| r.id())
        .collect();
    let already_done = order.iter().filter(|id| keep.contains(*id)).count();
    let retried = found
        .iter()
        .filter(|r| !keep.contains(&r.id()) && order.contains(&r.id()))
        .count();
    let pending = order.len() - already_done;
    let mut ctx = Ctx::new(settings, dir, &cells, pending, opts)?;
    let _ = writeln!(
        std::io::stderr(),
        "wattcast bench: {} cells ({} already done{}) in {}",
        order.len(),
        already_done,
        if retried > 0 {
            format!(", {retried} failed or skipped run again")
        } else {
            String::new()
        },
        ctx.dir.path.display()
    );
    if pending > 0 {
        ctx.announce(&cells);
    }
    // Idle before.
    let mut idle = ctx.dir.idle()?;
    let idles = pending > 0 && !ctx.meters.is_empty() && ctx.settings.idle_s > 0.0;
    if idles {
        idle.push(measure_idle(&mut ctx, "before"));
        ctx.dir.write_idle(&idle)?;
    }
    let progress = Progress {
        bar: progress_bar(pending as u64, opts.progress),
        lines: opts.progress,
        before: already_done,
        total: order.len(),
    };
    let (written, interrupted) = run_cells(&mut ctx, &cells, &keep, &order, &progress)?;
    progress.bar.finish_and_clear();
    if !interrupted && idles {
        idle.push(measure_idle(&mut ctx, "after"));
        ctx.dir.write_idle(&idle)?;
    }
    let rows = ctx.dir.write_results(&order)?;
    let planned_rows = || rows.iter().filter(|r| order.contains(&r.id()));
    let count = |s: Status| planned_rows().filter(|r| r.status == s).count();
    let figures = !interrupted && ctx.settings.figures;
    if figures {
        super::figures::write_all(&ctx.dir.path)?;
    }
    Ok(Outcome {
        dir: ctx.dir.path.clone(),
        planned: order.len(),
        already_done,
        written,
        failed: count(Status::Failed),
        skipped: count(Status::Skipped),
        interrupted,
        figures,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The run's settings, its directory and the directory's lock: those saved in `--resume
/// DIR` (the options given beside it checked against them), or new ones.
fn open_run(args: &BenchArgs, opts: &RunOptions) -> Result<(Settings, RunDir, Lock)> {
    Ok(match &args.resume {
        Some(d) => {
            if args.out.is_some() {
                return Err(Error::input(
                    "--resume and --out: give one (a resumed run stays in its directory)",
                ));
            }
            let dir = RunDir::open(d)?;
            let lock = Lock::acquire(d)?;
            let s = dir.settings()?;
            check_resume_options(args, opts.given.as_ref(), &s, d)?;
            let _ = writeln!(
                std::io::stderr(),
                "wattcast: continuing {} with the settings saved in its settings.json",
                d.display()
            );
            (s, dir, lock)
        }
        None => {
            if args.no_retry {
                return Err(Error::input(
                    "--no-retry: only with --resume DIR (a new run has no cells to keep)",
                ));
            }
            let s = settings_from(args, &opts.label)?;
            let path = args.out.clone().unwrap_or_else(|| {
                let t = results::now().replace([':', '-'], "");
                PathBuf::from("runs").join(t.trim_end_matches('Z'))
            });
            let dir = RunDir::create(&path)?;
            let lock = Lock::acquire(&path)?;
            // Another run may have started in it between the two.
            let dir = RunDir::create(&dir.path)?;
            dir.write_settings(&s)?;
            (s, dir, lock)
        }
    })
}

/// A setting a resumed run's options are checked against: the option's clap id and the
/// setting as the option would give it.
type SavedValue = (&'static str, fn(&Settings) -> String);

/// The settings of options that take a value.
const SAVED_VALUES: &[SavedValue] = &[
    ("scenes", |s| sorted(s.scenes.iter().cloned())),
    ("configs", |s| sorted(s.configs.iter().map(|c| c.name()))),
    ("sizes", |s| {
        sorted(s.sizes.iter().map(|&[w, h]| size_name(w, h)))
    }),
    ("duration", |s| shown(&s.duration_s)),
    ("frames", |s| shown(&s.frames)),
    ("min_frames", |s| s.min_frames.to_string()),
    ("warmup", |s| s.warmup.to_string()),
    ("meter", |s| s.meter.clone()),
    ("sample_hz", |s| s.sample_hz.to_string()),
    ("idle", |s| s.idle_s.to_string()),
    ("threads", |s| shown(&s.threads)),
    ("iters_per_pass", |s| s.iters_per_pass.to_string()),
    ("max_tex_width", |s| s.max_tex_width.to_string()),
    ("max_passes", |s| s.max_passes.to_string()),
    ("query_lag", |s| s.query_lag.to_string()),
    ("gpu_traversal", |s| s.gpu_traversal.clone()),
    ("build", |s| s.build.name().into()),
    ("sah_leaf_size", |s| s.sah_leaf_size.to_string()),
    ("kd_leaf_size", |s| s.kd_leaf_size.to_string()),
    ("kd_max_depth", |s| shown(&s.kd_max_depth)),
    ("grid_density", |s| s.grid_density.to_string()),
    ("intersect", |s| s.intersect.name().into()),
    ("max_memory", |s| shown(&s.max_memory)),
    ("naive_budget", |s| s.naive_budget.to_string()),
    ("cpu_traversal", |s| s.cpu_traversal.name().into()),
    ("check_every", |s| s.check_every.to_string()),
    ("gpu_pipeline", |s| config::pipeline_list(&s.gpu_pipeline)),
    ("gpu_tiles", |s| s.gpu_tiles.to_string()),
];

/// A flag a resumed run's options are checked against: its clap id and whether the
/// settings say it was given.
type SavedFlag = (&'static str, fn(&Settings) -> bool);

/// The settings of flags.
const SAVED_FLAGS: &[SavedFlag] = &[
    ("subtract_idle", |s| s.subtract_idle),
    ("no_resume", |s| !s.gpu_resume),
    ("no_figures", |s| !s.figures),
    ("skip", |s| s.skip),
];

fn sorted(v: impl IntoIterator<Item = String>) -> String {
    let mut v: Vec<String> = v.into_iter().collect();
    v.sort();
    v.join(",")
}

fn shown<T: std::fmt::Display>(v: &Option<T>) -> String {
    v.as_ref().map_or_else(|| "none".into(), |v| v.to_string())
}

/// `--resume DIR` with options that contradict the run's settings.json: an input error
/// naming each, with the saved value. `given` holds the options given (clap ids); `None`
/// checks nothing.
fn check_resume_options(
    args: &BenchArgs,
    given: Option<&BTreeSet<String>>,
    saved: &Settings,
    dir: &Path,
) -> Result<()> {
    let Some(given) = given.filter(|g| !g.is_empty()) else {
        return Ok(());
    };
    let asked = settings_from(args, &saved.label)?;
    let flag = |id: &str| format!("--{}", id.replace('_', "-"));
    let mut wrong = Vec::new();
    for (id, value) in SAVED_VALUES {
        let (a, s) = (value(&asked), value(saved));
        if given.contains(*id) && a != s {
            wrong.push(format!("{} {a} (saved: {s})", flag(id)));
        }
    }
    for (id, value) in SAVED_FLAGS {
        let (a, s) = (value(&asked), value(saved));
        if given.contains(*id) && a != s {
            let was = if s { "given" } else { "not given" };
            let now = if a {
                flag(id)
            } else {
                format!("no {}", flag(id))
            };
            wrong.push(format!("{now} (saved: {was})"));
        }
    }
    if wrong.is_empty() {
        return Ok(());
    }
    Err(Error::input(format!(
        "--resume {}: {} {} the run's settings.json; leave {} out to go on with the saved settings, or start a new run",
        dir.display(),
        wrong.join(", "),
        if wrong.len() == 1 { "contradicts" } else { "contradict" },
        if wrong.len() == 1 { "it" } else { "them" },
    )))
}

/// How the run shows its progress: a bar on a terminal, else a line per cell.
struct Progress {
    bar: indicatif::ProgressBar,
    lines: bool,
    /// Cells finished before this run started, and in the whole matrix.
    before: usize,
    total: usize,
}

/// Run every cell not in `keep`, writing each as it ends; the cells written, and whether
/// the run was interrupted.
fn run_cells(
    ctx: &mut Ctx,
    cells: &[CellSpec],
    keep: &BTreeSet<String>,
    order: &[String],
    p: &Progress,
) -> Result<(usize, bool)> {
    let mut written = 0usize;
    let mut scene_cache: Option<SceneCache> = None;
    for spec in cells {
        let scene_spec = &spec.scene;
        if keep.contains(&spec.id()) {
            continue;
        }
        if stopping(&ctx.stop) {
            return Ok((written, true));
        }
        // The scene, loaded once for its cells (a scene that does not load fails them).
        if scene_cache.as_ref().map(|c| &c.spec) != Some(scene_spec) {
            drop(scene_cache.take());
            scene_cache = Some(SceneCache {
                spec: scene_spec.clone(),
                mesh: scene::resolve(scene_spec).map_err(|e| e.to_string()),
                builds: Vec::new(),
            });
        }
        let scene = scene_cache.as_mut().expect("loaded above");
        let Some(end) = one_cell(ctx, scene, spec, &p.bar) else {
            return Ok((written, true));
        };
        ctx.dir.write_cell(&end.row, &end.frames, &end.samples)?;
        ctx.dir.write_results(order)?;
        written += 1;
        p.bar.inc(1);
        if p.bar.is_hidden() && p.lines {
            let _ = writeln!(
                std::io::stderr(),
                "[{}/{}] {}",
                p.before + written,
                p.total,
                cell_line(&end.row)
            );
        }
    }
    Ok((written, false))
}

/// A cell that ran to its end: ok, skipped or failed.
struct Ended {
    row: Row,
    frames: Vec<FrameRecord>,
    samples: Vec<SampleRecord>,
}

impl Ended {
    fn without_frames(row: Row) -> Ended {
        Ended {
            row,
            frames: Vec::new(),
            samples: Vec::new(),
        }
    }
}

/// Mark `row` failed for `why`.
fn fail(row: &mut Row, why: String) {
    row.status = Status::Failed;
    row.reason = why;
    if row.energy == Energy::Pending {
        row.energy = Energy::NotMeasured("cell failed".into());
    }
}

/// Run the cell `spec` of the loaded `scene`, building its structure where it is not built
/// yet; `None` when the run was interrupted.
fn one_cell(
    ctx: &mut Ctx,
    scene: &mut SceneCache,
    spec: &CellSpec,
    bar: &indicatif::ProgressBar,
) -> Option<Ended> {
    let scene_spec = &spec.scene;
    let (config, (w, h)) = (spec.config, spec.size);
    let builds = &mut scene.builds;
    let mesh = match &scene.mesh {
        Ok(m) => m,
        Err(why) => {
            let mut row = base_row(ctx, &scene_key(scene_spec), 0, spec);
            fail(&mut row, format!("scene {scene_spec}: {why}"));
            return Some(Ended::without_frames(row));
        }
    };
    let mut row = base_row(ctx, &mesh.name, mesh.tris.len() as u64, spec);
    bar.set_message(format!(
        "{} {} {} [{}]",
        mesh.name,
        spec.key(),
        size_name(w, h),
        options_of(&row)
    ));
    if let Some(reason) = skip_reason(ctx, mesh, config, w, h) {
        row.status = Status::Skipped;
        row.reason = reason;
        row.energy = Energy::NotMeasured("cell skipped".into());
        return Some(Ended::without_frames(row));
    }
    let built = match config.kind() {
        Some(k) => match built_for(ctx, builds, k, mesh) {
            Ok(b) => Some(b),
            Err(why) => {
                fail(&mut row, why);
                return Some(Ended::without_frames(row));
            }
        },
        None => None,
    };
    row.build_ms = built.map(|b| b.1);
    // The CPU's caster: the packet layout only where this cell casts packets, its time
    // added to the build's.
    let t = Instant::now();
    let caster = match (config, built) {
        (Config::Cpu(_), Some((b, _))) => {
            let c = CpuCaster::new(b, ctx.cpu_traversal);
            row.cpu_traversal = c.describe().into();
            if !matches!(c.caster(), Caster::Scalar(_)) {
                row.build_ms = row.build_ms.map(|b| b + t.elapsed().as_secs_f64() * 1e3);
            }
            Some(c)
        }
        _ => None,
    };
    let through = Through {
        built: built.map(|b| &b.0),
        caster: caster.as_ref().map(|c| c.caster()),
    };
    let cell = Cell {
        mesh,
        c: config,
        pipeline: spec.pipeline,
        through,
        size: (w, h),
    };
    match run_cell(ctx, cell, bar, &mut row) {
        Ok(CellEnd::Done(frames, samples)) => Some(Ended {
            row,
            frames,
            samples,
        }),
        Ok(CellEnd::Interrupted) => None,
        Err(e) => {
            fail(&mut row, e.to_string());
            if e.is_gpu_lost() {
                ctx.reopen_gpu(&e);
            }
            Some(Ended::without_frames(row))
        }
    }
}

impl Ctx {
    /// After the GL context was lost (`why`, which fails the cell that saw it): a new
    /// context for the cells after, or the reason there is none (their cells are skipped
    /// with it).
    fn reopen_gpu(&mut self, why: &Error) {
        // The old session first: its GL objects are deleted while its context is current.
        drop(self.gpu.take());
        match GpuSession::open() {
            Ok(g) => {
                log::warn!("{why}: the next cells run on a new GL context");
                self.gpu = Some(g);
            }
            Err(e) => {
                log::warn!("{why}: no new GL context could be opened: {e}");
                self.gpu_reason = Some(format!(
                    "the GL context was lost ({why}) and a new one could not be opened: {e}"
                ));
            }
        }
    }
}

/// The structure `k` of `mesh` with its build time in milliseconds, built on first use;
/// why it could not be built, for every cell that needs it.
fn built_for<'a>(
    ctx: &Ctx,
    builds: &'a mut Vec<BuildEntry>,
    k: Kind,
    mesh: &Mesh,
) -> std::result::Result<&'a (Built, f64), String> {
    if !builds.iter().any(|b| b.0 == k) {
        let t = Instant::now();
        let b = build(ctx, k, mesh).map(|b| (b, t.elapsed().as_secs_f64() * 1e3));
        builds.push((k, b.map_err(|e| e.to_string())));
    }
    match builds.iter().find(|b| b.0 == k) {
        Some((_, Ok(b))) => Ok(b),
        Some((_, Err(why))) => Err(why.clone()),
        None => Err(format!("{}: not built", k.name())),
    }
}

/// Build the structure `k` of `mesh` on the CPU cells' pool (--threads governs the SAH
/// builds too), refused where its memory estimate is over `--max-memory` or the machine's
/// memory; a build that is refused or panics is an error of its cells, not the end of the
/// run.
fn build(ctx: &Ctx, k: Kind, mesh: &Mesh) -> Result<Built> {
    let (pool, params) = (&ctx.pool, &ctx.params);
    let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        pool.install(|| Built::try_new(k, mesh, params))
    }));
    match built {
        Ok(b) => b,
        Err(p) => {
            let what = p
                .downcast_ref::<String>()
                .map(String::as_str)
                .or_else(|| p.downcast_ref::<&str>().copied())
                .unwrap_or("no message");
            Err(Error::other(format!("{} build panicked: {what}", k.name())))
        }
    }
}

impl Ctx {
    /// The machine, the GL context and the meters a run with `pending` cells to run needs.
    fn new(
        settings: Settings,
        dir: RunDir,
        cells: &[CellSpec],
        pending: usize,
        opts: &RunOptions,
    ) -> Result<Ctx> {
        let (method, cpu_traversal) = (settings.build, settings.cpu_traversal);
        let (kd_traversal, bvh_traversal) = gpu_traversals(&settings.gpu_traversal)?;
        let mut machine = machine_snapshot(&dir);
        let any_gpu = cells.iter().any(|c| c.config.on_gpu());
        let (gpu, gpu_reason) = if any_gpu && pending > 0 {
            match GpuSession::open() {
                Ok(g) => (Some(g), None),
                Err(e) => (None, Some(e.to_string())),
            }
        } else {
            (None, None)
        };
        let renderer = match &gpu {
            Some(g) => {
                let i = g.info();
                machine.gl = Some(GlSummary {
                    vendor: i.vendor.clone(),
                    renderer: i.renderer.clone(),
                    version: i.gl_version.clone(),
                    glsl: i.glsl_version.clone(),
                    egl_device: i.egl_device.clone(),
                });
                g.renderer()
            }
            None => String::new(),
        };
        if let Some(r) = &gpu_reason {
            machine.gl_unavailable = Some(r.clone());
        }
        let choice = MeterChoice::parse(&settings.meter)?;
        let mut roots = opts.roots.clone();
        let gpu_software = gpu.as_ref().is_some_and(|g| g.info().software);
        if let Some(g) = gpu.as_ref().filter(|_| !gpu_software) {
            // NVML meters the GPU that renders, not every GPU of the machine (a software
            // renderer is none of them: every board is metered).
            roots.nvml_gpu = Some(energy::nvml::GpuMatch {
                pci_bus_id: g.info().pci_bus_id.clone(),
                uuid: g.info().device_uuid.clone(),
                name: Some(g.info().renderer.clone()),
            });
        }
        let meters: Meters = if pending > 0 {
            energy::select(choice, &roots, opts.probe)
        } else {
            Meters {
                active: Vec::new(),
                status: Vec::new(),
            }
        };
        if pending > 0 {
            machine.meters = meters.status.clone();
            dir.append_machine(&machine)?;
        }
        let pool = crate::cpu::pool(settings.threads)?;
        let cpu_label = format!(
            "CPU: {}, {} threads",
            machine.cpu_model,
            pool.current_num_threads()
        );
        let params = BuildParams {
            grid_density: settings.grid_density,
            kd_leaf_size: settings.kd_leaf_size,
            kd_max_depth: settings.kd_max_depth,
            sah_leaf_size: settings.sah_leaf_size,
            intersect: settings.intersect,
            method,
            memory: system::memory_budget(settings.max_memory),
            memory_from: system::budget_source(settings.max_memory),
        };
        Ok(Ctx {
            settings,
            dir,
            meter_label: meters.label(),
            why_no_meter: meters.why_none(),
            meter_min_s: domain::min_cell_seconds(&meters.active),
            gpu_software,
            meter_status: meters.status,
            meters: meters.active,
            gpu,
            gpu_reason,
            renderer,
            cpu_label,
            pool,
            params,
            cpu_traversal,
            kd_traversal,
            bvh_traversal,
            stop: opts.stop.clone(),
        })
    }

    /// Say on stderr what runs the cells: the GL renderer, options beside the thesis', and
    /// the meters.
    fn announce(&self, cells: &[CellSpec]) {
        let mut e = std::io::stderr();
        let (gpu, gpu_reason, renderer) = (&self.gpu, &self.gpu_reason, &self.renderer);
        let (method, cpu_traversal) = (self.params.method, self.cpu_traversal);
        let settings = &self.settings;
        let why_no_meter = &self.why_no_meter;
        match (&gpu, &gpu_reason) {
            (Some(_), _) => {
                let _ = writeln!(e, "GL renderer: {renderer}");
            }
            (None, Some(r)) => {
                let _ = writeln!(e, "GPU cells skipped: no GL context ({r})");
            }
            _ => {}
        }
        if (
            method,
            cpu_traversal,
            settings.gpu_traversal.as_str(),
            settings.skip,
        ) != (Method::Faithful, Traversal::Scalar, "thesis", false)
        {
            let _ = writeln!(
                e,
                "options: --build {} --cpu-traversal {} --gpu-traversal {}{}",
                method.name(),
                cpu_traversal.name(),
                settings.gpu_traversal,
                if settings.skip { " --skip" } else { "" }
            );
            let faithful_only: Vec<&str> = cells
                .iter()
                .filter_map(|c| c.config.kind())
                .filter(|k| matches!(k, Kind::Grid | Kind::Naive))
                .map(|k| k.name())
                .collect::<BTreeSet<_>>()
                .into_iter()
                .collect();
            if method == Method::Sah && !faithful_only.is_empty() {
                let _ = writeln!(
                    e,
                    "  --build sah: {} {} the faithful build (SAH is implemented for bvh and kd)",
                    faithful_only.join(" and "),
                    if faithful_only.len() == 1 {
                        "keeps"
                    } else {
                        "keep"
                    }
                );
            }
        }
        if (settings.gpu_pipeline.as_slice(), settings.gpu_tiles) != (&[GpuPipeline::Fragment], 1)
            && cells.iter().any(|c| c.pipeline.is_some())
        {
            let _ = writeln!(
                e,
                "GPU pipelines: {}{}",
                config::pipeline_list(&settings.gpu_pipeline),
                match settings.gpu_tiles {
                    1 => String::new(),
                    t => format!(" (the fragment pipeline's quad in {t}x{t} tiles)"),
                }
            );
        }
        if self.meters.is_empty() {
            let _ = writeln!(e, "energy: unavailable, time only ({why_no_meter})");
        } else {
            for s in self.meter_status.iter().filter(|s| s.used) {
                let _ = writeln!(e, "energy: {} ({})", s.name, s.description);
                if let Some(d) = s.domain {
                    let every = s.update_ms.map_or("update period unknown".into(), |t| {
                        format!("updates every {t:.1} ms")
                    });
                    let _ = writeln!(e, "  covers {}; {every}", d.noun());
                }
                for c in &s.caveats {
                    let _ = writeln!(e, "  caveat: {c}");
                }
            }
            let _ = writeln!(e, "{}", self.energy_plan(cells));
        }
    }

    /// What each kind of cell of `cells` is charged with, on one line: "energy per cell:
    /// cpu: not measured (only the GPU board is metered); gpu: GPU board, NVML".
    fn energy_plan(&self, cells: &[CellSpec]) -> String {
        let metered: Vec<Domain> = self.meters.iter().map(|m| m.domain()).collect();
        let mut seen = BTreeSet::new();
        let parts: Vec<String> = (cells.iter().map(|c| c.config))
            .filter(|c| seen.insert(c.unit().name()))
            .map(|c| {
                let covers = domain::covers(&metered, unit_domain(self, c));
                let what = match covers {
                    Ok(v) => format!("{v} ({})", v.label()),
                    Err(why) => format!("not measured ({why})"),
                };
                format!("{}: {what}", c.unit().name())
            })
            .collect();
        let min = if self.meter_min_s > 0.0 {
            format!(
                "; a cell needs at least {:.2} s for ten counter updates{}",
                self.meter_min_s,
                match self.settings.frames {
                    None => " (--duration cells run that long)",
                    Some(_) =>
                        " (a --frames cell that ends sooner has no energy from the slower meters)",
                }
            )
        } else {
            String::new()
        };
        format!("energy per cell: {}{min}", parts.join("; "))
    }
}

/// The domain of the unit that runs cells of `c` ([`domain::unit_domain`]).
fn unit_domain(ctx: &Ctx, c: Config) -> Domain {
    domain::unit_domain(c.on_gpu(), ctx.gpu_software)
}

/// Whether a cell `el` seconds long is long enough for every meter's counter to have
/// updated ten times (a `--duration` cell runs on until it is).
fn meters_resolved(ctx: &Ctx, el: f64) -> bool {
    el >= ctx.meter_min_s
}

/// This session's machine, with a warning where the run's earlier sessions ran on another.
fn machine_snapshot(dir: &RunDir) -> Machine {
    let m = results::machine_info();
    let sessions = dir.machines().unwrap_or_default();
    if let Some(old) = sessions
        .iter()
        .find(|o| o.cpu_model != m.cpu_model || o.kernel != m.kernel)
    {
        let _ = writeln!(
            std::io::stderr(),
            "wattcast: warning: this run ran on another machine before ({}, {}); its cells will mix two machines",
            old.cpu_model,
            old.kernel
        );
    }
    m
}

fn progress_bar(n: u64, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{bar:24} {pos}/{len} cells  {msg}  [{elapsed_precise}, about {eta} left]",
    ) {
        bar.set_style(style);
    }
    bar
}

/// The cell's build, traversal and skipping, as its row records them: "sah, packet, skip".
fn options_of(r: &Row) -> String {
    let mut v: Vec<String> = [&r.build, &r.cpu_traversal, &r.gpu_traversal]
        .into_iter()
        .filter(|s| !s.is_empty())
        .cloned()
        .collect();
    match r.skip {
        Some(true) => v.push("skip".into()),
        Some(false) => v.push("no skip".into()),
        None => {}
    }
    v.join(", ")
}

fn cell_line(r: &Row) -> String {
    let opts = options_of(r);
    let config = config_key(r.config, r.pipeline());
    let what = if opts.is_empty() {
        format!("{} {config} {}x{}", r.scene, r.width, r.height)
    } else {
        format!("{} {config} {}x{} [{opts}]", r.scene, r.width, r.height)
    };
    match r.status {
        Status::Ok => format!(
            "{what}: {} frames, {:.4} s/frame, {:.2} Mrays/s{}{}",
            r.frames,
            r.s_per_frame.unwrap_or(f64::NAN),
            r.mrays_per_s.unwrap_or(f64::NAN),
            match (r.joules_per_frame, r.energy_domain) {
                (Some(j), Some(d)) => format!(", {j:.3} J/frame ({})", d.label()),
                (Some(j), None) => format!(", {j:.3} J/frame"),
                (None, _) => String::new(),
            },
            match r.unfinished {
                Some(u) if u > 0 => format!(", {u} rays unfinished"),
                _ => String::new(),
            }
        ),
        s => format!("{what}: {s}: {}", r.reason),
    }
}

/// The row of a cell about to run: the scene's name and triangles, what runs it and how.
fn base_row(ctx: &Ctx, scene: &str, triangles: u64, spec: &CellSpec) -> Row {
    let (c, (w, h)) = (spec.config, spec.size);
    let build = match c.kind() {
        Some(Kind::Bvh | Kind::Kd) => ctx.params.method.name(),
        Some(Kind::Grid | Kind::Naive) => Method::Faithful.name(),
        None => "",
    };
    let cpu_traversal = match c {
        // A packet cell's entry is replaced by what its packet layout says it casts.
        Config::Cpu(Kind::Bvh | Kind::Kd) => ctx.cpu_traversal.name(),
        Config::Cpu(_) => Traversal::Scalar.name(),
        _ => "",
    };
    let gpu_traversal = match c {
        Config::Gpu(Kind::Kd) => match ctx.kd_traversal {
            KdTraversal::Restart => "restart",
            KdTraversal::ShortStack => "short-stack",
        },
        Config::Gpu(Kind::Bvh) => match ctx.bvh_traversal {
            BvhTraversal::Escape => "escape",
            BvhTraversal::Ordered => "ordered",
        },
        Config::Gpu(_) => "thesis",
        _ => "",
    };
    Row {
        scene: scene.into(),
        triangles,
        width: w,
        height: h,
        pixels: w as u64 * h as u64,
        warmup: ctx.settings.warmup,
        meter: ctx.meter_label.clone(),
        renderer: if c.on_gpu() {
            ctx.renderer.clone()
        } else {
            ctx.cpu_label.clone()
        },
        threads: (!c.on_gpu()).then(|| ctx.pool.current_num_threads() as u64),
        gpu_resume: matches!(c, Config::Gpu(_)).then_some(ctx.settings.gpu_resume),
        build: build.into(),
        cpu_traversal: cpu_traversal.into(),
        gpu_traversal: gpu_traversal.into(),
        gpu_pipeline: spec.pipeline,
        gpu_tiles: gpu_tiles(spec.pipeline, ctx.settings.gpu_tiles),
        // The raster baseline is not scissored.
        skip: c.casts_rays().then_some(ctx.settings.skip),
        started: results::now(),
        ..Row::new(c)
    }
}

/// A GPU cell's tiles per side: `--gpu-tiles` in the fragment pipeline, none in the
/// compute pipeline (nor on the CPU and OpenGL).
fn gpu_tiles(pipeline: Option<GpuPipeline>, tiles: u32) -> Option<u32> {
    (pipeline == Some(GpuPipeline::Fragment)).then_some(tiles)
}

fn skip_reason(ctx: &Ctx, mesh: &Mesh, c: Config, w: u32, h: u32) -> Option<String> {
    if c.on_gpu() && ctx.gpu.is_none() {
        return Some(format!(
            "no GL context: {}",
            ctx.gpu_reason.as_deref().unwrap_or("not opened")
        ));
    }
    if c.kind() == Some(Kind::Naive) {
        let tests = mesh.active.len() as u64 * w as u64 * h as u64;
        if tests > ctx.settings.naive_budget {
            return Some(format!(
                "naive: {} triangles x {} pixels = {tests} ray-triangle tests per frame, over --naive-budget {} (the thesis' BasicAS did not finish the 11k-triangle Toy Scene in its 5 minutes)",
                mesh.active.len(),
                w as u64 * h as u64,
                ctx.settings.naive_budget
            ));
        }
    }
    None
}

enum CellEnd {
    Done(Vec<FrameRecord>, Vec<SampleRecord>),
    Interrupted,
}

/// One rendered frame of any unit.
struct Rendered {
    trace_ms: f64,
    gpu_ms: Option<f64>,
    /// GPU and OpenGL: the read-back's time, for a frame read back.
    readback_ms: Option<f64>,
    counters: Option<Counters>,
    passes: Option<u32>,
    /// GPU: the frame's GPU time by pass kind, where the context timed its passes.
    pass_times: Option<crate::gpu::PassTimes>,
    /// What the frame's pixels say, for a checked frame (see [`Checked`]).
    checked: Option<Checked>,
}

/// What a checked frame's pixels say.
struct Checked {
    work: u64,
    unfinished: Option<u64>,
    hits: u64,
    /// GPU: the frame's loop iterations per ray (its cost map, moved out of the frame),
    /// summarised by [`quantiles`] after the frame's wall time is taken.
    iterations: Option<Vec<u32>>,
}

/// The median, 99th percentile and largest of `v` (not empty; reordered).
fn quantiles(v: &mut [u32]) -> [u32; 3] {
    let mut at = |q: f64| {
        let k = ((v.len() - 1) as f64 * q).round() as usize;
        *v.select_nth_unstable(k).1
    };
    [at(0.5), at(0.99), at(1.0)]
}

/// Render one frame of the cell; `check`: read a GPU frame back and count what its pixels
/// say (a CPU frame is always in memory, and always counted).
fn render_one(
    ctx: &mut Ctx,
    (mesh, c, through): (&Mesh, Config, Through),
    cam: &crate::base::camera::RayGen,
    opts: &FrameOpts,
    check: bool,
) -> Result<Rendered> {
    match c {
        Config::Cpu(_) => {
            let caster = through
                .caster
                .ok_or_else(|| Error::other("CPU cell without a structure"))?;
            let (tris, pool, o) = (&mesh.tris, &ctx.pool, &opts.cpu);
            let f = crate::cpu::render_frame(caster, tris, cam, pool, o);
            Ok(Rendered {
                trace_ms: f.trace_ms,
                gpu_ms: None,
                readback_ms: None,
                counters: Some(f.counters),
                passes: None,
                pass_times: None,
                checked: Some(Checked {
                    work: f.frame.cost.iter().map(|&x| x as u64).sum(),
                    unfinished: None,
                    hits: f.frame.hits() as u64,
                    iterations: None,
                }),
            })
        }
        Config::Gpu(_) | Config::Raster => {
            let gpu = ctx
                .gpu
                .as_mut()
                .ok_or_else(|| Error::unavailable("no GL context"))?;
            let target = match (c, through.built) {
                (Config::Raster, _) => GpuTarget::Raster,
                (_, Some(b)) => GpuTarget::from(b),
                (_, None) => return Err(Error::other("GPU cell without a structure")),
            };
            let o = GpuOptions {
                read_back: check,
                ..opts.gpu.clone()
            };
            let f = gpu.render(mesh, target, cam, &o)?;
            let checked = f.read_back.then(|| Checked {
                work: f.frame.cost.iter().map(|&x| x as u64).sum(),
                unfinished: Some(f.unfinished),
                hits: f.frame.hits() as u64,
                iterations: (c != Config::Raster && !f.frame.cost.is_empty())
                    .then_some(f.frame.cost),
            });
            Ok(Rendered {
                trace_ms: f.wall_ms,
                gpu_ms: f.gpu_ms,
                readback_ms: f.read_back.then_some(f.readback_ms),
                counters: None,
                passes: Some(f.passes),
                pass_times: f.pass_times,
                checked,
            })
        }
    }
}

/// How the cell's frames are cast, from the run's settings; `pipeline`, a GPU cell's.
fn frame_opts(ctx: &Ctx, mesh: &Mesh, pipeline: Option<GpuPipeline>) -> FrameOpts {
    let s = &ctx.settings;
    FrameOpts {
        gpu: GpuOptions {
            max_tex_width: s.max_tex_width,
            iters_per_pass: s.iters_per_pass,
            max_passes: s.max_passes,
            resume: s.gpu_resume,
            intersect: ctx.params.intersect,
            scissor: s.skip,
            kd_traversal: ctx.kd_traversal,
            bvh_traversal: ctx.bvh_traversal,
            query_lag: s.query_lag,
            pipeline: pipeline.unwrap_or_default(),
            tiles: gpu_tiles(pipeline, s.gpu_tiles).unwrap_or(1),
            ..Default::default()
        },
        cpu: if s.skip {
            CpuOptions::skipping(mesh.bounds)
        } else {
            CpuOptions::faithful()
        },
    }
}

/// What the measured frames of a cell gave, before its figures are worked out.
struct Measured {
    frames: Vec<FrameRecord>,
    total: Counters,
    seconds: f64,
    traces: Vec<energy::Trace>,
}

/// One cell being run: its mesh, configuration, structure and size.
#[derive(Clone, Copy)]
struct Cell<'a> {
    mesh: &'a Mesh,
    c: Config,
    /// A GPU cell's pipeline.
    pipeline: Option<GpuPipeline>,
    through: Through<'a>,
    size: (u32, u32),
}

fn run_cell(
    ctx: &mut Ctx,
    cell: Cell,
    bar: &indicatif::ProgressBar,
    row: &mut Row,
) -> Result<CellEnd> {
    let Cell {
        mesh,
        c,
        pipeline,
        through,
        size: (w, h),
    } = cell;
    let opts = frame_opts(ctx, mesh, pipeline);
    // Warm-up: unmeasured frames from the first view.
    let cam0 = Camera::default_for(&mesh.bounds).raygen(w, h)?;
    for _ in 0..ctx.settings.warmup {
        // Read back as the checked frames are, so that the read-back path is warm too.
        render_one(ctx, (mesh, c, through), &cam0, &opts, true)?;
        if stopping(&ctx.stop) {
            return Ok(CellEnd::Interrupted);
        }
    }
    let mut m = match measure_frames(ctx, cell, bar, &opts)? {
        Some(m) => m,
        None => return Ok(CellEnd::Interrupted),
    };
    // The frame times first: cell_energy reads row.s_per_frame.
    cell_figures(row, mesh, c, through, &mut m);
    cell_energy(row, ctx, &m);
    let samples = sample_records(&m.traces);
    Ok(CellEnd::Done(m.frames, samples))
}

/// The measured frames, the camera turning 1 degree a frame, with the meters sampled on
/// their own thread; `None` when the run was interrupted.
fn measure_frames(
    ctx: &mut Ctx,
    cell: Cell,
    bar: &indicatif::ProgressBar,
    opts: &FrameOpts,
) -> Result<Option<Measured>> {
    let Cell {
        mesh,
        c,
        pipeline,
        through,
        size: (w, h),
    } = cell;
    let s = ctx.settings.clone();
    let base = Camera::default_for(&mesh.bounds);
    let sampler = (!ctx.meters.is_empty())
        .then(|| Sampler::start(std::mem::take(&mut ctx.meters), s.sample_hz));
    let t0 = Instant::now();
    let mut frames: Vec<FrameRecord> = Vec::new();
    let mut total = Counters::default();
    let mut interrupted = false;
    let mut failure = None;
    let mut last_msg = Instant::now();
    loop {
        let n = frames.len() as u64;
        let cam = match base.rotated(n as f64).raygen(w, h) {
            Ok(c) => c,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let f0 = Instant::now();
        let check = n % s.check_every.max(1) == 0;
        let r = match render_one(ctx, (mesh, c, through), &cam, opts, check) {
            Ok(r) => r,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let wall_ms = f0.elapsed().as_secs_f64() * 1e3;
        if let Some(k) = &r.counters {
            total.add(k);
        }
        frames.push(frame_record(n, wall_ms, w as u64 * h as u64, r));
        let done = frames.len() as u64;
        let el = t0.elapsed().as_secs_f64();
        if last_msg.elapsed() > Duration::from_millis(200) {
            bar.set_message(format!(
                "{} {} {}x{}: frame {done}, {:.1} fps",
                mesh.name,
                config_key(c, pipeline),
                w,
                h,
                done as f64 / el
            ));
            last_msg = Instant::now();
        }
        if stopping(&ctx.stop) {
            interrupted = true;
            break;
        }
        let by_frames = s.frames.is_some_and(|f| done >= f);
        let by_time = s.duration_s.is_some_and(|d| el >= d)
            && done >= s.min_frames
            && meters_resolved(ctx, el);
        if by_frames || by_time {
            break;
        }
    }
    let seconds = t0.elapsed().as_secs_f64();
    let traces = match sampler {
        Some(sm) => {
            let (meters, traces) = sm.stop();
            ctx.meters = meters;
            traces
        }
        None => Vec::new(),
    };
    if interrupted {
        return Ok(None);
    }
    if let Some(e) = failure {
        return Err(e);
    }
    Ok(Some(Measured {
        frames,
        total,
        seconds,
        traces,
    }))
}

/// The record of measured frame `n`, `wall_ms` around its render call, of `rays` rays;
/// its frame time and clock are settled for the whole cell by [`settle_frame_times`].
fn frame_record(n: u64, wall_ms: f64, rays: u64, r: Rendered) -> FrameRecord {
    let mut checked = r.checked;
    let q = checked
        .as_mut()
        .and_then(|k| k.iterations.as_mut())
        .map(|v| quantiles(v));
    let mut record = FrameRecord {
        frame: n,
        degrees: n as f64,
        wall_ms,
        trace_ms: r.trace_ms,
        gpu_ms: r.gpu_ms,
        frame_ms: None,
        frame_clock: None,
        checked: checked.is_some(),
        readback_ms: r.readback_ms,
        rays,
        nodes: r.counters.map(|k| k.nodes),
        tri_tests: r.counters.map(|k| k.tri_tests),
        work: checked.as_ref().map(|k| k.work),
        passes: r.passes,
        unfinished: checked.as_ref().and_then(|k| k.unfinished),
        hits: checked.as_ref().map(|k| k.hits),
        work_p50: q.map(|q| q[0]),
        work_p99: q.map(|q| q[1]),
        work_max: q.map(|q| q[2]),
        ..FrameRecord::default()
    };
    record.set_pass_times(r.pass_times);
    record
}

/// Each frame's time, on one clock for the whole cell, and that clock (`None` on the
/// CPU): a CPU frame's is its trace time (`render_frame`'s own clock, around the cast, its
/// buffers allocated before it starts); a GPU or OpenGL frame's is the GPU timer's where it
/// timed every frame of the cell, else the `glFinish`-ended wall time of the passes.
/// Neither counts the read-back.
fn settle_frame_times(c: Config, frames: &mut [FrameRecord]) -> Option<FrameClockKind> {
    let clock = match c {
        Config::Cpu(_) => None,
        _ if frames.iter().all(|f| f.gpu_ms.is_some()) => Some(FrameClockKind::GpuTimer),
        _ => Some(FrameClockKind::Finish),
    };
    for f in frames.iter_mut() {
        f.frame_clock = clock;
        f.frame_ms = Some(match clock {
            Some(FrameClockKind::GpuTimer) => f.gpu_ms.unwrap_or(f.trace_ms),
            _ => f.trace_ms,
        });
    }
    clock
}

/// The mean GPU time by pass kind of `frames`, where every one was timed.
fn mean_pass_times(frames: &[FrameRecord]) -> Option<crate::gpu::PassTimes> {
    let times: Vec<crate::gpu::PassTimes> = frames
        .iter()
        .map(FrameRecord::pass_times)
        .collect::<Option<_>>()?;
    let n = times.len() as f64;
    (n > 0.0).then(|| {
        let mut mean = crate::gpu::PassTimes::default();
        for t in &times {
            for k in crate::gpu::PassKind::ALL {
                mean.add(k, t.get(k) / n);
            }
        }
        mean
    })
}

/// The cell's time figures from its frames' own times (see [`settle_frame_times`]);
/// `seconds` stays the cell's wall time.
fn cell_times(row: &mut Row, c: Config, frames: &mut [FrameRecord], seconds: f64) {
    row.frame_clock = settle_frame_times(c, frames);
    row.set_pass_times(mean_pass_times(frames));
    let ms: Vec<f64> = frames.iter().filter_map(|f| f.frame_ms).collect();
    let spf = ms.iter().sum::<f64>() * 1e-3 / ms.len().max(1) as f64;
    row.frames = frames.len() as u64;
    row.seconds = Some(seconds);
    row.s_per_frame = Some(spf);
    row.fps = Some(1.0 / spf);
    row.mrays_per_s = Some(row.pixels as f64 / spf / 1e6);
    row.frame_ms_min = ms.iter().copied().reduce(f64::min);
    row.frame_ms_max = ms.iter().copied().reduce(f64::max);
    let rb: Vec<f64> = frames.iter().filter_map(|f| f.readback_ms).collect();
    row.readback_ms = (!rb.is_empty()).then(|| rb.iter().sum::<f64>() / rb.len() as f64);
}

/// The cell's time and work figures: times over every measured frame, what the pixels say
/// over the checked ones.
fn cell_figures(row: &mut Row, mesh: &Mesh, c: Config, through: Through, m: &mut Measured) {
    cell_times(row, c, &mut m.frames, m.seconds);
    let (frames, total) = (&m.frames, m.total);
    let nf = frames.len() as u64;
    let pixels = row.pixels;
    let rays = (nf * pixels) as f64;
    let checked: Vec<&FrameRecord> = frames.iter().filter(|f| f.checked).collect();
    let nc = checked.len() as u64;
    row.checked_frames = Some(nc);
    let hits: u64 = checked.iter().filter_map(|f| f.hits).sum();
    row.hits_per_frame = Some(hits as f64 / nc.max(1) as f64);
    let work: u64 = checked.iter().filter_map(|f| f.work).sum();
    match c {
        Config::Cpu(kind) => {
            row.nodes_per_ray = Some(total.nodes as f64 / rays);
            row.tri_tests_per_ray = Some(total.tri_tests as f64 / rays);
            let bytes = through.built.map(|b| b.accel().stats().bytes).unwrap_or(0)
                + mesh.tris.len() * std::mem::size_of::<crate::base::geom::Triangle>();
            row.model_joules_per_frame = Some(model::joules(kind, &total, bytes) / nf as f64);
        }
        Config::Gpu(_) | Config::Raster => {
            row.iterations_per_ray = Some(work as f64 / (nc.max(1) * pixels) as f64);
            let passes: Vec<u32> = frames.iter().filter_map(|f| f.passes).collect();
            row.passes_mean =
                Some(passes.iter().map(|&p| p as f64).sum::<f64>() / passes.len().max(1) as f64);
            row.passes_max = passes.iter().copied().max();
            let most =
                |q: fn(&FrameRecord) -> Option<u32>| checked.iter().filter_map(|f| q(f)).max();
            row.iterations_p50 = most(|f| f.work_p50);
            row.iterations_p99 = most(|f| f.work_p99);
            row.iterations_max = most(|f| f.work_max);
            row.unfinished = Some(checked.iter().filter_map(|f| f.unfinished).sum());
            row.unfinished_frames = Some(
                checked
                    .iter()
                    .filter(|f| f.unfinished.unwrap_or(0) > 0)
                    .count() as u64,
            );
        }
    }
}

/// The cell's energy, from the meters' traces over the whole cell: each domain apart, and
/// the figure of the domains that cover its unit ([`domain::cell_energy`]); joules per
/// frame are the figure's mean power times `s_per_frame`.
fn cell_energy(row: &mut Row, ctx: &Ctx, m: &Measured) {
    if m.traces.is_empty() {
        row.energy = Energy::Unavailable(ctx.why_no_meter.clone());
        return;
    }
    let span = Span {
        frames: m.frames.len() as u64,
        seconds: m.seconds,
    };
    let e = domain::cell_energy(&m.traces, unit_domain(ctx, row.config), span);
    let joules = |d: Domain| e.of(d).map(|x| x.joules);
    row.joules_cpu_package = joules(Domain::CpuPackage);
    row.joules_gpu_board = joules(Domain::GpuBoard);
    row.joules_machine = joules(Domain::Machine);
    match e.figure {
        Ok((covers, fig)) => {
            let jpf = row.s_per_frame.map(|s| fig.watts() * s);
            row.energy = Energy::Measured;
            row.energy_domain = Some(covers);
            row.joules = Some(fig.joules);
            row.watts = Some(fig.watts());
            row.joules_per_frame = jpf;
            row.joules_per_pixel = jpf.map(|j| j / row.pixels as f64);
            row.energy_samples = Some(fig.samples as u64);
        }
        Err(Missing::NotMetered(why)) => row.energy = Energy::NotMeasured(why),
        Err(Missing::Unavailable(why)) => row.energy = Energy::Unavailable(why),
    }
}

fn sample_records(traces: &[energy::Trace]) -> Vec<SampleRecord> {
    let mut v = Vec::new();
    for t in traces {
        for (s, r) in &t.readings {
            let (kind, value, error) = match r {
                Ok(Sample::Joules(j)) => ("joules", Some(*j), String::new()),
                Ok(Sample::Watts(w)) => ("watts", Some(*w), String::new()),
                Err(e) => ("error", None, e.clone()),
            };
            v.push(SampleRecord {
                seconds: *s,
                meter: t.meter.clone(),
                kind: kind.into(),
                value,
                error,
            });
        }
    }
    v
}

/// Sample the meters with nothing running for `idle_s` seconds.
fn measure_idle(ctx: &mut Ctx, when: &str) -> Idle {
    let started = results::now();
    let sampler = Sampler::start(std::mem::take(&mut ctx.meters), ctx.settings.sample_hz);
    let t0 = Instant::now();
    let want = Duration::from_secs_f64(ctx.settings.idle_s);
    let _ = writeln!(
        std::io::stderr(),
        "idle baseline ({when}): {:.0} s with nothing running",
        ctx.settings.idle_s
    );
    while t0.elapsed() < want && !stopping(&ctx.stop) {
        std::thread::sleep(Duration::from_millis(50).min(want.saturating_sub(t0.elapsed())));
    }
    let (meters, traces) = sampler.stop();
    ctx.meters = meters;
    let seconds = t0.elapsed().as_secs_f64();
    match energy::total(&traces) {
        Ok(e) => Idle {
            when: when.into(),
            started,
            seconds,
            watts: Some(e.watts()),
            reason: None,
        },
        Err(r) => Idle {
            when: when.into(),
            started,
            seconds,
            watts: None,
            reason: Some(r),
        },
    }
}

/// The thesis' sizes, for callers that build settings by hand.
pub fn thesis_sizes() -> Vec<Size> {
    THESIS_SIZES.map(Size::square).to_vec()
}

#[cfg(test)]
mod tests {

    #[test]
    fn quantiles_are_the_median_the_99th_percentile_and_the_largest() {
        assert_eq!(super::quantiles(&mut [5, 1, 3, 2, 4]), [3, 5, 5]);
        let mut v: Vec<u32> = (1..=100).rev().collect();
        assert_eq!(super::quantiles(&mut v), [51, 99, 100]);
        assert_eq!(super::quantiles(&mut [7]), [7, 7, 7]);
    }

    use super::*;

    /// A GPU frame record: `gpu_ms` from the timer (or none), `trace_ms` from `glFinish`,
    /// read back (checked, with `hits`) or not.
    fn gpu_frame(n: u64, trace_ms: f64, gpu_ms: Option<f64>, hits: Option<u64>) -> FrameRecord {
        FrameRecord {
            frame: n,
            wall_ms: trace_ms + 50.0,
            trace_ms,
            gpu_ms,
            checked: hits.is_some(),
            readback_ms: hits.map(|_| 40.0 + n as f64),
            hits,
            work: hits.map(|h| 10 * h),
            unfinished: hits.map(|_| 0),
            passes: Some(1),
            rays: 100,
            ..FrameRecord::default()
        }
    }

    fn measured(frames: Vec<FrameRecord>, seconds: f64) -> Measured {
        Measured {
            frames,
            total: Counters::default(),
            seconds,
            traces: Vec::new(),
        }
    }

    #[test]
    fn frame_times_leave_the_read_back_and_the_cell_s_wall_time_out() {
        let mesh = crate::scene::resolve("triangle").unwrap();
        let through = Through {
            built: None,
            caster: None,
        };
        let c = Config::Gpu(Kind::Bvh);
        let mut row = Row {
            pixels: 100,
            ..Row::new(c)
        };
        // The GPU timer timed every frame: its times, whatever the wall clocks say.
        let frames = vec![
            gpu_frame(0, 12.0, Some(10.0), Some(30)),
            gpu_frame(1, 13.0, Some(20.0), None),
            gpu_frame(2, 14.0, Some(30.0), Some(50)),
            gpu_frame(3, 15.0, Some(40.0), None),
        ];
        let mut m = measured(frames, 9.0);
        cell_figures(&mut row, &mesh, c, through, &mut m);
        assert_eq!(row.frame_clock, Some(FrameClockKind::GpuTimer));
        assert_eq!(row.seconds, Some(9.0), "the cell's wall time, as it was");
        assert!((row.s_per_frame.unwrap() - 0.025).abs() < 1e-15);
        assert!((row.fps.unwrap() - 40.0).abs() < 1e-9);
        assert!((row.mrays_per_s.unwrap() - 100.0 / 0.025 / 1e6).abs() < 1e-12);
        assert_eq!(
            (row.frame_ms_min, row.frame_ms_max),
            (Some(10.0), Some(40.0))
        );
        let ms: Vec<Option<f64>> = m.frames.iter().map(|f| f.frame_ms).collect();
        assert_eq!(ms, [Some(10.0), Some(20.0), Some(30.0), Some(40.0)]);
        // What the pixels say, over the checked frames 0 and 2 only.
        assert_eq!(row.checked_frames, Some(2));
        assert_eq!(row.readback_ms, Some(41.0));
        assert_eq!(row.hits_per_frame, Some(40.0));
        assert_eq!(row.iterations_per_ray, Some(800.0 / 200.0));
        assert_eq!((row.unfinished, row.unfinished_frames), (Some(0), Some(0)));
        assert_eq!(row.passes_mean, Some(1.0), "passes of every frame");

        // One frame without a timer's answer: the whole cell on glFinish's clock.
        let mut frames = vec![
            gpu_frame(0, 12.0, Some(10.0), Some(30)),
            gpu_frame(1, 14.0, None, None),
        ];
        assert_eq!(
            settle_frame_times(c, &mut frames),
            Some(FrameClockKind::Finish)
        );
        let ms: Vec<Option<f64>> = frames.iter().map(|f| f.frame_ms).collect();
        assert_eq!(ms, [Some(12.0), Some(14.0)]);
        assert!(frames
            .iter()
            .all(|f| f.frame_clock == Some(FrameClockKind::Finish)));

        // The CPU: the trace time, no GPU clock.
        let cpu = Config::Cpu(Kind::Bvh);
        let mut frames = vec![FrameRecord {
            trace_ms: 5.0,
            wall_ms: 9.0,
            checked: true,
            ..FrameRecord::default()
        }];
        assert_eq!(settle_frame_times(cpu, &mut frames), None);
        assert_eq!(
            (frames[0].frame_ms, frames[0].frame_clock),
            (Some(5.0), None)
        );
    }

    #[test]
    fn the_checked_settings_name_bench_options() {
        let cmd = <Defaults as clap::CommandFactory>::command();
        let ids: Vec<&str> = cmd.get_arguments().map(|a| a.get_id().as_str()).collect();
        let checked = SAVED_VALUES.iter().map(|v| v.0);
        for id in checked.chain(SAVED_FLAGS.iter().map(|f| f.0)) {
            assert!(ids.contains(&id), "{id} is not an option of bench");
        }
    }

    #[test]
    fn resume_options_must_agree_with_the_saved_settings() {
        let run = BenchArgs {
            scenes: "triangle".into(),
            sizes: vec![Size::square(16), Size::square(32)],
            frames: Some(1),
            ..BenchArgs::default()
        };
        let saved = settings_from(&run, "bench").unwrap();
        let dir = Path::new("RUN");
        let given = |ids: &[&str]| ids.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
        // Not given: fine, whatever the defaults say.
        let resume = BenchArgs::default();
        check_resume_options(&resume, Some(&given(&[])), &saved, dir).unwrap();
        // Given equal (in another order): fine.
        let same = BenchArgs {
            sizes: vec![Size::square(32), Size::square(16)],
            frames: Some(1),
            ..BenchArgs::default()
        };
        check_resume_options(&same, Some(&given(&["sizes", "frames"])), &saved, dir).unwrap();
        // Given and different: each named with the saved value, on one line.
        let other = BenchArgs {
            frames: Some(2),
            skip: true,
            ..same.clone()
        };
        let e = check_resume_options(&other, Some(&given(&["frames", "skip"])), &saved, dir)
            .unwrap_err();
        let msg = e.to_string();
        assert_eq!(e.exit_code(), 2);
        assert!(msg.contains("--frames 2 (saved: 1)"), "{msg}");
        assert!(msg.contains("--skip (saved: not given)"), "{msg}");
        assert!(!msg.contains("--sizes") && !msg.contains('\n'), "{msg}");
        // A caller whose arguments are not the user's: nothing checked.
        check_resume_options(&other, None, &saved, dir).unwrap();
    }
}
