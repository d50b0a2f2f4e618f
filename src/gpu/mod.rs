//! The GPU unit: an OpenGL context through EGL (headless) and the thesis' multipass
//! fragment-shader ray caster (sections 2.3, 3.3, 4.x.3), plus the OpenGL raster baseline.
//!
//! - [`context`]: the EGL device, surfaceless context and what `wattcast info` prints.
//! - [`program`]: the GLSL sources of `glsl/`, includes, the generated prelude, and
//!   programs whose declared uniforms are looked up when they are linked.
//! - [`layout`]: Equation 3-1 addressing, the triangle, normal and ray textures, and every
//!   structure's texture layout with its CPU decoder.
//! - [`texture`]: OpenGL textures (formats, creation, RGBA32F uploads); the layouts hold
//!   no GL.
//! - [`gl`]: the screen-aligned quad and the GL error check.
//! - [`record`]: the hit record, its channels and attachments, the miss record, the
//!   watertight test's constants.
//! - [`readback`]: colour attachments read back and assembled into a frame.
//! - [`targets`]: the render targets and framebuffers of one image size.
//! - [`programs`]: every program and its uniforms, the traversal passes, the generated
//!   defines, the cache of compiled variants.
//! - [`fragment`]: the thesis' fragment pipeline: ray generation, traversal passes with
//!   resume, masking and shading.
//! - [`probe`]: the bit-exactness probe's cases and answer; `probe_run` runs it on a
//!   context.
//! - [`compute`]: the compute pipeline (`GpuOptions::pipeline`): one dispatch per frame,
//!   each invocation casting its ray to the end with the fragment passes' traversal loops.
//! - [`raster`]: the raster baseline.
//! - `upload`: a structure's packed textures on the GPU and what its traversal pass binds.
//!
//! [`GpuSession`] keeps what it uploads: the triangles, normals and vertex buffer of each
//! mesh (keyed by the mesh's triangle array, which the session holds on to) and the packed
//! textures of each structure (keyed by the structure's identity, `accel::StructId`), so repeated
//! frames and image sizes reuse them. Upload happens before a frame's clock starts.
//!
//! [`GpuSession::render`] casts a camera's primary rays; [`GpuSession::trace_rays`] casts
//! given rays through the same traversal passes (the stress and differential tests).
//! `GpuOptions::intersect` picks the shaders' ray–triangle test: the thesis'
//! Möller–Trumbore, or the watertight test with conservative traversal decisions
//! (`glsl/intersect.glsl`). Sizes are checked against the GL limits before anything is
//! uploaded: every data texture's rows at the chosen width (Equation 3-1) against
//! `GL_MAX_TEXTURE_SIZE`, the image against [`GlInfo::max_image`]; each refusal is one line
//! naming the limit and the size needed. Indices of any size up to 2^31 - 3 x 2^23 are
//! stored exactly: as the thesis' floats below 2^24, as bit patterns from there on
//! ([`layout::texels::IndexCoding`], picked per structure; `GpuOptions::index_bits` forces
//! the bits).

pub mod compute;
pub mod context;
pub mod fragment;
pub mod gl;
pub mod layout;
pub mod probe;
mod probe_run;
pub mod program;
pub mod programs;
pub mod raster;
pub mod readback;
pub mod record;
pub mod ssbo;
pub mod targets;
pub mod texture;
mod upload;

use crate::accel::{bvh::Bvh, grid::Grid, kdtree::KdTree};
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::geom::{Hit, Ray, Triangle};
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use crate::scene::Mesh;
use context::GlContext;
pub use context::GlInfo;
use fragment::Cast;
use layout::texels::{IndexCoding, TexLayout, TriTexels};
use programs::Programs;
use raster::RasterMesh;
use std::sync::Arc;
use targets::Targets;
use texture::GlTexture;
use upload::{StructTex, Uploader};

/// What the GPU casts with.
#[derive(Clone, Copy)]
pub enum GpuTarget<'a> {
    Naive,
    Grid(&'a Grid),
    Kd(&'a KdTree),
    Bvh(&'a Bvh),
    /// The OpenGL raster baseline: the mesh drawn as triangles with a depth buffer.
    Raster,
}

impl<'a> From<&'a crate::accel::Built> for GpuTarget<'a> {
    fn from(b: &'a crate::accel::Built) -> GpuTarget<'a> {
        use crate::accel::Built;
        match b {
            Built::Naive(_) => GpuTarget::Naive,
            Built::Grid(g) => GpuTarget::Grid(g),
            Built::Kd(k) => GpuTarget::Kd(k),
            Built::Bvh(b) => GpuTarget::Bvh(b),
        }
    }
}

#[derive(Clone, Debug)]
pub struct GpuOptions {
    /// Maximum texture width for the data textures (Equation 3-1); default 4096.
    pub max_tex_width: u32,
    /// Loop iterations per traversal pass; default 2560 (the thesis' 256 x 10).
    pub iters_per_pass: u32,
    /// Upper bound on traversal passes per frame.
    pub max_passes: u32,
    /// `false` for `--no-resume`: one traversal pass only, as the thesis measured.
    pub resume: bool,
    /// The ray–triangle test of the traversal shaders (`--intersect`).
    pub intersect: Intersect,
    /// Draw ray generation, traversal and shading only over the scene's screen rectangle
    /// ([`RayGen::screen_rect`]), the rest cleared to a miss (same output). Off by default
    /// and in `--faithful`, on in [`GpuOptions::improved`].
    pub scissor: bool,
    /// Run the shading pass (and upload the normals it reads); `false` when only ids,
    /// depths or costs are wanted: the frame's `rgba` is then black.
    pub shade: bool,
    /// Kd-tree traversal (`--gpu-traversal`): the thesis' Kd-restart by default.
    pub kd_traversal: KdTraversal,
    /// BVH traversal (`--gpu-traversal`): the thesis' escape-index walk by default.
    pub bvh_traversal: BvhTraversal,
    /// Store every index as bits ([`layout::texels::IndexCoding::Bits`]) even where the
    /// thesis' floats are exact (every index below 2^24): off by default, where bits are used
    /// only by a structure that needs them; on, the layout of huge scenes on small ones
    /// (tests).
    pub index_bits: bool,
    /// Read each mark pass's occlusion query this many passes after issuing it
    /// (`--query-lag`), so that the GPU has passes queued instead of draining while the CPU
    /// waits for the count; 0, the default, is the thesis' loop (wait for each pass). The
    /// frame is the same bit for bit; up to this many idle passes may run after the last
    /// ray finishes.
    pub query_lag: u32,
    /// The precision of the traversal passes' intersection tests (`--gpu-precision`):
    /// `highp`, or `mediump` (an approximation where the renderer computes mediump with
    /// fewer bits, [`GpuSession::mediump_applies`]).
    pub precision: FloatPrecision,
    /// Read the frame back to the CPU after its passes (`true`, the default): the ids,
    /// distances, costs and shaded image of [`GpuFrame::frame`], timed apart as
    /// [`GpuFrame::readback_ms`]. `false` ends the frame on the GPU, as a displayed frame
    /// ends: [`GpuFrame::frame`] has no pixels and `readback_ms` is 0 (bench reads back only
    /// the frames it checks, `--check-every`).
    pub read_back: bool,
    /// The longest a traversal pass may take before the passes after it run fewer loop
    /// iterations (`--pass-ms-limit`), so that no draw outlasts a display driver's watchdog
    /// (Windows' is 2 s): [`PassLimit`].
    pub pass_limit: PassLimit,
    /// The fragment pipeline (the thesis', the default) or the compute one
    /// (`--gpu-pipeline`).
    pub pipeline: GpuPipeline,
    /// The fragment pipeline's quad split into this many tiles per side (`--gpu-tiles`,
    /// 1 to [`MAX_TILES`]), each with its own passes and occlusion query, so that a tile
    /// whose rays have finished stops being drawn (the thesis' future work, section 7.1,
    /// after Purcell et al.); 1, the default, is the thesis' one quad. The tiles split the
    /// scene's screen rectangle under [`GpuOptions::scissor`], else the image; the frame
    /// is the one quad's bit for bit (ids, depths and costs: every ray runs the same
    /// iterations). The tiles' passes are interleaved (see `fragment::pipeline`).
    pub tiles: u32,
}

/// The most tiles per side [`GpuOptions::tiles`] takes.
pub const MAX_TILES: u32 = 64;

/// How long one traversal pass may run ([`GpuOptions::pass_limit`]). A pass is timed from
/// the previous occlusion count read to its own (with `--query-lag 0` the pass and its mark
/// pass alone). A pass over the limit halves the iterations of every pass after it (down
/// to 1), so that later passes stay under it; the frame is the same, since each pass
/// resumes where the last stopped, in more passes. Not with `--no-resume` (one pass only,
/// the thesis' measurement): there a pass over the limit is only reported.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum PassLimit {
    /// [`PassLimit::HARDWARE_MS`] on a hardware renderer; none on a software one, which
    /// has no watchdog (llvmpipe's frames keep the thesis' iterations per pass).
    #[default]
    Auto,
    /// This many milliseconds, on any renderer.
    Ms(f64),
}

impl PassLimit {
    /// The automatic limit on hardware: half of Windows' 2 s display watchdog (TDR).
    pub const HARDWARE_MS: f64 = 1000.0;

    /// The limit in force on a renderer that is `software` or not, if any.
    pub fn ms(self, software: bool) -> Option<f64> {
        match (self, software) {
            (PassLimit::Ms(ms), _) => Some(ms),
            (PassLimit::Auto, false) => Some(PassLimit::HARDWARE_MS),
            (PassLimit::Auto, true) => None,
        }
    }
}

/// The float precision of the traversal shaders' intersection tests (`--gpu-precision`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum FloatPrecision {
    /// Float32 (`precision highp float`), as every other pass.
    #[default]
    Highp,
    /// Möller–Trumbore and the slab tests in `mediump` (at least 10 mantissa bits in
    /// OpenGL ES; desktop GLSL ignores precision qualifiers); indices and the traversal's
    /// state stay highp.
    Mediump,
}

impl FloatPrecision {
    pub fn name(self) -> &'static str {
        match self {
            FloatPrecision::Highp => "highp",
            FloatPrecision::Mediump => "mediump",
        }
    }
}

/// How the GPU casts its rays (`--gpu-pipeline`).
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    Hash,
    clap::ValueEnum,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum GpuPipeline {
    /// The thesis' design: a screen-aligned quad per pass, ray state in float textures,
    /// occlusion queries deciding when to stop ([`fragment`]).
    #[default]
    Fragment,
    /// One compute dispatch per frame: each invocation traverses its ray to the end over
    /// the same structure data, no loop limit, no ray state, no occlusion query.
    Compute,
}

impl GpuPipeline {
    pub const ALL: [GpuPipeline; 2] = [GpuPipeline::Fragment, GpuPipeline::Compute];

    pub fn name(self) -> &'static str {
        match self {
            GpuPipeline::Fragment => "fragment",
            GpuPipeline::Compute => "compute",
        }
    }
}

/// The kinds of GPU pass a frame's time is split into ([`PassTimes`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PassKind {
    /// Ray generation (`raygen.frag`); in the compute pipeline, part of its one dispatch,
    /// timed under [`PassKind::Trace`].
    RayGen,
    /// Traversal and intersection: every traversal pass, or the compute dispatch.
    Trace,
    /// The finished-ray mark passes with their occlusion queries (and stencil renumbering);
    /// none in the compute pipeline.
    Mark,
    /// Shading (`shade.frag`).
    Shade,
}

impl PassKind {
    pub const ALL: [PassKind; 4] = [
        PassKind::RayGen,
        PassKind::Trace,
        PassKind::Mark,
        PassKind::Shade,
    ];

    pub fn name(self) -> &'static str {
        match self {
            PassKind::RayGen => "raygen",
            PassKind::Trace => "trace",
            PassKind::Mark => "mark",
            PassKind::Shade => "shade",
        }
    }
}

/// A frame's GPU time by pass kind, in milliseconds, from timer queries around each pass
/// (a kind that did not run is 0).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct PassTimes {
    pub raygen_ms: f64,
    pub trace_ms: f64,
    pub mark_ms: f64,
    pub shade_ms: f64,
}

impl PassTimes {
    pub fn get(&self, kind: PassKind) -> f64 {
        match kind {
            PassKind::RayGen => self.raygen_ms,
            PassKind::Trace => self.trace_ms,
            PassKind::Mark => self.mark_ms,
            PassKind::Shade => self.shade_ms,
        }
    }

    pub fn add(&mut self, kind: PassKind, ms: f64) {
        match kind {
            PassKind::RayGen => self.raygen_ms += ms,
            PassKind::Trace => self.trace_ms += ms,
            PassKind::Mark => self.mark_ms += ms,
            PassKind::Shade => self.shade_ms += ms,
        }
    }

    /// The sum over every kind.
    pub fn total_ms(&self) -> f64 {
        PassKind::ALL.iter().map(|&k| self.get(k)).sum()
    }
}

/// The GPU Kd-tree traversals (`--gpu-traversal restart|short-stack`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum KdTraversal {
    /// Kd-restart (Foley and Sugerman 2005), the thesis' (`glsl/trace_kd.frag`).
    #[default]
    Restart,
    /// Kd-restart with a two-entry short stack (Horn et al. 2007), restarting only when the
    /// stack underflows (`glsl/trace_kd_shortstack.frag`).
    ShortStack,
}

/// The GPU BVH traversals (`--gpu-traversal escape|ordered`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BvhTraversal {
    /// The escape-index walk of Figure 4-14, the thesis' (`glsl/trace_bvh.frag`).
    #[default]
    Escape,
    /// Stackless, nearer child first: the tree threaded once per ray-direction octant,
    /// each thread walked as Figure 4-14 (`glsl/trace_bvh_ordered.frag`).
    Ordered,
}

/// Loop iterations per traversal pass in the improved mode, picked from a measurement on
/// llvmpipe (Mesa 22.3.6, LLVM 15, 2 shared cores; `cargo test --test gpu_traversal --
/// --ignored measure`, bunny, default view, fastest of 2-3 frames, ms per frame):
///
/// | 512x512      | 16   | 64  | 256 | 1024 | 2560 | 16384 | 65536 |
/// |--------------|------|-----|-----|------|------|-------|-------|
/// | grid         | 837  | 576 | 546 | 578  | 494  | 613   | 546   |
/// | kd (restart) | 1159 | 759 | 629 | 594  | 554  | 541   | 449   |
/// | kd short-stack | 586 | 560 | 279 | 291 | 276  | 276   | 324   |
/// | bvh (escape) | 579  | 335 | 380 | 303  | 322  | 340   | 302   |
/// | bvh ordered  | 300  | 236 | 221 | 179  | 214  | 224   | 219   |
///
/// Below 256 the extra passes cost up to twice the frame; from about 1024 on every
/// structure finishes the bunny in one or two passes and the cost is flat, within this
/// machine's run-to-run noise (15-30 %). 2560 is the smallest value on that plateau with
/// which every structure finishes the bunny and the dragon in one pass at 512 and 1024
/// (Kd-restart needs two at 1024 iterations), so the measurement keeps the thesis' value:
/// nothing above it was measurably faster, and a longer pass only risks a driver's
/// watchdog on a real GPU.
pub const IMPROVED_ITERS_PER_PASS: u32 = 2560;

impl GpuOptions {
    /// The improved mode's defaults (what `wattcast render` uses without `--faithful`):
    /// scissoring on and the measured `--iters-per-pass`; the traversals stay the thesis'.
    pub fn improved() -> GpuOptions {
        GpuOptions {
            scissor: true,
            iters_per_pass: IMPROVED_ITERS_PER_PASS,
            ..Default::default()
        }
    }
}

impl Default for GpuOptions {
    fn default() -> Self {
        GpuOptions {
            max_tex_width: 4096,
            iters_per_pass: 2560,
            max_passes: 10_000,
            resume: true,
            intersect: Intersect::Mt,
            scissor: false,
            shade: true,
            kd_traversal: KdTraversal::Restart,
            bvh_traversal: BvhTraversal::Escape,
            index_bits: false,
            query_lag: 0,
            precision: FloatPrecision::Highp,
            read_back: true,
            pass_limit: PassLimit::Auto,
            pipeline: GpuPipeline::Fragment,
            tiles: 1,
        }
    }
}

/// The answers for given rays ([`GpuSession::trace_rays`]).
#[derive(Clone, Debug, PartialEq)]
pub struct GpuRays {
    /// The closest hit of ray `k` (for a ray cut off by `--max-passes` or `--no-resume`, the
    /// closest found so far), `None` for a miss or for a ray with a non-finite component.
    pub hits: Vec<Option<Hit>>,
    /// Rays still active after the last pass.
    pub unfinished: u64,
    /// Traversal passes run (the most any batch of rays needed; see
    /// [`TRACE_RAYS_BATCH_SIDE`]).
    pub passes: u32,
}

/// [`GpuSession::trace_rays`] casts at most this many rays squared in one batch (the ray
/// textures and render targets are at most this many texels wide and high).
pub const TRACE_RAYS_BATCH_SIDE: u32 = 1024;

/// The clock that timed a GPU frame: its passes from ray generation to the shading pass
/// into the displayed image (the raster baseline: its draw), ended by the GPU, read-back
/// excluded. `gpu-timer` or `finish` in `frames.csv` and `results.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameClockKind {
    /// The GPU's own clock: two `GL_TIMESTAMP` queries around the passes
    /// ([`GpuFrame::gpu_ms`]).
    GpuTimer,
    /// The wall clock from a `glFinish` before the first pass to one after the last
    /// ([`GpuFrame::wall_ms`]), where the context has no usable timer.
    Finish,
}

impl FrameClockKind {
    pub fn name(self) -> &'static str {
        match self {
            FrameClockKind::GpuTimer => "gpu-timer",
            FrameClockKind::Finish => "finish",
        }
    }
}

/// One GPU frame and what it cost.
pub struct GpuFrame {
    /// Primitive ids, distances, the shaded image, and per-pixel loop iterations summed over
    /// passes (raster: fragments rasterised per pixel). Without read-back
    /// ([`GpuOptions::read_back`] false) it has the image's size and no pixels (every
    /// buffer empty).
    pub frame: Frame,
    /// Whether the frame was read back ([`GpuOptions::read_back`]).
    pub read_back: bool,
    /// Traversal passes until no ray was active, or all that ran when rays stayed active
    /// (1 for the raster baseline): the same whatever [`GpuOptions::query_lag`]. With
    /// [`GpuOptions::tiles`], the most passes any tile needed (the one quad's count).
    pub passes: u32,
    /// Passes issued after the last ray finished, before its count was read (only with a
    /// [`GpuOptions::query_lag`]); they run no fragment. With tiles, summed over the tiles.
    pub idle_passes: u32,
    /// Traversal passes after which the iterations per pass were halved, each having taken
    /// longer than the [`GpuOptions::pass_limit`] (0 in a frame whose passes stayed under it).
    pub pass_splits: u32,
    /// Rays still active after the last pass (cut off by `--no-resume` or `--max-passes`):
    /// their pixels hold the closest hit found so far, or a miss. Where the occlusion query
    /// counts samples (desktop GL) this is the last query's count; on OpenGL ES, whose query
    /// says only whether any ray is active, it is counted in the read-back, and a frame not
    /// read back says 1 for "some rays unfinished" (0: none).
    pub unfinished: u64,
    /// The pixels of those rays (`y * width + x`, rows from the top), ascending; empty
    /// without read-back.
    pub unfinished_px: Vec<u32>,
    /// GPU time of the frame's passes from the GPU timer (`context::GpuTimer`), where the
    /// context has one and its answer is plausible.
    pub gpu_ms: Option<f64>,
    /// Wall time from the first pass to a `glFinish` after the last (upload and read-back
    /// excluded).
    pub wall_ms: f64,
    /// Wall time of the read-back for the checks, apart from the frame's time: reading the
    /// render targets to the CPU and assembling [`GpuFrame::frame`] (the raster baseline:
    /// also the untimed depth-complexity draw that makes its cost map). 0 without read-back.
    /// `WATTCAST_TEST_READBACK_DELAY_MS` (test-only) adds a sleep inside it.
    pub readback_ms: f64,
    /// The frame's GPU time by pass kind: in the fragment pipeline, from `GL_TIMESTAMP`
    /// counters between its passes, read after the frame (`fragment::timing`); their sum is
    /// the frame's [`GpuFrame::gpu_ms`] up to the state changes just inside its timer.
    /// None where the context has no timestamps ([`context::TimerKind::Timestamp`]) or the
    /// frame no GPU time, and for the raster baseline (one draw: its time is `gpu_ms`).
    pub pass_times: Option<PassTimes>,
}

impl GpuFrame {
    /// The frame's time in milliseconds and the clock that gave it: the GPU timer where it
    /// gave a time ([`GpuFrame::gpu_ms`]), else the `glFinish`-ended wall time.
    pub fn frame_ms(&self) -> (f64, FrameClockKind) {
        match self.gpu_ms {
            Some(g) => (g, FrameClockKind::GpuTimer),
            None => (self.wall_ms, FrameClockKind::Finish),
        }
    }
}

/// A mesh's uploads, kept while the session holds its triangle array.
struct MeshEntry {
    tris: Arc<[Triangle]>,
    /// Uploaded on the first frame that shades.
    normals: Option<GlTexture>,
    raster: Option<RasterMesh>,
    layout: TexLayout,
    last_use: u64,
}

impl MeshEntry {
    /// # Safety
    /// The objects must belong to `gl` and not be used afterwards.
    unsafe fn delete(&self, gl: &glow::Context) {
        unsafe {
            if let Some(n) = &self.normals {
                n.delete(gl);
            }
            if let Some(r) = &self.raster {
                r.delete(gl);
            }
        }
    }
}

struct StructEntry {
    /// The mesh's triangles: held, so the array cannot be freed and its address reused.
    tris: Arc<[Triangle]>,
    key: (upload::Key, u32),
    tex: StructTex,
    /// How `tex` stores integers.
    coding: IndexCoding,
    last_use: u64,
}

impl StructEntry {
    /// # Safety
    /// As [`MeshEntry::delete`].
    unsafe fn delete(&self, gl: &glow::Context) {
        for t in self.tex.textures() {
            unsafe { t.delete(gl) };
        }
    }
}

const MAX_MESHES: usize = 4;
const MAX_STRUCTS: usize = 8;

/// Make room for one more entry in a cache of at most `max`: the least recently used entry
/// (by `last_use`), removed, when the cache is full.
fn evict<T>(cache: &mut Vec<T>, max: usize, last_use: impl Fn(&T) -> u64) -> Option<T> {
    if cache.len() < max {
        return None;
    }
    let old = (0..cache.len())
        .min_by_key(|&k| last_use(&cache[k]))
        .expect("not empty");
    Some(cache.swap_remove(old))
}

/// The options every cast checks: at least one loop iteration and one pass.
fn check_passes(opts: &GpuOptions) -> Result<()> {
    if opts.iters_per_pass == 0 {
        return Err(Error::input("--iters-per-pass: must be at least 1"));
    }
    if opts.max_passes == 0 {
        return Err(Error::input("--max-passes: must be at least 1"));
    }
    if !(1..=MAX_TILES).contains(&opts.tiles) {
        return Err(Error::input(format!(
            "--gpu-tiles: {} tiles per side; it takes 1 to {MAX_TILES}",
            opts.tiles
        )));
    }
    Ok(())
}

/// A GL context and the data uploaded for the scenes it has seen.
pub struct GpuSession {
    // Field order is drop order: GL objects are released in `Drop` before the context goes.
    progs: Programs,
    targets: Option<Targets>,
    /// The compute pipeline's programs and images.
    compute: compute::Compute,
    meshes: Vec<MeshEntry>,
    structs: Vec<StructEntry>,
    /// Structures packed and uploaded so far (cache misses).
    uploads: u64,
    clock: u64,
    ctx: GlContext,
}

impl GpuSession {
    /// Open a headless context (EGL device platform, surfaceless).
    pub fn open() -> Result<GpuSession> {
        Self::from_context(GlContext::open()?)
    }

    /// [`GpuSession::open`] on the device, API and rounding of `sel` rather than the
    /// process's selection (tests compare the profiles in one process).
    pub fn open_with(sel: &context::Selection) -> Result<GpuSession> {
        Self::from_context(GlContext::open_with(sel)?)
    }

    /// The session on `ctx`, whose bit-exactness is measured first ([`probe_run::run`], stored
    /// in [`GlInfo::exactness`]).
    fn from_context(mut ctx: GlContext) -> Result<GpuSession> {
        let progs = Programs::new(&ctx.gl)?;
        let t0 = std::time::Instant::now();
        ctx.info.exactness = probe_run::run(&ctx.gl, &ctx.info, progs.vao);
        log::debug!(
            "bit-exactness probe: {} ({:.1} ms)",
            ctx.info.exactness,
            t0.elapsed().as_secs_f64() * 1e3
        );
        Ok(GpuSession {
            progs,
            targets: None,
            compute: compute::Compute::default(),
            meshes: Vec::new(),
            structs: Vec::new(),
            uploads: 0,
            clock: 0,
            ctx,
        })
    }

    /// "OpenGL 4.5 (Core Profile) Mesa ..., llvmpipe ..." (or "OpenGL ES 3.2 Mesa ...,
    /// llvmpipe ..."): the renderer every report names.
    /// How many structures this session has packed and uploaded: a frame of a structure
    /// already uploaded (at the same texture width) adds none.
    pub fn uploads(&self) -> u64 {
        self.uploads
    }

    /// The compute pipeline's cast work group from now on (same frames; see
    /// [`compute::CastShape`]).
    pub fn set_cast_shape(&mut self, shape: compute::CastShape) {
        self.compute.shape = shape;
    }

    /// Whether the compute pipeline's casts read the structure from its textures (the
    /// default) or from shader storage buffer copies of them (same frames; see
    /// [`compute::CastFetch`]).
    pub fn set_cast_fetch(&mut self, fetch: compute::CastFetch) {
        self.compute.fetch = fetch;
    }

    pub fn renderer(&self) -> String {
        let i = &self.ctx.info;
        let perturbed = if i.perturbed {
            " (perturbed division)"
        } else {
            ""
        };
        match i.gl_version.starts_with("OpenGL") {
            // "OpenGL ES 3.2 Mesa 22.3.6": ES names itself.
            true => format!("{}, {}{perturbed}", i.gl_version, i.renderer),
            false => format!("OpenGL {}, {}{perturbed}", i.gl_version, i.renderer),
        }
    }

    /// Everything `wattcast info` prints (its `Display` is one line per item).
    pub fn info(&self) -> &GlInfo {
        &self.ctx.info
    }

    /// The mantissa bits this renderer's `mediump` arithmetic keeps, measured by a probe
    /// (`glsl/probe_mediump.frag`) rather than taken from `glGetShaderPrecisionFormat`,
    /// which llvmpipe answers with 10 in desktop GL too, where it computes 23.
    pub fn mediump_bits(&mut self) -> Result<u32> {
        programs::mediump_bits(&self.ctx.gl, &self.ctx.info, &mut self.progs)
    }

    /// Whether `--gpu-precision mediump` can change a frame here: an OpenGL ES context
    /// (desktop GLSL ignores precision qualifiers) whose mediump arithmetic keeps fewer
    /// bits than float32's 23, as measured ([`GpuSession::mediump_bits`]). `Err` names why
    /// not.
    pub fn mediump_applies(&mut self) -> std::result::Result<u32, String> {
        if !self.ctx.info.es {
            return Err("desktop GLSL ignores precision qualifiers (mediump needs --gl es)".into());
        }
        match self.mediump_bits() {
            Ok(b) if b < 23 => Ok(b),
            Ok(b) => Err(format!(
                "{} computes mediump floats with {b} mantissa bits, as highp (it reports {}), so precision qualifiers change nothing",
                self.ctx.info.renderer,
                self.ctx.info.float_bits.map_or("nothing".to_string(), |(_, m)| m.to_string())
            )),
            Err(e) => Err(format!("the mediump probe failed: {e}")),
        }
    }

    /// Compile every program of the GPU unit (a check; rendering compiles on first use).
    pub fn compile_all(&mut self) -> Result<()> {
        // The traversal passes in both variants (Möller–Trumbore and watertight), each with
        // both texel addressings (a power-of-two width, and any other) in the thesis' index
        // coding, and with the power-of-two one in the bit coding.
        // And in mediump, with the thesis' coding.
        let variants = [
            (4096, IndexCoding::Float, FloatPrecision::Highp),
            (3, IndexCoding::Float, FloatPrecision::Highp),
            (4096, IndexCoding::Bits, FloatPrecision::Highp),
            (4096, IndexCoding::Float, FloatPrecision::Mediump),
        ];
        for (width, coding, precision) in variants {
            self.progs.set_tex_width(width);
            self.progs.set_coding(coding);
            self.progs.set_precision(precision);
            for mode in Intersect::ALL {
                self.progs.set_intersect(mode);
                for spec in programs::ALL_PROGRAMS {
                    self.progs.get(&self.ctx.gl, &self.ctx.info, spec)?;
                }
            }
        }
        self.progs.set_coding(IndexCoding::Float);
        self.progs.set_precision(FloatPrecision::Highp);
        self.progs.set_intersect(Intersect::Mt);
        // The compute pipeline's programs in the same variants, where the context has
        // compute shaders.
        if program::compute_available(&self.ctx.info).is_ok() {
            for (width, coding, precision) in variants {
                for intersect in Intersect::ALL {
                    let opts = GpuOptions {
                        intersect,
                        precision,
                        ..GpuOptions::default()
                    };
                    let (gl, info) = (&self.ctx.gl, &self.ctx.info);
                    self.compute.compile_all(gl, info, width, coding, &opts)?;
                }
            }
        }
        Ok(())
    }

    /// Compile `text` in place of the GLSL file `frag` (e.g. "trace_kd.frag", includes and
    /// generated constants as usual): `Ok` or the driver's complaint with file names and
    /// lines. For shader development and the tests.
    pub fn check_glsl(&self, frag: &str, text: &str) -> Result<()> {
        self.progs.check(&self.ctx.gl, &self.ctx.info, frag, text)
    }

    /// The packed textures this session would upload for `target` (for the round-trip tests
    /// and for sizing reports); `None` for the raster baseline.
    pub fn texture_bytes(
        mesh: &Mesh,
        target: &GpuTarget<'_>,
        max_tex_width: u32,
    ) -> Result<Option<usize>> {
        let layout = TexLayout::new(max_tex_width)?;
        let tri = |t: &TriTexels| t.v.iter().map(|x| x.bytes(layout)).sum::<usize>();
        Ok(match target {
            GpuTarget::Naive => Some(tri(&layout::naive::pack(mesh)?.tris)),
            GpuTarget::Grid(g) => {
                let p = layout::grid::pack(g, &mesh.tris)?;
                Some(p.cells.bytes(layout) + tri(&p.tris))
            }
            GpuTarget::Kd(k) => {
                let p = layout::kd::pack(k, &mesh.tris)?;
                Some(p.nodes.bytes(layout) + tri(&p.tris))
            }
            GpuTarget::Bvh(b) => {
                let p = layout::bvh::pack(b, &mesh.tris)?;
                Some(p.tex.iter().map(|t| t.bytes(layout)).sum())
            }
            GpuTarget::Raster => None,
        })
    }

    /// The data textures' layout for `opts.max_tex_width`, checked against the GL limit.
    fn data_layout(&self, opts: &GpuOptions) -> Result<TexLayout> {
        let layout = TexLayout::new(opts.max_tex_width)?;
        let max = self.ctx.info.max_texture_size;
        if layout.width > max {
            return Err(Error::unavailable(format!(
                "--max-tex-width {}: this GPU's GL_MAX_TEXTURE_SIZE is {max}",
                layout.width
            )));
        }
        Ok(layout)
    }

    /// Render one frame of `mesh` with `target` from `cam`. A lost context (a GPU reset,
    /// [`GlContext::check_reset`]) is [`Error::GpuLost`], for this frame and every later
    /// one: the session must be replaced.
    pub fn render(
        &mut self,
        mesh: &Mesh,
        target: GpuTarget<'_>,
        cam: &RayGen,
        opts: &GpuOptions,
    ) -> Result<GpuFrame> {
        self.ctx.alive()?;
        let frame = self.render_frame(mesh, target, cam, opts);
        self.ctx.check_reset()?;
        frame
    }

    /// [`GpuSession::render`] before the context is checked.
    fn render_frame(
        &mut self,
        mesh: &Mesh,
        target: GpuTarget<'_>,
        cam: &RayGen,
        opts: &GpuOptions,
    ) -> Result<GpuFrame> {
        check_passes(opts)?;
        let new_traversal = match target {
            GpuTarget::Kd(_) => opts.kd_traversal != KdTraversal::Restart,
            GpuTarget::Bvh(_) => opts.bvh_traversal != BvhTraversal::Escape,
            _ => false,
        };
        if new_traversal && opts.intersect != Intersect::Mt {
            return Err(Error::input(
                "--gpu-traversal short-stack/ordered: only with --intersect mt (the watertight rules are the thesis traversals' only)",
            ));
        }
        let layout = self.data_layout(opts)?;
        // The image size against the GL limits before anything is uploaded.
        self.ctx.info.check_image(cam.width, cam.height)?;
        self.clock += 1;
        let raster = matches!(target, GpuTarget::Raster);
        let mi = self.mesh_entry(mesh, layout, raster, opts.shade)?;
        let compute = opts.pipeline == GpuPipeline::Compute && !raster;
        if !compute {
            self.ensure_targets(cam.width, cam.height)?;
        }
        if raster {
            let rm = self.meshes[mi]
                .raster
                .as_ref()
                .expect("raster mesh uploaded");
            let t = self.targets.as_ref().expect("targets were just made");
            let (gl, info) = (&self.ctx.gl, &self.ctx.info);
            // Primitive ids are the only integers the raster pass writes.
            let coding = IndexCoding::for_max(mesh.tris.len(), opts.index_bits, "raster")?;
            let rb = opts.read_back;
            return raster::draw(gl, info, &mut self.progs, t, (rm, mesh), cam, coding, rb);
        }
        let ordered = opts.bvh_traversal == BvhTraversal::Ordered;
        let si = self.struct_entry(mesh, &target, layout, (ordered, opts.index_bits))?;
        let rect = if opts.scissor {
            cam.screen_rect(&mesh.bounds)
        } else {
            Some((0, 0, cam.width, cam.height))
        };
        let s = &self.structs[si];
        let data = s.tex.trace_data(opts.kd_traversal, s.coding);
        let c = Cast {
            data: &data,
            normals: self.meshes[mi].normals.as_ref(),
            tex_width: layout.width,
            cam: Some(cam),
            rect,
        };
        let (gl, info) = (&self.ctx.gl, &self.ctx.info);
        if compute {
            let rays = compute::Rays::Camera(cam);
            let size = (cam.width, cam.height);
            return compute::cast(gl, info, &mut self.compute, &c, rays, size, opts);
        }
        let t = self.targets.as_ref().expect("targets were just made");
        fragment::cast(gl, info, &mut self.progs, t, &c, opts)
    }

    /// Cast the given `rays` (any origins and directions, e.g. the stress and differential
    /// tests' rays) through the traversal pass of `target`, exactly as [`GpuSession::render`]
    /// casts a camera's: the rays are written into the ray textures in place of the ray
    /// generation pass (layout: [`layout::texels::ray_texels`]), then the same traversal passes
    /// run with resume and masking; no shading. `opts.intersect` picks the triangle test.
    /// Rays go in batches of at most [`TRACE_RAYS_BATCH_SIDE`] squared, each laid out as
    /// an image of `w` x `h` texels with `w h - n < h` copies of the last ray as padding.
    /// A ray with a non-finite origin or direction component, or whose direction moves along
    /// no axis (every component zero or of magnitude at most 2^-128), is not cast: its
    /// answer is `None` (what every CPU caster answers for it, but for a direction made of
    /// subnormal components only, which the CPU's test may still find a hit along).
    pub fn trace_rays(
        &mut self,
        mesh: &Mesh,
        target: GpuTarget<'_>,
        rays: &[Ray],
        opts: &GpuOptions,
    ) -> Result<GpuRays> {
        if matches!(target, GpuTarget::Raster) {
            return Err(Error::input(
                "trace_rays: the raster baseline casts no given rays (use naive, grid, kd or bvh)",
            ));
        }
        check_passes(opts)?;
        self.ctx.alive()?;
        let layout = self.data_layout(opts)?;
        let mut out = GpuRays {
            hits: vec![None; rays.len()],
            unfinished: 0,
            passes: 0,
        };
        // Not cast: a non-finite ray, and one that moves along no axis (every component
        // zero or below 2^-128): every traversal would wait for it for ever.
        let finite = |r: &Ray| {
            r.o.is_finite() && r.d.is_finite() && !(r.parallel[0] && r.parallel[1] && r.parallel[2])
        };
        let cast: Vec<usize> = (0..rays.len()).filter(|&k| finite(&rays[k])).collect();
        if cast.is_empty() {
            return Ok(out);
        }
        self.clock += 1;
        let opts = GpuOptions {
            shade: false,
            scissor: false,
            ..opts.clone()
        };
        let ordered = opts.bvh_traversal == BvhTraversal::Ordered;
        let si = self.struct_entry(mesh, &target, layout, (ordered, opts.index_bits))?;
        let coding = self.structs[si].coding;
        let (lw, lh) = self.ctx.info.max_image();
        let side = TRACE_RAYS_BATCH_SIDE.min(lw).min(lh).max(1) as usize;
        for batch in cast.chunks(side * side) {
            let batch_rays: Vec<Ray> = batch.iter().map(|&k| rays[k]).collect();
            let got = self.trace_batch(si, &batch_rays, side, layout, &opts);
            self.ctx.check_reset()?;
            let (hits, f) = got?;
            out.passes = out.passes.max(f.passes);
            for (r, &k) in hits.chunks(4).zip(batch) {
                let prim = coding.get(r[record::HIT_PRIM]);
                if prim >= 0 {
                    out.hits[k] = Some(Hit {
                        t: r[record::HIT_T],
                        prim: prim as u32,
                    });
                }
                if r[record::HIT_DONE] == record::HIT_ACTIVE {
                    out.unfinished += 1;
                }
            }
        }
        Ok(out)
    }

    /// Cast one batch of `rays` (at most `side` squared) through the structure `si`: the
    /// result records in ray order (four floats each), and the frame.
    fn trace_batch(
        &mut self,
        si: usize,
        rays: &[Ray],
        side: usize,
        layout: TexLayout,
        opts: &GpuOptions,
    ) -> Result<(Vec<f32>, GpuFrame)> {
        let n = rays.len();
        let h = n.div_ceil(side);
        let w = n.div_ceil(h);
        self.ensure_targets(w as u32, h as u32)?;
        let texels = layout::texels::ray_texels(rays, w, h);
        let gl = &self.ctx.gl;
        let t = self.targets.as_ref().expect("targets were just made");
        // SAFETY: the ray textures are w x h RGBA32F targets of this context.
        unsafe {
            for (tex, data) in t.rays.iter().zip(&texels) {
                texture::write_rgba32f(gl, *tex, w as u32, h as u32, data);
            }
        }
        let s = &self.structs[si];
        let data = s.tex.trace_data(opts.kd_traversal, s.coding);
        let c = Cast {
            data: &data,
            normals: None,
            tex_width: layout.width,
            cam: None,
            rect: Some((0, 0, w as u32, h as u32)),
        };
        if opts.pipeline == GpuPipeline::Compute {
            let (rays, size) = (compute::Rays::Given(&t.rays), (w as u32, h as u32));
            let quiet = GpuOptions {
                read_back: false,
                ..opts.clone()
            };
            let f = compute::cast(
                gl,
                &self.ctx.info,
                &mut self.compute,
                &c,
                rays,
                size,
                &quiet,
            )?;
            // SAFETY: the cast just ran on this context at this size.
            let mut result = unsafe { compute::read_result(gl, &self.compute)? };
            result.truncate(n * 4);
            return Ok((result, f));
        }
        let f = fragment::cast(gl, &self.ctx.info, &mut self.progs, t, &c, opts)?;
        let attachment = glow::COLOR_ATTACHMENT0 + record::OUT_RESULT as u32;
        // SAFETY: the result texture is attachment `OUT_RESULT` of the traversal framebuffers.
        let mut result =
            unsafe { readback::read_f32(gl, t.trace_fbo[0], attachment, w as u32, h as u32, 4) };
        result.truncate(n * 4);
        Ok((result, f))
    }

    fn ensure_targets(&mut self, w: u32, h: u32) -> Result<()> {
        if let Some(t) = &self.targets {
            if t.width == w && t.height == h {
                return Ok(());
            }
            // SAFETY: the targets belong to this context and are not used again.
            unsafe { t.delete(&self.ctx.gl) };
            self.targets = None;
        }
        self.targets = Some(Targets::new(&self.ctx.gl, &self.ctx.info, w, h)?);
        Ok(())
    }

    fn uploader(&self, layout: TexLayout) -> Uploader<'_> {
        Uploader {
            gl: &self.ctx.gl,
            layout,
            max_size: self.ctx.info.max_texture_size,
        }
    }

    /// The cache entry of `mesh` at `layout`, with its normals (for a shaded ray-cast frame)
    /// or its vertex buffer (`raster`) uploaded.
    fn mesh_entry(
        &mut self,
        mesh: &Mesh,
        layout: TexLayout,
        raster: bool,
        shade: bool,
    ) -> Result<usize> {
        let pos = self
            .meshes
            .iter()
            .position(|m| Arc::ptr_eq(&m.tris, &mesh.tris) && m.layout == layout);
        let k = match pos {
            Some(k) => k,
            None => {
                if let Some(m) = evict(&mut self.meshes, MAX_MESHES, |m| m.last_use) {
                    // SAFETY: objects of this context, dropped from the cache.
                    unsafe { m.delete(&self.ctx.gl) };
                }
                self.meshes.push(MeshEntry {
                    tris: mesh.tris.clone(),
                    normals: None,
                    raster: None,
                    layout,
                    last_use: self.clock,
                });
                self.meshes.len() - 1
            }
        };
        self.meshes[k].last_use = self.clock;
        if shade && !raster && self.meshes[k].normals.is_none() {
            let normals = layout::texels::pack_normals(&mesh.tris)?;
            let n = self.uploader(layout).upload(&normals, "normals")?;
            self.meshes[k].normals = Some(n);
        }
        if raster && self.meshes[k].raster.is_none() {
            let rm = RasterMesh::upload(&self.ctx.gl, mesh)?;
            self.meshes[k].raster = Some(rm);
        }
        Ok(k)
    }

    /// The cache entry of `target`'s textures over `mesh` at `layout` (`variant`: the
    /// ordered BVH layout, and indices as bits, as `Uploader::structure` takes them), packed
    /// and uploaded unless cached.
    fn struct_entry(
        &mut self,
        mesh: &Mesh,
        target: &GpuTarget<'_>,
        layout: TexLayout,
        variant: (bool, bool),
    ) -> Result<usize> {
        let key = (upload::key(mesh, target, variant), layout.width);
        // Every texture of the structure against GL_MAX_TEXTURE_SIZE before any is uploaded.
        for (what, n) in upload::texel_counts(mesh, target) {
            layout::texels::check_fits(n, layout, self.ctx.info.max_texture_size, what)?;
        }
        let clock = self.clock;
        if let Some(k) = self
            .structs
            .iter()
            .position(|s| s.key == key && Arc::ptr_eq(&s.tris, &mesh.tris))
        {
            self.structs[k].last_use = clock;
            return Ok(k);
        }
        let (tex, coding) = self.uploader(layout).structure(mesh, target, variant)?;
        self.uploads += 1;
        if let Some(s) = evict(&mut self.structs, MAX_STRUCTS, |s| s.last_use) {
            // SAFETY: objects of this context, dropped from the cache (with the compute
            // pipeline's buffer copies, which may copy them).
            unsafe {
                s.delete(&self.ctx.gl);
                self.compute.forget_buffers(&self.ctx.gl);
            }
        }
        self.structs.push(StructEntry {
            tris: mesh.tris.clone(),
            key,
            tex,
            coding,
            last_use: clock,
        });
        Ok(self.structs.len() - 1)
    }
}

impl Drop for GpuSession {
    fn drop(&mut self) {
        let gl = &self.ctx.gl;
        // SAFETY: every object belongs to this context, which is still current.
        unsafe {
            if let Some(t) = &self.targets {
                t.delete(gl);
            }
            for m in &self.meshes {
                m.delete(gl);
            }
            for s in &self.structs {
                s.delete(gl);
            }
            self.compute.delete(gl);
            self.progs.delete(gl);
        }
    }
}

#[cfg(test)]
mod pass_limit_tests {
    use super::PassLimit;

    #[test]
    fn the_automatic_limit_applies_to_hardware_only() {
        assert_eq!(PassLimit::Auto.ms(false), Some(PassLimit::HARDWARE_MS));
        assert_eq!(PassLimit::Auto.ms(true), None);
        assert_eq!(PassLimit::Ms(5.0).ms(true), Some(5.0));
        assert_eq!(PassLimit::Ms(0.0).ms(false), Some(0.0));
    }
}

/// Shared by the packing round-trip tests: meshes, rays, and the agreement rule.
#[cfg(test)]
pub(crate) mod testkit {
    use super::layout::bvh::BvhWalk;
    use super::layout::kd::KdPack;
    use super::TexLayout;
    use crate::accel::{bvh::Bvh, kdtree::KdTree, Accel, BuildParams, Counters, Method};
    use crate::base::camera::Camera;
    use crate::base::geom::{Hit, Ray, Triangle, Vec3};
    use crate::base::intersect::{moller_trumbore, Intersect};
    use crate::scene::Mesh;

    /// The coarse Stanford bunny shipped in `scenes/` and a few random soups.
    pub fn meshes() -> Vec<Mesh> {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bun_zipper_res4.ply");
        let mut v =
            vec![crate::scene::load::load_file(&path).expect("scenes/bun_zipper_res4.ply loads")];
        for (seed, n, size) in [
            (11, 1, 0.5),
            (12, 2, 0.5),
            (13, 40, 0.3),
            (14, 600, 0.1),
            (15, 3000, 0.4),
        ] {
            v.push(crate::scene::soup::soup(seed, n, size));
        }
        v
    }

    /// The primary rays of a 40 x 40 image from the default view and two turned views, and
    /// random rays through the unit cube.
    pub fn rays(mesh: &Mesh) -> Vec<Ray> {
        let mut rays = crate::scene::soup::rays(7, 1500);
        for deg in [0.0, 33.0, 90.0] {
            let g = Camera::default_for(&mesh.bounds)
                .rotated(deg)
                .raygen(40, 40)
                .unwrap();
            for j in 0..40 {
                for i in 0..40 {
                    rays.push(g.ray(i, j));
                }
            }
        }
        rays
    }

    /// `want` and `got` agree: the same hit, or hits at exactly the same distance on two
    /// primitives that both really are hit there (a tie visited in another order).
    pub fn agree(mesh: &Mesh, ray: &Ray, want: Option<Hit>, got: Option<Hit>) -> bool {
        match (want, got) {
            (None, None) => true,
            (Some(w), Some(g)) if w == g => true,
            (Some(w), Some(g)) => {
                w.t == g.t && moller_trumbore(ray, &mesh.tris[g.prim as usize]) == Some(g.t)
            }
            _ => false,
        }
    }

    /// The default build parameters but for the build method.
    fn with_method(method: Method) -> BuildParams {
        BuildParams {
            method,
            ..Default::default()
        }
    }

    /// [`check_decoder`] over the faithful (default) and the SAH BVH builds, and
    /// [`check_resume`] over the faithful one, for the BVH texture layout `pack`.
    pub fn check_bvh_layout<P: BvhWalk>(
        pack: impl Fn(&Bvh, &[Triangle]) -> crate::base::error::Result<P>,
    ) {
        check_decoder(
            &[Method::Faithful, Method::Sah].map(with_method),
            &[4096, 3],
            Cost::Unchecked,
            |mesh, params| {
                let bvh = Bvh::build_with(mesh, params);
                let p = pack(&bvh, &mesh.tris).unwrap();
                (bvh, p)
            },
            |p, l, ray| p.intersect(l, ray, u32::MAX),
        );
        check_resume(
            |mesh| pack(&Bvh::build(mesh), &mesh.tris).unwrap(),
            |p, l, ray, iters| p.intersect(l, ray, iters),
        );
    }

    /// [`check_decoder`] over the faithful (default) kd-tree build, the faithful build with
    /// leaves of 2 and the SAH build, and [`check_resume`] over the faithful one, for the
    /// node texels of Figure 4-8 packed by `pack` and walked in passes by `intersect`.
    pub fn check_kd_layout(
        pack: impl Fn(&KdTree, &[Triangle]) -> crate::base::error::Result<KdPack>,
        intersect: impl Fn(&KdPack, TexLayout, &Ray, u32) -> (Option<Hit>, u64),
    ) {
        let leaves_of_2 = BuildParams {
            kd_leaf_size: 2,
            ..Default::default()
        };
        check_decoder(
            &[
                BuildParams::default(),
                leaves_of_2,
                with_method(Method::Sah),
            ],
            &[4096, 3],
            Cost::Unchecked,
            |mesh, params| {
                let tree = KdTree::build_with(mesh, params);
                let p = pack(&tree, &mesh.tris).unwrap();
                assert_eq!(p.nodes.len(), tree.nodes.len());
                (tree, p)
            },
            |p, l, ray| intersect(p, l, ray, u32::MAX),
        );
        let default = BuildParams::default();
        check_resume(
            |mesh| pack(&KdTree::build(mesh, &default), &mesh.tris).unwrap(),
            &intersect,
        );
    }

    /// What [`check_decoder`] demands of a decoder's iteration count besides the hit.
    pub enum Cost {
        /// Nothing.
        Unchecked,
        /// The CPU structure's work ([`Counters::work`]) on the same ray.
        CpuWork,
        /// One iteration per active triangle of the mesh.
        ActiveTriangles,
    }

    /// The "decoder matches the CPU structure" check. For every mesh of [`meshes`] and every
    /// build of `builds` (inner loop), `build(mesh, params)` makes the CPU structure and its
    /// packing (it may assert on the packing too). At every width of `widths`, for every ray
    /// of [`rays`], the decoder's hit from `got(packing, layout, ray)` (in one pass) must
    /// [`agree`] with the CPU structure's, and its iteration count must be as `cost` says.
    pub fn check_decoder<B, C: Accel, P>(
        builds: &[B],
        widths: &[u32],
        cost: Cost,
        build: impl Fn(&Mesh, &B) -> (C, P),
        got: impl Fn(&P, TexLayout, &Ray) -> (Option<Hit>, u64),
    ) {
        for mesh in meshes() {
            for params in builds {
                let (cpu, p) = build(&mesh, params);
                for &width in widths {
                    let l = TexLayout::new(width).unwrap();
                    for ray in rays(&mesh) {
                        let mut c = Counters::default();
                        let want = cpu.intersect(&ray, &mut c);
                        let (got, it) = got(&p, l, &ray);
                        assert!(
                            agree(&mesh, &ray, want, got),
                            "{}: {ray:?}: {want:?} vs {got:?}",
                            mesh.name
                        );
                        match cost {
                            Cost::Unchecked => {}
                            Cost::CpuWork => assert_eq!(it, c.work(), "{}: {ray:?}", mesh.name),
                            Cost::ActiveTriangles => {
                                assert_eq!(it, mesh.active.len() as u64, "{}: {ray:?}", mesh.name)
                            }
                        }
                    }
                }
            }
        }
    }

    /// The "resuming gives the same answer and cost" check. For every mesh of [`meshes`],
    /// `build(mesh)` makes the packing `S`; at width 64, for every seventh ray of [`rays`],
    /// `intersect(s, layout, ray, iters)` in passes of 1, 2 and 5 iterations must give the same
    /// hit and iteration count as in one pass of `u32::MAX`.
    pub fn check_resume<S>(
        build: impl Fn(&Mesh) -> S,
        intersect: impl Fn(&S, TexLayout, &Ray, u32) -> (Option<Hit>, u64),
    ) {
        for mesh in meshes() {
            let s = build(&mesh);
            let l = TexLayout::new(64).unwrap();
            for ray in rays(&mesh).iter().step_by(7) {
                let all = intersect(&s, l, ray, u32::MAX);
                for iters in [1, 2, 5] {
                    assert_eq!(
                        intersect(&s, l, ray, iters),
                        all,
                        "{}: iters {iters}: {ray:?}",
                        mesh.name
                    );
                }
            }
        }
    }

    /// As [`agree`], with the ray–triangle test `mode`.
    pub fn agree_with(
        mode: Intersect,
        mesh: &Mesh,
        ray: &Ray,
        want: Option<Hit>,
        got: Option<Hit>,
    ) -> bool {
        match (want, got) {
            (None, None) => true,
            (Some(w), Some(g)) if w == g => true,
            (Some(w), Some(g)) => {
                w.t == g.t && mode.hit(ray, &mesh.tris[g.prim as usize]) == Some(g.t)
            }
            _ => false,
        }
    }

    /// The closest hit of `ray` over every active triangle of `mesh` with `mode`.
    pub fn naive_hit(mode: Intersect, mesh: &Mesh, ray: &Ray) -> Option<Hit> {
        let mut best = None;
        for &id in &mesh.active {
            if let Some(t) = mode.hit(ray, &mesh.tris[id as usize]) {
                crate::base::geom::keep_closer(&mut best, Hit { t, prim: id });
            }
        }
        best
    }

    /// [`rays`] plus axis-parallel rays (`+0.0` and `-0.0` components) through the unit
    /// cube, half of them from origins exactly on one of `planes[a]` along their fixed axes.
    pub fn axis_rays(planes: &[Vec<f32>; 3]) -> Vec<Ray> {
        let mut rng = crate::scene::soup::Pcg::new(77);
        let mut dirs = Vec::new();
        for a in 0..3 {
            for s in [1.0f32, -1.0] {
                for z in [0.0f32, -0.0] {
                    let mut d = [z, -z, z];
                    d[a] = s;
                    dirs.push(Vec3::from(d));
                    let mut d = [0.6 * s, 0.8, 0.8];
                    d[a] = z;
                    dirs.push(Vec3::from(d).normalize());
                }
            }
        }
        (0..600)
            .map(|k| {
                let d = dirs[k % dirs.len()];
                let mut o = rng.vec_in(Vec3::splat(-0.2), Vec3::splat(1.2));
                for a in 0..3 {
                    if d[a] != 0.0 {
                        o[a] = if d[a] > 0.0 { -0.5 } else { 1.5 };
                    } else if k % 2 == 1 && !planes[a].is_empty() {
                        o[a] = planes[a][rng.next_u32() as usize % planes[a].len()];
                    }
                }
                Ray::new(o, d)
            })
            .collect()
    }
}
