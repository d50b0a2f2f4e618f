//! The run directory and what is written in it.
//!
//! ```text
//! RUN/settings.json        what was asked for (a resumed run reads it back)
//! RUN/machine.json         one entry per session (the first run and each resume): CPU,
//!                          cores, kernel, GL vendor/renderer/version, meters, commit
//! RUN/lock                 while a process writes the run: its pid, host and start
//!                          ([`super::lock`])
//! RUN/idle.json            the idle baselines (thesis Figure 5-6), before and after
//! RUN/cells/ID.json        one cell that ran to its end (its row of results.csv): ok,
//!                          skipped or failed with the reason; written last, so its
//!                          presence means the cell's files are complete
//! RUN/cells/ID.json.damaged  a cell file that could not be read, set aside by `bench`
//! RUN/frames/ID.csv        the cell's per-frame records
//! RUN/samples/ID.csv       the meters' raw readings during the cell
//! RUN/results.csv          one row per cell, rebuilt from cells/ after each cell
//! RUN/figures/, RUN/table7-1.csv, RUN/report.md   from `wattcast figures RUN`
//! ```
//!
//! Every file is written to a temporary name and renamed into place, so an interrupted run
//! leaves whole files or none; a cell is either written (its JSON exists) or run again. A
//! cell file damaged all the same (a full disk, a copy cut short) is skipped with a warning
//! by every reader, and set aside by `bench`, which runs its cell again. A run written
//! before sessions were kept has one machine object in machine.json: it reads as the first
//! session.

use super::{Config, Unit};
use crate::accel::{Kind, Method};
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::cpu::Traversal;
use crate::energy::{Covers, MeterStatus};
use crate::gpu::{FrameClockKind, GpuPipeline};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// One cell of the matrix: a row of `results.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub scene: String,
    pub triangles: u64,
    /// `cpu-grid`, `gpu-bvh`, `opengl`.
    pub config: Config,
    /// `cpu`, `gpu`, `opengl`.
    pub unit: Unit,
    /// `naive`, `grid`, `kd`, `bvh`, or `raster` (OpenGL: no structure).
    #[serde(with = "structure_name")]
    pub structure: Option<Kind>,
    pub width: u32,
    pub height: u32,
    pub pixels: u64,
    pub status: Status,
    /// Why a cell was skipped or failed; empty when ok.
    pub reason: String,
    /// Measured frames (warm-up excluded).
    pub frames: u64,
    pub warmup: u64,
    /// Wall time of the measured frames, first start to last end (read-backs, the
    /// figures' bookkeeping and the camera's turns included).
    pub seconds: Option<f64>,
    /// The mean of the measured frames' own times ([`FrameRecord::frame_ms`]), read-back
    /// excluded; `fps` and `mrays_per_s` are its inverse, and the pixels over it.
    pub s_per_frame: Option<f64>,
    pub fps: Option<f64>,
    pub mrays_per_s: Option<f64>,
    /// The shortest and longest frame time ([`FrameRecord::frame_ms`]).
    pub frame_ms_min: Option<f64>,
    pub frame_ms_max: Option<f64>,
    /// GPU and OpenGL: the clock of the frame times (`gpu-timer` or `finish`, see
    /// [`FrameClockKind`]); empty on the CPU, whose frame time is its trace time.
    #[serde(default)]
    pub frame_clock: Option<FrameClockKind>,
    /// GPU and OpenGL: the mean read-back time of the checked frames, not counted in the
    /// frame times ([`FrameRecord::readback_ms`]).
    #[serde(default)]
    pub readback_ms: Option<f64>,
    /// The frames checked (`--check-every`): read back and counted in `hits_per_frame`,
    /// `iterations_per_ray`, the iteration quantiles and `unfinished` (CPU: every frame).
    #[serde(default)]
    pub checked_frames: Option<u64>,
    /// Structure build time (not in the frame figures); CPU packet cells add the time of
    /// the packet layout over the structure.
    pub build_ms: Option<f64>,
    /// CPU: nodes (or voxels) visited per ray.
    pub nodes_per_ray: Option<f64>,
    /// CPU: ray-triangle tests per ray.
    pub tri_tests_per_ray: Option<f64>,
    /// GPU: shader loop iterations per ray summed over passes (OpenGL: fragments per pixel).
    pub iterations_per_ray: Option<f64>,
    /// GPU: traversal passes per frame.
    pub passes_mean: Option<f64>,
    pub passes_max: Option<u32>,
    /// GPU: rays left unfinished, summed over the checked frames, and checked frames with
    /// any.
    pub unfinished: Option<u64>,
    pub unfinished_frames: Option<u64>,
    /// Hits per checked frame.
    pub hits_per_frame: Option<f64>,
    /// The meters read, `rapl+nvml`, or `none` (the energy meters' own names, joined;
    /// `nvml (shared: MIG)` where a board is shared).
    pub meter: String,
    pub energy: Energy,
    /// What `joules`, `joules_per_frame`, `watts` and `joules_per_pixel` cover
    /// ([`crate::energy::domain`]): `total` (CPU package + GPU board), `machine` (a
    /// battery), or the cell's own unit's domain alone (`cpu-package`, `gpu-board`).
    #[serde(default)]
    pub energy_domain: Option<Covers>,
    /// The energy of the measured frames (the meters' integral over the cell).
    pub joules: Option<f64>,
    /// The mean power times `s_per_frame`.
    pub joules_per_frame: Option<f64>,
    /// Mean power over the measured frames.
    pub watts: Option<f64>,
    pub joules_per_pixel: Option<f64>,
    /// Meter readings the energy was drawn from.
    pub energy_samples: Option<u64>,
    /// Each domain's energy over the cell apart, where it was metered and measured: the CPU
    /// package (RAPL), the GPU board (NVML), the whole machine (a battery).
    #[serde(default)]
    pub joules_cpu_package: Option<f64>,
    #[serde(default)]
    pub joules_gpu_board: Option<f64>,
    #[serde(default)]
    pub joules_machine: Option<f64>,
    /// The mean idle baseline of the run (filled in results.csv from idle.json).
    pub idle_watts: Option<f64>,
    /// Joules per frame less the idle power over the frame's time.
    pub net_joules_per_frame: Option<f64>,
    /// A modelled energy per frame ([`crate::energy::model`]), CPU cells only: a model,
    /// never a measurement.
    pub model_joules_per_frame: Option<f64>,
    /// What ran the cell: the GL renderer (GPU, OpenGL) or the CPU model and threads.
    pub renderer: String,
    pub threads: Option<u64>,
    /// GPU: whether rays resumed in further passes (false: `--no-resume`, the thesis).
    pub gpu_resume: Option<bool>,
    /// The structure's build (`--build`): `faithful` or `sah` (bvh and kd; the grid and
    /// the naive caster have the faithful build only); empty for OpenGL.
    #[serde(default)]
    pub build: String,
    /// CPU: the traversal that ran (`--cpu-traversal`): `scalar`, `packet`, `tile`,
    /// `wide`, `first-hit` (each path's own description, saying its lanes), or
    /// `scalar (why)` where the one asked for could not run; empty on the GPU.
    #[serde(default)]
    pub cpu_traversal: String,
    /// GPU: the traversal that ran (`--gpu-traversal`): `restart` or `short-stack` (kd),
    /// `escape` or `ordered` (bvh), `thesis` (grid, naive); empty on the CPU and OpenGL.
    #[serde(default)]
    pub gpu_traversal: String,
    /// GPU: the pipeline that cast the cell (`--gpu-pipeline`): `fragment` (the thesis') or
    /// `compute`; empty on the CPU and OpenGL. A GPU cell of a run written before it was
    /// recorded reads as `fragment` ([`Row::pipeline`]).
    #[serde(default)]
    pub gpu_pipeline: Option<GpuPipeline>,
    /// GPU, fragment pipeline: the quad's tiles per side (`--gpu-tiles`; 1, the thesis' one
    /// quad, in runs written before it was recorded); empty on the CPU, OpenGL and the
    /// compute pipeline.
    #[serde(default)]
    pub gpu_tiles: Option<u32>,
    /// Whether rays outside the scene's screen rectangle were skipped (`--skip`: the CPU
    /// casts none there, the GPU scissors its passes to it); empty for OpenGL.
    #[serde(default)]
    pub skip: Option<bool>,
    /// GPU: loop iterations per ray (summed over passes), the largest over the checked
    /// frames of
    /// each frame's median, 99th percentile and maximum: the loop limit one pass needs.
    #[serde(default)]
    pub iterations_p50: Option<u32>,
    #[serde(default)]
    pub iterations_p99: Option<u32>,
    #[serde(default)]
    pub iterations_max: Option<u32>,
    /// GPU: a frame's GPU time by pass kind ([`crate::gpu::PassTimes`]), the mean over the
    /// measured frames, where the context timed every one's passes: ray generation, the
    /// traversal passes (or the compute dispatch), the finished-ray marks, shading.
    #[serde(default)]
    pub pass_raygen_ms: Option<f64>,
    #[serde(default)]
    pub pass_trace_ms: Option<f64>,
    #[serde(default)]
    pub pass_mark_ms: Option<f64>,
    #[serde(default)]
    pub pass_shade_ms: Option<f64>,
    /// UTC start of the cell.
    pub started: String,
}

impl Row {
    /// An empty row of `config` (its unit and structure follow from it): a cell about to
    /// run, or a test's row to fill in.
    pub fn new(config: Config) -> Row {
        Row {
            scene: String::new(),
            triangles: 0,
            config,
            unit: config.unit(),
            structure: config.kind(),
            width: 0,
            height: 0,
            pixels: 0,
            status: Status::Ok,
            reason: String::new(),
            frames: 0,
            warmup: 0,
            seconds: None,
            s_per_frame: None,
            fps: None,
            mrays_per_s: None,
            frame_ms_min: None,
            frame_ms_max: None,
            frame_clock: None,
            readback_ms: None,
            checked_frames: None,
            build_ms: None,
            nodes_per_ray: None,
            tri_tests_per_ray: None,
            iterations_per_ray: None,
            passes_mean: None,
            passes_max: None,
            unfinished: None,
            unfinished_frames: None,
            hits_per_frame: None,
            meter: String::new(),
            energy: Energy::Pending,
            energy_domain: None,
            joules: None,
            joules_per_frame: None,
            watts: None,
            joules_per_pixel: None,
            energy_samples: None,
            joules_cpu_package: None,
            joules_gpu_board: None,
            joules_machine: None,
            idle_watts: None,
            net_joules_per_frame: None,
            model_joules_per_frame: None,
            renderer: String::new(),
            threads: None,
            gpu_resume: None,
            build: String::new(),
            cpu_traversal: String::new(),
            gpu_traversal: String::new(),
            gpu_pipeline: None,
            gpu_tiles: None,
            skip: None,
            iterations_p50: None,
            iterations_p99: None,
            iterations_max: None,
            pass_raygen_ms: None,
            pass_trace_ms: None,
            pass_mark_ms: None,
            pass_shade_ms: None,
            started: String::new(),
        }
    }
    pub fn id(&self) -> String {
        let config = config_key(self.config, self.pipeline());
        cell_id(&self.scene, &config, self.width, self.height)
    }
    /// A frame's mean GPU time by pass kind, where it was timed.
    pub fn pass_times(&self) -> Option<crate::gpu::PassTimes> {
        pass_times_of([
            self.pass_raygen_ms,
            self.pass_trace_ms,
            self.pass_mark_ms,
            self.pass_shade_ms,
        ])
    }
    /// Record `t` as a frame's mean GPU time by pass kind.
    pub fn set_pass_times(&mut self, t: Option<crate::gpu::PassTimes>) {
        [
            self.pass_raygen_ms,
            self.pass_trace_ms,
            self.pass_mark_ms,
            self.pass_shade_ms,
        ] = pass_columns(t);
    }
    /// The GPU pipeline of a GPU cell (`fragment` where a row written before the pipeline
    /// was recorded does not say); `None` on the CPU and OpenGL.
    pub fn pipeline(&self) -> Option<GpuPipeline> {
        match self.config {
            Config::Gpu(_) => Some(self.gpu_pipeline.unwrap_or_default()),
            _ => None,
        }
    }
    /// A row read from a run written before the GPU pipeline and tiles were recorded: a GPU
    /// cell's are the thesis' (`fragment`, one quad).
    fn settle_old(mut self) -> Row {
        if matches!(self.config, Config::Gpu(_)) && self.gpu_pipeline.is_none() {
            self.gpu_pipeline = Some(GpuPipeline::Fragment);
            self.gpu_tiles = self.gpu_tiles.or(Some(1));
        }
        self
    }
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
    pub fn ok(&self) -> bool {
        self.status == Status::Ok
    }
    /// Measured, with every ray finished (a GPU cell cut off by `--no-resume` or
    /// `--max-passes` did not fully render its frames).
    pub fn complete(&self) -> bool {
        self.ok() && self.unfinished.unwrap_or(0) == 0
    }
}

/// Whether a cell ran: `ok`, `skipped` or `failed` in `results.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Ok,
    Skipped,
    Failed,
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Status::Ok => "ok",
            Status::Skipped => "skipped",
            Status::Failed => "failed",
        })
    }
}

/// Whether a cell's energy was measured, and why not: `measured`, `unavailable: why` (the
/// meters gave nothing) or `not measured: why` (the cell did not run, or no meter reads
/// its unit) in `results.csv`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Energy {
    /// Not settled yet: a row being filled in (empty in CSV; bench settles it before a
    /// cell is written).
    Pending,
    Measured,
    /// The meters gave no energy for the cell.
    Unavailable(String),
    /// The cell ran no measured frames (`cell skipped`, `cell failed`), or no meter read
    /// the domain of its unit (`only the GPU board is metered`).
    NotMeasured(String),
}

impl Energy {
    /// Why there is no energy: the reason of [`Energy::Unavailable`], else the whole text.
    pub fn why(&self) -> String {
        match self {
            Energy::Unavailable(why) => why.clone(),
            e => e.to_string(),
        }
    }
}

impl fmt::Display for Energy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Energy::Pending => Ok(()),
            Energy::Measured => f.write_str("measured"),
            Energy::Unavailable(why) => write!(f, "unavailable: {why}"),
            Energy::NotMeasured(why) => write!(f, "not measured: {why}"),
        }
    }
}

impl FromStr for Energy {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Energy, String> {
        if let Some(why) = s.strip_prefix("unavailable: ") {
            return Ok(Energy::Unavailable(why.into()));
        }
        if let Some(why) = s.strip_prefix("not measured: ") {
            return Ok(Energy::NotMeasured(why.into()));
        }
        match s {
            "" => Ok(Energy::Pending),
            "measured" => Ok(Energy::Measured),
            _ => Err(format!(
                "unknown energy '{s}' (measured, unavailable: why, not measured: why)"
            )),
        }
    }
}

impl Serialize for Energy {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Energy {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Energy, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// [`Row::structure`] as `results.csv` names it: the structure, or `raster` for none.
mod structure_name {
    use crate::accel::Kind;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(k: &Option<Kind>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(k.map_or("raster", Kind::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Kind>, D::Error> {
        match String::deserialize(d)?.as_str() {
            "raster" => Ok(None),
            s => <Kind as clap::ValueEnum>::from_str(s, false)
                .map(Some)
                .map_err(serde::de::Error::custom),
        }
    }
}

/// A cell's configuration as its id names it: the configuration (`gpu-bvh`), with the
/// GPU pipeline after it where it is not the thesis' (`gpu-bvh-compute`), so that the
/// cells of a run of both pipelines differ and a fragment cell keeps the id it had before
/// pipelines were recorded.
pub fn config_key(config: Config, pipeline: Option<GpuPipeline>) -> String {
    match pipeline {
        Some(GpuPipeline::Compute) => format!("{}-{}", config.name(), GpuPipeline::Compute.name()),
        _ => config.name(),
    }
}

/// The cell's file name: `bunny_gpu-bvh_512x512`.
pub fn cell_id(scene: &str, config: &str, w: u32, h: u32) -> String {
    let clean: String = scene
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect();
    format!("{clean}_{config}_{w}x{h}")
}

/// One measured frame. Fields read from the frame's pixels exist only for the frames
/// checked (`--check-every`: read back, on the GPU); they are empty for the others.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    /// The measured frame's number, from 0, and the camera's turn for it (1 degree a
    /// frame, warm-up frames included).
    pub frame: u64,
    pub degrees: f64,
    /// Wall time around the unit's render call (buffers and read-back included).
    pub wall_ms: f64,
    /// CPU: the trace time; GPU: first pass to glFinish.
    pub trace_ms: f64,
    /// GPU: the GPU timer's time of the passes, where it gave one.
    pub gpu_ms: Option<f64>,
    /// The frame's time, what the cell's `s_per_frame` averages: CPU, the trace time
    /// (`render_frame`'s, its buffers allocated before); GPU and OpenGL, the time on the
    /// cell's [`FrameRecord::frame_clock`]. Empty in runs written before it was recorded.
    #[serde(default)]
    pub frame_ms: Option<f64>,
    /// GPU and OpenGL: the clock of `frame_ms`, one for the whole cell: the GPU timer where
    /// it timed every frame, else `glFinish`.
    #[serde(default)]
    pub frame_clock: Option<FrameClockKind>,
    /// Whether the frame was checked: read back (GPU) and counted in the cell's hits, work,
    /// iteration quantiles and unfinished rays. CPU frames always are. Runs written before
    /// it was recorded read back every frame.
    #[serde(default = "checked_by_default")]
    pub checked: bool,
    /// GPU and OpenGL, checked frames: the read-back's wall time, outside `frame_ms`.
    #[serde(default)]
    pub readback_ms: Option<f64>,
    pub rays: u64,
    /// CPU counters.
    pub nodes: Option<u64>,
    pub tri_tests: Option<u64>,
    /// Checked frames: per-pixel work summed (CPU nodes + tests, GPU loop iterations,
    /// OpenGL fragments).
    pub work: Option<u64>,
    pub passes: Option<u32>,
    /// GPU and OpenGL, checked frames: rays left active.
    pub unfinished: Option<u64>,
    /// Checked frames: pixels that hit.
    pub hits: Option<u64>,
    /// GPU, checked frames: the median, 99th percentile and largest per-pixel work of the
    /// frame (loop iterations per ray, summed over passes).
    #[serde(default)]
    pub work_p50: Option<u32>,
    #[serde(default)]
    pub work_p99: Option<u32>,
    #[serde(default)]
    pub work_max: Option<u32>,
    /// GPU: the frame's GPU time by pass kind ([`crate::gpu::PassTimes`]), from timer
    /// queries around each pass, where the context gave them: ray generation, traversal
    /// passes (or the compute dispatch), the finished-ray marks, shading.
    #[serde(default)]
    pub pass_raygen_ms: Option<f64>,
    #[serde(default)]
    pub pass_trace_ms: Option<f64>,
    #[serde(default)]
    pub pass_mark_ms: Option<f64>,
    #[serde(default)]
    pub pass_shade_ms: Option<f64>,
}

/// The four `pass_*_ms` columns (ray generation, traversal, mark, shade) as pass times:
/// `None` unless all four are there.
fn pass_times_of([raygen, trace, mark, shade]: [Option<f64>; 4]) -> Option<crate::gpu::PassTimes> {
    Some(crate::gpu::PassTimes {
        raygen_ms: raygen?,
        trace_ms: trace?,
        mark_ms: mark?,
        shade_ms: shade?,
    })
}

/// Pass times as the four `pass_*_ms` columns, in [`pass_times_of`]'s order.
fn pass_columns(t: Option<crate::gpu::PassTimes>) -> [Option<f64>; 4] {
    [
        t.map(|t| t.raygen_ms),
        t.map(|t| t.trace_ms),
        t.map(|t| t.mark_ms),
        t.map(|t| t.shade_ms),
    ]
}

impl FrameRecord {
    /// The frame's GPU time by pass kind, where it was timed.
    pub fn pass_times(&self) -> Option<crate::gpu::PassTimes> {
        pass_times_of([
            self.pass_raygen_ms,
            self.pass_trace_ms,
            self.pass_mark_ms,
            self.pass_shade_ms,
        ])
    }

    /// Record `t` as the frame's GPU time by pass kind.
    pub fn set_pass_times(&mut self, t: Option<crate::gpu::PassTimes>) {
        [
            self.pass_raygen_ms,
            self.pass_trace_ms,
            self.pass_mark_ms,
            self.pass_shade_ms,
        ] = pass_columns(t);
    }
}

/// [`FrameRecord::checked`] of a run that does not say: every frame was read back.
fn checked_by_default() -> bool {
    true
}

/// One raw meter reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    pub seconds: f64,
    pub meter: String,
    /// `joules` (cumulative) or `watts`.
    pub kind: String,
    pub value: Option<f64>,
    pub error: String,
}

/// What was asked for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// What made the run: `bench`, `reproduce`, `reproduce --quick`.
    pub label: String,
    pub scenes: Vec<String>,
    pub configs: Vec<Config>,
    pub sizes: Vec<[u32; 2]>,
    pub duration_s: Option<f64>,
    pub frames: Option<u64>,
    pub min_frames: u64,
    pub warmup: u64,
    pub meter: String,
    pub sample_hz: f64,
    pub idle_s: f64,
    pub subtract_idle: bool,
    pub threads: Option<usize>,
    pub gpu_resume: bool,
    pub iters_per_pass: u32,
    pub max_passes: u32,
    pub max_tex_width: u32,
    pub grid_density: f32,
    pub kd_leaf_size: usize,
    pub kd_max_depth: Option<usize>,
    /// Naive cells run only where triangles x pixels is at most this.
    pub naive_budget: u64,
    pub figures: bool,
    pub created: String,
    /// `--build`: `faithful` (the thesis') or `sah` (bvh and kd). Runs written before the
    /// option existed read as `faithful`.
    #[serde(default)]
    pub build: Method,
    /// `--sah-leaf-size` of the SAH BVH build (runs written before it was recorded: 4).
    #[serde(default = "default_sah_leaf_size")]
    pub sah_leaf_size: usize,
    /// `--intersect`: the ray–triangle test (runs written before it was recorded: `mt`).
    #[serde(default)]
    pub intersect: Intersect,
    /// `--max-memory`: the bytes a structure's build may plan for (`None`, and runs written
    /// before it was recorded: the machine's memory).
    #[serde(default)]
    pub max_memory: Option<u64>,
    /// `--cpu-traversal`: `scalar` (the thesis'), `packet`, `tile`, `wide` or `first-hit`.
    #[serde(default)]
    pub cpu_traversal: Traversal,
    /// `--gpu-traversal`: `thesis`, or `restart`, `short-stack`, `escape`, `ordered`,
    /// comma-separated.
    #[serde(default = "default_gpu_traversal")]
    pub gpu_traversal: String,
    /// `--skip`: the CPU casts no ray outside the scene's screen rectangle and the GPU
    /// scissors to it (off: the thesis' casters).
    #[serde(default)]
    pub skip: bool,
    /// `--query-lag`: passes issued before each occlusion count is read (runs written
    /// before it was recorded: 0, the thesis' loop).
    #[serde(default)]
    pub query_lag: u32,
    /// `--check-every N`: the GPU reads back (and the cell's hits, work and unfinished rays
    /// count) frames 0, N, 2N, ... of each cell only (runs written before it was recorded:
    /// 1, every frame).
    #[serde(default = "default_check_every")]
    pub check_every: u64,
    /// `--gpu-pipeline`: the pipelines every GPU configuration runs in, side by side
    /// (runs written before it was recorded: `fragment`, the thesis').
    #[serde(default = "default_gpu_pipeline")]
    pub gpu_pipeline: Vec<GpuPipeline>,
    /// `--gpu-tiles`: the fragment pipeline's quad split into N x N tiles (runs written
    /// before it was recorded: 1, the thesis' one quad).
    #[serde(default = "default_gpu_tiles")]
    pub gpu_tiles: u32,
}

/// [`Settings::gpu_pipeline`] of a run that does not say: the thesis' fragment pipeline.
fn default_gpu_pipeline() -> Vec<GpuPipeline> {
    vec![GpuPipeline::Fragment]
}

/// [`Settings::gpu_tiles`] of a run that does not say: the thesis' one quad.
fn default_gpu_tiles() -> u32 {
    1
}

/// [`Settings::check_every`] of a run that does not say: every frame was read back.
fn default_check_every() -> u64 {
    1
}

/// [`Settings::sah_leaf_size`] of a run that does not say: the build's default.
fn default_sah_leaf_size() -> usize {
    crate::accel::BuildParams::default().sah_leaf_size
}

/// [`Settings::gpu_traversal`] of a run that does not say: the thesis' traversals.
pub fn default_gpu_traversal() -> String {
    "thesis".into()
}

/// The GL context the GPU cells ran on.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GlSummary {
    pub vendor: String,
    pub renderer: String,
    pub version: String,
    pub glsl: String,
    pub egl_device: String,
}

/// The machine.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Machine {
    /// `/proc/cpuinfo`'s model name, and the threads the system offers.
    pub cpu_model: String,
    pub logical_cpus: usize,
    pub memory_gib: Option<f64>,
    /// "Linux 6.1.0", and the distribution's pretty name.
    pub kernel: String,
    pub os: String,
    /// This wattcast's version and the commit it was built from ([`git_commit`]).
    pub crate_version: String,
    pub git_commit: String,
    /// The GL context, when one opened.
    pub gl: Option<GlSummary>,
    /// Why no GL context opened (GPU cells are then skipped).
    pub gl_unavailable: Option<String>,
    pub meters: Vec<MeterStatus>,
    pub recorded: String,
}

/// One idle baseline (the thesis' before and after samples of Figure 5-6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Idle {
    /// `before` or `after`.
    pub when: String,
    pub started: String,
    pub seconds: f64,
    pub watts: Option<f64>,
    pub reason: Option<String>,
}

/// The mean idle power over the baselines that were measured.
pub fn idle_mean(idle: &[Idle]) -> Option<f64> {
    let w: Vec<f64> = idle.iter().filter_map(|i| i.watts).collect();
    (!w.is_empty()).then(|| w.iter().sum::<f64>() / w.len() as f64)
}

/// Write `bytes` to `path` atomically: a temporary file beside it, flushed, renamed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::other(format!("{}: cannot create: {e}", dir.display())))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let res = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    res.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::other(format!("{}: cannot write: {e}", path.display()))
    })
}

/// Rows as CSV text (header from the field names).
pub fn to_csv<T: Serialize>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| Error::other(format!("CSV: {e}")))?;
    }
    w.into_inner()
        .map_err(|e| Error::other(format!("CSV: {e}")))
}

/// Rows from CSV text; errors name the file and line.
pub fn from_csv<T: for<'de> Deserialize<'de>>(bytes: &[u8], what: &Path) -> Result<Vec<T>> {
    let mut r = csv::Reader::from_reader(bytes);
    let mut v = Vec::new();
    for (k, rec) in r.deserialize().enumerate() {
        v.push(rec.map_err(|e| Error::input(format!("{}: line {}: {e}", what.display(), k + 2)))?);
    }
    Ok(v)
}

/// What reading a run's cells does with a cell file it cannot read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Damaged {
    /// Warn and go on without it (the figures, the report).
    Skip,
    /// Warn and rename it aside, so that its cell runs again (bench).
    SetAside,
}

/// A run directory.
#[derive(Clone, Debug)]
pub struct RunDir {
    pub path: PathBuf,
}

impl RunDir {
    /// A new run directory (it may exist, but must hold no run yet).
    pub fn create(path: &Path) -> Result<RunDir> {
        if path.join("settings.json").exists() {
            return Err(Error::input(format!(
                "{}: already holds a run (continue it with --resume {0})",
                path.display()
            )));
        }
        RunDir::with_subdirs(path)
    }

    /// An existing run directory.
    pub fn open(path: &Path) -> Result<RunDir> {
        if !path.join("settings.json").is_file() {
            return Err(Error::input(format!(
                "{}: not a wattcast run directory (no settings.json)",
                path.display()
            )));
        }
        RunDir::with_subdirs(path)
    }

    /// The run directory at `path`, its `cells/`, `frames/` and `samples/` made.
    fn with_subdirs(path: &Path) -> Result<RunDir> {
        for sub in ["cells", "frames", "samples"] {
            // A run directory that cannot be made is the user's to fix: an input error.
            std::fs::create_dir_all(path.join(sub)).map_err(|e| {
                Error::input(format!("{}: cannot create: {e}", path.join(sub).display()))
            })?;
        }
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    fn write_json<T: Serialize>(&self, name: &str, v: &T) -> Result<()> {
        let s =
            serde_json::to_string_pretty(v).map_err(|e| Error::other(format!("{name}: {e}")))?;
        atomic_write(&self.path.join(name), (s + "\n").as_bytes())
    }

    fn read_json<T: for<'de> Deserialize<'de>>(&self, name: &str) -> Result<T> {
        let p = self.path.join(name);
        let s = std::fs::read_to_string(&p)
            .map_err(|e| Error::input(format!("{}: cannot read: {e}", p.display())))?;
        serde_json::from_str(&s).map_err(|e| Error::input(format!("{}: {e}", p.display())))
    }

    pub fn write_settings(&self, s: &Settings) -> Result<()> {
        self.write_json("settings.json", s)
    }
    pub fn settings(&self) -> Result<Settings> {
        self.read_json("settings.json")
    }
    /// Add this session's machine to machine.json (a damaged file is set aside first).
    pub fn append_machine(&self, m: &Machine) -> Result<()> {
        let mut sessions = if self.path.join("machine.json").exists() {
            match self.machines() {
                Ok(v) => v,
                Err(e) => {
                    self.set_aside("machine.json", &e)?;
                    Vec::new()
                }
            }
        } else {
            Vec::new()
        };
        sessions.push(m.clone());
        self.write_json("machine.json", &sessions)
    }
    /// Every session's machine, the first first (a run from before sessions has one).
    pub fn machines(&self) -> Result<Vec<Machine>> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Sessions {
            List(Vec<Machine>),
            One(Box<Machine>),
        }
        Ok(match self.read_json::<Sessions>("machine.json")? {
            Sessions::List(v) => v,
            Sessions::One(m) => vec![*m],
        })
    }
    /// The machine of the last session.
    pub fn machine(&self) -> Result<Machine> {
        self.machines()?.pop().ok_or_else(|| {
            Error::input(format!(
                "{}: no session",
                self.path.join("machine.json").display()
            ))
        })
    }
    pub fn write_idle(&self, i: &[Idle]) -> Result<()> {
        self.write_json("idle.json", &i)
    }
    pub fn idle(&self) -> Result<Vec<Idle>> {
        if self.path.join("idle.json").exists() {
            self.read_json("idle.json")
        } else {
            Ok(Vec::new())
        }
    }

    /// Write a finished cell: its frames and samples first, its row last.
    pub fn write_cell(
        &self,
        row: &Row,
        frames: &[FrameRecord],
        samples: &[SampleRecord],
    ) -> Result<()> {
        let id = row.id();
        self.write_records("frames", &id, frames)?;
        self.write_records("samples", &id, samples)?;
        self.write_json(&format!("cells/{id}.json"), row)
    }

    /// `sub/ID.csv`, where there are records.
    fn write_records<T: Serialize>(&self, sub: &str, id: &str, records: &[T]) -> Result<()> {
        if records.is_empty() {
            return Ok(());
        }
        atomic_write(
            &self.path.join(sub).join(format!("{id}.csv")),
            &to_csv(records)?,
        )
    }

    /// The ids of the finished cells.
    pub fn done(&self) -> Result<std::collections::BTreeSet<String>> {
        let dir = self.path.join("cells");
        let rd = std::fs::read_dir(&dir)
            .map_err(|e| Error::other(format!("{}: cannot list: {e}", dir.display())))?;
        Ok(rd
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                n.strip_suffix(".json")
                    .filter(|_| !n.starts_with('.'))
                    .map(str::to_string)
            })
            .collect())
    }

    /// The written cells' rows (ok, skipped or failed), in id order; a damaged cell file is
    /// skipped with a warning.
    pub fn cells(&self) -> Result<Vec<Row>> {
        self.read_cells(Damaged::Skip)
    }

    /// The written cells' rows, in id order; a damaged cell file is skipped or set aside
    /// (`ID.json.damaged`), with a one-line warning naming it.
    pub fn read_cells(&self, damaged: Damaged) -> Result<Vec<Row>> {
        let mut v = Vec::new();
        for id in self.done()? {
            let name = format!("cells/{id}.json");
            match self.read_json::<Row>(&name) {
                Ok(r) => v.push(r.settle_old()),
                Err(e) => match damaged {
                    Damaged::Skip => {
                        let _ = writeln!(
                            std::io::stderr(),
                            "wattcast: warning: {e} (a damaged cell file, skipped)"
                        );
                    }
                    Damaged::SetAside if self.path.join(&name).exists() => {
                        self.set_aside(&name, &e)?;
                    }
                    Damaged::SetAside => {}
                },
            }
        }
        Ok(v)
    }

    /// Rename the damaged file `name` to `name.damaged` (or `.damaged-2`, ... where that
    /// is taken), with a warning naming both; the new name.
    pub fn set_aside(&self, name: &str, why: &Error) -> Result<PathBuf> {
        let from = self.path.join(name);
        let mut to = self.path.join(format!("{name}.damaged"));
        let mut k = 2;
        while to.exists() {
            to = self.path.join(format!("{name}.damaged-{k}"));
            k += 1;
        }
        std::fs::rename(&from, &to)
            .map_err(|e| Error::other(format!("{}: cannot set aside: {e}", from.display())))?;
        let _ = writeln!(
            std::io::stderr(),
            "wattcast: warning: {why}: a damaged file, set aside as {}",
            to.display()
        );
        Ok(to)
    }

    /// One cell's per-frame records.
    pub fn frames(&self, id: &str) -> Result<Vec<FrameRecord>> {
        read_csv(&self.path.join("frames").join(format!("{id}.csv")))
    }

    /// Rebuild results.csv from the finished cells (in `order`, then any others), with the
    /// run's idle baseline beside each row.
    pub fn write_results(&self, order: &[String]) -> Result<Vec<Row>> {
        let mut rows = self.cells()?;
        let rank = |r: &Row| {
            order
                .iter()
                .position(|id| *id == r.id())
                .unwrap_or(usize::MAX)
        };
        rows.sort_by_key(|r| (rank(r), r.id()));
        let idle = idle_mean(&self.idle()?);
        for r in &mut rows {
            r.idle_watts = idle;
            r.net_joules_per_frame = match (r.joules_per_frame, idle, r.s_per_frame) {
                (Some(j), Some(w), Some(s)) => Some(j - w * s),
                _ => None,
            };
        }
        atomic_write(&self.path.join("results.csv"), &to_csv(&rows)?)?;
        Ok(rows)
    }

    /// results.csv as written.
    pub fn results(&self) -> Result<Vec<Row>> {
        let rows: Vec<Row> = read_csv(&self.path.join("results.csv"))?;
        Ok(rows.into_iter().map(Row::settle_old).collect())
    }
}

/// The rows of the CSV file at `p`.
fn read_csv<T: for<'de> Deserialize<'de>>(p: &Path) -> Result<Vec<T>> {
    let b =
        std::fs::read(p).map_err(|e| Error::input(format!("{}: cannot read: {e}", p.display())))?;
    from_csv(&b, p)
}

/// A run as the figures, Table 7-1 and the report read it.
#[derive(Clone, Debug)]
pub struct Run {
    pub dir: PathBuf,
    pub settings: Settings,
    pub machine: Machine,
    pub idle: Vec<Idle>,
    pub rows: Vec<Row>,
}

impl Run {
    /// Load the run in `path`, rebuilding results.csv from its finished cells.
    pub fn load(path: &Path) -> Result<Run> {
        let d = RunDir::open(path)?;
        let settings = d.settings()?;
        let machine = if path.join("machine.json").exists() {
            match d.machines() {
                Ok(sessions) => sessions_summary(&sessions),
                Err(e) => {
                    let _ = writeln!(std::io::stderr(), "wattcast: warning: {e} (skipped)");
                    Machine::default()
                }
            }
        } else {
            Machine::default()
        };
        let idle = d.idle()?;
        let rows = if !d.done()?.is_empty() {
            d.write_results(&super::bench::planned_ids(&settings)?)?
        } else if path.join("results.csv").exists() {
            d.results()?
        } else {
            Vec::new()
        };
        Ok(Run {
            dir: path.to_path_buf(),
            settings,
            machine,
            idle,
            rows,
        })
    }
}

/// The machine of a run's sessions as one: the last session's, recorded "first, resumed
/// second, ...", with the GL context of the last session that opened one (or said why not)
/// where the last one needed none.
pub fn sessions_summary(sessions: &[Machine]) -> Machine {
    let Some(last) = sessions.last() else {
        return Machine::default();
    };
    let mut m = last.clone();
    if m.gl.is_none() && m.gl_unavailable.is_none() {
        if let Some(s) = sessions
            .iter()
            .rev()
            .find(|s| s.gl.is_some() || s.gl_unavailable.is_some())
        {
            m.gl = s.gl.clone();
            m.gl_unavailable = s.gl_unavailable.clone();
        }
    }
    m.recorded = sessions
        .iter()
        .map(|s| s.recorded.as_str())
        .collect::<Vec<_>>()
        .join(", resumed ");
    m
}

/// Seconds since the Unix epoch as "2025-01-31T12:34:56Z".
pub fn utc(t: std::time::SystemTime) -> String {
    let s = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0) as i64;
    let (days, rem) = (s.div_euclid(86_400), s.rem_euclid(86_400));
    // Civil date from days (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = if m <= 2 { y + 1 } else { y };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

pub fn now() -> String {
    utc(std::time::SystemTime::now())
}

/// What this machine is.
pub fn machine_info() -> Machine {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let field = |k: &str| {
        cpuinfo.lines().find_map(|l| {
            let (a, b) = l.split_once(':')?;
            (a.trim() == k).then(|| b.trim().to_string())
        })
    };
    let cpu_model = field("model name")
        .or_else(|| field("Model"))
        .or_else(|| field("Hardware"))
        .unwrap_or_else(|| "unknown".into());
    let logical_cpus = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    let memory_gib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines().find_map(|l| {
            let rest = l.strip_prefix("MemTotal:")?;
            let kb: f64 = rest.trim().trim_end_matches("kB").trim().parse().ok()?;
            Some(kb / (1024.0 * 1024.0))
        })
    });
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| format!("Linux {}", s.trim()))
        .unwrap_or_else(|_| std::env::consts::OS.to_string());
    let os = std::fs::read_to_string("/etc/os-release")
        .ok()
        .and_then(|s| {
            s.lines().find_map(|l| {
                l.strip_prefix("PRETTY_NAME=")
                    .map(|v| v.trim_matches('"').to_string())
            })
        })
        .unwrap_or_else(|| std::env::consts::OS.to_string());
    Machine {
        cpu_model,
        logical_cpus,
        memory_gib,
        kernel,
        os,
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        git_commit: git_commit(),
        gl: None,
        gl_unavailable: None,
        meters: Vec::new(),
        recorded: now(),
    }
}

/// The commit of the source tree this binary was built from (`git rev-parse HEAD` there, or
/// in the current directory), with "-dirty" for uncommitted changes; "unknown" without git.
/// `WATTCAST_COMMIT` where set: a GPU bundle runs where its source tree is not
/// (`tools/gpu-bundle` records the commit it was built from).
pub fn git_commit() -> String {
    if let Some(c) = std::env::var("WATTCAST_COMMIT")
        .ok()
        .filter(|c| !c.is_empty())
    {
        return c;
    }
    let run = |dir: &str, args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    for dir in [env!("CARGO_MANIFEST_DIR"), "."] {
        if let Some(c) = run(dir, &["rev-parse", "HEAD"]).filter(|c| !c.is_empty()) {
            let dirty = run(dir, &["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            return if dirty { format!("{c}-dirty") } else { c };
        }
    }
    "unknown".into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        let t = |s| utc(std::time::UNIX_EPOCH + std::time::Duration::from_secs(s));
        assert_eq!(t(0), "1970-01-01T00:00:00Z");
        assert_eq!(t(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(t(1_735_689_599), "2024-12-31T23:59:59Z");
    }

    /// Rows of every kind: measured, energy unavailable (commas, quotes), skipped, OpenGL.
    fn kinds_of_rows() -> Vec<Row> {
        let measured = Row {
            scene: "bunny".into(),
            triangles: 948,
            width: 16,
            height: 8,
            pixels: 128,
            frames: 2,
            s_per_frame: Some(0.25),
            passes_max: Some(3),
            meter: "rapl+nvml".into(),
            energy: Energy::Measured,
            energy_domain: Some(Covers::Total),
            joules_per_frame: Some(1.5),
            joules_cpu_package: Some(1.0),
            joules_gpu_board: Some(2.0),
            gpu_resume: Some(true),
            build: "faithful".into(),
            gpu_traversal: "escape".into(),
            gpu_pipeline: Some(GpuPipeline::Compute),
            skip: Some(false),
            pass_trace_ms: Some(0.5),
            started: "2025-01-31T12:34:56Z".into(),
            ..Row::new(Config::Gpu(Kind::Bvh))
        };
        let unavailable = Row {
            scene: "toys".into(),
            energy: Energy::Unavailable("rapl: no \"energy\", none".into()),
            cpu_traversal: "scalar (no packets, grid)".into(),
            threads: Some(2),
            ..Row::new(Config::Cpu(Kind::Grid))
        };
        let skipped = Row {
            scene: "toys".into(),
            status: Status::Skipped,
            reason: "naive: over --naive-budget".into(),
            energy: Energy::NotMeasured("cell skipped".into()),
            ..Row::new(Config::Cpu(Kind::Naive))
        };
        let raster = Row {
            scene: "triangle".into(),
            status: Status::Failed,
            energy: Energy::NotMeasured("cell failed".into()),
            ..Row::new(Config::Raster)
        };
        vec![measured, unavailable, skipped, raster]
    }

    #[test]
    fn typed_rows_keep_the_csv_text() {
        let rows = kinds_of_rows();
        let text = String::from_utf8(to_csv(&rows).unwrap()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                "scene,triangles,config,unit,structure,width,height,pixels,status,reason,frames,\
                 warmup,seconds,s_per_frame,fps,mrays_per_s,frame_ms_min,frame_ms_max,frame_clock,\
                 readback_ms,checked_frames,build_ms,nodes_per_ray,tri_tests_per_ray,\
                 iterations_per_ray,passes_mean,passes_max,\
                 unfinished,unfinished_frames,hits_per_frame,meter,energy,energy_domain,joules,\
                 joules_per_frame,watts,joules_per_pixel,energy_samples,joules_cpu_package,\
                 joules_gpu_board,joules_machine,idle_watts,net_joules_per_frame,\
                 model_joules_per_frame,renderer,threads,gpu_resume,build,cpu_traversal,\
                 gpu_traversal,gpu_pipeline,gpu_tiles,skip,iterations_p50,iterations_p99,\
                 iterations_max,pass_raygen_ms,pass_trace_ms,pass_mark_ms,pass_shade_ms,started",
                "bunny,948,gpu-bvh,gpu,bvh,16,8,128,ok,,2,0,,0.25,,,,,,,,,,,,,3,,,,rapl+nvml,measured,\
                 total,,1.5,,,,1.0,2.0,,,,,,,true,faithful,,escape,compute,,false,,,,,0.5,,,\
                 2025-01-31T12:34:56Z",
                "toys,0,cpu-grid,cpu,grid,0,0,0,ok,,0,0,,,,,,,,,,,,,,,,,,,,\
                 \"unavailable: rapl: no \"\"energy\"\", none\",,,,,,,,,,,,,,2,,,\
                 \"scalar (no packets, grid)\",,,,,,,,,,,,",
                "toys,0,cpu-naive,cpu,naive,0,0,0,skipped,naive: over --naive-budget,0,0,,,,,,,,,,,,,\
                 ,,,,,,,not measured: cell skipped,,,,,,,,,,,,,,,,,,,,,,,,,,,,,",
                "triangle,0,opengl,opengl,raster,0,0,0,failed,,0,0,,,,,,,,,,,,,,,,,,,,\
                 not measured: cell failed,,,,,,,,,,,,,,,,,,,,,,,,,,,,,",
            ]
        );
        let back: Vec<Row> = from_csv(text.as_bytes(), Path::new("results.csv")).unwrap();
        assert_eq!(back, rows);
    }

    #[test]
    fn old_cells_load() {
        // A cell as the string-typed rows wrote it (no build, traversal or skip columns).
        let json = r#"{"scene":"toys","triangles":11141,"config":"opengl","unit":"opengl",
            "structure":"raster","width":64,"height":64,"pixels":4096,"status":"ok","reason":"",
            "frames":2,"warmup":1,"seconds":null,"s_per_frame":null,"fps":null,
            "mrays_per_s":null,"frame_ms_min":null,"frame_ms_max":null,"build_ms":null,
            "nodes_per_ray":null,"tri_tests_per_ray":null,"iterations_per_ray":null,
            "passes_mean":null,"passes_max":null,"unfinished":null,"unfinished_frames":null,
            "hits_per_frame":null,"meter":"none","energy":"unavailable: no meter",
            "joules":null,"joules_per_frame":null,"watts":null,"joules_per_pixel":null,
            "energy_samples":null,"idle_watts":null,"net_joules_per_frame":null,
            "model_joules_per_frame":null,"renderer":"","threads":null,"gpu_resume":null,
            "started":""}"#;
        let r: Row = serde_json::from_str(json).unwrap();
        assert_eq!(
            (r.config, r.unit, r.structure),
            (Config::Raster, Unit::Raster, None)
        );
        assert_eq!(r.clone().settle_old().pipeline(), None);
        // A GPU cell of then: the thesis' fragment pipeline and one quad, and its old id.
        let gpu = json.replace("\"opengl\"", "\"gpu-bvh\"").replace(
            "\"unit\":\"gpu-bvh\",\n            \"structure\":\"raster\"",
            "\"unit\":\"gpu\",\n            \"structure\":\"bvh\"",
        );
        let g: Row = serde_json::from_str(&gpu).unwrap();
        assert_eq!((g.config, g.gpu_pipeline), (Config::Gpu(Kind::Bvh), None));
        assert_eq!(g.pipeline(), Some(GpuPipeline::Fragment));
        assert_eq!(g.id(), "toys_gpu-bvh_64x64");
        let g = g.settle_old();
        assert_eq!(
            (g.gpu_pipeline, g.gpu_tiles),
            (Some(GpuPipeline::Fragment), Some(1))
        );
        assert_eq!(r.energy, Energy::Unavailable("no meter".into()));
        assert_eq!(r.energy.why(), "no meter");
        assert!(serde_json::from_str::<Row>(&json.replace("\"ok\"", "\"fine\"")).is_err());
        assert!(serde_json::from_str::<Row>(&json.replace("unavailable:", "gone:")).is_err());
    }

    #[test]
    fn damaged_cells_are_skipped_or_set_aside() {
        let t = tempfile::tempdir().unwrap();
        let d = RunDir::create(t.path()).unwrap();
        let rows = kinds_of_rows();
        d.write_cell(&rows[0], &[], &[]).unwrap();
        let torn = "toys_cpu-grid_0x0";
        std::fs::write(
            t.path().join(format!("cells/{torn}.json")),
            "{\"scene\": \"to",
        )
        .unwrap();
        assert_eq!(d.done().unwrap().len(), 2);
        // A reader skips it and leaves it where it is.
        assert_eq!(d.cells().unwrap(), vec![rows[0].clone()]);
        assert!(t.path().join(format!("cells/{torn}.json")).exists());
        // Bench sets it aside, twice without losing the first one.
        assert_eq!(d.read_cells(Damaged::SetAside).unwrap().len(), 1);
        assert!(!t.path().join(format!("cells/{torn}.json")).exists());
        std::fs::write(t.path().join(format!("cells/{torn}.json")), "").unwrap();
        d.read_cells(Damaged::SetAside).unwrap();
        for n in ["json.damaged", "json.damaged-2"] {
            assert!(t.path().join(format!("cells/{torn}.{n}")).exists(), "{n}");
        }
        assert_eq!(d.done().unwrap().len(), 1);
    }

    #[test]
    fn machine_sessions_append_and_old_runs_read() {
        let t = tempfile::tempdir().unwrap();
        let d = RunDir::create(t.path()).unwrap();
        let first = Machine {
            cpu_model: "old".into(),
            gl_unavailable: Some("no EGL".into()),
            recorded: "T1".into(),
            ..Machine::default()
        };
        // A run from before sessions: one object.
        std::fs::write(
            t.path().join("machine.json"),
            serde_json::to_string(&first).unwrap(),
        )
        .unwrap();
        assert_eq!(d.machines().unwrap(), vec![first.clone()]);
        let second = Machine {
            cpu_model: "new".into(),
            recorded: "T2".into(),
            ..Machine::default()
        };
        d.append_machine(&second).unwrap();
        assert_eq!(d.machines().unwrap(), vec![first.clone(), second.clone()]);
        assert_eq!(d.machine().unwrap(), second);
        let m = sessions_summary(&d.machines().unwrap());
        assert_eq!(
            (m.cpu_model.as_str(), m.recorded.as_str()),
            ("new", "T1, resumed T2")
        );
        assert_eq!(m.gl_unavailable.as_deref(), Some("no EGL"));
        // A damaged machine.json is set aside and the list starts again.
        std::fs::write(t.path().join("machine.json"), "[{").unwrap();
        d.append_machine(&second).unwrap();
        assert_eq!(d.machines().unwrap(), vec![second]);
        assert!(t.path().join("machine.json.damaged").exists());
    }

    #[test]
    fn old_settings_read_as_the_thesis_pipeline_and_a_compute_cell_has_its_own_id() {
        let t = tempfile::tempdir().unwrap();
        let d = RunDir::create(t.path()).unwrap();
        let s = Settings {
            gpu_pipeline: vec![GpuPipeline::Fragment, GpuPipeline::Compute],
            gpu_tiles: 4,
            ..super::super::bench::settings_from(&Default::default(), "bench").unwrap()
        };
        d.write_settings(&s).unwrap();
        assert_eq!(d.settings().unwrap(), s);
        let mut json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(t.path().join("settings.json")).unwrap())
                .unwrap();
        assert_eq!(
            json["gpu_pipeline"],
            serde_json::json!(["fragment", "compute"])
        );
        assert_eq!(json["gpu_tiles"], 4);
        let o = json.as_object_mut().unwrap();
        o.remove("gpu_pipeline");
        o.remove("gpu_tiles");
        std::fs::write(t.path().join("settings.json"), json.to_string()).unwrap();
        let old = d.settings().unwrap();
        assert_eq!(
            (old.gpu_pipeline, old.gpu_tiles),
            (vec![GpuPipeline::Fragment], 1)
        );
        let row = |p| Row {
            scene: "toys".into(),
            width: 8,
            height: 8,
            gpu_pipeline: p,
            ..Row::new(Config::Gpu(Kind::Kd))
        };
        assert_eq!(row(Some(GpuPipeline::Fragment)).id(), "toys_gpu-kd_8x8");
        assert_eq!(
            row(Some(GpuPipeline::Compute)).id(),
            "toys_gpu-kd-compute_8x8"
        );
        assert_eq!(row(None).id(), "toys_gpu-kd_8x8");
    }

    #[test]
    fn cell_ids_are_file_names() {
        assert_eq!(
            cell_id("bunny", "gpu-bvh", 512, 512),
            "bunny_gpu-bvh_512x512"
        );
        assert_eq!(
            cell_id("my scene.v2", "cpu-kd", 16, 32),
            "my-scene-v2_cpu-kd_16x32"
        );
    }
}
