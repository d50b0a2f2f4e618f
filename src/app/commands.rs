//! The commands that are not a study of their own: `scenes`, `info` and `render` (one
//! frame of one configuration, with its figures as text or JSON and its images).

use crate::accel::{self, Built, Kind};
use crate::base::camera::{Camera, RayGen};
use crate::base::error::{Error, Result};
use crate::base::output::{self, Frame};
use crate::base::{system, upscale};
use crate::cpu;
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::{self, builtin, Mesh};
use crate::study::config::{self, at_least_one, BuildArgs, GpuArgs, Size, Unit};
use clap::Args;
use glam::DVec3;
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;

/// `--structure`: one structure, or `auto` (picked per scene, size and unit).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    Auto,
    Kind(Kind),
}

fn parse_pick(s: &str) -> std::result::Result<Pick, String> {
    use clap::ValueEnum;
    if s == "auto" {
        return Ok(Pick::Auto);
    }
    Kind::from_str(s, false)
        .map(Pick::Kind)
        .map_err(|_| format!("unknown structure '{s}' (naive, grid, kd, bvh, auto)"))
}

/// "x,y,z": three finite numbers.
pub fn parse_vec3(s: &str) -> std::result::Result<DVec3, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || format!("'{s}' is not three finite numbers x,y,z");
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut v = [0.0; 3];
    for (k, p) in parts.iter().enumerate() {
        v[k] = p.parse::<f64>().map_err(|_| bad())?;
        if !v[k].is_finite() {
            return Err(bad());
        }
    }
    Ok(DVec3::from_array(v))
}

/// A field of view in degrees, strictly between 0 and 180.
fn parse_fov(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 && f < 180.0 => Ok(f),
        _ => Err(format!("{s} is not between 0 and 180 degrees")),
    }
}

/// The camera options of `render`.
#[derive(Args, Debug, Clone)]
pub struct CameraArgs {
    /// Camera position x,y,z (default: framing the bounding sphere from +z).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub eye: Option<DVec3>,
    /// Point looked at x,y,z (default: the bounding-box centre).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_vec3)]
    pub target: Option<DVec3>,
    /// Up vector x,y,z.
    #[arg(long, allow_hyphen_values = true, default_value = "0,1,0", value_parser = parse_vec3)]
    pub up: DVec3,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 45.0, allow_hyphen_values = true, value_parser = parse_fov)]
    pub fov: f64,
    /// Frame number: the view turned this many degrees about the up axis.
    #[arg(long, default_value_t = 0)]
    pub frame: u32,
}

impl CameraArgs {
    /// The camera over the mesh's default view, before the frame's turn.
    fn unturned(&self, mesh: &Mesh) -> Camera {
        let mut cam = Camera::default_for(&mesh.bounds);
        if self.fov != cam.fov {
            // Keep the bounding sphere framed at the new field of view.
            let b = &mesh.bounds;
            let r = (b.max.as_dvec3() - b.min.as_dvec3()).length() * 0.5;
            cam.eye = cam.target + DVec3::new(0.0, 0.0, r / (self.fov.to_radians() * 0.5).sin());
            cam.fov = self.fov;
        }
        // --eye and --target are in the user's units, the mesh in its own (see Mesh::scale).
        cam.target = self.target.map_or(cam.target, |p| mesh.from_user(p));
        cam.eye = self.eye.map_or(cam.eye, |p| mesh.from_user(p));
        cam.up = self.up;
        cam
    }

    /// The camera of these options over `mesh`.
    pub fn camera(&self, mesh: &Mesh) -> Camera {
        self.unturned(mesh).rotated(self.frame as f64)
    }
}

#[derive(Args, Debug)]
pub struct RenderArgs {
    /// A built-in scene (triangle, toys, dragon, bunny, complex) or a path to an .obj/.ply file.
    #[arg(long, default_value = "bunny")]
    scene: String,
    /// The processing unit (raster: the OpenGL baseline).
    #[arg(long, value_enum, default_value_t = Unit::Cpu)]
    unit: Unit,
    /// naive, grid, kd, bvh, or auto (picked per scene, size and unit, and says why;
    /// ignored by --unit raster).
    #[arg(long, default_value = "bvh", value_parser = parse_pick)]
    structure: Pick,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    size: Size,
    #[command(flatten)]
    camera: CameraArgs,
    /// Shaded image (PNG).
    #[arg(short = 'o', long)]
    output: Option<PathBuf>,
    /// Primitive ids, uint32 (H, W), 0xFFFFFFFF on a miss (.npy).
    #[arg(long)]
    prim_out: Option<PathBuf>,
    /// Distances t, float32 (H, W), inf on a miss (.npy).
    #[arg(long)]
    depth_out: Option<PathBuf>,
    /// Heat map of per-pixel work with its scale bar (PNG).
    #[arg(long)]
    cost_out: Option<PathBuf>,
    /// Skip nothing (the thesis' caster): by default rays outside the scene's screen
    /// rectangle are not cast on the CPU and the GPU's passes are scissored to it (same
    /// image, less work), the GPU runs the tuned --iters-per-pass and skips the shading
    /// pass when only --prim-out/--depth-out/--cost-out are written.
    #[arg(long)]
    faithful: bool,
    /// Cast every pixel, keeping every other option (traversal, iterations per pass, shading
    /// choice): rays outside the scene's screen rectangle are cast on the CPU and the GPU's
    /// passes are not scissored, so a traversal can be compared with another caster on the
    /// same rays. Implied by --faithful.
    #[arg(long)]
    no_skip: bool,
    /// Print the figures as one JSON object.
    #[arg(long)]
    json: bool,
    /// CPU: also time the kernel alone, beside the whole frame (which stays the headline):
    /// every ray made before the clock starts, the clock around the traversal and the id
    /// and distance writes, nothing counted or shaded (trace_only_ms,
    /// trace_only_mrays_per_s; the fastest of --repeat, as the frame).
    #[arg(long)]
    trace_only: bool,
    /// CPU threads (default: one per core; 1 reproduces the thesis' single core; at most 4
    /// per core).
    #[arg(long, value_parser = config::thread_count)]
    threads: Option<usize>,
    #[command(flatten)]
    build: BuildArgs,
    #[command(flatten)]
    gpu: GpuArgs,
    /// GPU: loop iterations per traversal pass (default: the thesis' 256 x 10 = 2560 with
    /// --faithful, else the value tuned on llvmpipe, see GpuOptions::improved).
    #[arg(long, value_parser = at_least_one::<u32>)]
    iters_per_pass: Option<u32>,
    /// CPU traversal: scalar (the thesis', one ray at a time), packet (8 rays at a time
    /// through the BVH or Kd-tree, same hits; grid and naive stay scalar), tile (8 x 8 rays
    /// through the BVH, same hits) or first-hit (an approximation: the BVH and Kd-tree stop
    /// at the first leaf with a hit). Default: packet, or scalar with --faithful.
    #[arg(long, value_enum)]
    cpu_traversal: Option<cpu::Traversal>,
    /// Cast the frame this many times and report the fastest (CPU: trace_ms; GPU and
    /// OpenGL: frame_ms, with its wall_ms and gpu_ms; and mrays_per_s from it). The GPU
    /// reads back only the last (readback_ms), the image written out.
    #[arg(long, default_value_t = 1, value_parser = at_least_one::<u32>)]
    repeat: u32,
    /// An approximation: cast N times fewer pixels along each axis (about 1/N^2 of the
    /// rays) over the same image plane, then fill every pixel from its nearest cast sample
    /// (its own ray's distance and shade against that sample's triangle); 1 casts every
    /// pixel (exact).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=16))]
    upscale: u32,
    /// How --upscale shades: nearest (each pixel from its sample's triangle), or bilinear
    /// (pixels whose four surrounding samples see different triangles blend their greys).
    #[arg(long, value_enum, default_value_t = upscale::Filter::Nearest)]
    upscale_filter: upscale::Filter,
    /// An approximation (CPU): adaptive sampling in blocks of B x B pixels: the blocks'
    /// corner rays are cast, a block whose corners agree (--adaptive-agree) is filled from
    /// them (each pixel its own distance to their triangle's plane and its own shade), the
    /// others are cast in full; rays one at a time through the structure.
    #[arg(long, value_parser = clap::value_parser!(u32).range(2..=256))]
    adaptive: Option<u32>,
    /// When a block's corners agree for --adaptive: corners (the four hit one primitive or
    /// all miss), or centre (and the block's centre ray, cast for it, too).
    #[arg(long, value_enum, default_value_t = cpu::adaptive::Agree::Corners)]
    adaptive_agree: cpu::adaptive::Agree,
    /// An approximation: store the vertices as f32 (exact), unorm16 (16-bit integers on a
    /// lattice across the scene's box) or f16 (half floats, as an RGBA16F texture holds
    /// them), decoded to float32 before the build; the camera stays the float32 scene's.
    #[arg(long, value_enum, default_value_t = scene::quantize::VertexFormat::F32)]
    vertices: scene::quantize::VertexFormat,
    /// GPU: the traversal passes' float precision: highp (float32), or mediump (an
    /// approximation in OpenGL ES where the renderer gives mediump fewer bits; `wattcast
    /// info` prints both, and a renderer that computes mediump at full precision is named
    /// in a warning).
    #[arg(long, value_enum, default_value_t = crate::gpu::FloatPrecision::Highp)]
    gpu_precision: crate::gpu::FloatPrecision,
}

impl RenderArgs {
    /// Whether rays that cannot reach the scene are skipped (not with --faithful or
    /// --no-skip).
    fn skips(&self) -> bool {
        !(self.faithful || self.no_skip)
    }
}

/// `wattcast scenes`: the built-in scenes with their triangle counts, bounds and sources.
pub fn scenes() -> Result<()> {
    println!(
        "{:<9} {:>9}  {:<58}  source",
        "scene", "triangles", "bounds"
    );
    for name in builtin::NAMES {
        let m = builtin::load(name)?.expect("built-in scene");
        let b = m.bounds;
        let bounds = format!(
            "({:.3}, {:.3}, {:.3}) - ({:.3}, {:.3}, {:.3})",
            b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
        );
        println!(
            "{:<9} {:>9}  {:<58}  {}",
            name,
            m.tris.len(),
            bounds,
            builtin::describe(name)
        );
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// List every EGL device: its vendor, GL renderer and driver, and whether it is a
    /// software renderer.
    #[arg(long)]
    devices: bool,
    #[command(flatten)]
    device: config::DeviceArgs,
}

/// `wattcast info`: the GL context the GPU unit would use, or with `--devices` every EGL
/// device.
pub fn info(a: &InfoArgs) -> Result<()> {
    a.device.apply();
    if a.devices {
        return list_devices();
    }
    let mut gpu = GpuSession::open()?;
    println!("{}", gpu.info());
    match gpu.mediump_bits() {
        Ok(bits) => println!("mediump measured:  {bits} mantissa bits (glsl/probe_mediump.frag)"),
        Err(e) => println!("mediump measured:  the probe failed: {e}"),
    }
    Ok(())
}

/// `info --devices`: one line per EGL device and API tried.
fn list_devices() -> Result<()> {
    for d in crate::gpu::context::list_devices()? {
        let kind = if d.software { "software" } else { "hardware" };
        for (api, gl) in d.gl {
            let api = api.name();
            match gl {
                Ok((vendor, renderer, version)) => println!(
                    "{}: {kind}; --gl {api}: GL vendor {vendor}; renderer {renderer}; driver {version}",
                    d.label
                ),
                Err(e) => println!("{}: {kind}; --gl {api}: no context: {e}", d.label),
            }
        }
    }
    Ok(())
}

/// What one render needs once its arguments are resolved.
struct Job<'a> {
    a: &'a RenderArgs,
    mesh: Mesh,
    cam: RayGen,
    kind: Kind,
    params: accel::BuildParams,
    rays: f64,
}

/// `wattcast render`: one frame of one configuration.
pub fn render(a: &RenderArgs) -> Result<()> {
    check_outputs(a)?;
    a.gpu.device.apply();
    let t0 = Instant::now();
    let mesh = scene::resolve(&a.scene)?;
    let load_ms = ms(t0);
    let (w, h) = a.size.pair();
    let full = a.camera.camera(&mesh).raygen(w, h)?;
    let mesh = scene::quantize::quantized(&mesh, a.vertices)?;
    let (lw, lh) = upscale::low_size(&full, a.upscale);
    let cam = full.resized(lw, lh).unwrap_or(full);
    let auto_why = (a.structure == Pick::Auto).then(|| auto_structure(a.unit, &mesh, w, h));
    let kind = match (a.structure, &auto_why) {
        (Pick::Kind(k), _) => k,
        (Pick::Auto, Some((k, _))) => *k,
        (Pick::Auto, None) => Kind::Bvh,
    };
    let params = a.build.params();
    check_frame_memory(a.size, &params)?;
    if a.unit != Unit::Raster {
        accel::check(kind, &mesh, &params)?;
    }
    let mut report = json!({
        "scene": mesh.name,
        "source": mesh.source,
        "triangles": mesh.tris.len(),
        "zero_area": mesh.degenerate(),
        "unit": a.unit.name(),
        "width": w,
        "height": h,
        "load_ms": load_ms,
    });
    let rays = lw as f64 * lh as f64;
    if a.vertices != scene::quantize::VertexFormat::F32 {
        report["vertices"] = a.vertices.name().into();
    }
    if a.upscale > 1 {
        report["upscale"] = a.upscale.into();
        report["cast_size"] = json!([lw, lh]);
    }
    let job_scale = mesh.scale;
    report["scale"] = mesh.scale.into();
    let job = Job {
        a,
        mesh,
        cam,
        kind,
        params,
        rays,
    };
    let mut frame = match a.unit {
        Unit::Cpu => render_cpu(&job, &mut report)?,
        Unit::Gpu | Unit::Raster => render_gpu(&job, &mut report)?,
    };
    if a.upscale > 1 {
        // On --threads threads, as a CPU frame.
        let pool = cpu::pool(a.threads)?;
        let t = Instant::now();
        frame = pool.install(|| upscale::fill(&frame, &full, &job.mesh.tris, a.upscale_filter));
        report["upscale_filter"] = a.upscale_filter.name().into();
        report["upscale_ms"] = ms(t).into();
    }
    report["hits"] = frame.hits().into();
    if let Some((_, why)) = &auto_why {
        report["structure_auto"] = why.clone().into();
    }
    write_outputs(a, &frame, job_scale, &mut report)?;
    if let Some(b) = system::peak_rss() {
        report["peak_rss_bytes"] = b.into();
    }
    if a.json {
        println!("{report}");
    } else {
        print_report(&report);
    }
    Ok(())
}

/// The frame on the CPU, its figures added to `report`.
fn render_cpu(job: &Job, report: &mut Value) -> Result<Frame> {
    let a = job.a;
    let pool = cpu::pool(a.threads)?;
    let traversal = a.cpu_traversal.unwrap_or(if a.faithful {
        cpu::Traversal::Scalar
    } else {
        cpu::Traversal::Packet
    });
    let opts = if a.skips() {
        cpu::CpuOptions::skipping(job.mesh.bounds)
    } else {
        cpu::CpuOptions::faithful()
    };
    let t1 = Instant::now();
    // On the pool the frame runs on: --threads governs the (parallel) SAH builds too.
    let built = pool.install(|| Built::try_new(job.kind, &job.mesh, &job.params))?;
    let build_ms = ms(t1);
    // The packet layout is timed apart from the structure's build.
    let t2 = Instant::now();
    let caster = cpu::CpuCaster::new(&built, traversal);
    let layout_ms = ms(t2);
    let adaptive = a.adaptive.map(|block| cpu::adaptive::Adaptive {
        block,
        agree: a.adaptive_agree,
    });
    let f = cpu::fastest(a.repeat, || match adaptive {
        Some(ad) => cpu::adaptive::render(built.accel(), &job.mesh.tris, &job.cam, &pool, ad),
        None => cpu::render_frame(caster.caster(), &job.mesh.tris, &job.cam, &pool, &opts),
    });
    if let Some(ad) = adaptive {
        report["adaptive"] = json!({"block": ad.block, "agree": ad.agree.name()});
    }
    if a.trace_only {
        trace_only(job, &caster, &pool, &opts, &f.frame, report);
    }
    let c = f.counters;
    let fields = json!({
        "repeat": a.repeat,
        "eye": (job.cam.eye64 * job.mesh.scale).to_array(),
        "target": (a.camera.camera(&job.mesh).target * job.mesh.scale).to_array(),
        "skipping": a.skips(),
        "cpu_traversal": match adaptive {
            Some(_) => "scalar (adaptive sampling)",
            None => caster.describe(),
        },
        "structure": job.kind.name(),
        "method": job.params.method.name(),
        "build_ms": build_ms,
        "layout_ms": layout_ms,
        "build": serde_json::to_value(built.accel().stats()).unwrap_or_default(),
        "threads": pool.current_num_threads(),
        "trace_ms": f.trace_ms,
        "mrays_per_s": job.rays / f.trace_ms / 1e3,
        "counters": serde_json::to_value(c).unwrap_or_default(),
        "nodes_per_ray": c.nodes as f64 / job.rays,
        "tri_tests_per_ray": c.tri_tests as f64 / job.rays,
    });
    merge(report, fields);
    Ok(f.frame)
}

/// `--trace-only`: the kernel of the same frame (rays made beforehand, the traversal and
/// the id and distance writes timed), its figures added to `report`, and whether its ids
/// and distances are the whole frame's bit for bit (`trace_only_same_hits`).
fn trace_only(
    job: &Job,
    caster: &cpu::CpuCaster,
    pool: &rayon::ThreadPool,
    opts: &cpu::CpuOptions,
    frame: &Frame,
    report: &mut Value,
) {
    let rays = cpu::kernel::FrameRays::new(&job.cam);
    let k = cpu::kernel::fastest(job.a.repeat, || {
        cpu::kernel::trace_only(caster.caster(), &rays, pool, opts, &job.cam)
    });
    let bits = |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let same = k.prim == frame.prim && bits(&k.depth) == bits(&frame.depth);
    merge(
        report,
        json!({
            "trace_only_ms": k.trace_ms,
            "trace_only_mrays_per_s": job.rays / k.trace_ms / 1e3,
            "trace_only_same_hits": same,
        }),
    );
}

/// The GPU options of a render: the thesis' with `--faithful`, else the improved mode.
fn gpu_options(a: &RenderArgs, job: &Job) -> Result<GpuOptions> {
    let base = if a.faithful {
        GpuOptions::default()
    } else {
        GpuOptions::improved()
    };
    if a.unit == Unit::Gpu {
        config::check_gpu_traversals(&a.gpu.gpu_traversal, job.kind)?;
    }
    let (kd_traversal, bvh_traversal) = config::gpu_traversals(&a.gpu.gpu_traversal);
    let base = a.gpu.pipeline.apply(base, a.faithful)?;
    Ok(GpuOptions {
        max_tex_width: a.gpu.max_tex_width,
        iters_per_pass: a.iters_per_pass.unwrap_or(base.iters_per_pass),
        max_passes: a.gpu.max_passes,
        resume: !a.gpu.no_resume,
        query_lag: a.gpu.query_lag,
        pass_limit: a
            .gpu
            .pass_ms_limit
            .map_or(crate::gpu::PassLimit::Auto, crate::gpu::PassLimit::Ms),
        intersect: job.params.intersect,
        // No shading pass when only ids, depths or costs are written.
        shade: a.faithful
            || a.output.is_some()
            || (a.prim_out.is_none() && a.depth_out.is_none() && a.cost_out.is_none()),
        kd_traversal,
        bvh_traversal,
        scissor: base.scissor && a.skips(),
        precision: a.gpu_precision,
        ..base
    })
}

/// Warn where `--gpu-precision mediump` cannot change the frame.
fn warn_precision(gpu: &mut GpuSession, precision: crate::gpu::FloatPrecision) {
    if precision == crate::gpu::FloatPrecision::Mediump {
        if let Err(why) = gpu.mediump_applies() {
            log::warn!("--gpu-precision mediump: {why}: the frame is highp's");
        }
    }
}

fn render_gpu(job: &Job, report: &mut Value) -> Result<Frame> {
    let unit = job.a.unit;
    let mut gpu = GpuSession::open()?;
    let opts = gpu_options(job.a, job)?;
    warn_precision(&mut gpu, opts.precision);
    let used = config::gpu_traversal_used(job.kind, opts.kd_traversal, opts.bvh_traversal);
    merge(
        report,
        json!({
            "scissor": opts.scissor,
            "shaded": opts.shade,
            "iters_per_pass": opts.iters_per_pass,
            "gpu_traversal": used,
            "gpu_pipeline": opts.pipeline.name(),
            "gpu_tiles": opts.tiles,
            "gpu_precision": opts.precision.name(),
            "float_bits": gpu.info().float_bits.map(|(h, m)| json!({"highp": h, "mediump": m})),
        }),
    );
    let t1 = Instant::now();
    let built = match unit {
        Unit::Gpu => Some(Built::try_new(job.kind, &job.mesh, &job.params)?),
        _ => None,
    };
    let target = built.as_ref().map_or(GpuTarget::Raster, GpuTarget::from);
    let build_ms = ms(t1);
    let f = fastest_gpu(job.a.repeat, |read_back| {
        let o = GpuOptions {
            read_back,
            ..opts.clone()
        };
        gpu.render(&job.mesh, target, &job.cam, &o)
    })?;
    if unit == Unit::Gpu {
        merge(
            report,
            json!({
                "structure": job.kind.name(),
                "method": job.params.method.name(),
                "build_ms": build_ms,
            }),
        );
    }
    merge(
        report,
        json!({
            "renderer": gpu.renderer(),
            "passes": f.passes,
            "idle_passes": f.idle_passes,
            "pass_splits": f.pass_splits,
            "unfinished": f.unfinished,
            "repeat": job.a.repeat,
            "frame_ms": f.frame_ms,
            "frame_clock": f.clock.name(),
            "gpu_ms": f.gpu_ms,
            "wall_ms": f.wall_ms,
            "readback_ms": f.readback_ms,
            "pass_times": f.pass_times,
            "mrays_per_s": job.rays / f.frame_ms / 1e3,
        }),
    );
    Ok(f.frame)
}

/// What `render` reports of `--repeat` GPU frames: the fastest frame's times, and the
/// frame and read-back time of the last, the one read back.
struct Repeated {
    frame_ms: f64,
    clock: crate::gpu::FrameClockKind,
    gpu_ms: Option<f64>,
    wall_ms: f64,
    readback_ms: f64,
    frame: Frame,
    passes: u32,
    idle_passes: u32,
    /// Passes after which the iterations were halved (`--pass-ms-limit`).
    pass_splits: u32,
    unfinished: u64,
    /// The fastest frame's GPU time by pass kind, where the context timed its passes.
    pass_times: Option<crate::gpu::PassTimes>,
}

/// `n` (at least one) GPU renders of the same frame, `render(read_back)` reading back the
/// last only: the fastest by its frame time ([`crate::gpu::GpuFrame::frame_ms`]), on one
/// clock (the GPU timer where it timed every frame, else `glFinish`'s).
fn fastest_gpu(
    n: u32,
    mut render: impl FnMut(bool) -> Result<crate::gpu::GpuFrame>,
) -> Result<Repeated> {
    let mut times = Vec::new();
    for _ in 1..n {
        let f = render(false)?;
        times.push((f.gpu_ms, f.wall_ms, f.pass_times));
    }
    let last = render(true)?;
    times.push((last.gpu_ms, last.wall_ms, last.pass_times));
    let timer = times.iter().all(|t| t.0.is_some());
    let on_clock = |t: &(Option<f64>, f64, _)| match timer {
        true => t.0.unwrap_or(t.1),
        false => t.1,
    };
    let best = times
        .iter()
        .min_by(|a, b| on_clock(a).total_cmp(&on_clock(b)))
        .copied()
        .expect("at least one frame");
    Ok(Repeated {
        frame_ms: on_clock(&best),
        clock: match timer {
            true => crate::gpu::FrameClockKind::GpuTimer,
            false => crate::gpu::FrameClockKind::Finish,
        },
        gpu_ms: best.0,
        wall_ms: best.1,
        readback_ms: last.readback_ms,
        frame: last.frame,
        passes: last.passes,
        idle_passes: last.idle_passes,
        pass_splits: last.pass_splits,
        unfinished: last.unfinished,
        pass_times: best.2,
    })
}

/// Add every field of the object `fields` to the object `report`.
fn merge(report: &mut Value, fields: Value) {
    if let (Some(r), Value::Object(f)) = (report.as_object_mut(), fields) {
        r.extend(f);
    }
}

/// Every output named is writable and the GPU pipeline options agree, before any work
/// starts.
fn check_outputs(a: &RenderArgs) -> Result<()> {
    a.gpu.pipeline.one(a.faithful)?;
    match (a.adaptive, a.unit, a.upscale) {
        (Some(_), Unit::Gpu | Unit::Raster, _) => {
            return Err(Error::input("--adaptive: the CPU unit only (--unit cpu)"));
        }
        (_, Unit::Gpu | Unit::Raster, _) if a.trace_only => {
            return Err(Error::input("--trace-only: the CPU unit only (--unit cpu)"));
        }
        (Some(_), _, _) if a.trace_only => {
            return Err(Error::input(
                "--trace-only and --adaptive: the kernel casts every pixel; choose one",
            ));
        }
        (Some(_), _, 2..) => {
            return Err(Error::input(
                "--adaptive and --upscale: two approximations of the pixels; choose one",
            ));
        }
        _ => {}
    }
    let outs = [
        ("-o", &a.output),
        ("--prim-out", &a.prim_out),
        ("--depth-out", &a.depth_out),
        ("--cost-out", &a.cost_out),
    ];
    for (opt, p) in outs {
        if let Some(p) = p {
            system::writable(opt, p)?;
        }
    }
    Ok(())
}

/// Bytes a frame's buffers take per pixel on either unit: the CPU's id, depth, cost and
/// colour (16) and their copies as results; the GPU's float textures (ping-pong RGBA32F
/// ray states and hit records) and read-back.
const FRAME_BYTES_PER_PIXEL: u64 = 160;

/// A frame of `size` fits the memory the build may use.
fn check_frame_memory(size: Size, params: &accel::BuildParams) -> Result<()> {
    let need = size.w as u64 * size.h as u64 * FRAME_BYTES_PER_PIXEL;
    match params.memory {
        Some(limit) if need > limit => Err(crate::base::error::Error::input(format!(
            "--size {size}: the frame's buffers need about {}, more than the {} available ({}; set --max-memory)",
            system::bytes_text(need),
            system::bytes_text(limit),
            params.memory_from
        ))),
        _ => Ok(()),
    }
}

/// The images and arrays asked for.
fn write_outputs(a: &RenderArgs, frame: &Frame, scale: f64, report: &mut Value) -> Result<()> {
    if let Some(p) = &a.output {
        output::write_png(p, frame)?;
    }
    if let Some(p) = &a.prim_out {
        output::write_prim_npy(p, frame)?;
    }
    if let Some(p) = &a.depth_out {
        output::write_depth_npy(p, frame, scale)?;
    }
    if let Some(p) = &a.cost_out {
        let max = output::write_cost_png(p, frame, None)?;
        report["cost_scale_max"] = max.into();
    }
    Ok(())
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn print_report(r: &serde_json::Value) {
    let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
    println!(
        "scene {}: {} triangles ({} of zero area), loaded in {:.1} ms",
        r["scene"].as_str().unwrap_or(""),
        r["triangles"],
        r["zero_area"],
        f("load_ms")
    );
    let unit = r["unit"].as_str().unwrap_or("");
    let what = match (r["structure"].as_str(), r["method"].as_str()) {
        (Some(s), Some("sah")) => format!("{unit} {s} (SAH build)"),
        (Some(s), _) => format!("{unit} {s}"),
        _ => unit.to_string(),
    };
    if let Some(b) = r.get("build") {
        println!(
            "{what}: built in {:.1} ms ({} nodes, {} leaves, {} triangle references, depth {}){}",
            f("build_ms"),
            b["nodes"],
            b["leaves"],
            b["refs"],
            b["depth"],
            match r["layout_ms"].as_f64() {
                Some(l) if r["cpu_traversal"].as_str() != Some("scalar") => {
                    format!(", packet layout {l:.1} ms")
                }
                _ => String::new(),
            }
        );
    } else if r.get("build_ms").is_some() {
        println!("{what}: built in {:.1} ms", f("build_ms"));
    }
    if let Some(why) = r["structure_auto"].as_str() {
        println!("--structure auto: {why}");
    }
    if let Some(renderer) = r["renderer"].as_str() {
        println!("GL renderer: {renderer}");
        if let Some(it) = r["iters_per_pass"].as_u64() {
            println!(
                "GPU setup: {} pipeline{}, traversal {}, {it} iterations per pass, scissor {}, shading pass {}",
                r["gpu_pipeline"].as_str().unwrap_or("-"),
                match r["gpu_tiles"].as_u64() {
                    Some(t) if t > 1 => format!(" in {t}x{t} tiles"),
                    _ => String::new(),
                },
                r["gpu_traversal"].as_str().unwrap_or("-"),
                if r["scissor"] == true { "on" } else { "off" },
                if r["shaded"] == true { "on" } else { "off" }
            );
        }
        let gpu = r["gpu_ms"]
            .as_f64()
            .map_or("n/a".to_string(), |g| format!("{g:.2} ms"));
        println!(
            "{}x{}: frame {:.2} ms by the {} clock (wall {:.2} ms, GPU {gpu}), {:.2} Mrays/s, {} passes, {} rays unfinished",
            r["width"],
            r["height"],
            f("frame_ms"),
            r["frame_clock"].as_str().unwrap_or("-"),
            f("wall_ms"),
            f("mrays_per_s"),
            r["passes"],
            r["unfinished"]
        );
        if let Some(p) = r["pass_times"].as_object() {
            let kinds: Vec<String> = crate::gpu::PassKind::ALL
                .iter()
                .map(|k| {
                    let ms = p.get(&format!("{}_ms", k.name())).and_then(Value::as_f64);
                    format!("{} {:.2} ms", k.name(), ms.unwrap_or(f64::NAN))
                })
                .collect();
            println!("GPU time by pass kind: {}", kinds.join(", "));
        }
        println!(
            "read-back {:.2} ms (not in the frame time){}",
            f("readback_ms"),
            match r["repeat"].as_u64() {
                Some(n) if n > 1 => format!("; the fastest of {n} frames, the last read back"),
                _ => String::new(),
            }
        );
    } else {
        println!(
            "{}x{}: trace {:.2} ms on {} threads, {:.2} Mrays/s",
            r["width"],
            r["height"],
            f("trace_ms"),
            r["threads"],
            f("mrays_per_s")
        );
        if let Some(k) = r["trace_only_ms"].as_f64() {
            println!(
                "kernel (--trace-only: rays made beforehand, ids and distances written): {k:.2} ms, {:.2} Mrays/s{}",
                f("trace_only_mrays_per_s"),
                if r["trace_only_same_hits"] == true {
                    ", the frame's ids and distances"
                } else {
                    "; NOT the frame's ids and distances"
                }
            );
        }
        println!(
            "per ray: {:.2} nodes or voxels visited, {:.2} triangle tests",
            f("nodes_per_ray"),
            f("tri_tests_per_ray")
        );
    }
    println!(
        "hits: {} of {} pixels",
        r["hits"],
        r["width"].as_u64().unwrap_or(0) * r["height"].as_u64().unwrap_or(0)
    );
    if let Some(m) = r.get("cost_scale_max") {
        println!(
            "cost map scale: 0 (black, left of the bar) to {m} (white, right) operations per pixel"
        );
    }
}

/// Scenes of at most this many triangles are cast naively by `--structure auto`.
///
/// The thesis' Single Triangle results (section 6.1.1) found the naive caster the most
/// efficient there, every structure only adding box tests. Measured on llvmpipe at
/// 512x512 (GPU, default view, fastest of 3 frames; random soups of the unit cube): with
/// 1 to 4 triangles the naive caster is within the noise of the best structure (20-23 ms
/// against 18-21 ms) and needs no build; at 8 it is 17 % slower than the BVH, at 16 40 %,
/// at 64 3.3 times.
pub const AUTO_NAIVE_MAX_TRIS: usize = 4;

/// `--structure auto`: the structure for `mesh` at `w` x `h` on `unit`, and why.
///
/// Above [`AUTO_NAIVE_MAX_TRIS`] triangles, the fastest structure measured per unit (GPU:
/// llvmpipe, 2 shared cores, improved mode, fastest of 2-3 frames, ms per frame):
///
/// | GPU, 512x512      | grid | kd  | bvh | kd short-stack | bvh ordered |
/// |-------------------|------|-----|-----|----------------|-------------|
/// | toys (11,141)     | 129  | 184 | 179 | 203            | 153         |
/// | bunny (69,451)    | 494  | 554 | 322 | 276            | 214         |
/// | dragon            | 277  | 401 | 205 | 191            | 131         |
/// | complex (98,867)  | 166  | 137 | 57  | 82             | 52          |
///
/// and at 1024x1024 the BVH again on the bunny and the dragon. So the grid for the toys,
/// the BVH for every other scene (the winner on three of the four measured scenes, and
/// within 20 % of the grid on the fourth). The CPU: the BVH (see [`AUTO_CPU`]).
fn auto_structure(unit: Unit, mesh: &Mesh, w: u32, h: u32) -> (Kind, String) {
    let n = mesh.active.len();
    if n <= AUTO_NAIVE_MAX_TRIS {
        return (
            Kind::Naive,
            format!(
                "naive: {n} triangles, at most {AUTO_NAIVE_MAX_TRIS}, where no structure pays for its box tests (measured; the thesis' Single Triangle results agree)"
            ),
        );
    }
    let toys = mesh.name == "toys" && mesh.source == builtin::describe("toys");
    match unit {
        Unit::Gpu | Unit::Raster if toys => (
            Kind::Grid,
            format!("grid: the fastest GPU structure measured on the toys ({n} triangles, llvmpipe, 512x512; {w}x{h} asked)"),
        ),
        Unit::Gpu | Unit::Raster => (
            Kind::Bvh,
            format!("bvh: the fastest GPU structure measured on the bunny, dragon and complex scenes (llvmpipe, 512x512 and 1024x1024); {n} triangles, {w}x{h}"),
        ),
        Unit::Cpu => (
            Kind::Bvh,
            format!("bvh: {AUTO_CPU}; {n} triangles, {w}x{h}"),
        ),
    }
}

/// Why `--structure auto` picks the BVH on the CPU.
const AUTO_CPU: &str = "the fastest CPU structure measured";
