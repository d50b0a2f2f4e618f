//! The one vocabulary of the study and the commands: the processing [`Unit`], the
//! [`Config`] (a unit and a structure, or the raster baseline), image [`Size`]s, and the
//! option groups that every command taking them flattens into its own arguments
//! ([`BuildArgs`], [`GpuArgs`]). clap parses every value here into these types; the rest
//! of the crate never parses a name.

use crate::accel::{BuildParams, Kind, Method};
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::base::system;
use crate::gpu::{BvhTraversal, GpuPipeline, KdTraversal};
use std::fmt;
use std::str::FromStr;

/// The processing unit: the CPU, the GPU's fragment shaders, or the OpenGL raster baseline
/// (the thesis' seventh configuration). On the command line `raster` (or `opengl`); in
/// result rows `opengl`, as the thesis names it.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    Cpu,
    Gpu,
    #[value(alias = "opengl")]
    #[serde(rename = "opengl")]
    Raster,
}

impl Unit {
    /// The command-line name: `cpu`, `gpu`, `raster`.
    pub fn name(self) -> &'static str {
        match self {
            Unit::Cpu => "cpu",
            Unit::Gpu => "gpu",
            Unit::Raster => "raster",
        }
    }

    /// Whether it needs the GL context.
    pub fn on_gpu(self) -> bool {
        self != Unit::Cpu
    }
}

/// One configuration: a processing unit and a structure, or the OpenGL raster baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Config {
    Cpu(Kind),
    Gpu(Kind),
    /// The OpenGL raster baseline.
    Raster,
}

impl Config {
    /// Every configuration in the order of the figures' legends: the thesis' seven, then the
    /// naive caster on both units.
    pub const ALL: [Config; 9] = [
        Config::Cpu(Kind::Grid),
        Config::Cpu(Kind::Kd),
        Config::Cpu(Kind::Bvh),
        Config::Gpu(Kind::Grid),
        Config::Gpu(Kind::Kd),
        Config::Gpu(Kind::Bvh),
        Config::Raster,
        Config::Cpu(Kind::Naive),
        Config::Gpu(Kind::Naive),
    ];

    /// The configuration of `unit` with `kind` (the raster baseline has no structure).
    pub fn new(unit: Unit, kind: Kind) -> Config {
        match unit {
            Unit::Cpu => Config::Cpu(kind),
            Unit::Gpu => Config::Gpu(kind),
            Unit::Raster => Config::Raster,
        }
    }

    /// `cpu-grid`, `gpu-bvh`, `opengl`.
    pub fn name(self) -> String {
        match self.kind() {
            Some(k) => format!("{}-{}", self.unit().name(), k.name()),
            None => "opengl".into(),
        }
    }

    /// "CPU uniform grid", "GPU BVH", "OpenGL": the thesis' words.
    pub fn label(self) -> String {
        let s = |k: Kind| match k {
            Kind::Naive => "BasicAS (naive)",
            Kind::Grid => "uniform grid",
            Kind::Kd => "Kd-tree",
            Kind::Bvh => "BVH",
        };
        match self {
            Config::Cpu(k) => format!("CPU {}", s(k)),
            Config::Gpu(k) => format!("GPU {}", s(k)),
            Config::Raster => "OpenGL".into(),
        }
    }

    pub fn unit(self) -> Unit {
        match self {
            Config::Cpu(_) => Unit::Cpu,
            Config::Gpu(_) => Unit::Gpu,
            Config::Raster => Unit::Raster,
        }
    }

    /// The structure's name, or `raster` for OpenGL.
    pub fn structure(self) -> &'static str {
        self.kind().map_or("raster", Kind::name)
    }

    pub fn kind(self) -> Option<Kind> {
        match self {
            Config::Cpu(k) | Config::Gpu(k) => Some(k),
            Config::Raster => None,
        }
    }

    /// Whether it needs the GL context.
    pub fn on_gpu(self) -> bool {
        self.unit().on_gpu()
    }

    /// A ray caster (everything but the raster baseline).
    pub fn casts_rays(self) -> bool {
        self != Config::Raster
    }
}

impl fmt::Display for Config {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl FromStr for Config {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Config, String> {
        Config::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                let all = Config::ALL.map(|c| c.name()).join(", ");
                format!("unknown configuration '{s}' ({all})")
            })
    }
}

impl serde::Serialize for Config {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> serde::Deserialize<'de> for Config {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Config, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// The largest image side and pixel count wattcast accepts (GL's own limits are checked
/// again when a GPU frame is set up).
pub const MAX_SIDE: u32 = 16384;
pub const MAX_PIXELS: u64 = 1 << 26;

/// An image size: `WxH`, or `N` for `NxN`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Size {
    pub w: u32,
    pub h: u32,
}

impl Size {
    pub const fn square(n: u32) -> Size {
        Size { w: n, h: n }
    }
    pub fn pair(self) -> (u32, u32) {
        (self.w, self.h)
    }
}

impl fmt::Display for Size {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.w, self.h)
    }
}

impl FromStr for Size {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Size, String> {
        parse_size(s).map(|(w, h)| Size { w, h })
    }
}

/// "WxH" or "N" (for NxN) within [`MAX_SIDE`] per side and [`MAX_PIXELS`] pixels. The error
/// names the value, not the option: clap (or the caller) says which option it was.
pub fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let t = s.trim().to_ascii_lowercase();
    let bad = |why: &str| format!("'{s}' {why}");
    let (w, h) = t.split_once('x').unwrap_or((&t, &t));
    let num = |v: &str| {
        v.trim()
            .parse::<u32>()
            .map_err(|_| bad("is not N or WxH with whole numbers"))
    };
    let (w, h) = (num(w)?, num(h)?);
    if w == 0 || h == 0 {
        return Err(bad("has a zero side"));
    }
    if w > MAX_SIDE || h > MAX_SIDE || w as u64 * h as u64 > MAX_PIXELS {
        return Err(bad(&format!(
            "is too large (at most {MAX_SIDE} per side and {MAX_PIXELS} pixels)"
        )));
    }
    Ok((w, h))
}

/// A GPU traversal name of `--gpu-traversal`: `thesis` (Kd-restart and the escape-index
/// BVH), or one structure's traversal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum GpuTraversal {
    Thesis,
    Restart,
    ShortStack,
    Escape,
    Ordered,
}

impl GpuTraversal {
    /// The structure this traversal belongs to (`None` for `thesis`).
    fn kind(self) -> Option<Kind> {
        match self {
            GpuTraversal::Thesis => None,
            GpuTraversal::Restart | GpuTraversal::ShortStack => Some(Kind::Kd),
            GpuTraversal::Escape | GpuTraversal::Ordered => Some(Kind::Bvh),
        }
    }
}

/// The Kd-tree and BVH traversals that `list` picks (the thesis' where it does not say).
pub fn gpu_traversals(list: &[GpuTraversal]) -> (KdTraversal, BvhTraversal) {
    let (mut kd, mut bvh) = (KdTraversal::Restart, BvhTraversal::Escape);
    for t in list {
        match t {
            GpuTraversal::Thesis => {}
            GpuTraversal::Restart => kd = KdTraversal::Restart,
            GpuTraversal::ShortStack => kd = KdTraversal::ShortStack,
            GpuTraversal::Escape => bvh = BvhTraversal::Escape,
            GpuTraversal::Ordered => bvh = BvhTraversal::Ordered,
        }
    }
    (kd, bvh)
}

/// Check that `list` names a traversal of `kind` (or `thesis`), for a GPU render of one
/// structure.
pub fn check_gpu_traversals(list: &[GpuTraversal], kind: Kind) -> Result<()> {
    if list.iter().any(|t| t.kind().is_none_or(|k| k == kind)) {
        return Ok(());
    }
    let names: Vec<String> = list.iter().map(|t| traversal_name(*t)).collect();
    Err(Error::input(format!(
        "--gpu-traversal {}: none of these is a traversal of --structure {} (kd: restart, short-stack; bvh: escape, ordered)",
        names.join(","),
        kind.name()
    )))
}

/// The name of the traversal the GPU uses for `kind` under `list`.
pub fn gpu_traversal_used(kind: Kind, kd: KdTraversal, bvh: BvhTraversal) -> &'static str {
    match (kind, kd, bvh) {
        (Kind::Kd, KdTraversal::Restart, _) => "restart",
        (Kind::Kd, KdTraversal::ShortStack, _) => "short-stack",
        (Kind::Bvh, _, BvhTraversal::Escape) => "escape",
        (Kind::Bvh, _, BvhTraversal::Ordered) => "ordered",
        _ => "-",
    }
}

/// The command-line name of one traversal.
pub fn traversal_name(t: GpuTraversal) -> String {
    use clap::ValueEnum;
    t.to_possible_value()
        .map_or_else(String::new, |v| v.get_name().to_string())
}

/// A whole number of at least 1, for clap (`value_parser = at_least_one::<u32>`; the type
/// defaults to `usize` where clap infers it).
pub fn at_least_one<T>(s: &str) -> std::result::Result<T, String>
where
    T: FromStr + PartialOrd + From<u8>,
{
    match s.trim().parse::<T>() {
        Ok(n) if n >= T::from(1) => Ok(n),
        _ => Err(format!("'{s}' is not a whole number of at least 1")),
    }
}

/// `--threads`: a whole number from 1 to the thread cap ([`system::thread_cap`]: 4 per core).
pub fn thread_count(s: &str) -> std::result::Result<usize, String> {
    let n = at_least_one::<usize>(s)?;
    system::check_threads(n)
}

/// `--kd-max-depth`: 1 to 64.
fn kd_depth(s: &str) -> std::result::Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(n @ 1..=64) => Ok(n),
        _ => Err(format!("'{s}' is not a depth from 1 to 64")),
    }
}

/// A finite number above 0, for clap.
pub fn positive_f32(s: &str) -> std::result::Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("'{s}' is not a positive number")),
    }
}

/// The structure build options every command that builds a structure takes.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct BuildArgs {
    /// Structure build: faithful (the thesis', the default) or sah (the surface-area
    /// heuristic, for bvh and kd; the grid and the naive caster keep the faithful build).
    #[arg(long, value_enum, default_value_t = Method::Faithful)]
    pub build: Method,
    /// SAH BVH: triangles per leaf at most.
    #[arg(long, default_value_t = 4, value_parser = at_least_one::<usize>)]
    pub sah_leaf_size: usize,
    /// Kd-tree: triangles per leaf at most.
    #[arg(long, default_value_t = 10, value_parser = at_least_one::<usize>)]
    pub kd_leaf_size: usize,
    /// Kd-tree: maximum depth, 1 to 64 (default round(8 + 1.3 log2 n), at most 64).
    #[arg(long, value_parser = kd_depth)]
    pub kd_max_depth: Option<usize>,
    /// Grid: Havran's scene density d.
    #[arg(long, default_value_t = 1.0, value_parser = positive_f32, allow_hyphen_values = true)]
    pub grid_density: f32,
    /// Ray–triangle test: mt (the thesis' Möller–Trumbore) or watertight (Woop et al. 2013).
    #[arg(long, value_enum, default_value_t = Intersect::Mt)]
    pub intersect: Intersect,
    /// Memory a structure's build may plan for (e.g. 8G, 512M, 2GiB; default and ceiling:
    /// the machine's memory). A build whose estimate is larger is refused before it starts.
    #[arg(long, value_parser = system::parse_bytes)]
    pub max_memory: Option<u64>,
}

impl Default for BuildArgs {
    fn default() -> Self {
        let p = BuildParams::default();
        BuildArgs {
            build: p.method,
            sah_leaf_size: p.sah_leaf_size,
            kd_leaf_size: p.kd_leaf_size,
            kd_max_depth: p.kd_max_depth,
            grid_density: p.grid_density,
            intersect: p.intersect,
            max_memory: None,
        }
    }
}

impl BuildArgs {
    pub fn params(&self) -> BuildParams {
        BuildParams {
            method: self.build,
            sah_leaf_size: self.sah_leaf_size,
            grid_density: self.grid_density,
            kd_leaf_size: self.kd_leaf_size,
            kd_max_depth: self.kd_max_depth,
            intersect: self.intersect,
            memory: system::memory_budget(self.max_memory),
            memory_from: system::budget_source(self.max_memory),
        }
    }
}

/// Which GPU: the options every command that opens a GL context takes.
#[derive(clap::Args, Debug, Clone, PartialEq, Default)]
pub struct DeviceArgs {
    /// GPU: the EGL device to use, by number (see `wattcast info --devices`) or a part of its
    /// name (default: hardware devices before software; also WATTCAST_EGL_DEVICE).
    #[arg(long)]
    pub gpu_device: Option<String>,
    /// GPU: refuse a software renderer such as llvmpipe (also WATTCAST_REQUIRE_HARDWARE=1).
    #[arg(long)]
    pub require_hardware: bool,
    /// GPU: the OpenGL API: core (desktop OpenGL 3.3, float64 ray generation where the GPU
    /// has it), es (OpenGL ES 3, as on phones and single-board computers), or auto (core
    /// where the device gives it, else ES; also WATTCAST_GL).
    #[arg(long, value_enum)]
    pub gl: Option<crate::gpu::context::GlApi>,
}

impl DeviceArgs {
    /// Make these the process's device selection (before any GL context is opened).
    pub fn apply(&self) {
        crate::gpu::context::select(crate::gpu::context::Selection {
            device: self.gpu_device.clone(),
            require_hardware: self.require_hardware,
            api: self.gl,
            perturb: false,
        });
    }
}

/// The GPU unit's options every command that runs it takes.
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct GpuArgs {
    #[command(flatten)]
    pub device: DeviceArgs,
    /// GPU: maximum width of the data textures (Equation 3-1).
    #[arg(long, default_value_t = 4096, value_parser = at_least_one::<u32>)]
    pub max_tex_width: u32,
    /// GPU: traversal passes per frame at most.
    #[arg(long, default_value_t = 10_000, value_parser = at_least_one::<u32>)]
    pub max_passes: u32,
    /// GPU: run one traversal pass only, as the thesis' measurements did (rays left
    /// unfinished are counted).
    #[arg(long)]
    pub no_resume: bool,
    /// GPU traversal: thesis (Kd-restart and the escape-index BVH, the default),
    /// short-stack (kd), ordered (bvh, nearer child first), or restart / escape;
    /// comma-separated to set both.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "thesis")]
    pub gpu_traversal: Vec<GpuTraversal>,
    /// GPU: read each pass's occlusion query this many passes later, keeping that many
    /// passes queued instead of waiting for each count (0: the thesis' loop). The same
    /// frame; up to that many idle passes run after the last ray finishes.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=MAX_QUERY_LAG as i64))]
    pub query_lag: u32,
    /// GPU: the longest one traversal pass may take, in milliseconds, before the passes
    /// after it run half the loop iterations (the same frame in more passes), so that no
    /// draw outlasts a display driver's watchdog. Default: 1000 on a hardware renderer,
    /// none on a software one.
    #[arg(long, value_parser = pass_ms)]
    pub pass_ms_limit: Option<f64>,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

/// The most tiles per side `--gpu-tiles` takes.
pub const MAX_GPU_TILES: u32 = crate::gpu::MAX_TILES;

/// How the GPU casts its rays: the options every command that runs the GPU unit takes
/// (flattened into [`GpuArgs`], and beside [`DeviceArgs`] where a study takes no other GPU
/// option).
#[derive(clap::Args, Debug, Clone, PartialEq)]
pub struct PipelineArgs {
    /// GPU pipeline: fragment (the thesis': a screen-aligned quad per pass, ray state in
    /// textures, occlusion queries; the default) or compute (one compute-shader dispatch
    /// per frame, each invocation tracing its ray to the end). `bench` takes a
    /// comma-separated list and runs each GPU configuration once per pipeline.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "fragment")]
    pub gpu_pipeline: Vec<GpuPipeline>,
    /// GPU, fragment pipeline: split the screen-aligned quad into N x N tiles, each with its
    /// own passes and occlusion query (the thesis' future work, section 7.1); 1 to 64, 1
    /// (the default) is the thesis' one quad.
    #[arg(long, default_value_t = 1, value_parser = gpu_tiles)]
    pub gpu_tiles: u32,
}

impl Default for PipelineArgs {
    fn default() -> Self {
        PipelineArgs {
            gpu_pipeline: vec![GpuPipeline::Fragment],
            gpu_tiles: 1,
        }
    }
}

/// `--gpu-tiles`: 1 to [`MAX_GPU_TILES`].
fn gpu_tiles(s: &str) -> std::result::Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n @ 1..=MAX_GPU_TILES) => Ok(n),
        _ => Err(format!(
            "'{s}' is not a number of tiles per side from 1 to {MAX_GPU_TILES}"
        )),
    }
}

impl PipelineArgs {
    /// The pipelines asked for, each once, in the order given; `--gpu-tiles` other than 1
    /// with `compute` alone is refused (the tiles split the fragment pipeline's quad).
    pub fn pipelines(&self) -> Result<Vec<GpuPipeline>> {
        let mut v: Vec<GpuPipeline> = Vec::new();
        for &p in &self.gpu_pipeline {
            if !v.contains(&p) {
                v.push(p);
            }
        }
        if v.is_empty() {
            return Err(Error::input("--gpu-pipeline: no pipeline given"));
        }
        if self.gpu_tiles != 1 && !v.contains(&GpuPipeline::Fragment) {
            return Err(self.tiles_with_compute());
        }
        Ok(v)
    }

    /// The one pipeline of a command that runs one, and its tiles per side: a list of
    /// several, `--gpu-tiles` with `compute`, or (`faithful`: `--faithful` was given) any
    /// pipeline but the thesis' one quad is refused, naming the options.
    pub fn one(&self, faithful: bool) -> Result<(GpuPipeline, u32)> {
        let v = self.pipelines()?;
        let [p] = v[..] else {
            return Err(Error::input(format!(
                "--gpu-pipeline {}: this command runs one pipeline (bench runs several side by side)",
                pipeline_list(&v)
            )));
        };
        if p == GpuPipeline::Compute && self.gpu_tiles != 1 {
            return Err(self.tiles_with_compute());
        }
        if faithful && p != GpuPipeline::Fragment {
            return Err(Error::input(format!(
                "--faithful and --gpu-pipeline {}: --faithful is the thesis' fragment pipeline; leave one out",
                p.name()
            )));
        }
        if faithful && self.gpu_tiles != 1 {
            return Err(Error::input(format!(
                "--faithful and --gpu-tiles {}: --faithful is the thesis' one quad; leave one out",
                self.gpu_tiles
            )));
        }
        Ok((p, self.gpu_tiles))
    }

    fn tiles_with_compute(&self) -> Error {
        Error::input(format!(
            "--gpu-tiles {} and --gpu-pipeline compute: the tiles split the fragment pipeline's quad; the compute pipeline has none",
            self.gpu_tiles
        ))
    }

    /// `options` with this pipeline and its tiles, for a command that runs one
    /// ([`PipelineArgs::one`]; `faithful`: `--faithful` was given).
    pub fn apply(
        &self,
        options: crate::gpu::GpuOptions,
        faithful: bool,
    ) -> Result<crate::gpu::GpuOptions> {
        let (pipeline, tiles) = self.one(faithful)?;
        Ok(crate::gpu::GpuOptions {
            pipeline,
            tiles,
            ..options
        })
    }
}

/// `fragment,compute`.
pub fn pipeline_list(v: &[GpuPipeline]) -> String {
    v.iter().map(|p| p.name()).collect::<Vec<_>>().join(",")
}

/// `--pass-ms-limit`: a finite number of milliseconds, 0 or more.
fn pass_ms(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("'{s}': expected milliseconds, a number 0 or more")),
    }
}

/// The most passes `--query-lag` may keep queued.
pub const MAX_QUERY_LAG: u32 = 16;

impl Default for GpuArgs {
    fn default() -> Self {
        GpuArgs {
            device: DeviceArgs::default(),
            max_tex_width: 4096,
            max_passes: 10_000,
            no_resume: false,
            gpu_traversal: vec![GpuTraversal::Thesis],
            query_lag: 0,
            pass_ms_limit: None,
            pipeline: PipelineArgs::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn configs_round_trip_through_their_names() {
        for c in Config::ALL {
            assert_eq!(c.name().parse::<Config>(), Ok(c));
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(serde_json::from_str::<Config>(&json).unwrap(), c);
        }
        assert!("cpu-octree".parse::<Config>().is_err());
    }

    #[test]
    fn sizes_parse_square_and_rectangular_within_limits() {
        assert_eq!(parse_size("128"), Ok((128, 128)));
        assert_eq!(parse_size(" 240X320 "), Ok((240, 320)));
        for bad in ["0x5", "x", "12xq", "", "16385x1", "9000x9000"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn gpu_traversals_pick_per_structure() {
        use GpuTraversal::*;
        assert_eq!(
            gpu_traversals(&[Thesis]),
            (KdTraversal::Restart, BvhTraversal::Escape)
        );
        assert_eq!(
            gpu_traversals(&[ShortStack, Ordered]),
            (KdTraversal::ShortStack, BvhTraversal::Ordered)
        );
        assert!(check_gpu_traversals(&[Ordered], Kind::Kd).is_err());
        assert!(check_gpu_traversals(&[Ordered], Kind::Bvh).is_ok());
        assert!(check_gpu_traversals(&[Thesis], Kind::Grid).is_ok());
    }

    #[test]
    fn pipelines_parse_and_refuse_what_contradicts() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct T {
            #[command(flatten)]
            p: PipelineArgs,
        }
        let parse = |v: &[&str]| T::try_parse_from(std::iter::once("t").chain(v.iter().copied()));
        let d = parse(&[]).unwrap().p;
        assert_eq!(d, PipelineArgs::default());
        assert_eq!(d.one(true).unwrap(), (GpuPipeline::Fragment, 1));
        for bad in ["0", "65", "-1", "two"] {
            assert!(parse(&["--gpu-tiles", bad]).is_err(), "{bad}");
        }
        assert!(parse(&["--gpu-pipeline", "vertex"]).is_err());
        let both = parse(&["--gpu-pipeline", "compute,fragment,compute"])
            .unwrap()
            .p;
        assert_eq!(
            both.pipelines().unwrap(),
            [GpuPipeline::Compute, GpuPipeline::Fragment]
        );
        let e = both.one(false).unwrap_err().to_string();
        assert!(e.contains("--gpu-pipeline compute,fragment"), "{e}");
        let compute = parse(&["--gpu-pipeline", "compute"]).unwrap().p;
        assert_eq!(compute.one(false).unwrap(), (GpuPipeline::Compute, 1));
        let e = compute.one(true).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(
            e.contains("--faithful") && e.contains("--gpu-pipeline compute"),
            "{e}"
        );
        let tiled = parse(&["--gpu-tiles", "4"]).unwrap().p;
        assert_eq!(tiled.one(false).unwrap(), (GpuPipeline::Fragment, 4));
        let e = tiled.one(true).unwrap_err().to_string();
        assert!(
            e.contains("--faithful") && e.contains("--gpu-tiles 4"),
            "{e}"
        );
        let t = parse(&["--gpu-tiles", "64", "--gpu-pipeline", "compute"])
            .unwrap()
            .p;
        let e = t.pipelines().unwrap_err().to_string();
        assert!(
            e.contains("--gpu-tiles 64") && e.contains("--gpu-pipeline compute"),
            "{e}"
        );
        // Beside fragment in a bench's list, the tiles split the fragment cells' quads.
        let t = parse(&["--gpu-tiles", "2", "--gpu-pipeline", "fragment,compute"])
            .unwrap()
            .p;
        assert_eq!(t.pipelines().unwrap().len(), 2);
        assert!(t.one(false).is_err());
    }
}
