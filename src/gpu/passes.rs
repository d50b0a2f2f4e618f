//! The multipass ray caster (thesis sections 2.3 and 3.3, Figure 3-5 right, after Thrane and
//! Simonsen 2005): a screen-aligned quad drawn into framebuffer objects with RGBA32F render
//! targets, one fragment per ray.
//!
//! 1. **Ray generation** (`raygen.frag`) writes each pixel's origin, direction and
//!    reciprocal direction into three ray textures.
//! 2. **Traversal + intersection** (`trace_<structure>.frag`), one combined pass per
//!    structure, runs at most `--iters-per-pass` loop iterations per ray and writes the
//!    ray's resume state (Figures 4-5, 4-9, 4-15) and its closest hit so far. The CPU runs
//!    it again while an occlusion query reports rays still active, up to `--max-passes`
//!    (`--no-resume`: once, as the thesis measured).
//! 3. **Shading** (`shade.frag`) writes the final colour from the result record; skipped
//!    (and the normals never uploaded) when `GpuOptions::shade` is off, as when only ids or
//!    depths are written.
//!
//! With `GpuOptions::scissor` (the improved mode) every pass above is drawn with the
//! scissor test over the scene's screen rectangle (`RayGen::screen_rect`) only, and nothing
//! outside it is touched: the read-back makes those pixels a finished miss (black), so the
//! GPU's work follows the rectangle's area. A scene wholly off screen runs no pass. The
//! frame is the unscissored one bit for bit, except that the cost map counts only the rays
//! cast.
//!
//! ## Ping-pong, masking and the result record
//!
//! Each traversal pass reads the hit record and state textures of one set and writes the
//! other (two sets, swapped every pass). Finished rays are masked by the stencil test, so
//! their fragments never run the traversal shader (with `layout(early_fragment_tests)`
//! the test is made before the shader where GLSL allows saying so; drivers do it anyway
//! for a shader that neither discards nor writes depth). A masked fragment writes nothing,
//! so a ping-pong set holds stale data for the rays that finished: it is never read for
//! them, because they stay masked. What every ray's answer *is* lives elsewhere: each
//! traversal pass also writes the **result record** `(t, prim, cost, finished)` into one
//! texture attached to both sets' framebuffers and never read while being written. An
//! active ray overwrites its result every pass it runs; a finished one keeps the result of
//! the pass in which it finished. After the last pass the result texture holds every ray's
//! final answer (or, for a ray cut off by `--no-resume` or `--max-passes`, its closest hit
//! so far), whichever set was written last.
//!
//! The stencil value of an active ray is the pass counter `cur`; after each traversal pass
//! a **mark pass** (`mark.frag`, stencil test `== cur`) discards the rays that finished and
//! increments the stencil value of those still active, which the occlusion query
//! (`GL_SAMPLES_PASSED`) counts: the count is the number of rays still active, and only
//! they pass the next traversal pass's test `== cur + 1`. A finished ray keeps the value
//! it had, which is smaller than every later `cur`. Before the 8-bit value would wrap, two
//! stencil-only passes renumber finished rays to 0 and active ones to 1.
//!
//! Hit record channels (`HIT_*`, in the ping-pong sets and the result texture):
//! `HIT_T` r = distance, `HIT_PRIM` g = primitive id or -1, `HIT_COST` b = loop iterations
//! summed over passes, `HIT_DONE` a = `HIT_FINISHED` (1) when the ray has finished, else
//! `HIT_ACTIVE` (0); a miss has `HIT_PRIM` = `HIT_NONE` (-1). `HIT_PRIM` is an integer in
//! the structure's index coding ([`IndexCoding`]: the thesis' float unless the layout
//! stores an index of 2^24 or more), which every program of the frame is built with
//! (`IDX`/`IDXF` in the generated prelude) and the read-back decodes; the other channels
//! are floats.
//!
//! Every program's uniforms are declared here ([`ProgramSpec`]s) and looked up when it is
//! linked; the samplers get their texture units from their place in the list.

use super::context::{FrameClock, GlInfo};
use super::layout::texels::{
    as_bytes_mut, new_texture, GlTexture, IndexCoding, TexFormat, CHANNELS, RAY_D, RAY_INV, RAY_O,
    RGBA32F, U_TRI,
};
use super::layout::{bvh, grid, kd, naive};
use super::program::{Program, ProgramSpec, Uniform, Value};
use super::{FloatPrecision, GpuFrame, GpuOptions};
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::geom::MISS;
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use glow::HasContext;
use std::collections::HashMap;

/// Hit record channels.
pub const HIT_T: usize = 0;
pub const HIT_PRIM: usize = 1;
pub const HIT_COST: usize = 2;
pub const HIT_DONE: usize = 3;
/// `HIT_PRIM` of a miss.
pub const HIT_NONE: i32 = -1;
/// `HIT_DONE` of a finished ray, and of one still active.
pub const HIT_FINISHED: f32 = 1.0;
pub const HIT_ACTIVE: f32 = 0.0;

/// The colour attachments a traversal pass writes (`layout(location = ...)` of
/// glsl/common.glsl and of the grid's and short stack's `o_state1`): the result record,
/// then the ping-pong set's hit record and state textures.
pub const OUT_RESULT: usize = 0;
pub const OUT_HIT: usize = 1;
pub const OUT_STATE0: usize = 2;
pub const OUT_STATE1: usize = 3;

pub fn glsl_defines() -> String {
    format!(
        "#define INF uintBitsToFloat(0x{:08x}u)\n#define HIT_T {}\n#define HIT_PRIM {}\n#define HIT_COST {}\n#define HIT_DONE {}\n#define HIT_NONE {HIT_NONE}\n#define HIT_FINISHED {HIT_FINISHED:.1}\n#define HIT_ACTIVE {HIT_ACTIVE:.1}\n#define OUT_RESULT {OUT_RESULT}\n#define OUT_HIT {OUT_HIT}\n#define OUT_STATE0 {OUT_STATE0}\n#define OUT_STATE1 {OUT_STATE1}\n#define BASIS64 {BASIS64}\n",
        f32::INFINITY.to_bits(),
        CHANNELS[HIT_T],
        CHANNELS[HIT_PRIM],
        CHANNELS[HIT_COST],
        CHANNELS[HIT_DONE]
    )
}

/// Every layout constant of the crate, as GLSL `#define`s.
pub fn all_defines() -> String {
    [
        super::layout::texels::glsl_defines(),
        glsl_defines(),
        super::raster::glsl_defines(),
        naive::glsl_defines(),
        grid::glsl_defines(),
        kd::glsl_defines(),
        bvh::glsl_defines(),
        super::layout::kd_shortstack::glsl_defines(),
    ]
    .concat()
}

/// The hit record of a finished miss (what a pixel no pass drew reads as), its primitive
/// id in `coding`.
pub fn miss_record(coding: IndexCoding) -> [f32; 4] {
    let mut miss = [0.0f32; 4];
    miss[HIT_T] = f32::INFINITY;
    miss[HIT_PRIM] = coding.code(HIT_NONE as i64);
    miss[HIT_COST] = 0.0;
    miss[HIT_DONE] = HIT_FINISHED;
    miss
}

/// The float32 constants of the watertight variant as exact bit patterns: `GAMMA2`,
/// `GAMMA3`, `GAMMA5` (`gamma32(n)`) and `WT_WIDEN` ([`crate::base::intersect::T_WIDEN`],
/// `1 + 2 gamma32(3)`, pbrt-v4's widening of a far distance): the CPU's own constants.
pub fn watertight_defines() -> String {
    use crate::base::intersect::gamma32;
    let bits = |x: f32| format!("uintBitsToFloat(0x{:08x}u)", x.to_bits());
    format!(
        "#define GAMMA2 {}\n#define GAMMA3 {}\n#define GAMMA5 {}\n#define WT_WIDEN {}\n",
        bits(gamma32(2)),
        bits(gamma32(3)),
        bits(gamma32(5)),
        bits(crate::base::intersect::T_WIDEN)
    )
}

/// `Ok` when the traversal pass `frag` has a watertight variant: it tests triangles through
/// `hit_triangle` (or `test_tri`), never by calling `moller_trumbore` itself.
pub fn watertight_available(frag: &str) -> Result<()> {
    let src = super::program::SOURCES
        .iter()
        .find(|(n, _)| *n == frag)
        .map_or("", |(_, s)| s);
    if src.contains("moller_trumbore(") {
        return Err(Error::input(format!(
            "--intersect watertight: glsl/{frag} calls moller_trumbore itself, so this traversal has no watertight variant (use the thesis' traversal)"
        )));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Every program and its uniforms.

/// The camera of the ray generation pass (glsl/raygen.frag) and the raster baseline's eye.
pub const U_EYE: Uniform = Uniform::value("u_eye");
const U_SIZE: Uniform = Uniform::value("u_size");
/// The float64 basis, declared only where the GPU has float64 (`HAVE_FP64`).
const U_BASIS64: Uniform = Uniform::value("u_basis64").optional();
/// The float32 basis (right, up2, forward) and tan(fov / 2): read only without
/// `HAVE_FP64` (the float64 path reads `u_basis64`).
const U_BASIS32: [Uniform; 3] = [
    Uniform::value("u_right").optional(),
    Uniform::value("u_up2").optional(),
    Uniform::value("u_forward").optional(),
];
const U_TAN_HALF: Uniform = Uniform::value("u_tan_half").optional();
/// Values of the basis: right, up2 and forward xyz, then tan(fov / 2) (the length of
/// `u_basis64` in glsl/raygen.frag).
pub const BASIS64: usize = 10;

/// The ray textures, indexed by `RAY_O`, `RAY_D`, `RAY_INV` (glsl/common.glsl).
const U_RAYS: [Uniform; 3] = [
    Uniform::sampler("u_ray_o"),
    Uniform::sampler("u_ray_d"),
    Uniform::sampler("u_ray_inv"),
];
const U_HIT_IN: Uniform = Uniform::sampler("u_hit_in");
/// The state textures read back, by state (1, or 2 for the grid and the short stack).
const U_STATE_IN: [Uniform; 2] = [
    Uniform::sampler("u_state0_in"),
    Uniform::sampler("u_state1_in"),
];
const U_FIRST: Uniform = Uniform::value("u_first");
const U_ITERS: Uniform = Uniform::value("u_iters");
/// Equation 3-1's width (glsl/texfetch.glsl): unused where the width is a power of two
/// (`TEX_SHIFT`: a mask and a shift instead).
const U_TEX_WIDTH: Uniform = Uniform::value("u_tex_width").optional();
/// The result record (the mark and shading passes) and the normals (shading).
const U_RESULT: Uniform = Uniform::sampler("u_result");
const U_NORMALS: Uniform = Uniform::sampler("u_normals");

/// What every traversal pass reads, rays first (units 0-2), then the hit record and the
/// first state (3, 4). `u_ray_inv` only steers the structures' box and split tests, so the
/// naive caster's program drops it.
const TRACE_INPUTS: &[Uniform] = &[
    U_RAYS[RAY_O],
    U_RAYS[RAY_D],
    U_RAYS[RAY_INV].optional(),
    U_HIT_IN,
    U_STATE_IN[0],
    U_FIRST,
    U_ITERS,
    U_TEX_WIDTH,
];
/// The second state texture, after [`TRACE_INPUTS`] (the grid and the short stack).
const SECOND_STATE: &[Uniform] = &[U_STATE_IN[1]];
const TRI_TEXTURES: &[Uniform] = &U_TRI;

/// A traversal pass (`trace_<structure>.frag`): its program and the state textures it
/// writes per ray.
#[derive(Debug)]
pub struct TracePass {
    pub program: ProgramSpec,
    pub states: usize,
}

impl TracePass {
    /// The pass of `frag` over the screen-aligned quad, reading `uniforms` and writing
    /// `states` state textures.
    const fn new(
        frag: &'static str,
        uniforms: &'static [&'static [Uniform]],
        states: usize,
    ) -> TracePass {
        TracePass {
            program: ProgramSpec {
                vert: "quad.vert",
                frag,
                uniforms,
            },
            states,
        }
    }
}

pub const TRACE_NAIVE: TracePass = TracePass::new(
    "trace_naive.frag",
    &[TRACE_INPUTS, TRI_TEXTURES, naive::UNIFORMS],
    1,
);
pub const TRACE_GRID: TracePass = TracePass::new(
    "trace_grid.frag",
    &[TRACE_INPUTS, SECOND_STATE, grid::UNIFORMS, TRI_TEXTURES],
    2,
);
pub const TRACE_KD: TracePass = TracePass::new(
    "trace_kd.frag",
    &[TRACE_INPUTS, kd::UNIFORMS, TRI_TEXTURES],
    1,
);
/// The Kd-tree's node texels under the short stack (src/gpu/layout/kd_shortstack.rs).
pub const TRACE_KD_SHORTSTACK: TracePass = TracePass::new(
    "trace_kd_shortstack.frag",
    &[TRACE_INPUTS, SECOND_STATE, kd::UNIFORMS, TRI_TEXTURES],
    2,
);
pub const TRACE_BVH: TracePass =
    TracePass::new("trace_bvh.frag", &[TRACE_INPUTS, bvh::UNIFORMS], 1);
/// The octant-threaded layout of the nearer-child-first walk, with the escape layout's
/// uniforms (src/gpu/layout/bvh_ordered.rs).
pub const TRACE_BVH_ORDERED: TracePass =
    TracePass::new("trace_bvh_ordered.frag", &[TRACE_INPUTS, bvh::UNIFORMS], 1);

const RAYGEN: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "raygen.frag",
    uniforms: &[&[U_EYE, U_SIZE, U_BASIS64, U_TAN_HALF], &U_BASIS32],
};
const MARK: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "mark.frag",
    uniforms: &[&[U_RESULT]],
};
const FILL: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "fill.frag",
    uniforms: &[],
};
const SHADE: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "shade.frag",
    uniforms: &[&[U_RESULT, U_RAYS[RAY_D], U_NORMALS, U_TEX_WIDTH]],
};

const PROBE_MEDIUMP: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "probe_mediump.frag",
    uniforms: &[],
};

/// The mantissa bits of mediump arithmetic as the renderer computes it
/// (`glsl/probe_mediump.frag` on a one-pixel R32F target).
pub fn mediump_bits(gl: &glow::Context, info: &GlInfo, progs: &mut Programs) -> Result<u32> {
    let vao = progs.vao;
    progs.use_(gl, info, &PROBE_MEDIUMP)?;
    // SAFETY: objects of the current context, deleted before returning.
    unsafe {
        let tex = new_target(gl, 1, 1, R32F)?;
        let fbo = new_fbo(gl, &[tex], None, "precision probe");
        let bits = fbo.map(|fbo| {
            gl.bind_framebuffer(glow::FRAMEBUFFER, Some(fbo));
            gl.viewport(0, 0, 1, 1);
            gl.disable(glow::STENCIL_TEST);
            gl.disable(glow::SCISSOR_TEST);
            quad(gl, vao);
            let v = read_f32(gl, fbo, glow::COLOR_ATTACHMENT0, 1, 1, 1);
            gl.bind_framebuffer(glow::FRAMEBUFFER, None);
            gl.delete_framebuffer(fbo);
            v[0]
        });
        gl.delete_texture(tex);
        gl_check(gl, "the mediump precision probe")?;
        Ok(bits? as u32)
    }
}

/// Every program of the crate's passes (for checking that they all compile).
pub const ALL_PROGRAMS: &[&ProgramSpec] = &[
    &PROBE_MEDIUMP,
    &RAYGEN,
    &TRACE_NAIVE.program,
    &TRACE_GRID.program,
    &TRACE_KD.program,
    &TRACE_BVH.program,
    &TRACE_KD_SHORTSTACK.program,
    &TRACE_BVH_ORDERED.program,
    &MARK,
    &FILL,
    &SHADE,
    &super::raster::RASTER,
    &super::raster::RASTER_COUNT,
    &super::raster::RASTER_COUNT_BITS,
];

/// What a traversal pass binds: its program, its data textures and uniforms, and how the
/// textures store integers (every program of the frame is built for it).
pub struct TraceData<'a> {
    pub pass: &'static TracePass,
    pub coding: IndexCoding,
    /// Sampler and texture, bound to the sampler's unit.
    pub textures: Vec<(Uniform, &'a GlTexture)>,
    pub values: Vec<(Uniform, Value<'a>)>,
}

/// The render targets for one image size.
pub struct Targets {
    pub width: u32,
    pub height: u32,
    /// Indexed by `RAY_O`, `RAY_D`, `RAY_INV`.
    pub rays: [glow::Texture; 3],
    pub ray_fbo: glow::Framebuffer,
    /// Ping-pong sets: hit record, state 0, state 1.
    pub sets: [[glow::Texture; 3]; 2],
    pub result: glow::Texture,
    pub depth_stencil: glow::Renderbuffer,
    /// `trace_fbo[k]` writes result + set k (+ the stencil buffer), attachments `OUT_*`.
    pub trace_fbo: [glow::Framebuffer; 2],
    pub mark_fbo: glow::Framebuffer,
    pub shade: glow::Texture,
    pub shade_fbo: glow::Framebuffer,
    /// The raster baseline's depth buffer and framebuffers (result + shade as colour).
    pub raster_depth: glow::Renderbuffer,
    pub raster_fbo: glow::Framebuffer,
    /// The raster cost map: R32F (a count per pixel) where [`GlInfo::float_blend`], else
    /// RGBA8 (count / 256 in red, count mod 256 in green, each / 255), its framebuffer then
    /// with the stencil buffer too (`raster::depth_complexity`).
    pub count: glow::Texture,
    pub count_fbo: glow::Framebuffer,
}

const RGBA8: TexFormat = TexFormat {
    internal: glow::RGBA8,
    format: glow::RGBA,
    ty: glow::UNSIGNED_BYTE,
};
const R32F: TexFormat = TexFormat {
    internal: glow::R32F,
    format: glow::RED,
    ty: glow::FLOAT,
};

/// # Safety
/// Object creation on the current context.
unsafe fn new_target(gl: &glow::Context, w: u32, h: u32, f: TexFormat) -> Result<glow::Texture> {
    unsafe { new_texture(gl, w, h, f, None) }
        .map_err(|e| Error::other(format!("cannot create a render target: {e}")))
}

/// # Safety
/// Object creation on the current context; `colors` and `depth` of one size.
pub(super) unsafe fn new_fbo(
    gl: &glow::Context,
    colors: &[glow::Texture],
    depth: Option<(u32, glow::Renderbuffer)>,
    what: &str,
) -> Result<glow::Framebuffer> {
    unsafe {
        let f = gl
            .create_framebuffer()
            .map_err(|e| Error::other(format!("cannot create a framebuffer: {e}")))?;
        gl.bind_framebuffer(glow::FRAMEBUFFER, Some(f));
        for (k, &t) in colors.iter().enumerate() {
            gl.framebuffer_texture_2d(
                glow::FRAMEBUFFER,
                glow::COLOR_ATTACHMENT0 + k as u32,
                glow::TEXTURE_2D,
                Some(t),
                0,
            );
        }
        if let Some((attachment, rb)) = depth {
            gl.framebuffer_renderbuffer(
                glow::FRAMEBUFFER,
                attachment,
                glow::RENDERBUFFER,
                Some(rb),
            );
        }
        if colors.is_empty() {
            // glDrawBuffers, not glDrawBuffer: OpenGL ES has only the former.
            gl.draw_buffers(&[glow::NONE]);
            gl.read_buffer(glow::NONE);
        } else {
            gl.draw_buffers(&color_attachments(colors.len()));
        }
        let status = gl.check_framebuffer_status(glow::FRAMEBUFFER);
        gl.bind_framebuffer(glow::FRAMEBUFFER, None);
        if status != glow::FRAMEBUFFER_COMPLETE {
            gl.delete_framebuffer(f);
            return Err(Error::unavailable(format!(
                "the {what} framebuffer is incomplete on this GPU (status 0x{status:04x}): float (RGBA32F) render targets are needed"
            )));
        }
        Ok(f)
    }
}

/// Colour attachments 0 .. n.
fn color_attachments(n: usize) -> Vec<u32> {
    (0..n as u32).map(|k| glow::COLOR_ATTACHMENT0 + k).collect()
}

/// # Safety
/// Object creation on the current context.
unsafe fn new_rb(gl: &glow::Context, format: u32, w: u32, h: u32) -> Result<glow::Renderbuffer> {
    unsafe {
        let rb = gl
            .create_renderbuffer()
            .map_err(|e| Error::other(format!("cannot create a renderbuffer: {e}")))?;
        gl.bind_renderbuffer(glow::RENDERBUFFER, Some(rb));
        gl.renderbuffer_storage(glow::RENDERBUFFER, format, w as i32, h as i32);
        gl.bind_renderbuffer(glow::RENDERBUFFER, None);
        Ok(rb)
    }
}

/// The colour attachments of a traversal framebuffer, in `OUT_*` order.
fn trace_outputs(result: glow::Texture, set: [glow::Texture; 3]) -> [glow::Texture; 4] {
    let mut out = [result; 4];
    out[OUT_RESULT] = result;
    out[OUT_HIT] = set[0];
    out[OUT_STATE0] = set[1];
    out[OUT_STATE1] = set[2];
    out
}

impl Targets {
    pub fn new(gl: &glow::Context, info: &GlInfo, w: u32, h: u32) -> Result<Targets> {
        info.check_image(w, h)?;
        // SAFETY: object creation on the current context; sizes checked above.
        unsafe {
            let f32tex = |gl: &glow::Context| new_target(gl, w, h, RGBA32F);
            let three = |gl: &glow::Context| -> Result<[glow::Texture; 3]> {
                Ok([f32tex(gl)?, f32tex(gl)?, f32tex(gl)?])
            };
            let rays = three(gl)?;
            let sets = [three(gl)?, three(gl)?];
            let result = f32tex(gl)?;
            let shade = new_target(gl, w, h, RGBA8)?;
            // The raster cost map: R32F where float targets blend, else RGBA8 with the
            // stencil buffer (the layout in src/gpu/raster.rs, `depth_complexity`).
            let count = new_target(gl, w, h, if info.float_blend { R32F } else { RGBA8 })?;
            let depth_stencil = new_rb(gl, glow::DEPTH24_STENCIL8, w, h)?;
            let raster_depth = new_rb(gl, glow::DEPTH_COMPONENT32F, w, h)?;
            let ds = Some((glow::DEPTH_STENCIL_ATTACHMENT, depth_stencil));
            let trace = |k: usize| new_fbo(gl, &trace_outputs(result, sets[k]), ds, "traversal");
            Ok(Targets {
                width: w,
                height: h,
                rays,
                ray_fbo: new_fbo(gl, &rays, None, "ray generation")?,
                sets,
                result,
                depth_stencil,
                trace_fbo: [trace(0)?, trace(1)?],
                mark_fbo: new_fbo(gl, &[], ds, "stencil")?,
                shade,
                shade_fbo: new_fbo(gl, &[shade], None, "shading")?,
                raster_depth,
                raster_fbo: new_fbo(
                    gl,
                    &super::raster::raster_outputs(result, shade),
                    Some((glow::DEPTH_ATTACHMENT, raster_depth)),
                    "raster",
                )?,
                count,
                count_fbo: new_fbo(
                    gl,
                    &[count],
                    if info.float_blend { None } else { ds },
                    "raster cost",
                )?,
            })
        }
    }

    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn delete(&self, gl: &glow::Context) {
        unsafe {
            for f in [
                self.ray_fbo,
                self.trace_fbo[0],
                self.trace_fbo[1],
                self.mark_fbo,
                self.shade_fbo,
                self.raster_fbo,
                self.count_fbo,
            ] {
                gl.delete_framebuffer(f);
            }
            for t in self.rays.iter().chain(self.sets.iter().flatten()) {
                gl.delete_texture(*t);
            }
            for t in [self.result, self.shade, self.count] {
                gl.delete_texture(t);
            }
            gl.delete_renderbuffer(self.depth_stencil);
            gl.delete_renderbuffer(self.raster_depth);
        }
    }
}

/// Compiled programs (built on first use) and the empty vertex array the quad needs.
pub struct Programs {
    map: HashMap<Key, Program>,
    defines: String,
    pub vao: glow::VertexArray,
    /// The ray–triangle test the traversal programs (`trace_*.frag`) are built with:
    /// `Intersect::Watertight` adds `#define WATERTIGHT 1` (see `glsl/intersect.glsl`); the
    /// Möller–Trumbore programs are built from the unchanged sources. Set per frame by
    /// [`Programs::set_intersect`]; other programs do not depend on it.
    intersect: Intersect,
    /// log2 of the data textures' width when it is a power of two: the programs are then
    /// built with `#define TEX_SHIFT` and address texels with a mask and a shift instead
    /// of an integer modulo and division (`glsl/texfetch.glsl`; the same texel, and
    /// llvmpipe has no vector integer division). Set per frame by [`Programs::set_tex_width`].
    tex_shift: Option<u32>,
    /// How the frame's textures and hit records store integers: every program is built
    /// with that coding's `IDX`/`IDXF` (`IndexCoding::glsl_defines`). Set per frame by
    /// [`Programs::set_coding`].
    coding: IndexCoding,
    /// The precision of the traversal programs' intersection tests: `mediump` defines
    /// `ISECT_P mediump` (`glsl/intersect.glsl`). Set per frame by
    /// [`Programs::set_precision`].
    precision: FloatPrecision,
}

/// A program variant: the fragment shader, its ray–triangle test, its texel addressing,
/// its index coding, its float precision.
type Key = (
    &'static str,
    Intersect,
    Option<u32>,
    IndexCoding,
    FloatPrecision,
);

impl Programs {
    pub fn new(gl: &glow::Context) -> Result<Programs> {
        // SAFETY: object creation on the current context.
        let vao = unsafe { gl.create_vertex_array() }
            .map_err(|e| Error::other(format!("cannot create a vertex array: {e}")))?;
        Ok(Programs {
            map: HashMap::new(),
            defines: all_defines(),
            vao,
            intersect: Intersect::Mt,
            tex_shift: None,
            coding: IndexCoding::Float,
            precision: FloatPrecision::Highp,
        })
    }

    /// Build (and look up) the traversal programs in `precision` from now on.
    pub fn set_precision(&mut self, precision: FloatPrecision) {
        self.precision = precision;
    }

    /// Build (and look up) the programs for integers stored as `coding` from now on.
    pub fn set_coding(&mut self, coding: IndexCoding) {
        self.coding = coding;
    }

    /// Build (and look up) the programs for data textures `width` texels wide from now on.
    pub fn set_tex_width(&mut self, width: u32) {
        self.tex_shift = width.is_power_of_two().then(|| width.trailing_zeros());
    }

    /// Build (and look up) the traversal programs with ray–triangle test `mode` from now on.
    pub fn set_intersect(&mut self, mode: Intersect) {
        self.intersect = mode;
    }

    /// The variant key of `frag`: only the traversal passes include `intersect.glsl`.
    fn key(&self, frag: &'static str) -> Key {
        if frag.starts_with("trace_") {
            (
                frag,
                self.intersect,
                self.tex_shift,
                self.coding,
                self.precision,
            )
        } else {
            let high = FloatPrecision::Highp;
            (frag, Intersect::Mt, self.tex_shift, self.coding, high)
        }
    }

    /// The `#define`s `frag` is built with (the layout constants, plus the test's switch,
    /// the texel addressing and the index coding).
    fn defines_for(&self, key: Key) -> String {
        let shift = key
            .2
            .map(|s| format!("#define TEX_SHIFT {s}\n"))
            .unwrap_or_default()
            + &key.3.glsl_defines()
            + match key.4 {
                FloatPrecision::Highp => "",
                FloatPrecision::Mediump => "#define ISECT_P mediump\n",
            };
        match key.1 {
            Intersect::Mt => format!("{}{shift}", self.defines),
            Intersect::Watertight => {
                format!(
                    "{}{shift}#define WATERTIGHT 1\n{}",
                    self.defines,
                    watertight_defines()
                )
            }
        }
    }

    /// The program `spec`, compiled (and its uniforms looked up) on first use.
    pub fn get(
        &mut self,
        gl: &glow::Context,
        info: &GlInfo,
        spec: &'static ProgramSpec,
    ) -> Result<&Program> {
        let key = self.key(spec.frag);
        if !self.map.contains_key(&key) {
            let p = Program::build(gl, info, &self.defines_for(key), spec, None)?;
            self.map.insert(key, p);
        }
        Ok(&self.map[&key])
    }

    /// The program `spec`, made current.
    fn use_(
        &mut self,
        gl: &glow::Context,
        info: &GlInfo,
        spec: &'static ProgramSpec,
    ) -> Result<&Program> {
        let p = self.get(gl, info, spec)?;
        p.use_(gl);
        Ok(p)
    }

    /// Compile `text` as the fragment shader `frag` (a file of `glsl/`, with its program's
    /// vertex shader) and throw the program away: for checking edited GLSL, so only that it
    /// compiles and links, not what uniforms it reads. A traversal pass is checked in both
    /// of its variants (Möller–Trumbore, watertight).
    pub fn check(&self, gl: &glow::Context, info: &GlInfo, frag: &str, text: &str) -> Result<()> {
        let modes: &[Intersect] = if frag.starts_with("trace_") {
            &Intersect::ALL
        } else {
            &[Intersect::Mt]
        };
        let spec = ProgramSpec {
            vert: ALL_PROGRAMS
                .iter()
                .find(|p| p.frag == frag)
                .map_or("quad.vert", |p| p.vert),
            frag: super::program::SOURCES
                .iter()
                .find(|(n, _)| *n == frag)
                .map(|(n, _)| *n)
                .ok_or_else(|| Error::other(format!("glsl/{frag}: no such shader source")))?,
            uniforms: &[],
        };
        for &m in modes {
            let key = ("", m, self.tex_shift, self.coding, FloatPrecision::Highp);
            let defines = self.defines_for(key);
            let p = Program::build(gl, info, &defines, &spec, Some(text))?;
            // SAFETY: the program was just built on this context.
            unsafe { p.delete(gl) };
        }
        Ok(())
    }

    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn delete(&mut self, gl: &glow::Context) {
        unsafe {
            for p in self.map.values() {
                p.delete(gl);
            }
            gl.delete_vertex_array(self.vao);
        }
        self.map.clear();
    }
}

/// Float64 `x` as the (low, high) 32-bit words `packDouble2x32` takes.
fn f64_words(x: f64) -> [u32; 2] {
    let b = x.to_bits();
    [b as u32, (b >> 32) as u32]
}

/// Draw the screen-aligned quad.
///
/// # Safety
/// A program and framebuffer must be bound.
pub unsafe fn quad(gl: &glow::Context, vao: glow::VertexArray) {
    unsafe {
        gl.bind_vertex_array(Some(vao));
        gl.draw_arrays(glow::TRIANGLE_STRIP, 0, 4);
    }
}

/// `Ok`, or the pending OpenGL error as one line naming `what` was done.
pub fn gl_check(gl: &glow::Context, what: &str) -> Result<()> {
    // SAFETY: an error query.
    let e = unsafe { gl.get_error() };
    if e != glow::NO_ERROR {
        return Err(Error::other(format!(
            "OpenGL error 0x{e:04x} during {what}"
        )));
    }
    Ok(())
}

/// Read colour attachment `attachment` of `fbo` into `out` as `format` and `ty`, rows
/// bottom-up as GL stores them, rows packed to `align` bytes.
///
/// # Safety
/// `fbo` must be complete with such an attachment of `w` x `h`, and `out` its size.
pub(super) unsafe fn read_pixels(
    gl: &glow::Context,
    (fbo, attachment): (glow::Framebuffer, u32),
    (w, h): (u32, u32),
    (format, ty, align): (u32, u32, i32),
    out: &mut [u8],
) {
    unsafe {
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, Some(fbo));
        gl.read_buffer(attachment);
        gl.pixel_store_i32(glow::PACK_ALIGNMENT, align);
        gl.read_pixels(
            0,
            0,
            w as i32,
            h as i32,
            format,
            ty,
            glow::PixelPackData::Slice(Some(out)),
        );
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, None);
    }
}

/// Read an RGBA32F (`channels` 4) or R32F (1) colour attachment `attachment` of `fbo`, rows
/// bottom-up as GL stores them. Read as RGBA floats either way: the one float format
/// OpenGL ES guarantees `glReadPixels` (an R32F attachment reads as `(r, 0, 0, 1)`).
///
/// # Safety
/// `fbo` must be complete with such an attachment of the targets' size.
pub unsafe fn read_f32(
    gl: &glow::Context,
    fbo: glow::Framebuffer,
    attachment: u32,
    w: u32,
    h: u32,
    channels: usize,
) -> Vec<f32> {
    let mut v = vec![0f32; w as usize * h as usize * 4];
    let how = (glow::RGBA, glow::FLOAT, 4);
    unsafe { read_pixels(gl, (fbo, attachment), (w, h), how, as_bytes_mut(&mut v)) };
    match channels {
        4 => v,
        _ => v.into_iter().step_by(4).collect(),
    }
}

/// Read the RGBA8 shade target, rows bottom-up.
///
/// # Safety
/// As [`read_f32`].
pub unsafe fn read_rgba8(
    gl: &glow::Context,
    fbo: glow::Framebuffer,
    attachment: u32,
    w: u32,
    h: u32,
) -> Vec<u8> {
    let mut v = vec![0u8; w as usize * h as usize * 4];
    let how = (glow::RGBA, glow::UNSIGNED_BYTE, 1);
    unsafe { read_pixels(gl, (fbo, attachment), (w, h), how, &mut v) };
    v
}

/// Turn the read-back result record and shade image (GL rows, bottom-up) into a [`Frame`]
/// (row 0 at the top), primitive ids decoded from `coding`. `cost` overrides the record's
/// cost channel when given.
pub fn assemble(
    (w, h): (u32, u32),
    result: &[f32],
    shade: &[u8],
    cost: Option<&[f32]>,
    coding: IndexCoding,
) -> Frame {
    let n = w as usize * h as usize;
    let mut f = Frame {
        width: w,
        height: h,
        prim: vec![MISS; n],
        depth: vec![f32::INFINITY; n],
        cost: vec![0; n],
        rgba: vec![0; n * 4],
    };
    for y in 0..h as usize {
        let j = h as usize - 1 - y;
        for i in 0..w as usize {
            let src = y * w as usize + i;
            let dst = j * w as usize + i;
            let r = &result[src * 4..src * 4 + 4];
            let prim = coding.get(r[HIT_PRIM]);
            if prim >= 0 {
                f.prim[dst] = prim as u32;
                f.depth[dst] = r[HIT_T];
            }
            let c = cost.map_or(r[HIT_COST], |c| c[src]);
            f.cost[dst] = c.max(0.0) as u32;
            f.rgba[dst * 4..dst * 4 + 4].copy_from_slice(&shade[src * 4..src * 4 + 4]);
        }
    }
    f
}

/// Scissoring: the pixels outside `rect` (rows from the top; `None`: all of them) were not
/// drawn this frame; their read-back texels (GL rows, bottom-up) become a finished miss at
/// no cost (its id in `coding`), and black.
fn outside_is_miss(
    (w, h): (u32, u32),
    rect: Option<(u32, u32, u32, u32)>,
    result: &mut [f32],
    shade: &mut [u8],
    coding: IndexCoding,
) {
    let miss = miss_record(coding);
    let (i0, j0, i1, j1) = rect.unwrap_or((0, 0, 0, 0));
    for y in 0..h {
        let j = h - 1 - y;
        for i in 0..w {
            if (j0..j1).contains(&j) && (i0..i1).contains(&i) {
                continue;
            }
            let k = (y * w + i) as usize;
            result[k * 4..k * 4 + 4].copy_from_slice(&miss);
            shade[k * 4..k * 4 + 4].copy_from_slice(&[0, 0, 0, 255]);
        }
    }
}

/// What one frame casts (see the module comment).
pub struct Cast<'a> {
    pub data: &'a TraceData<'a>,
    /// The normal texture the shading pass reads (`None`: no shading).
    pub normals: Option<&'a GlTexture>,
    /// The data textures' width (Equation 3-1).
    pub tex_width: u32,
    /// The camera of the ray generation pass; `None` casts the rays already in the ray
    /// textures (`GpuSession::trace_rays`).
    pub cam: Option<&'a RayGen>,
    /// The scene's screen rectangle (half-open, rows from the top; `None`: off screen),
    /// used with `GpuOptions::scissor`.
    pub rect: Option<(u32, u32, u32, u32)>,
}

/// The occlusion queries of one frame's mark passes: `lag + 1` of them, used in turn.
struct Queries {
    q: Vec<glow::Query>,
}

impl Queries {
    fn new(gl: &glow::Context, lag: u32) -> Result<Queries> {
        let mut q = Vec::with_capacity(lag as usize + 1);
        for _ in 0..=lag {
            // SAFETY: creating a query object on the current context.
            match unsafe { gl.create_query() } {
                Ok(x) => q.push(x),
                Err(e) => {
                    Queries { q }.delete(gl);
                    return Err(Error::other(format!(
                        "cannot create an occlusion query: {e}"
                    )));
                }
            }
        }
        Ok(Queries { q })
    }
    /// Passes issued before the count of the first of them is read.
    fn lag(&self) -> u32 {
        self.q.len() as u32 - 1
    }
    /// The query of mark pass number `pass`.
    fn get(&self, pass: u32) -> glow::Query {
        self.q[pass as usize % self.q.len()]
    }
    fn delete(self, gl: &glow::Context) {
        for q in self.q {
            // SAFETY: a query of this context, no longer used.
            unsafe { gl.delete_query(q) };
        }
    }
}

/// The bookkeeping of [`Pipeline::traverse`]: passes issued, counts read, and the rays
/// still active by the latest count read.
struct Ring {
    issued: u32,
    read: u32,
    active: u64,
    /// The passes up to and including the first whose count read 0 (the thesis' pass
    /// count), once that count is read.
    needed: Option<u32>,
}

/// What a frame's traversal passes did.
#[derive(Debug, PartialEq, Eq)]
struct Passes {
    /// Passes until no ray was active, or all that ran when rays stayed active: the thesis'
    /// loop's count, whatever the lag.
    needed: u32,
    /// Passes issued after that, which ran no fragment (only with a lag).
    idle: u32,
    /// Rays still active after the last needed pass.
    active: u64,
}

impl Ring {
    fn new(active: u64) -> Ring {
        Ring {
            issued: 0,
            read: 0,
            active,
            needed: (active == 0).then_some(0),
        }
    }
    /// Whether no count has read 0 yet and a count is still to be read or a pass to be
    /// issued. (Once one reads 0, the later passes are idle: their counts are not read.)
    fn go_on(&self, max_passes: u32) -> bool {
        self.needed.is_none() && (self.read < self.issued || self.issued < max_passes)
    }
    /// Whether a pass may still find an active ray: none has read 0 yet, and passes remain.
    fn may_need_more(&self, max_passes: u32) -> bool {
        self.needed.is_none() && self.issued < max_passes
    }
    /// Whether another pass goes in now: it may be needed and fewer than `lag + 1` counts
    /// are unread.
    fn may_issue(&self, max_passes: u32, lag: u32) -> bool {
        self.may_need_more(max_passes) && self.issued - self.read <= lag
    }
    /// The count of the oldest unread mark pass.
    fn read(&mut self, count: u64) {
        self.read += 1;
        if self.needed.is_none() {
            self.active = count;
            if count == 0 {
                self.needed = Some(self.read);
            }
        }
    }
    fn passes(&self) -> Passes {
        let needed = self.needed.unwrap_or(self.issued);
        Passes {
            needed,
            idle: self.issued - needed,
            active: self.active,
        }
    }
}

/// The mark passes' occlusion query: `GL_SAMPLES_PASSED` counts the active rays; ES has
/// only `GL_ANY_SAMPLES_PASSED` (0 when none is active, else 1), so there the count of rays
/// left unfinished comes from the read-back. Not `GL_ANY_SAMPLES_PASSED_CONSERVATIVE`: it
/// may answer 1 with no ray active (a tiler may test before the mark shader discards the
/// finished rays), and the loop would then run to `--max-passes`.
fn occlusion_target(info: &GlInfo) -> u32 {
    match info.sample_counts {
        true => glow::SAMPLES_PASSED,
        false => glow::ANY_SAMPLES_PASSED,
    }
}

/// The pass time limit of one frame ([`crate::gpu::PassLimit`]): the time from one
/// occlusion count read to the next, and the iterations for the passes issued after it.
struct PassClock {
    limit_ms: Option<f64>,
    /// Passes may be split (resume is on: a split pass is finished by the next).
    resume: bool,
    last: std::time::Instant,
    /// Times the iterations were halved.
    splits: u32,
    warned: bool,
}

impl PassClock {
    fn new(limit_ms: Option<f64>, resume: bool) -> PassClock {
        PassClock {
            limit_ms,
            resume,
            last: std::time::Instant::now(),
            splits: 0,
            warned: false,
        }
    }

    /// After a count was read: the iterations of the passes issued next, `iters` halved
    /// (down to 1) where the pass just counted took longer than the limit.
    fn next_iters(&mut self, iters: i32) -> i32 {
        let ms = self.last.elapsed().as_secs_f64() * 1e3;
        self.last = std::time::Instant::now();
        let Some(limit) = self.limit_ms.filter(|&l| ms > l) else {
            return iters;
        };
        if !self.resume || iters <= 1 {
            if !self.warned {
                log::warn!(
                    "a traversal pass took {ms:.0} ms, over the pass time limit of {limit:.0} ms, and cannot be split ({})",
                    if self.resume { "1 iteration a pass already" } else { "--no-resume: one pass only" }
                );
                self.warned = true;
            }
            return iters;
        }
        self.splits += 1;
        (iters / 2).max(1)
    }
}

/// The 8-bit stencil value at which active rays are renumbered before it wraps.
const STENCIL_WRAP: i32 = 255;

/// Cast one frame (see the module comment).
pub fn cast(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    c: &Cast<'_>,
    opts: &GpuOptions,
) -> Result<GpuFrame> {
    prepare(gl, info, progs, c, opts)?;
    let (w, h) = (t.width, t.height);
    let mut p = Pipeline { gl, info, progs, t };
    // SAFETY: all objects belong to this context; the programs were built above.
    unsafe {
        let queries = Queries::new(gl, opts.query_lag)?;
        let clock = FrameClock::start(gl, info);
        let visible = begin(gl, w, h, opts.scissor, c.rect);
        // Pass 1: ray generation (none for given rays: `GpuSession::trace_rays` has written
        // the ray textures).
        if let Some(cam) = c.cam {
            p.raygen(cam)?;
        }
        let active = if visible { w as u64 * h as u64 } else { 0 };
        let run = p.traverse(c, opts, &queries, active);
        queries.delete(gl);
        let (
            Passes {
                needed: passes,
                idle: idle_passes,
                active,
            },
            pass_splits,
        ) = run?;
        // Shading (skipped when only ids, depths or costs are wanted).
        if let (true, Some(normals)) = (opts.shade && visible, c.normals) {
            p.shade(normals, c.tex_width)?;
        }
        gl.disable(glow::SCISSOR_TEST);
        let (wall_ms, gpu_ms) = clock.stop(gl);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
        gl_check(gl, &format!("the {} passes", c.data.pass.program.frag))?;
        let ((frame, unfinished_px), readback_ms) = match opts.read_back {
            true => timed_read_back(|| read_back(gl, t, c, opts, active))?,
            false => ((Frame::unread(w, h), Vec::new()), 0.0),
        };
        // Without sample counts the last query said only "some": the read-back's
        // unfinished pixels are the count (without read-back, the query's 0 or 1).
        let unfinished = match info.sample_counts || !opts.read_back {
            true => active,
            false => unfinished_px.len() as u64,
        };
        debug_assert!(
            !info.sample_counts
                || !opts.read_back
                || active == 0
                || active == unfinished_px.len() as u64
        );
        Ok(GpuFrame {
            frame,
            read_back: opts.read_back,
            passes,
            idle_passes,
            pass_splits,
            unfinished,
            unfinished_px,
            gpu_ms,
            wall_ms,
            readback_ms,
            pass_times: None,
        })
    }
}

/// The test-only delay of every read-back: `WATTCAST_TEST_READBACK_DELAY_MS=D` (a
/// non-negative number of milliseconds) sleeps D ms inside the timed read-back, so that a
/// test can show the read-back is kept out of the frame's time. Read once per process.
pub const TEST_READBACK_DELAY_VAR: &str = "WATTCAST_TEST_READBACK_DELAY_MS";

/// [`TEST_READBACK_DELAY_VAR`]'s delay (none where it is unset or empty), or one line
/// naming the variable and its bad value.
fn test_readback_delay() -> Result<Option<std::time::Duration>> {
    static DELAY: std::sync::OnceLock<std::result::Result<Option<f64>, String>> =
        std::sync::OnceLock::new();
    let d = DELAY.get_or_init(|| {
        let Some(v) = std::env::var_os(TEST_READBACK_DELAY_VAR).filter(|v| !v.is_empty()) else {
            return Ok(None);
        };
        let v = v.to_string_lossy();
        match v.trim().parse::<f64>() {
            Ok(ms) if ms.is_finite() && ms >= 0.0 => Ok(Some(ms)),
            _ => Err(format!(
                "{TEST_READBACK_DELAY_VAR}: '{v}' is not a non-negative number of milliseconds"
            )),
        }
    });
    match d {
        Ok(ms) => Ok(ms.map(|ms| std::time::Duration::from_secs_f64(ms * 1e-3))),
        Err(e) => Err(Error::input(e.clone())),
    }
}

/// Run `read` (a frame's read-back and assembly) on the wall clock, with the test-only
/// delay of [`TEST_READBACK_DELAY_VAR`] inside: what it gives and its milliseconds.
pub fn timed_read_back<T>(read: impl FnOnce() -> Result<T>) -> Result<(T, f64)> {
    let delay = test_readback_delay()?;
    let t = std::time::Instant::now();
    let out = read()?;
    if let Some(d) = delay {
        std::thread::sleep(d);
    }
    Ok((out, t.elapsed().as_secs_f64() * 1e3))
}

/// Compile everything before the clock starts (the traversal pass with `--intersect`).
fn prepare(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    c: &Cast<'_>,
    opts: &GpuOptions,
) -> Result<()> {
    progs.set_intersect(opts.intersect);
    progs.set_precision(opts.precision);
    progs.set_tex_width(c.tex_width);
    progs.set_coding(c.data.coding);
    let trace = &c.data.pass.program;
    if opts.intersect == Intersect::Watertight {
        watertight_available(trace.frag)?;
    }
    for spec in [&RAYGEN, trace, &MARK, &FILL, &SHADE] {
        progs.get(gl, info, spec)?;
    }
    Ok(())
}

/// The frame's fixed state: the viewport, no depth test, blending or culling, and with
/// `scissor` the scissor test over `rect`. Whether any pixel is drawn.
///
/// # Safety
/// State changes on the current context.
unsafe fn begin(
    gl: &glow::Context,
    w: u32,
    h: u32,
    scissor: bool,
    rect: Option<(u32, u32, u32, u32)>,
) -> bool {
    unsafe {
        gl.viewport(0, 0, w as i32, h as i32);
        gl.disable(glow::DEPTH_TEST);
        gl.disable(glow::BLEND);
        gl.disable(glow::CULL_FACE);
        gl.disable(glow::STENCIL_TEST);
        gl.color_mask(true, true, true, true);
        gl.disable(glow::SCISSOR_TEST);
        if scissor {
            // Scissor: the passes draw only over the scene's screen rectangle `rect`
            // (half-open, rows from the top; GL counts rows from the bottom). Nothing is
            // cleared: the read-back writes a finished miss outside it. Nothing on screen:
            // every draw is clipped away.
            gl.enable(glow::SCISSOR_TEST);
            match rect {
                Some((i0, j0, i1, j1)) => gl.scissor(
                    i0 as i32,
                    (h - j1) as i32,
                    (i1 - i0) as i32,
                    (j1 - j0) as i32,
                ),
                None => gl.scissor(0, 0, 0, 0),
            }
        }
    }
    rect.is_some() || !scissor
}

/// The GL objects one frame's passes draw with.
struct Pipeline<'a> {
    gl: &'a glow::Context,
    info: &'a GlInfo,
    progs: &'a mut Programs,
    t: &'a Targets,
}

impl Pipeline<'_> {
    /// The program `spec`, current.
    fn use_(&mut self, spec: &'static ProgramSpec) -> Result<&Program> {
        self.progs.use_(self.gl, self.info, spec)
    }

    /// The ray generation pass: the ray textures from the camera `cam`.
    ///
    /// # Safety
    /// Called inside [`cast`] with its GL state.
    unsafe fn raygen(&mut self, cam: &RayGen) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        let mut basis = Vec::with_capacity(2 * BASIS64);
        for v in [cam.right, cam.up2, cam.forward] {
            for c in v.to_array() {
                basis.extend_from_slice(&f64_words(c));
            }
        }
        basis.extend_from_slice(&f64_words(cam.tan_half));
        debug_assert_eq!(basis.len(), 2 * BASIS64);
        let basis32 = [cam.right, cam.up2, cam.forward].map(|v| v.as_vec3().to_array());
        unsafe { gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.ray_fbo)) };
        let p = self.use_(&RAYGEN)?;
        p.set(gl, U_EYE, Value::Vec3(cam.eye.to_array()))?;
        p.set(gl, U_SIZE, Value::IVec2([t.width as i32, t.height as i32]))?;
        p.set(gl, U_BASIS64, Value::UVec2s(&basis))?;
        for (u, v) in U_BASIS32.iter().zip(basis32) {
            p.set(gl, *u, Value::Vec3(v))?;
        }
        p.set(gl, U_TAN_HALF, Value::F32(cam.tan_half as f32))?;
        unsafe { quad(gl, vao) };
        Ok(())
    }

    /// Traversal passes and their mark passes while rays stay active (`active` of them at
    /// first) and passes are allowed. Each mark pass's count is read `queries.lag()` passes
    /// after it was issued (0: before the next pass, the thesis' loop), so that many passes
    /// stay queued; a pass issued after every ray finished runs no fragment (the stencil
    /// masks them all) and is counted idle.
    ///
    /// # Safety
    /// Called inside [`cast`] with its GL state; `queries` of this context.
    unsafe fn traverse(
        &mut self,
        c: &Cast<'_>,
        opts: &GpuOptions,
        queries: &Queries,
        active: u64,
    ) -> Result<(Passes, u32)> {
        let gl = self.gl;
        let mut iters = opts.iters_per_pass.clamp(1, i32::MAX as u32) as i32;
        let mut limit = PassClock::new(opts.pass_limit.ms(self.info.software), opts.resume);
        let max_passes = if opts.resume {
            opts.max_passes.max(1)
        } else {
            1
        };
        // Stencil: every ray active at value 0.
        unsafe {
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(self.t.mark_fbo));
            gl.stencil_mask(0xFF);
            gl.clear_stencil(0);
            gl.clear(glow::STENCIL_BUFFER_BIT);
            gl.enable(glow::STENCIL_TEST);
        }
        let mut ring = Ring::new(active);
        let mut cur: i32 = 0;
        while ring.go_on(max_passes) {
            while ring.may_issue(max_passes, queries.lag()) {
                unsafe { self.trace_pass(c, ring.issued, cur, iters)? };
                unsafe { self.mark(cur, queries.get(ring.issued))? };
                ring.issued += 1;
                cur += 1;
                // Without a count yet (lag), renumber whenever the value would wrap: with
                // no ray active it changes nothing that is read.
                if cur == STENCIL_WRAP && ring.may_need_more(max_passes) {
                    unsafe { self.renumber()? };
                    cur = 1;
                }
            }
            ring.read(unsafe {
                gl.get_query_parameter_u32(queries.get(ring.read), glow::QUERY_RESULT)
            } as u64);
            iters = limit.next_iters(iters);
        }
        unsafe { gl.disable(glow::STENCIL_TEST) };
        Ok((ring.passes(), limit.splits))
    }

    /// Traversal pass number `pass` (reading set `pass % 2`, writing the other): only rays
    /// with stencil value `cur` run, at most `iters` loop iterations each.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`].
    unsafe fn trace_pass(&mut self, c: &Cast<'_>, pass: u32, cur: i32, iters: i32) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        let (src, dst) = (pass as usize % 2, (pass as usize + 1) % 2);
        let states = c.data.pass.states;
        unsafe {
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.trace_fbo[dst]));
            gl.draw_buffers(&color_attachments(OUT_STATE0 + states));
            gl.stencil_func(glow::EQUAL, cur, 0xFF);
            gl.stencil_op(glow::KEEP, glow::KEEP, glow::KEEP);
            gl.stencil_mask(0x00);
        }
        let p = self.use_(&c.data.pass.program)?;
        for (u, &tex) in U_RAYS.iter().zip(&t.rays) {
            p.bind(gl, *u, tex)?;
        }
        p.bind(gl, U_HIT_IN, t.sets[src][0])?;
        for (u, &tex) in U_STATE_IN.iter().zip(&t.sets[src][1..]).take(states) {
            p.bind(gl, *u, tex)?;
        }
        for (u, tex) in &c.data.textures {
            p.bind(gl, *u, tex.tex)?;
        }
        p.set(gl, U_FIRST, Value::I32((pass == 0) as i32))?;
        p.set(gl, U_ITERS, Value::I32(iters))?;
        p.set(gl, U_TEX_WIDTH, Value::I32(c.tex_width as i32))?;
        for (u, v) in &c.data.values {
            p.set(gl, *u, *v)?;
        }
        unsafe { quad(gl, vao) };
        Ok(())
    }

    /// The mark pass after a traversal pass: count the rays still active (stencil `cur`,
    /// result not finished) into `occlusion`, to be read later, and move them to stencil
    /// `cur + 1`.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`].
    unsafe fn mark(&mut self, cur: i32, occlusion: glow::Query) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        unsafe {
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.mark_fbo));
            gl.stencil_func(glow::EQUAL, cur, 0xFF);
            gl.stencil_op(glow::KEEP, glow::KEEP, glow::INCR);
            gl.stencil_mask(0xFF);
        }
        let p = self.use_(&MARK)?;
        p.bind(gl, U_RESULT, t.result)?;
        let target = occlusion_target(self.info);
        unsafe {
            gl.begin_query(target, occlusion);
            quad(gl, vao);
            gl.end_query(target);
        }
        Ok(())
    }

    /// Renumber before the 8-bit stencil wraps: finished rays to 0, active ones (at
    /// [`STENCIL_WRAP`]) to 1.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`], after [`Pipeline::mark`].
    unsafe fn renumber(&mut self) -> Result<()> {
        let (gl, vao) = (self.gl, self.progs.vao);
        self.use_(&FILL)?;
        unsafe {
            gl.stencil_func(glow::NOTEQUAL, STENCIL_WRAP, 0xFF);
            gl.stencil_op(glow::KEEP, glow::KEEP, glow::ZERO);
            quad(gl, vao);
            gl.stencil_func(glow::EQUAL, STENCIL_WRAP, 0xFF);
            gl.stencil_mask(0xFE);
            quad(gl, vao);
            gl.stencil_mask(0xFF);
        }
        Ok(())
    }

    /// The shading pass: the shade target from the result record and `normals`.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`].
    unsafe fn shade(&mut self, normals: &GlTexture, tex_width: u32) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        unsafe { gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.shade_fbo)) };
        let p = self.use_(&SHADE)?;
        p.bind(gl, U_RESULT, t.result)?;
        p.bind(gl, U_RAYS[RAY_D], t.rays[RAY_D])?;
        p.bind(gl, U_NORMALS, normals.tex)?;
        p.set(gl, U_TEX_WIDTH, Value::I32(tex_width as i32))?;
        unsafe { quad(gl, vao) };
        Ok(())
    }
}

/// The frame's result record and shade image, read back (black without shading; with
/// scissoring, a finished miss outside the rectangle), and the pixels of the `active` rays
/// still active (looked for only when the last count says there are some).
///
/// # Safety
/// After [`cast`]'s passes, on its targets.
unsafe fn read_back(
    gl: &glow::Context,
    t: &Targets,
    c: &Cast<'_>,
    opts: &GpuOptions,
    active: u64,
) -> Result<(Frame, Vec<u32>)> {
    let (w, h) = (t.width, t.height);
    let attachment = glow::COLOR_ATTACHMENT0 + OUT_RESULT as u32;
    let mut result = unsafe { read_f32(gl, t.trace_fbo[0], attachment, w, h, 4) };
    let mut shade = if opts.shade && c.normals.is_some() {
        unsafe { read_rgba8(gl, t.shade_fbo, glow::COLOR_ATTACHMENT0, w, h) }
    } else {
        [0u8, 0, 0, 255].repeat(w as usize * h as usize)
    };
    gl_check(gl, "reading back the frame")?;
    let coding = c.data.coding;
    if opts.scissor {
        outside_is_miss((w, h), c.rect, &mut result, &mut shade, coding);
    }
    let active = match active {
        0 => Vec::new(),
        _ => active_pixels((w, h), &result),
    };
    Ok((assemble((w, h), &result, &shade, None, coding), active))
}

/// The pixels (rows from the top, ascending) whose result record (GL rows, bottom-up) is
/// still [`HIT_ACTIVE`].
fn active_pixels((w, h): (u32, u32), result: &[f32]) -> Vec<u32> {
    (0..h * w)
        .filter(|&k| {
            let (x, j) = (k % w, k / w);
            let src = ((h - 1 - j) * w + x) as usize;
            result[src * 4 + HIT_DONE] == HIT_ACTIVE
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{Passes, Ring};

    /// Drive [`Ring`] as [`super::Pipeline::traverse`] does, with `counts[k]` the count of
    /// pass `k` (the rays active after it): the passes issued in all and what it says.
    fn drive(active: u64, counts: &[u64], max_passes: u32, lag: u32) -> (u32, Passes) {
        let mut ring = Ring::new(active);
        while ring.go_on(max_passes) {
            while ring.may_issue(max_passes, lag) {
                ring.issued += 1;
            }
            assert!(ring.read < ring.issued && ring.issued - ring.read <= lag + 1);
            let k = ring.read as usize;
            ring.read(counts.get(k).copied().unwrap_or(0));
        }
        (ring.issued, ring.passes())
    }

    #[test]
    fn counts_read_late_give_the_thesis_loop_s_passes() {
        let counts = [90, 40, 7, 0, 0];
        for lag in [0, 1, 2, 5] {
            let (issued, p) = drive(100, &counts, 10_000, lag);
            assert_eq!((p.needed, p.active), (4, 0), "lag {lag}");
            assert_eq!(p.idle, issued - 4);
            assert!(p.idle <= lag, "lag {lag}: {p:?}");
        }
        // Lag 0 issues no idle pass.
        assert_eq!(drive(100, &counts, 10_000, 0).1.idle, 0);
    }

    #[test]
    fn a_pass_limit_keeps_the_last_count() {
        for lag in [0, 1, 4] {
            let (issued, p) = drive(100, &[90, 40, 7, 3, 0], 2, lag);
            assert_eq!(issued, 2);
            assert_eq!(
                p,
                Passes {
                    needed: 2,
                    idle: 0,
                    active: 40
                },
                "lag {lag}"
            );
            let (_, p) = drive(100, &[90], 1, lag);
            assert_eq!(
                p,
                Passes {
                    needed: 1,
                    idle: 0,
                    active: 90
                },
                "lag {lag}"
            );
        }
    }

    #[test]
    fn nothing_visible_runs_no_pass() {
        for lag in [0, 3] {
            let (issued, p) = drive(0, &[], 10_000, lag);
            assert_eq!(issued, 0);
            assert_eq!(
                p,
                Passes {
                    needed: 0,
                    idle: 0,
                    active: 0
                }
            );
        }
    }
}
