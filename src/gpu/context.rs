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
//!
//! Every device is tried, hardware first: one that fails is named with its error (a
//! warning) before the next is tried. Where EGL cannot list devices (no
//! `EGL_EXT_device_enumeration`: Android, some vendor drivers) or lists none, the context is
//! opened on `EGL_DEFAULT_DISPLAY` instead ([`EglPath::DefaultDisplay`];
//! `WATTCAST_EGL_NO_DEVICES=1` forces it, to test it on Mesa). Either way the context is
//! surfaceless where the display has `EGL_KHR_surfaceless_context`, else current on a 1x1
//! pbuffer (`WATTCAST_EGL_PBUFFER=1` forces the pbuffer). A robust context (lose context on
//! reset) is asked for where EGL offers one, and a plain one made where it is refused;
//! [`GlContext::check_reset`] turns a reset into [`Error::GpuLost`].
//!
//! Forcing the fallbacks of drivers without a feature, to test them here:
//! `WATTCAST_GL_NO_FLOAT_BLEND=1` (the raster cost map counted without float blending, see
//! [`GlInfo::float_blend`]) and `WATTCAST_GL_NO_TIMESTAMP=1` (timestamps taken as 0 bits,
//! so frames are timed with `GL_TIME_ELAPSED`, see [`TimerKind`]). Test-only:
//! `WATTCAST_TEST_LOSE_CONTEXT_AT=N` makes the N-th GPU frame of the process report a lost
//! context ([`GlContext::check_reset`]).

use crate::base::error::{Error, Result};
use crate::gpu::probe::Exactness;
use glow::HasContext;
use glutin::api::egl::context::{NotCurrentContext, PossiblyCurrentContext};
use glutin::api::egl::{device::Device, display::Display, surface::Surface};
use glutin::config::{Api, ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Robustness, Version};
use glutin::display::{DisplayFeatures, GetDisplayExtensions};
use glutin::prelude::*;
use glutin::surface::{PbufferSurface, SurfaceAttributesBuilder};
use std::fmt;
use std::num::NonZeroU32;
use std::sync::atomic::{AtomicU64, Ordering};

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
    /// `program.rs`).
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
    /// Whether timer queries time the frames (core 3.3 or `GL_ARB_timer_query`, ES with
    /// `GL_EXT_disjoint_timer_query`, and counter bits: [`GlInfo::timer`] says which).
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
    /// How the EGL display was reached (device enumeration or `EGL_DEFAULT_DISPLAY`).
    pub egl_path: EglPath,
    /// The context is current on a 1x1 pbuffer (the display has no
    /// `EGL_KHR_surfaceless_context`, or `WATTCAST_EGL_PBUFFER=1`), not surfaceless.
    pub pbuffer: bool,
    /// Float (R32F) render targets blend (desktop GL; ES with `GL_EXT_float_blend`): the
    /// raster cost map adds its fragments there. Without it the count goes through the
    /// stencil buffer into an RGBA8 target (`src/gpu/raster.rs`);
    /// `WATTCAST_GL_NO_FLOAT_BLEND=1` forces that path.
    pub float_blend: bool,
    /// How a frame's GPU time is measured ([`GlInfo::timer_query`] says whether it is).
    pub timer: TimerKind,
    /// The context is robust (`EGL_CONTEXT_OPENGL_ROBUST_ACCESS`, lose context on reset):
    /// EGL offered it. Either way [`GlContext::check_reset`] asks
    /// `glGetGraphicsResetStatus` where the context has it.
    pub robust: bool,
    /// The device's UUID as `GL_EXT_memory_object` gives it (`GL_DEVICE_UUID_EXT`, 16
    /// bytes in hex), where the context has that extension: how the NVML meter finds the GPU
    /// that renders when its PCI address is not visible (a GPU in a VM).
    pub device_uuid: Option<String>,
    /// Whether float32 division, reciprocal, `sqrt` and `normalize` and float64 division and
    /// `sqrt` give the CPU's bits on the probe's hard cases (`glsl/probe_exact.frag`): run by
    /// the session once its context is open (`probe_run::run`).
    pub exactness: Exactness,
}

/// How the GPU unit reached its EGL display.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum EglPath {
    /// EGL listed its devices (`EGL_EXT_device_enumeration`), each opened as a display of
    /// its own (`EGL_EXT_platform_device`).
    #[default]
    Devices,
    /// `EGL_DEFAULT_DISPLAY` (`EGL_KHR_platform_android` where offered, else
    /// `eglGetDisplay`), because device enumeration gave nothing: the reason.
    DefaultDisplay(String),
}

impl fmt::Display for EglPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EglPath::Devices => f.write_str("device enumeration (EGL_EXT_device_enumeration)"),
            EglPath::DefaultDisplay(why) => write!(f, "EGL_DEFAULT_DISPLAY ({why})"),
        }
    }
}

/// How a frame's GPU time is measured.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TimerKind {
    /// No timer query works: frames are timed by the wall clock around `glFinish` only.
    #[default]
    None,
    /// Two `GL_TIMESTAMP` counters (`glQueryCounter`) around the frame, their difference.
    Timestamp,
    /// One `GL_TIME_ELAPSED` query around the frame: where timestamps have 0 bits
    /// (`GL_QUERY_COUNTER_BITS`, as OpenGL ES's `GL_EXT_disjoint_timer_query` allows).
    Elapsed,
}

impl TimerKind {
    /// The timer of a context whose timer queries are `offered`, given the counter bits of
    /// `GL_TIMESTAMP` and `GL_TIME_ELAPSED`: timestamps where they have bits (Mesa 22's
    /// llvmpipe reports the end timestamp for `GL_TIME_ELAPSED`, so it is not preferred),
    /// else elapsed time where it has bits, else none.
    pub fn choose(offered: bool, timestamp_bits: i32, elapsed_bits: i32) -> TimerKind {
        match (offered, timestamp_bits > 0, elapsed_bits > 0) {
            (false, _, _) => TimerKind::None,
            (true, true, _) => TimerKind::Timestamp,
            (true, false, true) => TimerKind::Elapsed,
            (true, false, false) => TimerKind::None,
        }
    }

    fn describe(self) -> &'static str {
        match self {
            TimerKind::None => "no",
            TimerKind::Timestamp => "yes (GL_TIMESTAMP)",
            TimerKind::Elapsed => "yes (GL_TIME_ELAPSED: timestamps have 0 bits)",
        }
    }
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
            "EGL display:       {}, {}",
            self.egl_path,
            if self.pbuffer {
                "current on a 1x1 pbuffer"
            } else {
                "surfaceless"
            }
        )?;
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
        writeln!(f, "timer queries:     {}", self.timer.describe())?;
        writeln!(
            f,
            "float blending:    {}",
            match self.float_blend {
                true => "yes (the raster cost map blends into R32F)",
                false => "no (the raster cost map counts through the stencil buffer into RGBA8)",
            }
        )?;
        writeln!(f, "robust context:    {}", yn(self.robust))?;
        writeln!(
            f,
            "device UUID:       {}",
            self.device_uuid
                .as_deref()
                .unwrap_or("unknown (no GL_EXT_memory_object)")
        )?;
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
/// functions, then the context, its pbuffer if any, then the display).
pub struct GlContext {
    pub gl: glow::Context,
    pub info: GlInfo,
    /// `glGetGraphicsResetStatus` (or its ARB, EXT or KHR name), where the context has it.
    reset_status: Option<ResetStatusFn>,
    /// Why the context was lost, once it was ([`GlContext::check_reset`]).
    lost: Option<String>,
    _context: PossiblyCurrentContext,
    _surface: Option<Surface<PbufferSurface>>,
    _display: Display,
}

/// `GLenum glGetGraphicsResetStatus(void)`.
type ResetStatusFn = unsafe extern "system" fn() -> u32;

/// `GL_CONTEXT_LOST` (a `glGetError` value of GL 4.5, `GL_KHR_robustness`).
const CONTEXT_LOST: u32 = 0x0507;

/// GPU frames checked by [`GlContext::check_reset`] in this process (for the test-only
/// `WATTCAST_TEST_LOSE_CONTEXT_AT`).
static FRAMES_CHECKED: AtomicU64 = AtomicU64::new(0);

/// The name and meaning of a `glGetGraphicsResetStatus` value other than `GL_NO_ERROR`.
fn reset_meaning(status: u32) -> (&'static str, &'static str) {
    match status {
        glow::GUILTY_CONTEXT_RESET => (
            "GUILTY_CONTEXT_RESET",
            "a GPU reset caused by this context's commands, such as a frame past the driver's watchdog",
        ),
        glow::INNOCENT_CONTEXT_RESET => (
            "INNOCENT_CONTEXT_RESET",
            "a GPU reset caused by another context",
        ),
        CONTEXT_LOST => ("GL_CONTEXT_LOST", "glGetError reports the context lost"),
        _ => ("UNKNOWN_CONTEXT_RESET", "a GPU reset of unknown cause"),
    }
}

/// The frame number at which the test-only `WATTCAST_TEST_LOSE_CONTEXT_AT` simulates a lost
/// context, if set.
fn simulated_loss_at() -> Result<Option<u64>> {
    let Ok(v) = std::env::var("WATTCAST_TEST_LOSE_CONTEXT_AT") else {
        return Ok(None);
    };
    match v.trim().parse::<u64>() {
        Ok(n) if n >= 1 => Ok(Some(n)),
        _ => Err(Error::input(format!(
            "WATTCAST_TEST_LOSE_CONTEXT_AT={v}: expected a GPU frame number, 1 or more"
        ))),
    }
}

impl GlContext {
    /// Check the context after a GPU frame: [`Error::GpuLost`] (one line: "GPU context lost
    /// (GUILTY_CONTEXT_RESET: ...)") when `glGetGraphicsResetStatus` reports a reset or
    /// `glGetError` `GL_CONTEXT_LOST`, and on every call after; nothing drawn since can be
    /// trusted, and the caller must open a new context. The test-only
    /// `WATTCAST_TEST_LOSE_CONTEXT_AT=N` makes the N-th check of the process (its N-th GPU
    /// frame) report `GUILTY_CONTEXT_RESET`, so that recovery can be tested on any driver.
    pub fn check_reset(&mut self) -> Result<()> {
        if let Some(why) = &self.lost {
            return Err(Error::gpu_lost(why.clone()));
        }
        let frame = FRAMES_CHECKED.fetch_add(1, Ordering::Relaxed) + 1;
        let why = match simulated_loss_at()? {
            Some(n) if n == frame => Some(format!(
                "GPU context lost (GUILTY_CONTEXT_RESET, simulated at GPU frame {n} of this process by the test-only WATTCAST_TEST_LOSE_CONTEXT_AT={n})"
            )),
            _ => self.reset_status().map(|status| {
                let (name, meaning) = reset_meaning(status);
                format!(
                    "GPU context lost ({name}: {meaning}) on {}",
                    self.info.renderer
                )
            }),
        };
        match why {
            Some(why) => {
                self.lost = Some(why.clone());
                Err(Error::gpu_lost(why))
            }
            None => Ok(()),
        }
    }

    /// `Err` once the context is known to be lost ([`GlContext::check_reset`]).
    pub fn alive(&self) -> Result<()> {
        match &self.lost {
            Some(why) => Err(Error::gpu_lost(why.clone())),
            None => Ok(()),
        }
    }

    /// The reset status, `None` for `GL_NO_ERROR` (or a context that cannot tell).
    fn reset_status(&self) -> Option<u32> {
        // SAFETY: the function was loaded for this context, which is current.
        let status = self.reset_status.map_or(glow::NO_ERROR, |f| unsafe { f() });
        if status != glow::NO_ERROR {
            return Some(status);
        }
        // SAFETY: a state query on the current context. Other errors are left for the
        // frame's own checks (read and cleared here, they are not lost: gl_check runs
        // inside the frame, before this).
        (unsafe { self.gl.get_error() } == CONTEXT_LOST).then_some(CONTEXT_LOST)
    }
}

/// Where a context can be opened: an EGL device, or the default display.
enum Source {
    Device(Device),
    /// `EGL_DEFAULT_DISPLAY`, where EGL lists no device.
    Default,
}

/// One place the GPU unit can open a context, and its label (`#k ...`, as `--gpu-device`
/// and `info --devices` name it).
struct Candidate {
    source: Source,
    label: String,
}

impl Candidate {
    /// A software rasteriser by what EGL says of the device (`EGL_MESA_device_software`);
    /// the renderer's name says more once a context is open.
    fn software(&self) -> bool {
        matches!(&self.source, Source::Device(d) if device_software(d))
    }

    fn pci_bus_id(&self) -> Option<String> {
        match &self.source {
            Source::Device(d) => pci_bus_id(d),
            Source::Default => None,
        }
    }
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

/// Why the EGL devices are not used: `WATTCAST_EGL_NO_DEVICES=1`, or EGL cannot list them,
/// or lists none; `None` with the devices where it lists some.
fn enumerate() -> std::result::Result<Vec<Device>, String> {
    if std::env::var("WATTCAST_EGL_NO_DEVICES").is_ok_and(|v| v == "1") {
        return Err("WATTCAST_EGL_NO_DEVICES=1".into());
    }
    let devices: Vec<Device> = Device::query_devices()
        .map_err(|e| format!("EGL cannot list devices: {e}"))?
        .collect();
    match devices.is_empty() {
        true => Err("EGL lists no device".into()),
        false => Ok(devices),
    }
}

/// Every place a context can be opened, in EGL's order, and how they were found: the EGL
/// devices, or `EGL_DEFAULT_DISPLAY` alone where there are none (labelled `#0
/// EGL_DEFAULT_DISPLAY (why)`).
fn candidates() -> (Vec<Candidate>, EglPath) {
    match enumerate() {
        Ok(devices) => {
            let c = devices
                .into_iter()
                .enumerate()
                .map(|(k, d)| Candidate {
                    label: device_label(k, &d),
                    source: Source::Device(d),
                })
                .collect();
            (c, EglPath::Devices)
        }
        Err(why) => {
            let c = Candidate {
                source: Source::Default,
                label: format!("#0 EGL_DEFAULT_DISPLAY (no device enumeration: {why})"),
            };
            (vec![c], EglPath::DefaultDisplay(why))
        }
    }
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

/// The candidates to try, in order: the selected one alone, else hardware before software.
fn attempt_order(cands: &[Candidate], sel: &Selection) -> Result<Vec<usize>> {
    let Some(want) = &sel.device else {
        let mut o: Vec<usize> = (0..cands.len()).filter(|&k| !cands[k].software()).collect();
        o.extend((0..cands.len()).filter(|&k| cands[k].software()));
        return Ok(o);
    };
    let labels: Vec<&str> = cands.iter().map(|c| c.label.as_str()).collect();
    let all = labels.join("; ");
    if let Ok(k) = want.trim().parse::<usize>() {
        return match k < cands.len() {
            true => Ok(vec![k]),
            false => Err(Error::input(format!(
                "--gpu-device {k}: only {} EGL devices ({all})",
                cands.len()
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
    /// `#k` and the device's name and DRM node, or `#0 EGL_DEFAULT_DISPLAY (why)` where EGL
    /// lists no device.
    pub label: String,
    /// For each API tried (the selection's: core and ES for `auto`): `GL_VENDOR`,
    /// `GL_RENDERER`, `GL_VERSION` (the driver's version is in it), or why no context could
    /// be made on it.
    pub gl: Vec<(GlApi, ContextReport)>,
    pub software: bool,
}

/// Every EGL device with the GL contexts it gives (`wattcast info --devices`); where EGL
/// lists none, the default display (see [`EglPath`]).
pub fn list_devices() -> Result<Vec<DeviceReport>> {
    let sel = selection()?;
    let (cands, _) = candidates();
    let apis = sel.api.unwrap_or_default().attempts();
    Ok(cands
        .iter()
        .map(|c| {
            let gl: Vec<_> = apis
                .iter()
                .map(|&api| {
                    let got = open_on(&c.source, api).map(|o| {
                        let i = query_info(&o.gl, api);
                        (i.vendor, i.renderer, i.gl_version)
                    });
                    (api, got)
                })
                .collect();
            let software = c.software()
                || gl
                    .iter()
                    .any(|(_, g)| g.as_ref().is_ok_and(|(_, r, _)| software_renderer(r)));
            DeviceReport {
                label: c.label.clone(),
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

/// What trying the candidates gave, for the error when none is used.
#[derive(Default)]
struct Attempts {
    /// `label: --gl api: why; ...` of every candidate that gave no context (or none that
    /// meets [`check_api`]).
    failures: Vec<String>,
    /// `renderer on label` of every software context `--require-hardware` refused.
    refused: Vec<String>,
}

impl Attempts {
    /// The one-line error when no candidate gave a context `sel` accepts.
    fn error(self, sel: &Selection) -> Error {
        let failed = match self.failures.is_empty() {
            true => String::new(),
            false => format!(" ({})", self.failures.join("; ")),
        };
        if sel.require_hardware {
            let refused = match self.refused.is_empty() {
                true => String::new(),
                false => format!(
                    "; refused the software rasteriser{} running on the CPU's cores: {}",
                    if self.refused.len() > 1 { "s" } else { "" },
                    self.refused.join("; ")
                ),
            };
            let none = match self.failures.is_empty() {
                true => "no hardware EGL device here",
                false => "no hardware EGL device gave a context",
            };
            return Error::unavailable(format!("--require-hardware: {none}{failed}{refused}"));
        }
        let want = match sel.api.unwrap_or_default() {
            GlApi::Core => "an OpenGL 3.3 core context",
            GlApi::Es => "an OpenGL ES 3 context",
            GlApi::Auto => "an OpenGL 3.3 core or OpenGL ES 3 context",
        };
        Error::unavailable(format!("no EGL device gave {want}{failed}: {INSTALL_HINT}"))
    }
}

impl GlContext {
    /// Open a headless context on the selected EGL device, or the best one, with the selected
    /// API (see the module comment).
    pub fn open() -> Result<GlContext> {
        Self::open_with(&selection()?)
    }

    /// [`GlContext::open`] with `sel` in place of the process's selection (tests open every
    /// profile in one process). Every candidate in [`attempt_order`] is tried; a hardware one
    /// that fails is named with its errors in a warning before the next is tried, and with
    /// `sel.require_hardware` every software one is refused (opened only to name its
    /// renderer), the error listing each failure and each refusal.
    pub fn open_with(sel: &Selection) -> Result<GlContext> {
        let (cands, path) = candidates();
        let mut tried = Attempts::default();
        let order = attempt_order(&cands, sel)?;
        for (n, &k) in order.iter().enumerate() {
            let Some(ctx) = Self::open_candidate(&cands, k, &path, sel, &mut tried) else {
                if !cands[k].software() {
                    log::warn!(
                        "EGL device {}{}",
                        tried.failures.last().expect("a failure was recorded"),
                        if n + 1 < order.len() {
                            "; trying the next device"
                        } else {
                            ""
                        }
                    );
                }
                continue;
            };
            if sel.require_hardware && ctx.info.software {
                tried
                    .refused
                    .push(format!("{} on {}", ctx.info.renderer, cands[k].label));
                continue;
            }
            return Ok(ctx);
        }
        Err(tried.error(sel))
    }

    /// The first API of the selection that gives a context on candidate `k` meeting
    /// [`check_api`]; each failure recorded in `tried`.
    fn open_candidate(
        cands: &[Candidate],
        k: usize,
        path: &EglPath,
        sel: &Selection,
        tried: &mut Attempts,
    ) -> Option<GlContext> {
        let c = &cands[k];
        let mut why = Vec::new();
        for &api in sel.api.unwrap_or_default().attempts() {
            let opened = open_on(&c.source, api).and_then(|o| {
                let mut info = describe(&o, cands, k, api);
                info.egl_path = path.clone();
                info.perturbed = sel.perturb;
                check_api(&info).map(|()| (o, info))
            });
            match opened {
                Ok((o, info)) => {
                    return Some(GlContext {
                        gl: o.gl,
                        info,
                        reset_status: o.reset_status,
                        lost: None,
                        _context: o.context,
                        _surface: o.surface,
                        _display: o.display,
                    })
                }
                Err(e) => why.push(format!("--gl {}: {e}", api.name())),
            }
        }
        tried
            .failures
            .push(format!("{}: {}", c.label, why.join("; ")));
        None
    }
}

/// What a context opened on candidate `k` reports, with the candidates' names.
fn describe(o: &Opened, cands: &[Candidate], k: usize, api: GlApi) -> GlInfo {
    let mut info = query_info(&o.gl, api);
    info.egl_version = o.egl_version.clone();
    info.egl_device = cands[k].label.clone();
    info.software = cands[k].software() || software_renderer(&info.renderer);
    info.pci_bus_id = cands[k].pci_bus_id();
    info.egl_devices = cands
        .iter()
        .enumerate()
        .map(|(j, c)| match j == k {
            true => format!("{} *", c.label),
            false => c.label.clone(),
        })
        .collect();
    info.pbuffer = o.surface.is_some();
    info.robust = o.robust;
    // SAFETY: the context is current.
    info.timer = unsafe { timer_kind(&o.gl, &o.display, &info) };
    info.timer_query = info.timer != TimerKind::None;
    // SAFETY: as above.
    info.device_uuid = unsafe { device_uuid(&o.gl, &o.display) };
    info
}

/// `GL_DEVICE_UUID_EXT` of device 0 (`glGetUnsignedBytei_vEXT`, `GL_EXT_memory_object`)
/// as 32 hex digits, or `None` without the extension or where the query fails.
///
/// # Safety
/// `gl` current, loaded from `display`.
unsafe fn device_uuid(gl: &glow::Context, display: &Display) -> Option<String> {
    const DEVICE_UUID_EXT: u32 = 0x9597;
    if !gl.supported_extensions().contains("GL_EXT_memory_object") {
        return None;
    }
    type GetUnsignedBytei = unsafe extern "system" fn(u32, u32, *mut u8);
    let p = display.get_proc_address(c"glGetUnsignedBytei_vEXT");
    if p.is_null() {
        return None;
    }
    // SAFETY: EGL gave this address for glGetUnsignedBytei_vEXT,
    // `void (GLenum, GLuint, GLubyte *)`; GL_DEVICE_UUID_EXT writes 16 bytes (GL_UUID_SIZE_EXT).
    let get = unsafe { std::mem::transmute::<*const std::ffi::c_void, GetUnsignedBytei>(p) };
    let mut uuid = [0u8; 16];
    unsafe {
        while gl.get_error() != glow::NO_ERROR {}
        get(DEVICE_UUID_EXT, 0, uuid.as_mut_ptr());
        if gl.get_error() != glow::NO_ERROR {
            return None;
        }
    }
    (uuid != [0; 16]).then(|| uuid.iter().map(|b| format!("{b:02x}")).collect())
}

/// A current context on one device, before its limits are checked.
struct Opened {
    gl: glow::Context,
    context: PossiblyCurrentContext,
    surface: Option<Surface<PbufferSurface>>,
    display: Display,
    egl_version: String,
    robust: bool,
    reset_status: Option<ResetStatusFn>,
}

/// The EGL display of `source`.
fn display_of(source: &Source) -> std::result::Result<Display, String> {
    match source {
        // SAFETY: no native display handle is passed; the device comes from EGL itself.
        Source::Device(d) => unsafe { Display::with_device(d, None) },
        // SAFETY: the Android handle carries no pointer: glutin asks for EGL_DEFAULT_DISPLAY
        // (eglGetPlatformDisplay with EGL_PLATFORM_ANDROID_KHR where EGL offers it, else
        // eglGetDisplay(EGL_DEFAULT_DISPLAY)).
        Source::Default => unsafe {
            use winit::raw_window_handle::{AndroidDisplayHandle, RawDisplayHandle};
            Display::new(RawDisplayHandle::Android(AndroidDisplayHandle::new()))
        },
    }
    .map_err(|e| match source {
        Source::Device(_) => e.to_string(),
        Source::Default if std::env::var_os("EGL_PLATFORM").is_none() => format!(
            "EGL_DEFAULT_DISPLAY: {e} (without a window system, Mesa needs EGL_PLATFORM=surfaceless)"
        ),
        Source::Default => format!("EGL_DEFAULT_DISPLAY: {e}"),
    })
}

/// A context of `context_api` for `config`: robust (lose context on reset) where the
/// display offers robustness and the driver accepts it, else a plain one; and whether it is
/// robust.
fn create_context(
    display: &Display,
    config: &glutin::api::egl::config::Config,
    context_api: ContextApi,
    what: &str,
) -> std::result::Result<(NotCurrentContext, bool), String> {
    let attrs = |r| {
        ContextAttributesBuilder::new()
            .with_profile(GlProfile::Core)
            .with_context_api(context_api)
            .with_robustness(r)
            .build(None)
    };
    if display
        .supported_features()
        .contains(DisplayFeatures::CONTEXT_ROBUSTNESS)
    {
        let robust = attrs(Robustness::RobustLoseContextOnReset);
        // SAFETY: the config belongs to this display.
        if let Ok(c) = unsafe { display.create_context(config, &robust) } {
            return Ok((c, true));
        }
    }
    // SAFETY: as above.
    unsafe { display.create_context(config, &attrs(Robustness::NotRobust)) }
        .map(|c| (c, false))
        .map_err(|e| format!("cannot create {what}: {e}"))
}

/// A context of `api` on `source`, made current: surfaceless where the display has
/// `EGL_KHR_surfaceless_context` (and `WATTCAST_EGL_PBUFFER=1` is not set), else on a 1x1
/// pbuffer.
fn open_on(source: &Source, api: GlApi) -> std::result::Result<Opened, String> {
    let display = display_of(source)?;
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
    let pbuffer = !display.extensions().contains("EGL_KHR_surfaceless_context")
        || std::env::var("WATTCAST_EGL_PBUFFER").is_ok_and(|v| v == "1");
    let surface_type = match pbuffer {
        true => ConfigSurfaceTypes::PBUFFER,
        false => ConfigSurfaceTypes::empty(),
    };
    let template = ConfigTemplateBuilder::new()
        .with_surface_type(surface_type)
        .with_api(config_api)
        .build();
    let kind = if pbuffer { "a pbuffer" } else { "no surface" };
    // SAFETY: the template asks for no window surface, so no native window is involved.
    let config = unsafe { display.find_configs(template) }
        .map_err(|e| format!("no EGL config: {e}"))?
        .next()
        .ok_or(format!("no EGL config with {kind} for {what}"))?;
    let (context, robust) = create_context(&display, &config, context_api, what)?;
    let (context, surface) = match pbuffer {
        false => (
            context
                .make_current_surfaceless()
                .map_err(|e| format!("cannot make the context current without a surface: {e}"))?,
            None,
        ),
        true => {
            let one = NonZeroU32::MIN;
            let attrs = SurfaceAttributesBuilder::<PbufferSurface>::new().build(one, one);
            // SAFETY: the config belongs to this display and has the pbuffer surface type.
            let surface = unsafe { display.create_pbuffer_surface(&config, &attrs) }
                .map_err(|e| format!("cannot create a 1x1 pbuffer: {e}"))?;
            let context = context
                .make_current(&surface)
                .map_err(|e| format!("cannot make the context current on a pbuffer: {e}"))?;
            (context, Some(surface))
        }
    };
    // SAFETY: the context is current on this thread; the loader returns its functions.
    let gl = unsafe {
        glow::Context::from_loader_function_cstr(|s| display.get_proc_address(s) as *const _)
    };
    let reset_status = load_reset_status(&gl, &display);
    let egl_version = display.version_string();
    Ok(Opened {
        gl,
        context,
        surface,
        display,
        egl_version,
        robust,
        reset_status,
    })
}

/// `glGetGraphicsResetStatus` under the name the context has it by: core in OpenGL 4.5 and
/// OpenGL ES 3.2, else from `GL_KHR_robustness` (suffix KHR in ES), `GL_ARB_robustness` or
/// `GL_EXT_robustness`; `None` where it has none of them.
fn load_reset_status(gl: &glow::Context, display: &Display) -> Option<ResetStatusFn> {
    let v = gl.version();
    let ext = gl.supported_extensions();
    let has = |e: &str| ext.contains(e);
    let core = match v.is_embedded {
        true => (v.major, v.minor) >= (3, 2),
        false => (v.major, v.minor) >= (4, 5),
    };
    let name: &std::ffi::CStr = match () {
        _ if core => c"glGetGraphicsResetStatus",
        _ if has("GL_KHR_robustness") && v.is_embedded => c"glGetGraphicsResetStatusKHR",
        _ if has("GL_KHR_robustness") => c"glGetGraphicsResetStatus",
        _ if has("GL_ARB_robustness") => c"glGetGraphicsResetStatusARB",
        _ if has("GL_EXT_robustness") => c"glGetGraphicsResetStatusEXT",
        _ => return None,
    };
    let p = display.get_proc_address(name);
    // SAFETY: a non-null address EGL gives for this name is that function, whose type is
    // `GLenum (void)`.
    (!p.is_null())
        .then(|| unsafe { std::mem::transmute::<*const std::ffi::c_void, ResetStatusFn>(p) })
}

fn parse_version(s: &str) -> (u32, u32) {
    let mut it = s
        .split(|c: char| !c.is_ascii_digit())
        .filter(|p| !p.is_empty())
        .map(|p| p.parse::<u32>().unwrap_or(0));
    (it.next().unwrap_or(0), it.next().unwrap_or(0))
}

/// How this context times frames ([`TimerKind::choose`]): its timer queries are offered
/// (desktop 3.3 or `GL_ARB_timer_query`, ES with `GL_EXT_disjoint_timer_query`) and a
/// timestamp counter is taken without an error, with the counter bits of `GL_TIMESTAMP`
/// and `GL_TIME_ELAPSED` (`glGetQueryiv(target, GL_QUERY_COUNTER_BITS)`; ES:
/// `glGetQueryivEXT`). `WATTCAST_GL_NO_TIMESTAMP=1` takes timestamps as 0 bits.
///
/// # Safety
/// `gl` current, loaded from `display`.
unsafe fn timer_kind(gl: &glow::Context, display: &Display, info: &GlInfo) -> TimerKind {
    let ext = gl.supported_extensions();
    let offered = match info.es {
        true => ext.contains("GL_EXT_disjoint_timer_query"),
        false => info.gl >= (3, 3) || ext.contains("GL_ARB_timer_query"),
    };
    if !offered {
        return TimerKind::None;
    }
    type GetQueryiv = unsafe extern "system" fn(u32, u32, *mut i32);
    let name = if info.es {
        c"glGetQueryivEXT"
    } else {
        c"glGetQueryiv"
    };
    let p = display.get_proc_address(name);
    if p.is_null() {
        return TimerKind::None;
    }
    // SAFETY: EGL gave this address for glGetQueryiv(EXT), `void (GLenum, GLenum, GLint *)`.
    let get: GetQueryiv = unsafe { std::mem::transmute::<*const std::ffi::c_void, GetQueryiv>(p) };
    let bits = |target: u32| {
        let mut b = 0i32;
        // SAFETY: a state query writing one GLint; errors (a target the context lacks) are
        // cleared and read as 0 bits.
        unsafe {
            while gl.get_error() != glow::NO_ERROR {}
            get(target, glow::QUERY_COUNTER_BITS, &mut b);
            if gl.get_error() != glow::NO_ERROR {
                b = 0;
            }
        }
        b
    };
    let forced = std::env::var("WATTCAST_GL_NO_TIMESTAMP").is_ok_and(|v| v == "1");
    let stamp = match forced {
        // SAFETY: the context is current.
        false if unsafe { timestamp_works(gl) } => bits(glow::TIMESTAMP),
        _ => 0,
    };
    TimerKind::choose(true, stamp, bits(glow::TIME_ELAPSED))
}

/// Whether a `GL_TIMESTAMP` counter is taken without an error.
///
/// # Safety
/// A current context with timer queries.
unsafe fn timestamp_works(gl: &glow::Context) -> bool {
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
            // Set by `describe` (`timer_kind`), which has the EGL loader.
            timer_query: false,
            fp64,
            precise,
            early_fragment_tests: early,
            sample_counts: !es,
            color_buffer_float: !es || has("GL_EXT_color_buffer_float"),
            software: false,
            pci_bus_id: None,
            float_bits: float_bits(gl),
            egl_path: EglPath::Devices,
            pbuffer: false,
            float_blend: float_blend(es, &has),
            timer: TimerKind::None,
            robust: false,
            device_uuid: None,
            exactness: Exactness::NotProbed,
        }
    }
}

/// Whether R32F targets blend: desktop GL (3.0 and newer) always, ES with
/// `GL_EXT_float_blend`; never with `WATTCAST_GL_NO_FLOAT_BLEND=1`.
fn float_blend(es: bool, has: &dyn Fn(&str) -> bool) -> bool {
    let forced_off = std::env::var("WATTCAST_GL_NO_FLOAT_BLEND").is_ok_and(|v| v == "1");
    !forced_off && (!es || has("GL_EXT_float_blend"))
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

/// GPU time of a stretch of commands, as [`GlInfo::timer`] says: two `GL_TIMESTAMP`
/// queries (`glQueryCounter`) and their difference, or where timestamps have 0 bits one
/// `GL_TIME_ELAPSED` query around it (timestamps are preferred: Mesa 22's llvmpipe reports
/// the end timestamp for `GL_TIME_ELAPSED`). A result that cannot be right — zero, or
/// longer than the wall time around a `glFinish` — is reported as unavailable rather than
/// printed.
pub struct GpuTimer {
    /// The start and end timestamps, or the elapsed-time query twice.
    q: [glow::Query; 2],
    kind: TimerKind,
    /// ES (`GL_EXT_disjoint_timer_query`): a disjoint operation (a clock change, a power
    /// state) voids the timing, as `GL_GPU_DISJOINT_EXT` says.
    es: bool,
}

/// `GL_GPU_DISJOINT_EXT` (`GL_EXT_disjoint_timer_query`; glow has no name for it).
const GPU_DISJOINT_EXT: u32 = 0x8FBB;

impl GpuTimer {
    /// Start timing (None when the context has no timer queries).
    pub fn start(gl: &glow::Context, info: &GlInfo) -> Option<GpuTimer> {
        if !info.timer_query || info.timer == TimerKind::None {
            return None;
        }
        // SAFETY: query objects of the current context.
        unsafe {
            let a = gl.create_query().ok()?;
            let b = match info.timer {
                TimerKind::Timestamp => match gl.create_query() {
                    Ok(b) => b,
                    Err(_) => {
                        gl.delete_query(a);
                        return None;
                    }
                },
                _ => a,
            };
            if info.es {
                // Reading the flag clears it: a disjoint operation before the frame is not
                // the frame's.
                let _ = gl.get_parameter_i32(GPU_DISJOINT_EXT);
            }
            match info.timer {
                TimerKind::Timestamp => gl.query_counter(a, glow::TIMESTAMP),
                _ => gl.begin_query(glow::TIME_ELAPSED, a),
            }
            Some(GpuTimer {
                q: [a, b],
                kind: info.timer,
                es: info.es,
            })
        }
    }

    /// Mark the end (before the `glFinish` that ends the wall time).
    pub fn stop(&self, gl: &glow::Context) {
        // SAFETY: as above.
        unsafe {
            match self.kind {
                TimerKind::Timestamp => gl.query_counter(self.q[1], glow::TIMESTAMP),
                _ => gl.end_query(glow::TIME_ELAPSED),
            }
        }
    }

    /// The elapsed GPU time in milliseconds, checked against `wall_ms`.
    pub fn ms(self, gl: &glow::Context, wall_ms: f64) -> Option<f64> {
        // SAFETY: the queries have been issued and ended.
        let ns = unsafe {
            let r = match self.kind {
                TimerKind::Timestamp => {
                    query_u64(gl, self.q[1]).checked_sub(query_u64(gl, self.q[0]))
                }
                _ => Some(query_u64(gl, self.q[0])),
            };
            gl.delete_query(self.q[0]);
            if self.q[1] != self.q[0] {
                gl.delete_query(self.q[1]);
            }
            r
        };
        // SAFETY: a state query.
        if self.es && unsafe { gl.get_parameter_i32(GPU_DISJOINT_EXT) } != 0 {
            log::warn!("GPU timer: a disjoint operation during the frame, not reported");
            return None;
        }
        let ms = ns? as f64 * 1e-6;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_lists_every_failure_and_every_software_renderer_in_one_line() {
        let tried = Attempts {
            failures: vec![
                "#0 NVIDIA Corporation GPU: --gl core: cannot create an OpenGL 3.3 core context: bad match".into(),
                "#1 AMD GPU /dev/dri/renderD129: --gl core: no EGL config".into(),
            ],
            refused: vec!["llvmpipe (LLVM 15) on #2 software rasteriser".into()],
        };
        let sel = Selection {
            require_hardware: true,
            ..Default::default()
        };
        let e = tried.error(&sel).to_string();
        assert_eq!(e.lines().count(), 1, "{e}");
        for part in [
            "#0 NVIDIA",
            "bad match",
            "#1 AMD",
            "no EGL config",
            "llvmpipe (LLVM 15) on #2",
            "software",
        ] {
            assert!(e.contains(part), "{part}: {e}");
        }
        let none = Attempts {
            failures: Vec::new(),
            refused: vec!["llvmpipe on #0".into()],
        };
        let e = none.error(&sel).to_string();
        assert!(
            e.starts_with("--require-hardware: no hardware EGL device here; refused"),
            "{e}"
        );
    }

    #[test]
    fn without_require_hardware_the_error_says_what_to_install() {
        let tried = Attempts {
            failures: vec!["#0 EGL_DEFAULT_DISPLAY (no device enumeration: EGL lists no device): --gl core: EGL_DEFAULT_DISPLAY: not found".into()],
            refused: Vec::new(),
        };
        let e = tried.error(&Selection::default()).to_string();
        assert!(
            e.contains("EGL_DEFAULT_DISPLAY") && e.contains(INSTALL_HINT),
            "{e}"
        );
    }
}
