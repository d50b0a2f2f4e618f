//! The command line: `wattcast scenes | render | info | view | bench | figures | reproduce |
//! accuracy | stress | tradeoff`.

use crate::accel::{self, BuildParams, Kind};
use crate::base::camera::Camera;
use crate::base::error::{Error, Result};
use crate::base::output;
use crate::cpu;
use crate::gpu::{GpuOptions, GpuSession, GpuTarget};
use crate::scene::{self, builtin, Mesh};
use clap::{Args, Parser, Subcommand};
use glam::DVec3;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser, Debug)]
#[command(
    name = "wattcast",
    version,
    about = "Ray casting with a uniform grid, Kd-tree and BVH on the CPU and as GPGPU fragment shaders"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// List the built-in scenes with their triangle counts, bounds and sources.
    Scenes,
    /// Render one frame of a scene with one unit and structure.
    Render(Box<RenderArgs>),
    /// Print the GL context the GPU unit would use (EGL device, version, renderer, limits).
    Info,
    /// Open a window that shows a configuration casting rays live (keys 1-9 switch).
    View(Box<crate::app::view::ViewArgs>),
    /// Run the energy and time study: scenes x configurations x sizes (thesis chapter 5).
    Bench(Box<crate::study::bench::BenchArgs>),
    /// Draw the figures, Table 7-1 and the report of a bench run directory.
    Figures(Box<crate::study::figures::FiguresArgs>),
    /// The whole study on the built-in scenes with the thesis' settings (--quick: ~10 min).
    Reproduce(Box<crate::study::reproduce::ReproduceArgs>),
    /// Error of every configuration against a float64 reference caster.
    Accuracy(Box<crate::study::accuracy::AccuracyArgs>),
    /// The catalogue of adversarial numerical cases on every configuration.
    Stress(Box<crate::study::stress::StressArgs>),
    /// Run time against error: every configuration and knob, CSV and Pareto plots.
    Tradeoff(Box<crate::study::tradeoff::TradeoffArgs>),
    /// Frame cost against screen coverage, skipping on and off (the field of view widened).
    Coverage(Box<crate::study::coverage::CoverageArgs>),
}

/// The processing unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    Cpu,
    Gpu,
    /// The OpenGL raster baseline (the thesis' seventh configuration).
    Raster,
}

impl Unit {
    fn parse(s: &str) -> Result<Unit> {
        match s {
            "cpu" => Ok(Unit::Cpu),
            "gpu" => Ok(Unit::Gpu),
            "raster" => Ok(Unit::Raster),
            _ => Err(Error::input(format!(
                "--unit: unknown unit '{s}' (cpu, gpu, raster)"
            ))),
        }
    }
    fn name(self) -> &'static str {
        match self {
            Unit::Cpu => "cpu",
            Unit::Gpu => "gpu",
            Unit::Raster => "raster",
        }
    }
}

#[derive(Args, Debug)]
struct RenderArgs {
    /// A built-in scene (triangle, toys, dragon, bunny, complex) or a path to an .obj/.ply file.
    #[arg(long, default_value = "bunny")]
    scene: String,
    /// cpu, gpu or raster.
    #[arg(long, default_value = "cpu")]
    unit: String,
    /// naive, grid, kd, bvh, or auto (picked per scene, size and unit, and says why;
    /// ignored by --unit raster).
    #[arg(long, default_value = "bvh")]
    structure: String,
    /// Image size WxH.
    #[arg(long, default_value = "512x512")]
    size: String,
    /// Camera position x,y,z (default: framing the bounding sphere from +z).
    #[arg(long, allow_hyphen_values = true)]
    eye: Option<String>,
    /// Point looked at x,y,z (default: the bounding-box centre).
    #[arg(long, allow_hyphen_values = true)]
    target: Option<String>,
    /// Up vector x,y,z.
    #[arg(long, allow_hyphen_values = true, default_value = "0,1,0")]
    up: String,
    /// Vertical field of view in degrees.
    #[arg(long, default_value_t = 45.0, allow_hyphen_values = true)]
    fov: f64,
    /// Frame number: the view turned this many degrees about the up axis.
    #[arg(long, default_value_t = 0)]
    frame: u32,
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
    /// Print the figures as one JSON object.
    #[arg(long)]
    json: bool,
    /// CPU threads (default: one per core; 1 reproduces the thesis' single core).
    #[arg(long)]
    threads: Option<usize>,
    /// faithful (the thesis' build, the default) or sah (bvh and kd).
    #[arg(long, default_value = "faithful")]
    build: String,
    /// SAH BVH: triangles per leaf at most.
    #[arg(long, default_value_t = 4)]
    sah_leaf_size: usize,
    /// Kd-tree: triangles per leaf at most.
    #[arg(long, default_value_t = 10)]
    kd_leaf_size: usize,
    /// Kd-tree: maximum depth (default round(8 + 1.3 log2 n), at most 64).
    #[arg(long)]
    kd_max_depth: Option<usize>,
    /// Grid: Havran's scene density d.
    #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
    grid_density: f32,
    /// GPU: maximum width of the data textures (Equation 3-1).
    #[arg(long, default_value_t = 4096)]
    max_tex_width: u32,
    /// GPU: loop iterations per traversal pass (default: the thesis' 256 x 10 = 2560 with
    /// --faithful, else the value tuned on llvmpipe, see GpuOptions::improved).
    #[arg(long)]
    iters_per_pass: Option<u32>,
    /// GPU: traversal passes per frame at most.
    #[arg(long, default_value_t = 10_000)]
    max_passes: u32,
    /// GPU: run one traversal pass only, as the thesis' measurements did.
    #[arg(long)]
    no_resume: bool,
    /// Ray–triangle test: mt (the thesis' Möller–Trumbore) or watertight (Woop et al. 2013).
    #[arg(long, default_value = "mt")]
    intersect: String,
    /// CPU traversal: scalar (the thesis', one ray at a time) or packet (8 rays at a time
    /// through the BVH or Kd-tree, same hits; grid and naive stay scalar). Default: packet,
    /// or scalar with --faithful.
    #[arg(long)]
    cpu_traversal: Option<String>,
    /// CPU: cast the frame this many times and report the fastest (trace_ms, mrays_per_s).
    #[arg(long, default_value_t = 1)]
    repeat: u32,
    /// GPU traversal: thesis (Kd-restart and the escape-index BVH, the default),
    /// short-stack (kd), ordered (bvh, nearer child first), or restart / escape;
    /// comma-separated to set both.
    #[arg(long, default_value = "thesis")]
    gpu_traversal: String,
}

/// Parse the command line and run it.
pub fn run() -> Result<()> {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                std::process::exit(
                    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                        2
                    } else {
                        0
                    },
                );
            }
            // clap's message runs over several lines; keep the first, which names the
            // option and the value at fault.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            return Err(Error::input(format!("{first} (see wattcast --help)")));
        }
    };
    match cli.cmd {
        Cmd::Scenes => cmd_scenes(),
        Cmd::Render(a) => cmd_render(&a),
        Cmd::Info => cmd_info(),
        Cmd::View(a) => crate::app::view::view(&a),
        Cmd::Bench(a) => crate::study::bench::bench(&a),
        Cmd::Figures(a) => crate::study::figures::figures(&a),
        Cmd::Reproduce(a) => crate::study::reproduce::reproduce(&a),
        Cmd::Accuracy(a) => crate::study::accuracy::accuracy(&a),
        Cmd::Stress(a) => crate::study::stress::stress(&a),
        Cmd::Tradeoff(a) => crate::study::tradeoff::tradeoff(&a),
        Cmd::Coverage(a) => crate::study::coverage::coverage_cmd(&a),
    }
}

fn cmd_scenes() -> Result<()> {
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

fn cmd_info() -> Result<()> {
    let gpu = GpuSession::open()?;
    println!("{}", gpu.info());
    Ok(())
}

/// Parse "x,y,z" for the option `opt`.
pub fn parse_vec3(opt: &str, s: &str) -> Result<DVec3> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let bad = || Error::input(format!("{opt}: '{s}' is not three finite numbers x,y,z"));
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

/// The largest image side and pixel count wattcast accepts (GL's own limits are checked
/// again when a GPU frame is set up).
pub const MAX_SIDE: u32 = 16384;
pub const MAX_PIXELS: u64 = 1 << 26;

/// Parse "WxH".
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let bad = |why: &str| Error::input(format!("--size: '{s}' {why}"));
    let (w, h) = s
        .to_ascii_lowercase()
        .split_once('x')
        .map(|(a, b)| (a.trim().to_string(), b.trim().to_string()))
        .ok_or_else(|| bad("is not WxH"))?;
    let w: u32 = w
        .parse()
        .map_err(|_| bad("is not WxH with whole numbers"))?;
    let h: u32 = h
        .parse()
        .map_err(|_| bad("is not WxH with whole numbers"))?;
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

/// The camera of `--eye/--target/--up/--fov/--frame` over the mesh's default view.
fn camera_for(mesh: &Mesh, a: &RenderArgs) -> Result<Camera> {
    let mut cam = Camera::default_for(&mesh.bounds);
    if !a.fov.is_finite() || a.fov <= 0.0 || a.fov >= 180.0 {
        return Err(Error::input(format!(
            "--fov: {} is not between 0 and 180 degrees",
            a.fov
        )));
    }
    if a.fov != cam.fov {
        // Keep the bounding sphere framed at the new field of view.
        let r = (mesh.bounds.max.as_dvec3() - mesh.bounds.min.as_dvec3()).length() * 0.5;
        cam.eye = cam.target + DVec3::new(0.0, 0.0, r / (a.fov.to_radians() * 0.5).sin());
        cam.fov = a.fov;
    }
    if let Some(t) = &a.target {
        cam.target = parse_vec3("--target", t)?;
    }
    if let Some(e) = &a.eye {
        cam.eye = parse_vec3("--eye", e)?;
    }
    cam.up = parse_vec3("--up", &a.up)?;
    Ok(cam.rotated(a.frame as f64))
}

fn cmd_render(a: &RenderArgs) -> Result<()> {
    let unit = Unit::parse(&a.unit)?;
    let auto = a.structure == "auto";
    let kind = if auto {
        Kind::Bvh
    } else {
        Kind::parse(&a.structure)?
    };
    let (w, h) = parse_size(&a.size)?;
    let t0 = Instant::now();
    let mesh = scene::resolve(&a.scene)?;
    let load_ms = ms(t0);
    let cam = camera_for(&mesh, a)?.raygen(w, h)?;
    let auto_why = auto.then(|| auto_structure(unit, &mesh, w, h));
    let kind = auto_why.as_ref().map_or(kind, |(k, _)| *k);
    let params = BuildParams {
        method: accel::Method::parse(&a.build)?,
        sah_leaf_size: a.sah_leaf_size,
        grid_density: a.grid_density,
        kd_leaf_size: a.kd_leaf_size,
        kd_max_depth: a.kd_max_depth,
        intersect: crate::base::intersect::Intersect::parse(&a.intersect)?,
    };
    if a.repeat == 0 {
        return Err(Error::input("--repeat: must be at least 1"));
    }
    if !(a.grid_density.is_finite() && a.grid_density > 0.0) {
        return Err(Error::input(format!(
            "--grid-density: {} is not a positive number",
            a.grid_density
        )));
    }
    if a.kd_leaf_size == 0 {
        return Err(Error::input("--kd-leaf-size: must be at least 1"));
    }
    if a.sah_leaf_size == 0 {
        return Err(Error::input("--sah-leaf-size: must be at least 1"));
    }
    accel::check_method(kind, &params)?;

    let mut report = serde_json::json!({
        "scene": mesh.name,
        "source": mesh.source,
        "triangles": mesh.tris.len(),
        "zero_area": mesh.degenerate(),
        "unit": unit.name(),
        "width": w,
        "height": h,
        "load_ms": load_ms,
    });
    let rays = w as f64 * h as f64;
    let frame = match unit {
        Unit::Cpu => {
            let pool = cpu::pool(a.threads)?;
            let traversal = cpu::Traversal::choose(a.cpu_traversal.as_deref(), a.faithful)?;
            let opts = if a.faithful {
                cpu::CpuOptions::faithful()
            } else {
                cpu::CpuOptions::skipping(mesh.bounds)
            };
            let t1 = Instant::now();
            // On the pool the frame runs on: --threads governs the (parallel) SAH builds too.
            let built = pool.install(|| accel::Built::new(kind, &mesh, &params));
            let build_ms = ms(t1);
            // The packet layout is timed apart from the structure's build.
            let t2 = Instant::now();
            let caster = cpu::CpuCaster::new(&built, traversal);
            let layout_ms = ms(t2);
            let f = cpu::fastest(a.repeat, || {
                cpu::render_frame(caster.caster(), &mesh.tris, &cam, &pool, &opts)
            });
            let (stats, used) = (built.accel().stats(), caster.describe());
            report["repeat"] = a.repeat.into();
            report["eye"] = serde_json::json!(cam.eye64.to_array());
            report["target"] = serde_json::json!(camera_for(&mesh, a)?.target.to_array());
            report["skipping"] = (!a.faithful).into();
            report["cpu_traversal"] = used.into();
            let c = f.counters;
            report["structure"] = kind.name().into();
            report["method"] = params.method.name().into();
            report["build_ms"] = build_ms.into();
            report["layout_ms"] = layout_ms.into();
            report["build"] = serde_json::to_value(stats).unwrap_or_default();
            report["threads"] = pool.current_num_threads().into();
            report["trace_ms"] = f.trace_ms.into();
            report["mrays_per_s"] = (rays / f.trace_ms / 1e3).into();
            report["counters"] = serde_json::to_value(c).unwrap_or_default();
            report["nodes_per_ray"] = (c.nodes as f64 / rays).into();
            report["tri_tests_per_ray"] = (c.tri_tests as f64 / rays).into();
            f.frame
        }
        Unit::Gpu | Unit::Raster => {
            let mut gpu = GpuSession::open()?;
            let base = if a.faithful {
                GpuOptions::default()
            } else {
                GpuOptions::improved()
            };
            let (kd_traversal, bvh_traversal) = gpu_traversal(&a.gpu_traversal, kind, unit)?;
            let opts = GpuOptions {
                max_tex_width: a.max_tex_width,
                iters_per_pass: a.iters_per_pass.unwrap_or(base.iters_per_pass),
                max_passes: a.max_passes,
                resume: !a.no_resume,
                intersect: params.intersect,
                // No shading pass when only ids, depths or costs are written.
                shade: a.faithful
                    || a.output.is_some()
                    || (a.prim_out.is_none() && a.depth_out.is_none() && a.cost_out.is_none()),
                kd_traversal,
                bvh_traversal,
                ..base
            };
            report["scissor"] = opts.scissor.into();
            report["shaded"] = opts.shade.into();
            report["iters_per_pass"] = opts.iters_per_pass.into();
            report["gpu_traversal"] = match (kind, opts.kd_traversal, opts.bvh_traversal) {
                (Kind::Kd, crate::gpu::KdTraversal::Restart, _) => "restart",
                (Kind::Kd, crate::gpu::KdTraversal::ShortStack, _) => "short-stack",
                (Kind::Bvh, _, crate::gpu::BvhTraversal::Escape) => "escape",
                (Kind::Bvh, _, crate::gpu::BvhTraversal::Ordered) => "ordered",
                _ => "-",
            }
            .into();
            let t1 = Instant::now();
            let built = (unit == Unit::Gpu).then(|| accel::Built::new(kind, &mesh, &params));
            let target = built.as_ref().map_or(GpuTarget::Raster, GpuTarget::from);
            let build_ms = ms(t1);
            let f = gpu.render(&mesh, target, &cam, &opts)?;
            if unit == Unit::Gpu {
                report["structure"] = kind.name().into();
                report["method"] = params.method.name().into();
                report["build_ms"] = build_ms.into();
            }
            report["renderer"] = gpu.renderer().into();
            report["passes"] = f.passes.into();
            report["unfinished"] = f.unfinished.into();
            report["gpu_ms"] = f.gpu_ms.into();
            report["wall_ms"] = f.wall_ms.into();
            report["mrays_per_s"] = (rays / f.wall_ms / 1e3).into();
            f.frame
        }
    };
    report["hits"] = frame.hits().into();
    if let Some((_, why)) = &auto_why {
        report["structure_auto"] = why.clone().into();
    }

    if let Some(p) = &a.output {
        output::write_png(p, &frame)?;
    }
    if let Some(p) = &a.prim_out {
        output::write_prim_npy(p, &frame)?;
    }
    if let Some(p) = &a.depth_out {
        output::write_depth_npy(p, &frame)?;
    }
    if let Some(p) = &a.cost_out {
        let max = output::write_cost_png(p, &frame, None)?;
        report["cost_scale_max"] = max.into();
    }
    if a.json {
        println!("{report}");
    } else {
        print_report(&report);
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
                "GPU setup: traversal {}, {it} iterations per pass, scissor {}, shading pass {}",
                r["gpu_traversal"].as_str().unwrap_or("-"),
                if r["scissor"] == true { "on" } else { "off" },
                if r["shaded"] == true { "on" } else { "off" }
            );
        }
        let gpu = r["gpu_ms"]
            .as_f64()
            .map_or("n/a".to_string(), |g| format!("{g:.2} ms"));
        println!(
            "{}x{}: wall {:.2} ms (GPU {gpu}), {:.2} Mrays/s, {} passes, {} rays unfinished",
            r["width"],
            r["height"],
            f("wall_ms"),
            f("mrays_per_s"),
            r["passes"],
            r["unfinished"]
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

/// `--gpu-traversal` for a render of `kind` on `unit`: thesis (Kd-restart, the escape-index
/// BVH), restart or short-stack (kd), escape or ordered (bvh), comma-separated.
pub(crate) fn gpu_traversal(
    s: &str,
    kind: Kind,
    unit: Unit,
) -> Result<(crate::gpu::KdTraversal, crate::gpu::BvhTraversal)> {
    use crate::gpu::{BvhTraversal, KdTraversal};
    let (mut kd, mut bvh) = (KdTraversal::Restart, BvhTraversal::Escape);
    let mut applies = false;
    for name in s.split(',').map(str::trim) {
        match name {
            "thesis" => applies = true,
            "restart" | "short-stack" => {
                kd = if name == "restart" {
                    KdTraversal::Restart
                } else {
                    KdTraversal::ShortStack
                };
                applies |= kind == Kind::Kd;
            }
            "escape" | "ordered" => {
                bvh = if name == "escape" {
                    BvhTraversal::Escape
                } else {
                    BvhTraversal::Ordered
                };
                applies |= kind == Kind::Bvh;
            }
            _ => {
                return Err(Error::input(format!(
                    "--gpu-traversal: unknown traversal '{name}' (thesis, restart, short-stack, escape, ordered)"
                )))
            }
        }
    }
    if !applies && unit == Unit::Gpu {
        return Err(Error::input(format!(
            "--gpu-traversal {s}: none of these is a traversal of --structure {} (kd: restart, short-stack; bvh: escape, ordered)",
            kind.name()
        )));
    }
    Ok((kd, bvh))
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
