//! The headless OpenGL context: glutin's EGL device platform (`EGL_EXT_platform_device`),
//! surfaceless (`EGL_KHR_surfaceless_context`), so it needs no display server. On a machine
//! without a GPU this is Mesa's software device (llvmpipe); where a vendor driver exposes an
//! EGL device (NVIDIA's, Mesa's for AMD and Intel) that device is preferred.
//!
//! Nothing here is Mesa-specific: the only vendor knowledge is that a device listing
//! `EGL_MESA_device_software`, or a renderer named llvmpipe, softpipe or SwiftShader, is a
//! software rasteriser, tried last. [`select`] (the commands' `--gpu-device N|NAME`, or
//! `WATTCAST_EGL_DEVICE=N|NAME`) picks a device instead: its number (0-based, in EGL's
//! order) or a case-insensitive part of its name; `--require-hardware` (or
//! `WATTCAST_REQUIRE_HARDWARE=1`) refuses a software renderer with one line naming it.
//!
//! [`GlApi`] (`--gl core|es|auto`, or `WATTCAST_GL`) picks the API: desktop OpenGL 3.3 core
//! (float64 ray generation where the GPU has it), OpenGL ES 3.0 or newer (the profile of
//! phones, tablets and single-board computers: float32 ray generation, float render targets
//! through `GL_EXT_color_buffer_float`, any-samples occlusion queries), or core where a
//! device gives it and ES otherwise (the default).

use crate::base::error::{Error, Result};
use crate::gpu::probe::Exactness;
use glow::HasContext;
use glutin::api::egl::{context::PossiblyCurrentContext, device::Device, display::Display};
use glutin::config::{Api, ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::*;
use std::fmt;

/// What to install when no EGL device can be opened (Debian and Ubuntu package names).
pub const INSTALL_HINT: &str =
    "install libegl1 libegl-mesa0 libgl1-mesa-dri (Mesa's llvmpipe) or a GPU driver with EGL";

/// The OpenGL API of the GPU unit's context (`--gl`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum GlApi {
    /// Desktop OpenGL 3.3 core or newer.
    Core,
    /// OpenGL ES 3.0 or newer.
    Es,
    /// Core where the device gives it, else ES.
    #[default]
    Auto,
}

impl GlApi {
    /// The APIs to try on a device, in order.
    fn attempts(self) -> &'static [GlApi] {
        match self {
            GlApi::Core => &[GlApi::Core],
            GlApi::Es => &[GlApi::Es],
            GlApi::Auto => &[GlApi::Core, GlApi::Es],
        }
    }

    /// `core`, `es` or `auto`, as `--gl` spells it.
    pub fn name(self) -> &'static str {
        match self {
            GlApi::Core => "core",
            GlApi::Es => "es",
            GlApi::Auto => "auto",
        }
    }

    fn parse(s: &str) -> Option<GlApi> {
        [GlApi::Core, GlApi::Es, GlApi::Auto]
            .into_iter()
            .find(|a| a.name() == s.trim().to_ascii_lowercase())
    }
}

/// Which EGL device and API the GPU unit opens, and whether a software renderer is refused.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Selection {
    /// A device number or a part of its name (`None`: hardware first, then software).
    pub device: Option<String>,
    /// Refuse a software renderer.
    pub require_hardware: bool,
    /// The API (`None`: `WATTCAST_GL`, else [`GlApi::Auto`]).
    pub api: Option<GlApi>,
    /// Build every shader with its float32 divisions, reciprocals and `normalize`s off by
    /// one ulp, as a GPU without IEEE division rounds (also `WATTCAST_GPU_PERTURB=1`; see
    /// [`crate::gpu::program`]).
    pub perturb: bool,
}

static SELECTED: std::sync::OnceLock<Selection> = std::sync::OnceLock::new();

/// Set the process's [`Selection`] (the first call wins: the command line sets it once).
pub fn select(sel: Selection) {
    let _ = SELECTED.set(sel);
}

/// The selection in force: the one [`select`]ed, each field defaulting to the environment
/// (`WATTCAST_EGL_DEVICE`, `WATTCAST_REQUIRE_HARDWARE=1`, `WATTCAST_GL=core|es|auto`,
/// `WATTCAST_GPU_PERTURB=1`).
pub fn selection() -> Result<Selection> {
    let set = SELECTED.get().cloned().unwrap_or_default();
    let api = match (set.api, std::env::var("WATTCAST_GL")) {
        (Some(a), _) => a,
        (None, Ok(v)) => GlApi::parse(&v)
            .ok_or_else(|| Error::input(format!("WATTCAST_GL={v}: expected core, es or auto")))?,
        (None, Err(_)) => GlApi::Auto,
    };
    Ok(Selection {
        device: set
            .device
            .or_else(|| std::env::var("WATTCAST_EGL_DEVICE").ok()),
        require_hardware: set.require_hardware
            || std::env::var("WATTCAST_REQUIRE_HARDWARE").is_ok_and(|v| v == "1"),
        api: Some(api),
        perturb: set.perturb || std::env::var("WATTCAST_GPU_PERTURB").is_ok_and(|v| v == "1"),
    })
}

/// Whether a GL renderer string names a software rasteriser.
pub fn software_renderer(renderer: &str) -> bool {
    let r = renderer.to_ascii_lowercase();
    ["llvmpipe", "softpipe", "swiftshader", "software rasterizer"]
        .iter()
        .any(|s| r.contains(s))
}

/// The profile of a context, as it reports it (`GL_CONTEXT_PROFILE_MASK` in desktop GL;
/// an OpenGL ES context has none).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContextProfile {
    /// `GL_CONTEXT_CORE_PROFILE_BIT`.
    Core,
    /// `GL_CONTEXT_COMPATIBILITY_PROFILE_BIT`.
    Compatibility,
    /// OpenGL ES.
    Es,
    /// A desktop context whose mask has neither bit (the value it gave).
    Unreported(i32),
}

impl ContextProfile {
    /// The profile of the current context (`es`: an OpenGL ES context).
    ///
    /// # Safety
    /// `gl` must be current.
    unsafe fn query(gl: &glow::Context, es: bool) -> ContextProfile {
        if es {
            return ContextProfile::Es;
        }
        let mask = unsafe { gl.get_parameter_i32(glow::CONTEXT_PROFILE_MASK) };
        // Older than 3.2, the query is an error and the mask 0.
        while unsafe { gl.get_error() } != glow::NO_ERROR {}
        match mask as u32 {
            m if m & glow::CONTEXT_CORE_PROFILE_BIT != 0 => ContextProfile::Core,
            m if m & glow::CONTEXT_COMPATIBILITY_PROFILE_BIT != 0 => ContextProfile::Compatibility,
            _ => ContextProfile::Unreported(mask),
        }
    }
}

impl fmt::Display for ContextProfile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ContextProfile::Core => write!(f, "core"),
            ContextProfile::Compatibility => write!(f, "compatibility"),
            ContextProfile::Es => write!(f, "OpenGL ES"),
            ContextProfile::Unreported(m) => {
                write!(f, "not reported (GL_CONTEXT_PROFILE_MASK {m:#x})")
            }
        }
    }
}

/// What `wattcast info` prints about the GPU unit.
#[derive(Clone, Debug)]
pub struct GlInfo {
    /// The EGL device the context runs on: its name, or its DRM node, or "software".
    pub egl_device: String,
    /// Every EGL device found, in EGL's order, `*` marking the one used.
    pub egl_devices: Vec<String>,
    /// "EGL 1.5".
    pub egl_version: String,
    /// `GL_VERSION`, e.g. "4.5 (Core Profile) Mesa 22.3.6".
    pub gl_version: String,
    /// `GL_RENDERER`, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)".
    pub renderer: String,
    /// `GL_VENDOR`.
    pub vendor: String,
    /// `GL_SHADING_LANGUAGE_VERSION`.
    pub glsl_version: String,
    /// Parsed GL version (major, minor).
    pub gl: (u32, u32),
    /// `GL_MAX_TEXTURE_SIZE`: the largest width or height of a data texture or image.
    pub max_texture_size: u32,
    /// `GL_MAX_RENDERBUFFER_SIZE`.
    pub max_renderbuffer_size: u32,
    /// `GL_MAX_VIEWPORT_DIMS` (width, height): the largest pass a quad can cover.
    pub max_viewport_dims: (u32, u32),
    /// `GL_MAX_DRAW_BUFFERS` (the traversal passes need 4).
    pub max_draw_buffers: u32,
    /// Whether `GL_TIMESTAMP` counters work (core 3.3 or `GL_ARB_timer_query`, ES with
    /// `GL_EXT_disjoint_timer_query`).
    pub timer_query: bool,
    /// Double precision in shaders (GLSL 4.00 or `GL_ARB_gpu_shader_fp64`): the ray
    /// generation pass then computes directions in float64 exactly as the CPU does.
    pub fp64: bool,
    /// `precise` in GLSL (4.00 or `GL_ARB_gpu_shader5`): stops the compiler fusing
    /// multiply-adds, so that intersections round as on the CPU.
    pub precise: bool,
    /// `layout(early_fragment_tests)` (4.20 or `GL_ARB_shader_image_load_store`): finished
    /// rays are masked by the stencil test before the traversal shader runs.
    pub early_fragment_tests: bool,
    /// An OpenGL ES context (`--gl es`, or `auto` where the device has no core profile).
    pub es: bool,
    /// The context's profile, as it reports it (not read from `GL_VERSION`).
    pub profile: ContextProfile,
    /// The shaders are built with perturbed division ([`Selection::perturb`]).
    pub perturbed: bool,
    /// Occlusion queries count samples (`GL_SAMPLES_PASSED`, desktop GL); ES has only
    /// `GL_ANY_SAMPLES_PASSED`, so the unfinished rays are counted from the read-back
    /// instead.
    pub sample_counts: bool,
    /// Float colour buffers can be rendered to (desktop GL 3.0; ES with
    /// `GL_EXT_color_buffer_float`).
    pub color_buffer_float: bool,
    /// A software rasteriser on the CPU's own cores (the device lists
    /// `EGL_MESA_device_software`, or [`software_renderer`] says so of its renderer).
    pub software: bool,
    /// The device's PCI address (`0000:01:00.0`), from its DRM node in sysfs, where it has
    /// one: how the NVML meter finds the GPU that renders.
    pub pci_bus_id: Option<String>,
    /// Mantissa bits of a fragment shader's `highp` and `mediump` float, as the renderer
    /// reports them (`glGetShaderPrecisionFormat`; `None` where it does not). A report, not
    /// a measurement: llvmpipe (Mesa 22.3) says 10 for mediump in both APIs, and computes
    /// 10 in OpenGL ES but 23 in desktop GL ([`crate::gpu::GpuSession::mediump_bits`]
    /// measures).
    pub float_bits: Option<(i32, i32)>,
    /// Whether float32 division, reciprocal, `sqrt` and `normalize` and float64 division and
    /// `sqrt` give the CPU's bits on the probe's hard cases (`glsl/probe_exact.frag`): run by
    /// the session once its context is open ([`crate::gpu::probe::run`]).
    pub exactness: Exactness,
}

impl GlInfo {
    /// Whether the ray generation pass computes in float64 (the CPU's rays bit for bit): the
    /// GPU has float64 and `WATTCAST_GPU_FP32_RAYS=1` (float32 rays, to measure what exact
    /// rays are worth) is not set.
    pub fn fp64_rays(&self) -> bool {
        self.fp64 && std::env::var_os("WATTCAST_GPU_FP32_RAYS").is_none()
    }

    /// Whether the GPU's frames are the CPU's bit for bit, ids and depths: the bit-exactness
    /// probe found every operation it checks correctly rounded ([`GlInfo::exactness`]; the
    /// passes' `DIV`, `RCP` and `NORMALIZE`, so perturbed shaders are not), and the rays are
    /// computed in float64. Elsewhere they agree within the float error bound of
    /// `study::accuracy::agreement`.
    pub fn bit_exact(&self) -> bool {
        self.exactness.exact() && self.fp64_rays()
    }

    /// Why the frames are not the CPU's bit for bit ([`GlInfo::bit_exact`]), or `None`.
    pub fn why_not_bit_exact(&self) -> Option<String> {
        if !self.exactness.exact() {
            return Some("the bit-exactness probe does not say exact".into());
        }
        match (self.fp64, self.fp64_rays()) {
            (false, _) => Some("float32 ray generation (no shader float64)".into()),
            (true, false) => Some("float32 ray generation (WATTCAST_GPU_FP32_RAYS)".into()),
            _ => None,
        }
    }

    /// The largest image (width, height) the passes can render: every render target is a
    /// texture (`GL_MAX_TEXTURE_SIZE`) or a renderbuffer (`GL_MAX_RENDERBUFFER_SIZE`), and
    /// the quad covers it through one viewport (`GL_MAX_VIEWPORT_DIMS`).
    pub fn max_image(&self) -> (u32, u32) {
        let side = self.max_texture_size.min(self.max_renderbuffer_size);
        (
            side.min(self.max_viewport_dims.0),
            side.min(self.max_viewport_dims.1),
        )
    }

    /// `Ok` when a `w` x `h` image fits [`GlInfo::max_image`], else a one-line error naming
    /// the limit that is exceeded and the size needed.
    pub fn check_image(&self, w: u32, h: u32) -> crate::base::error::Result<()> {
        if w == 0 || h == 0 {
            return Err(Error::input(format!(
                "image size {w}x{h}: both sides must be at least 1"
            )));
        }
        let limits = [
            (
                "GL_MAX_TEXTURE_SIZE",
                self.max_texture_size,
                self.max_texture_size,
            ),
            (
                "GL_MAX_RENDERBUFFER_SIZE",
                self.max_renderbuffer_size,
                self.max_renderbuffer_size,
            ),
            (
                "GL_MAX_VIEWPORT_DIMS",
                self.max_viewport_dims.0,
                self.max_viewport_dims.1,
            ),
        ];
        for (name, mw, mh) in limits {
            if w > mw || h > mh {
                return Err(Error::unavailable(format!(
                    "image size {w}x{h}: this GPU's {name} is {mw} x {mh}, so render targets of {w} x {h} cannot be made (largest image: {} x {})",
                    self.max_image().0,
                    self.max_image().1
                )));
            }
        }
        Ok(())
    }
}

impl fmt::Display for GlInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let yn = |b: bool| if b { "yes" } else { "no" };
        writeln!(f, "EGL device:        {}", self.egl_device)?;
        if self.egl_devices.len() > 1 {
            writeln!(f, "EGL devices:       {}", self.egl_devices.join("; "))?;
        }
        writeln!(f, "EGL version:       {}", self.egl_version)?;
        writeln!(
            f,
            "GL version:        {}{}",
            self.gl_version,
            if self.es && !self.gl_version.starts_with("OpenGL ES") {
                " (OpenGL ES)"
            } else {
                ""
            }
        )?;
        writeln!(
            f,
            "GL renderer:       {}{}",
            self.renderer,
            if self.software {
                " (software: runs on the CPU's cores)"
            } else {
                ""
            }
        )?;
        writeln!(f, "GL vendor:         {}", self.vendor)?;
        writeln!(f, "GL profile:        {}", self.profile)?;
        writeln!(f, "GLSL version:      {}", self.glsl_version)?;
        writeln!(f, "max texture size:  {}", self.max_texture_size)?;
        writeln!(
            f,
            "max image size:    {} x {} (render targets: texture, renderbuffer and viewport limits)",
            self.max_image().0,
            self.max_image().1
        )?;
        writeln!(f, "timer queries:     {}", yn(self.timer_query))?;
        writeln!(f, "shader float64:    {}", yn(self.fp64))?;
        if self.perturbed {
            writeln!(f, "perturbed:         yes (float32 division, reciprocal and normalize off by one ulp)")?;
        }
        writeln!(f, "GLSL precise:      {}", yn(self.precise))?;
        if let Some((high, medium)) = self.float_bits {
            writeln!(
                f,
                "float precision:   highp {high} bits, mediump {medium} bits (as reported)"
            )?;
        }
        writeln!(f, "early frag tests:  {}", yn(self.early_fragment_tests))?;
        writeln!(
            f,
            "bit-exact probe:   {} (glsl/probe_exact.frag)",
            self.exactness
        )?;
        for e in self.exactness.examples() {
            writeln!(f, "  first off:       {e}")?;
        }
        match self.why_not_bit_exact() {
            None => write!(f, "CPU bit for bit:   yes"),
            Some(why) => write!(f, "CPU bit for bit:   no: {why}"),
        }
    }
}

/// A current GL context and the EGL objects that keep it alive (dropped in field order: GL
/// functions, then the context, then the display).
pub struct GlContext {
    pub gl: glow::Context,
    pub info: GlInfo,
    _context: PossiblyCurrentContext,
    _display: Display,
}

fn device_label(k: usize, d: &Device) -> String {
    let software = d.extensions().contains("EGL_MESA_device_software");
    let mut s = format!("#{k}");
    match (d.vendor(), d.name()) {
        (Some(v), Some(n)) => s.push_str(&format!(" {v} {n}")),
        (None, Some(n)) => s.push_str(&format!(" {n}")),
        _ if software => s.push_str(" software rasteriser (EGL_MESA_device_software)"),
        _ => s.push_str(" (unnamed)"),
    }
    if let Some(p) = d.drm_render_device_node_path().or(d.drm_device_node_path()) {
        s.push_str(&format!(" {}", p.display()));
    }
    s
}

/// Every EGL device, in EGL's order, with its label (see `device_label`).
fn devices() -> Result<(Vec<Device>, Vec<String>)> {
    let devices: Vec<Device> = Device::query_devices()
        .map_err(|e| {
            Error::unavailable(format!(
                "no EGL device could be listed ({e}): {INSTALL_HINT}"
            ))
        })?
        .collect();
    if devices.is_empty() {
        return Err(Error::unavailable(format!(
            "EGL lists no device: {INSTALL_HINT}"
        )));
    }
    let labels = devices
        .iter()
        .enumerate()
        .map(|(k, d)| device_label(k, d))
        .collect();
    Ok((devices, labels))
}

/// The PCI address of a device with a DRM node: `/sys/class/drm/<node>/device` links to
/// the PCI device, whose folder is named by its address.
fn pci_bus_id(d: &Device) -> Option<String> {
    let node = d
        .drm_render_device_node_path()
        .or(d.drm_device_node_path())?;
    let name = node.file_name()?;
    let link = std::path::Path::new("/sys/class/drm")
        .join(name)
        .join("device");
    let target = std::fs::canonicalize(link).ok()?;
    let id = target.file_name()?.to_str()?.to_string();
    id.contains(':').then_some(id)
}

fn device_software(d: &Device) -> bool {
    d.extensions().contains("EGL_MESA_device_software")
}

/// The devices to try, in order: the selected one alone, else hardware before software.
fn attempt_order(devices: &[Device], labels: &[String], sel: &Selection) -> Result<Vec<usize>> {
    let Some(want) = &sel.device else {
        let mut o: Vec<usize> = (0..devices.len())
            .filter(|&k| !device_software(&devices[k]))
            .collect();
        o.extend((0..devices.len()).filter(|&k| device_software(&devices[k])));
        return Ok(o);
    };
    let all = labels.join("; ");
    if let Ok(k) = want.trim().parse::<usize>() {
        return match k < devices.len() {
            true => Ok(vec![k]),
            false => Err(Error::input(format!(
                "--gpu-device {k}: only {} EGL devices ({all})",
                devices.len()
            ))),
        };
    }
    let w = want.to_ascii_lowercase();
    let hits: Vec<usize> = (0..labels.len())
        .filter(|&k| labels[k].to_ascii_lowercase().contains(&w))
        .collect();
    match hits.len() {
        1 => Ok(hits),
        0 => Err(Error::input(format!(
            "--gpu-device {want}: no EGL device has that name ({all})"
        ))),
        _ => Err(Error::input(format!(
            "--gpu-device {want}: names {} devices; give its number ({all})",
            hits.len()
        ))),
    }
}

/// `GL_VENDOR`, `GL_RENDERER` and `GL_VERSION` of a context, or why none could be made.
pub type ContextReport = std::result::Result<(String, String, String), String>;

/// One EGL device as `info --devices` lists it.
#[derive(Clone, Debug)]
pub struct DeviceReport {
    pub label: String,
    /// For each API tried (the selection's: core and ES for `auto`): `GL_VENDOR`,
    /// `GL_RENDERER`, `GL_VERSION` (the driver's version is in it), or why no context could
    /// be made on it.
    pub gl: Vec<(GlApi, ContextReport)>,
    pub software: bool,
}

/// Every EGL device with the GL contexts it gives (`wattcast info --devices`).
pub fn list_devices() -> Result<Vec<DeviceReport>> {
    let sel = selection()?;
    let (devices, labels) = devices()?;
    let apis = sel.api.unwrap_or_default().attempts();
    Ok(devices
        .iter()
        .zip(labels)
        .map(|(d, label)| {
            let gl: Vec<_> = apis
                .iter()
                .map(|&api| {
                    let got = open_device(d, api).map(|o| {
                        let i = query_info(&o.gl, api);
                        (i.vendor, i.renderer, i.gl_version)
                    });
                    (api, got)
                })
                .collect();
            let software = device_software(d)
                || gl
                    .iter()
                    .any(|(_, g)| g.as_ref().is_ok_and(|(_, r, _)| software_renderer(r)));
            DeviceReport {
                label,
                gl,
                software,
            }
        })
        .collect())
}

/// What a context of `api` needs, or why this one falls short.
fn check_api(info: &GlInfo) -> std::result::Result<(), String> {
    match info.es {
        false if info.gl < (3, 3) => Err(format!("OpenGL {} is older than 3.3", info.gl_version)),
        true if info.gl < (3, 0) => Err(format!("{} is older than OpenGL ES 3.0", info.gl_version)),
        true if !info.color_buffer_float => Err(format!(
            "{} lacks GL_EXT_color_buffer_float, which the float (RGBA32F) render targets need",
            info.gl_version
        )),
        _ => Ok(()),
    }
}

impl GlContext {
    /// Open a headless context on the selected EGL device, or the best one, with the selected
    /// API (see the module comment).
    pub fn open() -> Result<GlContext> {
        Self::open_with(&selection()?)
    }

    /// [`GlContext::open`] with `sel` in place of the process's selection (tests open every
    /// profile in one process).
    pub fn open_with(sel: &Selection) -> Result<GlContext> {
        let (devices, labels) = devices()?;
        let mut failures = Vec::new();
        for k in attempt_order(&devices, &labels, sel)? {
            for &api in sel.api.unwrap_or_default().attempts() {
                let opened = open_device(&devices[k], api).and_then(|o| {
                    let mut info = describe(&o, &devices[k], &labels, k, api);
                    info.perturbed = sel.perturb;
                    check_api(&info).map(|()| (o, info))
                });
                let (o, info) = match opened {
                    Ok(x) => x,
                    Err(e) => {
                        failures.push(format!("{} ({}): {e}", labels[k], api.name()));
                        continue;
                    }
                };
                if sel.require_hardware && info.software {
                    return Err(Error::unavailable(format!(
                        "--require-hardware: the GL renderer is {} on {}, a software rasteriser running on the CPU's cores",
                        info.renderer, labels[k]
                    )));
                }
                return Ok(GlContext {
                    gl: o.gl,
                    info,
                    _context: o.context,
                    _display: o.display,
                });
            }
        }
        let want = match sel.api.unwrap_or_default() {
            GlApi::Core => "an OpenGL 3.3 core context",
            GlApi::Es => "an OpenGL ES 3 context",
            GlApi::Auto => "an OpenGL 3.3 core or OpenGL ES 3 context",
        };
        Err(Error::unavailable(format!(
            "no EGL device gave {want} ({}): {INSTALL_HINT}",
            failures.join("; ")
        )))
    }
}

/// What a context opened on device `k` reports, with the device's names.
fn describe(o: &Opened, d: &Device, labels: &[String], k: usize, api: GlApi) -> GlInfo {
    let mut info = query_info(&o.gl, api);
    info.egl_version = o.egl_version.clone();
    info.egl_device = labels[k].clone();
    info.software = device_software(d) || software_renderer(&info.renderer);
    info.pci_bus_id = pci_bus_id(d);
    info.egl_devices = labels
        .iter()
        .enumerate()
        .map(|(j, l)| if j == k { format!("{l} *") } else { l.clone() })
        .collect();
    info
}

/// A current context on one device, before its limits are checked.
struct Opened {
    gl: glow::Context,
    context: PossiblyCurrentContext,
    display: Display,
    egl_version: String,
}

/// A surfaceless context of `api` on `device`, made current.
fn open_device(device: &Device, api: GlApi) -> std::result::Result<Opened, String> {
    // SAFETY: no native display handle is passed; the device comes from EGL itself.
    let display = unsafe { Display::with_device(device, None) }.map_err(|e| e.to_string())?;
    let (config_api, context_api, what) = match api {
        GlApi::Es => (
            Api::GLES3,
            ContextApi::Gles(Some(Version::new(3, 0))),
            "an OpenGL ES 3 context",
        ),
        _ => (
            Api::OPENGL,
            ContextApi::OpenGl(Some(Version::new(3, 3))),
            "an OpenGL 3.3 core context",
        ),
    };
    let template = ConfigTemplateBuilder::new()
        .with_surface_type(ConfigSurfaceTypes::empty())
        .with_api(config_api)
        .build();
    // SAFETY: the template asks for no surface type, so no native window is involved.
    let config = unsafe { display.find_configs(template) }
        .map_err(|e| format!("no EGL config: {e}"))?
        .next()
        .ok_or(format!("no EGL config for a surfaceless context of {what}"))?;
    let attrs = ContextAttributesBuilder::new()
        .with_profile(GlProfile::Core)
        .with_context_api(context_api)
        .build(None);
    // SAFETY: the config belongs to this display.
    let context = unsafe { display.create_context(&config, &attrs) }
        .map_err(|e| format!("cannot create {what}: {e}"))?;
    let context = context
        .make_current_surfaceless()
        .map_err(|e| format!("cannot make the context current without a surface: {e}"))?;
    // SAFETY: the context is current on this thread; the loader returns its functions.
    let gl = unsafe {
        glow::Context::from_loader_function_cstr(|s| display.get_proc_address(s) as *const _)
    };
    let egl_version = display.version_string();
    Ok(Opened {
        gl,
        context,
        display,
        egl_version,
    })
}

fn parse_version(s: &str) -> (u32, u32) {
    let mut it = s
        .split(|c: char| !c.is_ascii_digit())
        .filter(|p| !p.is_empty())
        .map(|p| p.parse::<u32>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

/// Whether `GL_TIMESTAMP` counters work: desktop 3.3 or `GL_ARB_timer_query`, or ES with
/// `GL_EXT_disjoint_timer_query`, and a counter that takes a timestamp without an error.
///
/// # Safety
/// A current context.
unsafe fn timer_works(
    gl: &glow::Context,
    es: bool,
    v: (u32, u32),
    has: &dyn Fn(&str) -> bool,
) -> bool {
    let offered = match es {
        true => has("GL_EXT_disjoint_timer_query"),
        false => v >= (3, 3) || has("GL_ARB_timer_query"),
    };
    if !offered {
        return false;
    }
    unsafe {
        let Ok(q) = gl.create_query() else {
            return false;
        };
        while gl.get_error() != glow::NO_ERROR {}
        gl.query_counter(q, glow::TIMESTAMP);
        let _ = query_u64(gl, q);
        gl.delete_query(q);
        gl.get_error() == glow::NO_ERROR
    }
}

fn query_info(gl: &glow::Context, api: GlApi) -> GlInfo {
    // SAFETY: plain state queries on the current context.
    unsafe {
        let gl_version = gl.get_parameter_string(glow::VERSION);
        let es = api == GlApi::Es || gl_version.starts_with("OpenGL ES");
        let v = parse_version(&gl_version);
        let ext = gl.supported_extensions();
        let has = |e: &str| ext.contains(e);
        let (fp64, precise, early) = match es {
            // GLSL ES has no float64; `precise` is GLSL ES 3.20 (or EXT_gpu_shader5), early
            // fragment tests GLSL ES 3.10.
            true => (false, v >= (3, 2), v >= (3, 1)),
            false => (
                v >= (4, 0) || has("GL_ARB_gpu_shader_fp64"),
                v >= (4, 0) || has("GL_ARB_gpu_shader5"),
                v >= (4, 2) || has("GL_ARB_shader_image_load_store"),
            ),
        };
        GlInfo {
            egl_device: String::new(),
            egl_devices: Vec::new(),
            egl_version: String::new(),
            renderer: gl.get_parameter_string(glow::RENDERER),
            vendor: gl.get_parameter_string(glow::VENDOR),
            glsl_version: gl.get_parameter_string(glow::SHADING_LANGUAGE_VERSION),
            gl_version,
            gl: v,
            es,
            profile: ContextProfile::query(gl, es),
            perturbed: false,
            max_texture_size: gl.get_parameter_i32(glow::MAX_TEXTURE_SIZE).max(0) as u32,
            max_renderbuffer_size: gl.get_parameter_i32(glow::MAX_RENDERBUFFER_SIZE).max(0) as u32,
            max_viewport_dims: {
                let mut d = [0i32; 2];
                gl.get_parameter_i32_slice(glow::MAX_VIEWPORT_DIMS, &mut d);
                (d[0].max(0) as u32, d[1].max(0) as u32)
            },
            max_draw_buffers: gl.get_parameter_i32(glow::MAX_DRAW_BUFFERS).max(0) as u32,
            timer_query: timer_works(gl, es, v, &has),
            fp64,
            precise,
            early_fragment_tests: early,
            sample_counts: !es,
            color_buffer_float: !es || has("GL_EXT_color_buffer_float"),
            software: false,
            pci_bus_id: None,
            float_bits: float_bits(gl),
            exactness: Exactness::NotProbed,
        }
    }
}

/// `(highp, mediump)` mantissa bits of fragment-shader floats.
///
/// # Safety
/// `gl` must be current.
unsafe fn float_bits(gl: &glow::Context) -> Option<(i32, i32)> {
    let bits = |p| unsafe { gl.get_shader_precision_format(glow::FRAGMENT_SHADER, p) };
    let out = bits(glow::HIGH_FLOAT).zip(bits(glow::MEDIUM_FLOAT));
    while unsafe { gl.get_error() } != glow::NO_ERROR {}
    out.map(|(h, m)| (h.precision, m.precision))
}

/// The 64-bit result of a finished query (waits for it).
///
/// # Safety
/// `q` must be a query object of the current context that has ended.
pub unsafe fn query_u64(gl: &glow::Context, q: glow::Query) -> u64 {
    let mut out: u64 = 0;
    // glow passes the "offset" straight to glGetQueryObjectui64v, which reads it as the
    // result pointer while no query buffer is bound (wattcast never binds one).
    unsafe {
        gl.get_query_parameter_u64_with_offset(
            q,
            glow::QUERY_RESULT,
            &mut out as *mut u64 as usize,
        );
    }
    out
}

/// GPU time of a stretch of commands: two `GL_TIMESTAMP` queries (`glQueryCounter`), their
/// difference. (Not `GL_TIME_ELAPSED`: Mesa 22's llvmpipe reports the end timestamp for it.)
/// A result that cannot be right — zero, or longer than the wall time around a `glFinish`
/// — is reported as unavailable rather than printed.
pub struct GpuTimer {
    q: [glow::Query; 2],
    /// ES (`GL_EXT_disjoint_timer_query`): a disjoint operation (a clock change, a power
    /// state) voids the timing, as `GL_GPU_DISJOINT_EXT` says.
    es: bool,
}

/// `GL_GPU_DISJOINT_EXT` (`GL_EXT_disjoint_timer_query`; glow has no name for it).
const GPU_DISJOINT_EXT: u32 = 0x8FBB;

impl GpuTimer {
    /// Start timing (None when the context has no timer queries).
    pub fn start(gl: &glow::Context, info: &GlInfo) -> Option<GpuTimer> {
        if !info.timer_query {
            return None;
        }
        // SAFETY: query objects of the current context.
        unsafe {
            let a = gl.create_query().ok()?;
            let b = match gl.create_query() {
                Ok(b) => b,
                Err(_) => {
                    gl.delete_query(a);
                    return None;
                }
            };
            if info.es {
                // Reading the flag clears it: a disjoint operation before the frame is not
                // the frame's.
                let _ = gl.get_parameter_i32(GPU_DISJOINT_EXT);
            }
            gl.query_counter(a, glow::TIMESTAMP);
            Some(GpuTimer {
                q: [a, b],
                es: info.es,
            })
        }
    }

    /// Mark the end (before the `glFinish` that ends the wall time).
    pub fn stop(&self, gl: &glow::Context) {
        // SAFETY: as above.
        unsafe { gl.query_counter(self.q[1], glow::TIMESTAMP) };
    }

    /// The elapsed GPU time in milliseconds, checked against `wall_ms`.
    pub fn ms(self, gl: &glow::Context, wall_ms: f64) -> Option<f64> {
        // SAFETY: both queries have been issued.
        let (a, b) = unsafe {
            let r = (query_u64(gl, self.q[0]), query_u64(gl, self.q[1]));
            gl.delete_query(self.q[0]);
            gl.delete_query(self.q[1]);
            r
        };
        // SAFETY: a state query.
        if self.es && unsafe { gl.get_parameter_i32(GPU_DISJOINT_EXT) } != 0 {
            log::warn!("GPU timer: a disjoint operation during the frame, not reported");
            return None;
        }
        let ms = b.checked_sub(a)? as f64 * 1e-6;
        if ms <= 0.0 || ms > wall_ms * 1.05 + 0.5 {
            log::warn!(
                "GPU timer query gave {ms:.3} ms for {wall_ms:.3} ms of wall time: not reported"
            );
            return None;
        }
        Some(ms)
    }
}

/// A frame's clock: wall time from a `glFinish` before the first pass to one after the
/// last (upload and read-back excluded), and the GPU time of the same stretch where the
/// context has timer queries.
pub struct FrameClock {
    start: std::time::Instant,
    timer: Option<GpuTimer>,
}

impl FrameClock {
    /// Wait for earlier work, then start the clock.
    pub fn start(gl: &glow::Context, info: &GlInfo) -> FrameClock {
        // SAFETY: a synchronisation call on the current context.
        unsafe { gl.finish() };
        FrameClock {
            start: std::time::Instant::now(),
            timer: GpuTimer::start(gl, info),
        }
    }

    /// Stop the clock after the frame's last pass: `(wall_ms, gpu_ms)`.
    pub fn stop(self, gl: &glow::Context) -> (f64, Option<f64>) {
        if let Some(tm) = &self.timer {
            tm.stop(gl);
        }
        // SAFETY: as above.
        unsafe { gl.finish() };
        let wall_ms = self.start.elapsed().as_secs_f64() * 1e3;
        (wall_ms, self.timer.and_then(|tm| tm.ms(gl, wall_ms)))
    }
}
