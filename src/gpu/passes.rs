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
//! summed over passes, `HIT_DONE` a = 1 when the ray has finished, else 0.

use super::context::{query_u64, GlInfo, GpuTimer};
use super::layout::texels::{as_bytes_mut, set_nearest, GlTexture};
use super::program::Program;
use super::{GpuFrame, GpuOptions};
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::geom::MISS;
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use crate::gpu::layout::texels::CHANNELS;
use glow::HasContext;
use std::collections::HashMap;
use std::time::Instant;

/// Hit record channels.
pub const HIT_T: usize = 0;
pub const HIT_PRIM: usize = 1;
pub const HIT_COST: usize = 2;
pub const HIT_DONE: usize = 3;

/// Texture units: rays 0-2, hit and state inputs 3-5, structure data from 6.
const UNIT_DATA: u32 = 6;

pub fn glsl_defines() -> String {
    format!(
        "#define HIT_T {}\n#define HIT_PRIM {}\n#define HIT_COST {}\n#define HIT_DONE {}\n",
        CHANNELS[HIT_T], CHANNELS[HIT_PRIM], CHANNELS[HIT_COST], CHANNELS[HIT_DONE]
    )
}

/// Every layout constant of the crate, as GLSL `#define`s.
pub fn all_defines() -> String {
    let mut s = String::new();
    s.push_str(&super::layout::texels::glsl_defines());
    s.push_str(&glsl_defines());
    s.push_str(&super::layout::naive::glsl_defines());
    s.push_str(&crate::gpu::layout::grid::glsl_defines());
    s.push_str(&crate::gpu::layout::kd::glsl_defines());
    s.push_str(&crate::gpu::layout::bvh::glsl_defines());
    s.push_str(&crate::gpu::layout::bvh_ordered::glsl_defines());
    s.push_str(&crate::gpu::layout::kd_shortstack::glsl_defines());
    s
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

/// What a traversal pass binds: its program, its data textures and uniforms.
pub struct TraceData<'a> {
    /// `trace_naive.frag` etc.
    pub program: &'static str,
    /// Sampler name and texture, bound from unit 6 on.
    pub textures: Vec<(&'static str, &'a GlTexture)>,
    pub ints: Vec<(&'static str, i32)>,
    pub ivec3s: Vec<(&'static str, [i32; 3])>,
    pub vec3s: Vec<(&'static str, [f32; 3])>,
    /// State textures written per ray (1, or 2 for the grid).
    pub states: usize,
}

/// The render targets for one image size.
pub struct Targets {
    pub width: u32,
    pub height: u32,
    pub rays: [glow::Texture; 3],
    pub ray_fbo: glow::Framebuffer,
    /// Ping-pong sets: hit record, state 0, state 1.
    pub sets: [[glow::Texture; 3]; 2],
    pub result: glow::Texture,
    pub depth_stencil: glow::Renderbuffer,
    /// `trace_fbo[k]` writes result + set k (+ the stencil buffer).
    pub trace_fbo: [glow::Framebuffer; 2],
    pub mark_fbo: glow::Framebuffer,
    pub shade: glow::Texture,
    pub shade_fbo: glow::Framebuffer,
    /// The raster baseline's depth buffer and framebuffers (result + shade as colour).
    pub raster_depth: glow::Renderbuffer,
    pub raster_fbo: glow::Framebuffer,
    pub count: glow::Texture,
    pub count_fbo: glow::Framebuffer,
}

unsafe fn new_tex(
    gl: &glow::Context,
    w: u32,
    h: u32,
    internal: u32,
    format: u32,
    ty: u32,
) -> Result<glow::Texture> {
    unsafe {
        let t = gl
            .create_texture()
            .map_err(|e| Error::other(format!("cannot create a render target: {e}")))?;
        gl.bind_texture(glow::TEXTURE_2D, Some(t));
        set_nearest(gl);
        gl.tex_image_2d(
            glow::TEXTURE_2D,
            0,
            internal as i32,
            w as i32,
            h as i32,
            0,
            format,
            ty,
            glow::PixelUnpackData::Slice(None),
        );
        gl.bind_texture(glow::TEXTURE_2D, None);
        Ok(t)
    }
}

unsafe fn new_fbo(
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
            gl.draw_buffer(glow::NONE);
            gl.read_buffer(glow::NONE);
        } else {
            let bufs: Vec<u32> = (0..colors.len() as u32)
                .map(|k| glow::COLOR_ATTACHMENT0 + k)
                .collect();
            gl.draw_buffers(&bufs);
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

impl Targets {
    pub fn new(gl: &glow::Context, info: &GlInfo, w: u32, h: u32) -> Result<Targets> {
        info.check_image(w, h)?;
        // SAFETY: object creation on the current context; sizes checked above.
        unsafe {
            let f32tex =
                |gl: &glow::Context| new_tex(gl, w, h, glow::RGBA32F, glow::RGBA, glow::FLOAT);
            let rays = [f32tex(gl)?, f32tex(gl)?, f32tex(gl)?];
            let sets = [
                [f32tex(gl)?, f32tex(gl)?, f32tex(gl)?],
                [f32tex(gl)?, f32tex(gl)?, f32tex(gl)?],
            ];
            let result = f32tex(gl)?;
            let shade = new_tex(gl, w, h, glow::RGBA8, glow::RGBA, glow::UNSIGNED_BYTE)?;
            let count = new_tex(gl, w, h, glow::R32F, glow::RED, glow::FLOAT)?;
            let depth_stencil = new_rb(gl, glow::DEPTH24_STENCIL8, w, h)?;
            let raster_depth = new_rb(gl, glow::DEPTH_COMPONENT32F, w, h)?;
            let ds = Some((glow::DEPTH_STENCIL_ATTACHMENT, depth_stencil));
            let ray_fbo = new_fbo(gl, &rays, None, "ray generation")?;
            let trace_fbo = [
                new_fbo(
                    gl,
                    &[result, sets[0][0], sets[0][1], sets[0][2]],
                    ds,
                    "traversal",
                )?,
                new_fbo(
                    gl,
                    &[result, sets[1][0], sets[1][1], sets[1][2]],
                    ds,
                    "traversal",
                )?,
            ];
            let mark_fbo = new_fbo(gl, &[], ds, "stencil")?;
            let shade_fbo = new_fbo(gl, &[shade], None, "shading")?;
            let raster_fbo = new_fbo(
                gl,
                &[result, shade],
                Some((glow::DEPTH_ATTACHMENT, raster_depth)),
                "raster",
            )?;
            let count_fbo = new_fbo(gl, &[count], None, "raster cost")?;
            Ok(Targets {
                width: w,
                height: h,
                rays,
                ray_fbo,
                sets,
                result,
                depth_stencil,
                trace_fbo,
                mark_fbo,
                shade,
                shade_fbo,
                raster_depth,
                raster_fbo,
                count,
                count_fbo,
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
}

/// A program variant: the fragment shader, its ray–triangle test, its texel addressing.
type Key = (&'static str, Intersect, Option<u32>);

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
        })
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
            (frag, self.intersect, self.tex_shift)
        } else {
            (frag, Intersect::Mt, self.tex_shift)
        }
    }

    /// The `#define`s `frag` is built with (the layout constants, plus the test's switch
    /// and the texel addressing).
    fn defines_for(&self, key: Key) -> String {
        let shift = key
            .2
            .map(|s| format!("#define TEX_SHIFT {s}\n"))
            .unwrap_or_default();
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

    /// The program with fragment shader `frag` (and `vert`), compiled on first use.
    pub fn get(
        &mut self,
        gl: &glow::Context,
        info: &GlInfo,
        vert: &'static str,
        frag: &'static str,
    ) -> Result<&mut Program> {
        let key = self.key(frag);
        if !self.map.contains_key(&key) {
            let p = Program::build(gl, info, &self.defines_for(key), vert, frag)?;
            self.map.insert(key, p);
        }
        Ok(self.map.get_mut(&key).expect("just inserted"))
    }

    /// Compile `text` as the fragment shader `frag` (a file of `glsl/`) with `quad.vert`,
    /// and throw the program away: for checking edited GLSL.
    /// A traversal pass is checked in both of its variants (Möller–Trumbore, watertight).
    pub fn check(&self, gl: &glow::Context, info: &GlInfo, frag: &str, text: &str) -> Result<()> {
        let modes: &[Intersect] = if frag.starts_with("trace_") {
            &Intersect::ALL
        } else {
            &[Intersect::Mt]
        };
        for &m in modes {
            let defines = self.defines_for(("", m, self.tex_shift));
            let p = Program::build_text(gl, info, &defines, "quad.vert", frag, Some(text))?;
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

/// Every program of the crate's passes (for checking that they all compile).
pub const ALL_PROGRAMS: &[(&str, &str)] = &[
    ("quad.vert", "raygen.frag"),
    ("quad.vert", "trace_naive.frag"),
    ("quad.vert", "trace_grid.frag"),
    ("quad.vert", "trace_kd.frag"),
    ("quad.vert", "trace_bvh.frag"),
    ("quad.vert", "trace_kd_shortstack.frag"),
    ("quad.vert", "trace_bvh_ordered.frag"),
    ("quad.vert", "mark.frag"),
    ("quad.vert", "fill.frag"),
    ("quad.vert", "shade.frag"),
    ("raster.vert", "raster.frag"),
    ("raster.vert", "raster_count.frag"),
];

/// Float64 `x` as the (low, high) 32-bit words `packDouble2x32` takes.
fn f64_words(x: f64) -> [u32; 2] {
    let b = x.to_bits();
    [b as u32, (b >> 32) as u32]
}

/// Draw the screen-aligned quad.
///
/// # Safety
/// A program and framebuffer must be bound.
unsafe fn quad(gl: &glow::Context, vao: glow::VertexArray) {
    unsafe {
        gl.bind_vertex_array(Some(vao));
        gl.draw_arrays(glow::TRIANGLE_STRIP, 0, 4);
    }
}

fn gl_check(gl: &glow::Context, what: &str) -> Result<()> {
    // SAFETY: an error query.
    let e = unsafe { gl.get_error() };
    if e != glow::NO_ERROR {
        return Err(Error::other(format!(
            "OpenGL error 0x{e:04x} during {what}"
        )));
    }
    Ok(())
}

/// Read an RGBA32F colour attachment `attachment` of `fbo`, rows bottom-up as GL stores them.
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
    let mut v = vec![0f32; w as usize * h as usize * channels];
    let format = if channels == 4 { glow::RGBA } else { glow::RED };
    unsafe {
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, Some(fbo));
        gl.read_buffer(attachment);
        gl.pixel_store_i32(glow::PACK_ALIGNMENT, 4);
        gl.read_pixels(
            0,
            0,
            w as i32,
            h as i32,
            format,
            glow::FLOAT,
            glow::PixelPackData::Slice(Some(as_bytes_mut(&mut v))),
        );
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, None);
    }
    v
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
    unsafe {
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, Some(fbo));
        gl.read_buffer(attachment);
        gl.pixel_store_i32(glow::PACK_ALIGNMENT, 1);
        gl.read_pixels(
            0,
            0,
            w as i32,
            h as i32,
            glow::RGBA,
            glow::UNSIGNED_BYTE,
            glow::PixelPackData::Slice(Some(&mut v)),
        );
        gl.bind_framebuffer(glow::READ_FRAMEBUFFER, None);
    }
    v
}

/// Turn the read-back result record and shade image (GL rows, bottom-up) into a [`Frame`]
/// (row 0 at the top). `cost` overrides the record's cost channel when given.
pub fn assemble(w: u32, h: u32, result: &[f32], shade: &[u8], cost: Option<&[f32]>) -> Frame {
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
            if r[HIT_PRIM] >= 0.0 {
                f.prim[dst] = r[HIT_PRIM] as u32;
                f.depth[dst] = r[HIT_T];
            }
            let c = cost.map_or(r[HIT_COST], |c| c[src]);
            f.cost[dst] = c.max(0.0) as u32;
            f.rgba[dst * 4..dst * 4 + 4].copy_from_slice(&shade[src * 4..src * 4 + 4]);
        }
    }
    f
}

/// The ray generation pass: the ray textures from the camera `cam`.
///
/// # Safety
/// `t` must belong to `gl`; called inside [`cast`] with its GL state.
unsafe fn raygen(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    cam: &RayGen,
) -> Result<()> {
    let (w, h) = (t.width, t.height);
    let vao = progs.vao;
    unsafe {
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.ray_fbo));
        let p = progs.get(gl, info, "quad.vert", "raygen.frag")?;
        p.use_(gl);
        p.set_vec3(gl, "u_eye", cam.eye.to_array());
        p.set_ivec2(gl, "u_size", [w as i32, h as i32]);
        let mut basis = Vec::with_capacity(20);
        for v in [cam.right, cam.up2, cam.forward] {
            for c in v.to_array() {
                basis.extend_from_slice(&f64_words(c));
            }
        }
        basis.extend_from_slice(&f64_words(cam.tan_half));
        if info.fp64 {
            p.set_uvec2_array(gl, "u_basis64", &basis);
        }
        p.set_vec3(gl, "u_right", cam.right.as_vec3().to_array());
        p.set_vec3(gl, "u_up2", cam.up2.as_vec3().to_array());
        p.set_vec3(gl, "u_forward", cam.forward.as_vec3().to_array());
        p.set_f32(gl, "u_tan_half", cam.tan_half as f32);
        quad(gl, vao);
    }
    Ok(())
}

/// Scissoring: the pixels outside `rect` (rows from the top; `None`: all of them) were not
/// drawn this frame; their read-back texels (GL rows, bottom-up) become a finished miss at
/// no cost, and black.
fn outside_is_miss(
    w: u32,
    h: u32,
    rect: Option<(u32, u32, u32, u32)>,
    result: &mut [f32],
    shade: &mut [u8],
) {
    let mut miss = [0.0f32; 4];
    miss[HIT_T] = f32::INFINITY;
    miss[HIT_PRIM] = -1.0;
    miss[HIT_COST] = 0.0;
    miss[HIT_DONE] = 1.0;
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

/// Cast one frame through the traversal pass `data` (see the module comment). `cam: None`
/// casts the rays already in the ray textures (`GpuSession::trace_rays`).
#[allow(clippy::too_many_arguments)]
pub fn cast(
    gl: &glow::Context,
    info: &GlInfo,
    progs: &mut Programs,
    t: &Targets,
    data: &TraceData<'_>,
    normals: Option<&GlTexture>,
    tex_width: u32,
    cam: Option<&RayGen>,
    opts: &GpuOptions,
    rect: Option<(u32, u32, u32, u32)>,
) -> Result<GpuFrame> {
    let (w, h) = (t.width, t.height);
    let vao = progs.vao;
    let iters = opts.iters_per_pass.clamp(1, i32::MAX as u32) as i32;
    let max_passes = if opts.resume {
        opts.max_passes.max(1)
    } else {
        1
    };
    // Compile everything before the clock starts (the traversal pass with `--intersect`).
    progs.set_intersect(opts.intersect);
    progs.set_tex_width(tex_width);
    if opts.intersect == Intersect::Watertight {
        watertight_available(data.program)?;
    }
    for f in [
        "raygen.frag",
        data.program,
        "mark.frag",
        "fill.frag",
        "shade.frag",
    ] {
        progs.get(gl, info, "quad.vert", f)?;
    }
    // SAFETY: all objects belong to this context; the programs were built above.
    unsafe {
        let occlusion = gl
            .create_query()
            .map_err(|e| Error::other(format!("cannot create an occlusion query: {e}")))?;
        gl.finish();
        let start = Instant::now();
        let timer = GpuTimer::start(gl, info);
        gl.viewport(0, 0, w as i32, h as i32);
        gl.disable(glow::DEPTH_TEST);
        gl.disable(glow::BLEND);
        gl.disable(glow::CULL_FACE);
        gl.disable(glow::STENCIL_TEST);
        gl.color_mask(true, true, true, true);
        gl.disable(glow::SCISSOR_TEST);
        if opts.scissor {
            // Scissor: the passes below draw only over the scene's screen rectangle `rect`
            // (half-open, rows from the top; GL counts rows from the bottom). Nothing is
            // cleared: the read-back writes a finished miss outside it.
            if let Some((i0, j0, i1, j1)) = rect {
                gl.enable(glow::SCISSOR_TEST);
                gl.scissor(
                    i0 as i32,
                    (h - j1) as i32,
                    (i1 - i0) as i32,
                    (j1 - j0) as i32,
                );
            } else {
                // Nothing on screen: every draw below is clipped away.
                gl.enable(glow::SCISSOR_TEST);
                gl.scissor(0, 0, 0, 0);
            }
        }
        let visible = rect.is_some() || !opts.scissor;

        // Pass 1: ray generation (none for given rays: `GpuSession::trace_rays` has written
        // the ray textures).
        if let Some(cam) = cam {
            raygen(gl, info, progs, t, cam)?;
        }

        // Stencil: every ray active at value 0.
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.mark_fbo));
        gl.stencil_mask(0xFF);
        gl.clear_stencil(0);
        gl.clear(glow::STENCIL_BUFFER_BIT);
        gl.enable(glow::STENCIL_TEST);

        let mut cur: i32 = 0;
        let mut passes = 0u32;
        let mut active = if visible { w as u64 * h as u64 } else { 0 };
        let draw_bufs: Vec<u32> = (0..2 + data.states as u32)
            .map(|k| glow::COLOR_ATTACHMENT0 + k)
            .collect();
        while active > 0 && passes < max_passes {
            let (src, dst) = (passes as usize % 2, (passes as usize + 1) % 2);
            // Traversal + intersection: only rays with stencil == cur run.
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.trace_fbo[dst]));
            gl.draw_buffers(&draw_bufs);
            gl.stencil_func(glow::EQUAL, cur, 0xFF);
            gl.stencil_op(glow::KEEP, glow::KEEP, glow::KEEP);
            gl.stencil_mask(0x00);
            let p = progs.get(gl, info, "quad.vert", data.program)?;
            p.use_(gl);
            p.set_texture(gl, "u_ray_o", 0, t.rays[0]);
            p.set_texture(gl, "u_ray_d", 1, t.rays[1]);
            p.set_texture(gl, "u_ray_inv", 2, t.rays[2]);
            p.set_texture(gl, "u_hit_in", 3, t.sets[src][0]);
            p.set_texture(gl, "u_state0_in", 4, t.sets[src][1]);
            p.set_texture(gl, "u_state1_in", 5, t.sets[src][2]);
            for (k, (name, tex)) in data.textures.iter().enumerate() {
                p.set_texture(gl, name, UNIT_DATA + k as u32, tex.tex);
            }
            p.set_i32(gl, "u_first", (passes == 0) as i32);
            p.set_i32(gl, "u_iters", iters);
            p.set_i32(gl, "u_tex_width", tex_width as i32);
            for (name, v) in &data.ints {
                p.set_i32(gl, name, *v);
            }
            for (name, v) in &data.ivec3s {
                p.set_ivec3(gl, name, *v);
            }
            for (name, v) in &data.vec3s {
                p.set_vec3(gl, name, *v);
            }
            quad(gl, vao);
            passes += 1;

            // Mark: count the rays still active and move them to stencil cur + 1.
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.mark_fbo));
            gl.stencil_func(glow::EQUAL, cur, 0xFF);
            gl.stencil_op(glow::KEEP, glow::KEEP, glow::INCR);
            gl.stencil_mask(0xFF);
            let p = progs.get(gl, info, "quad.vert", "mark.frag")?;
            p.use_(gl);
            p.set_texture(gl, "u_result", 0, t.result);
            gl.begin_query(glow::SAMPLES_PASSED, occlusion);
            quad(gl, vao);
            gl.end_query(glow::SAMPLES_PASSED);
            active = query_u64(gl, occlusion);
            cur += 1;
            if cur == 255 && active > 0 && passes < max_passes {
                // Renumber before the 8-bit stencil wraps: finished -> 0, active -> 1.
                let p = progs.get(gl, info, "quad.vert", "fill.frag")?;
                p.use_(gl);
                gl.stencil_func(glow::NOTEQUAL, 255, 0xFF);
                gl.stencil_op(glow::KEEP, glow::KEEP, glow::ZERO);
                quad(gl, vao);
                gl.stencil_func(glow::EQUAL, 255, 0xFF);
                gl.stencil_mask(0xFE);
                quad(gl, vao);
                gl.stencil_mask(0xFF);
                cur = 1;
            }
        }
        gl.disable(glow::STENCIL_TEST);

        // Shading (skipped when only ids, depths or costs are wanted).
        if let (true, Some(normals)) = (opts.shade && visible, normals) {
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.shade_fbo));
            let p = progs.get(gl, info, "quad.vert", "shade.frag")?;
            p.use_(gl);
            p.set_texture(gl, "u_result", 0, t.result);
            p.set_texture(gl, "u_ray_d", 1, t.rays[1]);
            p.set_texture(gl, "u_normals", 2, normals.tex);
            p.set_i32(gl, "u_tex_width", tex_width as i32);
            quad(gl, vao);
        }
        gl.disable(glow::SCISSOR_TEST);
        if let Some(tm) = &timer {
            tm.stop(gl);
        }
        gl.finish();
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        let gpu_ms = timer.and_then(|tm| tm.ms(gl, wall_ms));
        gl.delete_query(occlusion);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
        gl_check(gl, &format!("the {} passes", data.program))?;

        let mut result = read_f32(gl, t.trace_fbo[0], glow::COLOR_ATTACHMENT0, w, h, 4);
        let mut shade = if opts.shade && normals.is_some() {
            read_rgba8(gl, t.shade_fbo, glow::COLOR_ATTACHMENT0, w, h)
        } else {
            [0u8, 0, 0, 255].repeat(w as usize * h as usize)
        };
        gl_check(gl, "reading back the frame")?;
        if opts.scissor {
            outside_is_miss(w, h, rect, &mut result, &mut shade);
        }
        Ok(GpuFrame {
            frame: assemble(w, h, &result, &shade, None),
            passes,
            unfinished: active,
            gpu_ms,
            wall_ms,
        })
    }
}
