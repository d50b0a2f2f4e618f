//! The compute pipeline ([`GpuPipeline::Compute`], issue 24): beside the thesis' multipass
//! fragment caster ([`super::fragment`]), one compute dispatch per frame over the same
//! structure data (the textures of [`super::layout`] as [`super::upload`] uploads them, read
//! with `texelFetch`).
//!
//! 1. **Cast** (`glsl/compute_<structure>.comp`, one invocation per pixel in work groups of
//!    [`CastShape`], 8 x 8 in 4 x 2 blocks unless [`GpuSession::set_cast_shape`](super::GpuSession::set_cast_shape) says otherwise): each invocation makes its pixel's camera ray with the code of
//!    the fragment pipeline's ray generation pass (`glsl/camera.glsl`, so the rays are the
//!    same bit for bit), traverses it to the end with the structure's loop
//!    (`glsl/traverse_<structure>.glsl`, the very loop the fragment passes run, here with no
//!    iteration budget and its state in registers: no ray state in textures, no occlusion
//!    query, one pass), and stores its hit record with `imageStore`.
//! 2. **Shade** (`glsl/compute_shade.comp`, skipped when `GpuOptions::shade` is off): the
//!    grey of `glsl/shade.glsl` (the fragment shading pass's) from the result image, the ray
//!    direction made again from the camera.
//!
//! With `GpuOptions::scissor` both dispatches cover the scene's screen rectangle only; the
//! rest of the result image is cleared to a finished miss and the shade image to black
//! beforehand, as the fragment pipeline's read-back makes them: the same frame.
//!
//! Images ([`ComputeTargets`], immutable storage as OpenGL ES requires for image units):
//! the result, RGBA32F, one texel per pixel in GL rows (bottom-up), the hit record of
//! [`super::fragment`] (`HIT_T` distance, `HIT_PRIM` primitive id in the structure's
//! [`IndexCoding`] or `HIT_NONE`, `HIT_COST` loop iterations, `HIT_DONE` = `HIT_FINISHED`,
//! or `HIT_ACTIVE` for a ray whose loops the driver cut short: llvmpipe ends an invocation's
//! loops after 65,535 iterations in all, so the naive cast tests eight triangles a loop
//! iteration, and a ray cut off anyway is counted in `GpuFrame::unfinished`, not finished
//! wrong),
//! bound to image unit [`IMG_RESULT`]; the shaded image, RGBA8, grey level / 255 in RGB and
//! alpha 1, image unit [`IMG_SHADE`]. Both are read back through framebuffers, so the
//! frame is assembled by the fragment pipeline's own [`assemble`].
//!
//! [`GpuSession::trace_rays`](super::GpuSession::trace_rays) casts given rays the same way
//! (`GIVEN_RAYS`: each invocation reads its ray from the ray textures the fragment pipeline's
//! given rays are written to, `glsl/rays.glsl`).
//!
//! Needs compute shaders (desktop OpenGL 4.3, OpenGL ES 3.1): elsewhere every frame is
//! refused with [`program::compute_available`]'s one line.

use super::context::{FrameClock, GlInfo, GpuTimer, TimerKind};
use super::fragment::Cast;
use super::gl::gl_check;
use super::layout::texels::{IndexCoding, RAY_D, RAY_INV, RAY_O, U_TRI};
use super::layout::{bvh, grid, kd, naive};
use super::program::{self, ComputeSpec, Program, Uniform, Value};
use super::programs::{
    all_defines, set_camera, TraceData, U_BASIS32, U_BASIS64, U_EYE, U_NORMALS, U_RAYS, U_SIZE,
    U_TAN_HALF, U_TEX_WIDTH,
};
use super::readback::{assemble, read_f32, read_rgba8, timed_read_back};
use super::record::{miss_record, watertight_available, watertight_defines, HIT_ACTIVE, HIT_DONE};
use super::ssbo::Buffers;
use super::targets::new_fbo;
use super::texture::GlTexture;
use super::{FloatPrecision, GpuFrame, GpuOptions, PassTimes};
use crate::base::camera::RayGen;
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use glow::HasContext;
use std::collections::HashMap;

/// Invocations per work group side of the shading dispatch (`CAST_GROUP` in
/// `glsl/compute_shade.comp`): 8 x 8 = 64, a multiple of every GPU's SIMD width and
/// llvmpipe's 8- or 16-wide vectors. The cast's work groups are [`CastShape`]'s.
pub const CAST_GROUP: u32 = 8;

/// The cast's work group (`CAST_GROUP_X` x `CAST_GROUP_Y` pixels, `glsl/cast.glsl`) and how
/// its invocations map to those pixels. Every shape casts the same rays into the same
/// pixels (the same frame bit for bit, `tests/gpu_compute.rs`); only the order in which the
/// driver runs them, and so which rays share a SIMD vector, differs. llvmpipe runs a work
/// group's invocations in index order, 8 to an AVX2 vector, and a vector loops until its
/// slowest ray ends: compact blocks of rays diverge less than rows. Measured on llvmpipe
/// (ordered BVH, bunny and dragon at 1024x1024, `gpu_compute::measure`), 8 x 8 in 4 x 2
/// blocks casts 8-9% more Mrays/s than 8 x 8 in rows, hence the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CastShape {
    /// 8 x 8 pixels, each 8 consecutive invocations a 4 x 2 block (`local_size` 64 x 1).
    #[default]
    Blocks8x8,
    /// 8 x 8 pixels in rows (`local_size` 8 x 8): an 8-wide vector takes an 8 x 1 row.
    Rows8x8,
    /// 16 x 16 pixels in rows.
    Rows16x16,
    /// 16 x 16 pixels in 4 x 2 blocks.
    Blocks16x16,
    /// 32 x 1 pixels (a row).
    Rows32x1,
    /// 4 x 4 pixels in 4 x 2 blocks (two vectors a group).
    Blocks4x4,
}

impl CastShape {
    /// Every shape, the default first.
    pub const ALL: [CastShape; 6] = [
        CastShape::Blocks8x8,
        CastShape::Rows8x8,
        CastShape::Rows16x16,
        CastShape::Blocks16x16,
        CastShape::Rows32x1,
        CastShape::Blocks4x4,
    ];

    /// The work group's pixels, wide x high.
    pub fn size(self) -> (u32, u32) {
        match self {
            CastShape::Rows8x8 | CastShape::Blocks8x8 => (8, 8),
            CastShape::Rows16x16 | CastShape::Blocks16x16 => (16, 16),
            CastShape::Rows32x1 => (32, 1),
            CastShape::Blocks4x4 => (4, 4),
        }
    }

    /// Whether consecutive invocations cover 4 x 2 blocks (`CAST_BLOCKS`), not rows.
    pub fn blocks(self) -> bool {
        matches!(
            self,
            CastShape::Blocks8x8 | CastShape::Blocks16x16 | CastShape::Blocks4x4
        )
    }

    /// The shape's `#define`s (`glsl/cast.glsl`).
    fn glsl_defines(self) -> String {
        let (x, y) = self.size();
        let n = x * y;
        let mut d = format!(
            "#define CAST_GROUP_X {x}\n#define CAST_GROUP_Y {y}\n#define CAST_GROUP_N {n}\n"
        );
        if self.blocks() {
            d += "#define CAST_BLOCKS 1\n";
        }
        d
    }
}
/// How a cast reads the structure: from its data textures with `texelFetch`, or from
/// shader storage buffer copies of them ([`super::ssbo`], the same texels, the same frame
/// bit for bit). Only the ordered BVH cast has a buffer variant
/// (`glsl/compute_bvh_ordered_buf.comp`; the triangles it tests are in its own nodes).
/// Measured on llvmpipe (Mesa 22.3, `gpu_compute::measure`) the buffers are about 4x
/// slower than the textures (its storage buffer loads go lane by lane), hence the default.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum CastFetch {
    #[default]
    Textures,
    Buffers,
}

/// Shader storage buffer bindings of the buffer casts: `u_bvh0..2`'s copies at
/// `BUF_BVH + k` (`BUF_BVH0..2`) (`glsl/compute_bvh_ordered_buf.comp`).
pub const BUF_BVH: u32 = 0;

/// Image units of the result and shade images (`layout(binding = ...)` in the shaders).
pub const IMG_RESULT: u32 = 0;
pub const IMG_SHADE: u32 = 1;

/// The compute pipeline's own GLSL constants.
pub fn glsl_defines() -> String {
    format!(
        "#define CAST_GROUP {CAST_GROUP}\n#define IMG_RESULT {IMG_RESULT}\n#define IMG_SHADE {IMG_SHADE}\n#define BUF_BVH0 {BUF_BVH}\n#define BUF_BVH1 {}\n#define BUF_BVH2 {}\n",
        BUF_BVH + 1,
        BUF_BVH + 2
    )
}

/// The dispatch's rectangle (glsl/cast.glsl): first pixel and size, GL rows.
const U_ORIGIN: Uniform = Uniform::value("u_origin");
const U_EXTENT: Uniform = Uniform::value("u_extent");

/// What a cast from the camera reads before its structure's uniforms.
const CAMERA_INPUTS: &[Uniform] = &[
    U_EYE,
    U_SIZE,
    U_BASIS64,
    U_BASIS32[0],
    U_BASIS32[1],
    U_BASIS32[2],
    U_TAN_HALF,
    U_ORIGIN,
    U_EXTENT,
    U_TEX_WIDTH,
];
/// What a cast of given rays reads before its structure's uniforms.
const GIVEN_INPUTS: &[Uniform] = &[
    U_RAYS[RAY_O],
    U_RAYS[RAY_D],
    // Only the structures' box and split tests read it: the naive caster drops it.
    U_RAYS[RAY_INV].optional(),
    U_ORIGIN,
    U_EXTENT,
    U_TEX_WIDTH,
];
/// What the shading dispatch reads (the camera's, the normals).
const SHADE_INPUTS: &[Uniform] = &[
    U_SIZE,
    U_BASIS64,
    U_BASIS32[0],
    U_BASIS32[1],
    U_BASIS32[2],
    U_TAN_HALF,
    U_ORIGIN,
    U_EXTENT,
    U_NORMALS,
    U_TEX_WIDTH,
];

const TRI: &[Uniform] = &U_TRI;

/// The cast of each traversal (by its `TracePass::cast`), over the same textures and
/// uniforms as the fragment pass ([`TraceData`]).
const CASTS: &[ComputeSpec] = &[
    ComputeSpec {
        comp: "compute_naive.comp",
        uniforms: &[TRI, naive::UNIFORMS],
    },
    ComputeSpec {
        comp: "compute_grid.comp",
        uniforms: &[grid::UNIFORMS, TRI],
    },
    ComputeSpec {
        comp: "compute_kd.comp",
        uniforms: &[kd::UNIFORMS, TRI],
    },
    ComputeSpec {
        comp: "compute_kd_shortstack.comp",
        uniforms: &[kd::UNIFORMS, TRI],
    },
    ComputeSpec {
        comp: "compute_bvh.comp",
        uniforms: &[bvh::UNIFORMS],
    },
    ComputeSpec {
        comp: "compute_bvh_ordered.comp",
        uniforms: &[bvh::UNIFORMS],
    },
];

/// The buffer variants ([`CastFetch::Buffers`]): (the texture cast, its buffer cast). The
/// samplers are declared optional: the buffer cast reads none of them.
const BUFFER_CASTS: &[(&str, ComputeSpec)] = &[(
    "compute_bvh_ordered.comp",
    ComputeSpec {
        comp: "compute_bvh_ordered_buf.comp",
        uniforms: &[&[
            bvh::U_BVH[0].optional(),
            bvh::U_BVH[1].optional(),
            bvh::U_BVH[2].optional(),
            bvh::U_BVH_COUNT,
        ]],
    },
)];

const SHADE: ComputeSpec = ComputeSpec {
    comp: "compute_shade.comp",
    uniforms: &[],
};

/// The compute program `cast` (a `TracePass::cast`) reading the structure as `fetch` says.
fn cast_spec(cast: &str, fetch: CastFetch) -> Result<&'static ComputeSpec> {
    match fetch {
        CastFetch::Textures => CASTS
            .iter()
            .find(|s| s.comp == cast)
            .ok_or_else(|| Error::other(format!("glsl/{cast}: no such compute cast"))),
        CastFetch::Buffers => BUFFER_CASTS
            .iter()
            .find(|(t, _)| *t == cast)
            .map(|(_, s)| s)
            .ok_or_else(|| {
                Error::input(format!(
                    "glsl/{cast}: no shader storage buffer variant (only the ordered BVH cast has one)"
                ))
            }),
    }
}

/// Every compute program (for checking that they all compile).
pub fn all_specs() -> impl Iterator<Item = &'static ComputeSpec> {
    let bufs = BUFFER_CASTS.iter().map(|(_, s)| s);
    CASTS.iter().chain(bufs).chain(std::iter::once(&SHADE))
}

/// A compute program variant: the shader, given rays or the camera's, the ray–triangle
/// test, the texel addressing, the index coding, the float precision (as the fragment
/// pipeline's `programs::Programs` keys its traversal programs), the cast's work group.
type Key = (
    &'static str,
    bool,
    Intersect,
    Option<u32>,
    IndexCoding,
    FloatPrecision,
    CastShape,
);

/// The result and shade images of one size, and the framebuffers they are read back through.
pub struct ComputeTargets {
    pub width: u32,
    pub height: u32,
    pub result: glow::Texture,
    pub shade: glow::Texture,
    pub result_fbo: glow::Framebuffer,
    pub shade_fbo: glow::Framebuffer,
}

/// # Safety
/// Object creation on the current context.
unsafe fn storage(gl: &glow::Context, w: u32, h: u32, format: u32) -> Result<glow::Texture> {
    unsafe {
        let tex = gl
            .create_texture()
            .map_err(|e| Error::other(format!("cannot create a compute image: {e}")))?;
        gl.bind_texture(glow::TEXTURE_2D, Some(tex));
        gl.tex_storage_2d(glow::TEXTURE_2D, 1, format, w as i32, h as i32);
        for p in [glow::TEXTURE_MIN_FILTER, glow::TEXTURE_MAG_FILTER] {
            gl.tex_parameter_i32(glow::TEXTURE_2D, p, glow::NEAREST as i32);
        }
        gl.bind_texture(glow::TEXTURE_2D, None);
        Ok(tex)
    }
}

impl ComputeTargets {
    fn new(gl: &glow::Context, info: &GlInfo, w: u32, h: u32) -> Result<ComputeTargets> {
        info.check_image(w, h)?;
        // SAFETY: object creation on the current context; sizes checked above.
        unsafe {
            let result = storage(gl, w, h, glow::RGBA32F)?;
            let shade = storage(gl, w, h, glow::RGBA8)?;
            Ok(ComputeTargets {
                width: w,
                height: h,
                result,
                shade,
                result_fbo: new_fbo(gl, &[result], None, "compute result")?,
                shade_fbo: new_fbo(gl, &[shade], None, "compute shade")?,
            })
        }
    }

    /// # Safety
    /// The objects must belong to `gl`.
    unsafe fn delete(&self, gl: &glow::Context) {
        unsafe {
            gl.delete_framebuffer(self.result_fbo);
            gl.delete_framebuffer(self.shade_fbo);
            gl.delete_texture(self.result);
            gl.delete_texture(self.shade);
        }
    }
}

/// The compute pipeline's programs (built on first use) and images, kept by the session.
#[derive(Default)]
pub struct Compute {
    progs: HashMap<Key, Program>,
    targets: Option<ComputeTargets>,
    /// The cast's work group ([`CastShape::Blocks8x8`] unless set).
    pub shape: CastShape,
    /// How the casts read the structure ([`CastFetch::Textures`] unless set).
    pub fetch: CastFetch,
    /// The buffer copies of [`CastFetch::Buffers`].
    buffers: Buffers,
}

/// Where the rays of a cast come from.
#[derive(Clone, Copy)]
pub enum Rays<'a> {
    /// The camera's primary rays (`camera.glsl`).
    Camera(&'a RayGen),
    /// Given rays in the ray textures (`RAY_O`, `RAY_D`, `RAY_INV`, the layout of
    /// `layout::texels::ray_texels`), one texel per pixel of the image.
    Given(&'a [glow::Texture; 3]),
}

impl Compute {
    /// The `#define`s of variant `key` (the fragment pipeline's layout constants and
    /// switches, and this pipeline's).
    fn defines(key: Key) -> String {
        let (_, given, mode, shift, coding, precision, shape) = key;
        let mut d = all_defines() + &glsl_defines() + &coding.glsl_defines();
        d += &shape.glsl_defines();
        if let Some(s) = shift {
            d += &format!("#define TEX_SHIFT {s}\n");
        }
        if precision == FloatPrecision::Mediump {
            d += "#define ISECT_P mediump\n";
        }
        if mode == Intersect::Watertight {
            d += "#define WATERTIGHT 1\n";
            d += &watertight_defines();
        }
        if given {
            d += "#define GIVEN_RAYS 1\n";
        }
        d
    }

    /// The program `spec` in variant `key` ([`variant`]), compiled and its uniforms looked
    /// up on first use.
    fn get(
        &mut self,
        gl: &glow::Context,
        info: &GlInfo,
        spec: &'static ComputeSpec,
        key: Key,
    ) -> Result<&Program> {
        let inputs = match (spec.comp == SHADE.comp, key.1) {
            (true, _) => SHADE_INPUTS,
            (false, true) => GIVEN_INPUTS,
            (false, false) => CAMERA_INPUTS,
        };
        match self.progs.entry(key) {
            std::collections::hash_map::Entry::Occupied(e) => Ok(e.into_mut()),
            std::collections::hash_map::Entry::Vacant(e) => {
                let p = Program::build_compute(gl, info, &Self::defines(key), spec, inputs)?;
                Ok(e.insert(p))
            }
        }
    }

    /// Compile every compute program in the variant of `opts` and `coding` (for checking).
    pub fn compile_all(
        &mut self,
        gl: &glow::Context,
        info: &GlInfo,
        tex_width: u32,
        coding: IndexCoding,
        opts: &GpuOptions,
    ) -> Result<()> {
        for spec in all_specs() {
            for given in [false, true] {
                let key = variant(spec, given, opts, tex_width, coding, self.shape);
                self.get(gl, info, spec, key)?;
            }
        }
        Ok(())
    }

    /// The images for `w` x `h`, made (or remade) as needed.
    fn targets(&mut self, gl: &glow::Context, info: &GlInfo, w: u32, h: u32) -> Result<()> {
        if let Some(t) = &self.targets {
            if (t.width, t.height) == (w, h) {
                return Ok(());
            }
            // SAFETY: the images belong to this context and are not used again.
            unsafe { t.delete(gl) };
            self.targets = None;
        }
        self.targets = Some(ComputeTargets::new(gl, info, w, h)?);
        Ok(())
    }

    /// Delete the buffer copies of the data textures (one of which is being deleted).
    ///
    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn forget_buffers(&mut self, gl: &glow::Context) {
        unsafe { self.buffers.forget(gl) };
    }

    /// # Safety
    /// The objects must belong to `gl`.
    pub unsafe fn delete(&mut self, gl: &glow::Context) {
        unsafe {
            self.buffers.forget(gl);
            for p in self.progs.values() {
                p.delete(gl);
            }
            if let Some(t) = &self.targets {
                t.delete(gl);
            }
        }
        self.progs.clear();
        self.targets = None;
    }
}

/// The variant key of `spec` for a frame with `opts` over textures `tex_width` wide storing
/// integers as `coding`, casting in work groups of `shape`: the shading program is built
/// with the thesis' test, highp and the default shape (it runs none of them), and only a
/// cast reads given rays.
fn variant(
    spec: &'static ComputeSpec,
    given: bool,
    opts: &GpuOptions,
    tex_width: u32,
    coding: IndexCoding,
    shape: CastShape,
) -> Key {
    let shift = tex_width
        .is_power_of_two()
        .then(|| tex_width.trailing_zeros());
    match spec.comp == SHADE.comp {
        true => (
            spec.comp,
            false,
            Intersect::Mt,
            shift,
            coding,
            FloatPrecision::Highp,
            CastShape::default(),
        ),
        false => (
            spec.comp,
            given,
            opts.intersect,
            shift,
            coding,
            opts.precision,
            shape,
        ),
    }
}

/// The dispatch's rectangle in GL rows: first pixel and size, from `rect` (rows from the
/// top, half-open) of an image `h` rows high.
fn gl_rect(h: u32, (i0, j0, i1, j1): (u32, u32, u32, u32)) -> ([i32; 2], [i32; 2]) {
    let origin = [i0 as i32, (h - j1) as i32];
    (origin, [(i1 - i0) as i32, (j1 - j0) as i32])
}

/// Dispatch the current program over `extent` pixels in work groups of `group` pixels
/// (nothing for an empty extent).
///
/// # Safety
/// A compute program is current with its images bound.
unsafe fn dispatch(gl: &glow::Context, extent: [i32; 2], group: (u32, u32)) {
    let groups = |n: i32, g: u32| (n.max(0) as u32).div_ceil(g);
    if extent[0] > 0 && extent[1] > 0 {
        let (x, y) = (groups(extent[0], group.0), groups(extent[1], group.1));
        unsafe { gl.dispatch_compute(x, y, 1) };
    }
}

/// The rectangle one frame casts and the GPU timers of its two dispatches.
struct Frame1<'a> {
    rays: Rays<'a>,
    /// GL rows; `None`: nothing on screen.
    rect: Option<([i32; 2], [i32; 2])>,
    shade: Option<&'a GlTexture>,
}

/// Cast one frame of `c` with the compute pipeline (see the module comment): `rays` from the
/// camera `c.cam` or given. `GpuFrame::passes` is 1 (0 with nothing on screen), the rays
/// left unfinished are those the driver cut short (counted in the read-back; 0 without
/// it), and `pass_times` holds the cast (ray generation included) under
/// `Trace` and the shading under `Shade` where the context has timestamp queries.
pub fn cast(
    gl: &glow::Context,
    info: &GlInfo,
    st: &mut Compute,
    c: &Cast<'_>,
    rays: Rays<'_>,
    (w, h): (u32, u32),
    opts: &GpuOptions,
) -> Result<GpuFrame> {
    program::compute_available(info)?;
    let given = matches!(rays, Rays::Given(_));
    let data = c.data;
    let spec = cast_spec(data.pass.cast, st.fetch)?;
    if opts.intersect == Intersect::Watertight {
        watertight_available(data.pass.traverse)?;
    }
    let key = variant(spec, given, opts, c.tex_width, data.coding, st.shape);
    st.get(gl, info, spec, key)?;
    let shade = c.normals.filter(|_| opts.shade && !given);
    if shade.is_some() {
        st.get(
            gl,
            info,
            &SHADE,
            variant(&SHADE, false, opts, c.tex_width, data.coding, st.shape),
        )?;
    }
    st.targets(gl, info, w, h)?;
    if st.fetch == CastFetch::Buffers {
        copy_buffers(gl, st, data)?;
    }
    let f = Frame1 {
        rays,
        rect: c.rect.map(|r| gl_rect(h, r)),
        shade,
    };
    // SAFETY: objects of this context; the programs and images were made above.
    unsafe {
        clear(gl, st.targets.as_ref().expect("made above"), data.coding);
        let clock = FrameClock::start(gl, info);
        let timed = info.timer == TimerKind::Timestamp;
        let trace_t = timed.then(|| GpuTimer::start(gl, info)).flatten();
        run_cast(gl, st, key, spec, data, &f, c.tex_width)?;
        let shade_t = stop_then_start(gl, info, trace_t.as_ref(), shade.is_some());
        if let Some(normals) = f.shade {
            run_shade(
                gl,
                st,
                variant(&SHADE, false, opts, c.tex_width, data.coding, st.shape),
                &f,
                normals,
                c.tex_width,
            )?;
        }
        if let Some(t) = &shade_t {
            t.stop(gl);
        }
        gl.memory_barrier(glow::ALL_BARRIER_BITS);
        let (wall_ms, gpu_ms) = clock.stop(gl);
        gl_check(gl, &format!("the {} dispatch", spec.comp))?;
        let pass_times = pass_times(gl, (trace_t, shade_t), shade.is_some(), wall_ms);
        let t = st.targets.as_ref().expect("made above");
        let ((frame, unfinished_px), readback_ms) = match opts.read_back {
            true => timed_read_back(|| read_frame(gl, t, shade.is_some(), data.coding))?,
            false => ((Frame::unread(w, h), Vec::new()), 0.0),
        };
        Ok(GpuFrame {
            frame,
            read_back: opts.read_back,
            passes: f.rect.is_some() as u32,
            idle_passes: 0,
            pass_splits: 0,
            unfinished: unfinished_px.len() as u64,
            unfinished_px,
            gpu_ms,
            wall_ms,
            readback_ms,
            pass_times,
        })
    }
}

/// Make the buffer copies of `data`'s BVH textures (before the frame's clock starts: a
/// structure's copy is made once, as its upload is) and bind them at `BUF_BVH + k`.
fn copy_buffers(gl: &glow::Context, st: &mut Compute, data: &TraceData<'_>) -> Result<()> {
    for (k, u) in bvh::U_BVH.iter().enumerate() {
        let tex = data
            .textures
            .iter()
            .find(|(v, _)| v.name == u.name)
            .map(|(_, t)| *t)
            .ok_or_else(|| Error::other(format!("the buffer cast has no {} texture", u.name)))?;
        let b = st.buffers.of(gl, tex)?;
        // SAFETY: a buffer of this context.
        unsafe { gl.bind_buffer_base(glow::SHADER_STORAGE_BUFFER, BUF_BVH + k as u32, Some(b)) };
    }
    Ok(())
}

/// End the cast's timer and start the shading's (when `shading`).
fn stop_then_start(
    gl: &glow::Context,
    info: &GlInfo,
    trace: Option<&GpuTimer>,
    shading: bool,
) -> Option<GpuTimer> {
    let t = trace?;
    t.stop(gl);
    shading.then(|| GpuTimer::start(gl, info)).flatten()
}

/// The frame's time by pass kind: the cast's timer and the shading's (where shading ran),
/// each checked against the frame's wall time; `None` where either gave no time.
fn pass_times(
    gl: &glow::Context,
    (trace, shade): (Option<GpuTimer>, Option<GpuTimer>),
    shading: bool,
    wall_ms: f64,
) -> Option<PassTimes> {
    let trace_ms = trace?.ms(gl, wall_ms);
    let shade_ms = match (shading, shade) {
        (false, _) => Some(0.0),
        (true, s) => s.and_then(|s| s.ms(gl, wall_ms)),
    };
    Some(PassTimes {
        trace_ms: trace_ms?,
        shade_ms: shade_ms?,
        ..PassTimes::default()
    })
}

/// Clear the result image to a finished miss (its id in `coding`) and the shade image to
/// black: what the pixels outside the dispatch's rectangle read as.
///
/// # Safety
/// The images of this context.
unsafe fn clear(gl: &glow::Context, t: &ComputeTargets, coding: IndexCoding) {
    unsafe {
        gl.disable(glow::SCISSOR_TEST);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.result_fbo));
        gl.clear_buffer_f32_slice(glow::COLOR, 0, &miss_record(coding));
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.shade_fbo));
        gl.clear_buffer_f32_slice(glow::COLOR, 0, &[0.0, 0.0, 0.0, 1.0]);
        gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, None);
    }
}

/// The cast dispatch: program `key` of `spec` with the structure's `data`, into the result
/// image.
///
/// # Safety
/// Inside [`cast`], the program built.
unsafe fn run_cast(
    gl: &glow::Context,
    st: &Compute,
    key: Key,
    spec: &ComputeSpec,
    data: &TraceData<'_>,
    f: &Frame1<'_>,
    tex_width: u32,
) -> Result<()> {
    let Some((origin, extent)) = f.rect else {
        return Ok(());
    };
    let t = st.targets.as_ref().expect("made by cast");
    let p = st
        .progs
        .get(&key)
        .ok_or_else(|| Error::other(format!("glsl/{}: not built before the frame", spec.comp)))?;
    p.use_(gl);
    match f.rays {
        Rays::Camera(cam) => {
            p.set(gl, U_EYE, Value::Vec3(cam.eye.to_array()))?;
            set_camera(gl, p, cam)?;
        }
        Rays::Given(tex) => {
            for (u, &x) in U_RAYS.iter().zip(tex) {
                p.bind(gl, *u, x)?;
            }
        }
    }
    for (u, tex) in &data.textures {
        p.bind(gl, *u, tex.tex)?;
    }
    for (u, v) in &data.values {
        p.set(gl, *u, *v)?;
    }
    p.set(gl, U_TEX_WIDTH, Value::I32(tex_width as i32))?;
    p.set(gl, U_ORIGIN, Value::IVec2(origin))?;
    p.set(gl, U_EXTENT, Value::IVec2(extent))?;
    unsafe {
        gl.bind_image_texture(
            IMG_RESULT,
            Some(t.result),
            0,
            false,
            0,
            glow::WRITE_ONLY,
            glow::RGBA32F,
        );
        dispatch(gl, extent, key.6.size());
    }
    Ok(())
}

/// The shading dispatch: the grey of each pixel of the rectangle into the shade image.
///
/// # Safety
/// Inside [`cast`], after [`run_cast`], the program built.
unsafe fn run_shade(
    gl: &glow::Context,
    st: &Compute,
    key: Key,
    f: &Frame1<'_>,
    normals: &GlTexture,
    tex_width: u32,
) -> Result<()> {
    let (Some((origin, extent)), Rays::Camera(cam)) = (f.rect, f.rays) else {
        return Ok(());
    };
    let t = st.targets.as_ref().expect("made by cast");
    let p = st
        .progs
        .get(&key)
        .ok_or_else(|| Error::other("glsl/compute_shade.comp: not built before the frame"))?;
    unsafe { gl.memory_barrier(glow::SHADER_IMAGE_ACCESS_BARRIER_BIT) };
    p.use_(gl);
    set_camera(gl, p, cam)?;
    p.bind(gl, U_NORMALS, normals.tex)?;
    p.set(gl, U_TEX_WIDTH, Value::I32(tex_width as i32))?;
    p.set(gl, U_ORIGIN, Value::IVec2(origin))?;
    p.set(gl, U_EXTENT, Value::IVec2(extent))?;
    unsafe {
        gl.bind_image_texture(
            IMG_RESULT,
            Some(t.result),
            0,
            false,
            0,
            glow::READ_ONLY,
            glow::RGBA32F,
        );
        gl.bind_image_texture(
            IMG_SHADE,
            Some(t.shade),
            0,
            false,
            0,
            glow::WRITE_ONLY,
            glow::RGBA8,
        );
        dispatch(gl, extent, (CAST_GROUP, CAST_GROUP));
    }
    Ok(())
}

/// The result records of the last cast (GL rows, bottom-up, four floats a pixel).
///
/// # Safety
/// After [`cast`] on this context, with an image of `w` x `h`.
pub unsafe fn read_result(gl: &glow::Context, st: &Compute) -> Result<Vec<f32>> {
    let t = st
        .targets
        .as_ref()
        .ok_or_else(|| Error::other("the compute pipeline has cast nothing to read back"))?;
    let attachment = glow::COLOR_ATTACHMENT0;
    let v = unsafe { read_f32(gl, t.result_fbo, attachment, t.width, t.height, 4) };
    gl_check(gl, "reading back the compute result")?;
    Ok(v)
}

/// The frame from the result and shade images (black without shading), and the pixels
/// (rows from the top, ascending) of the rays left unfinished.
///
/// # Safety
/// After [`cast`]'s dispatches, on its images.
unsafe fn read_frame(
    gl: &glow::Context,
    t: &ComputeTargets,
    shaded: bool,
    coding: IndexCoding,
) -> Result<(Frame, Vec<u32>)> {
    let (w, h) = (t.width, t.height);
    let attachment = glow::COLOR_ATTACHMENT0;
    let result = unsafe { read_f32(gl, t.result_fbo, attachment, w, h, 4) };
    let shade = match shaded {
        true => unsafe { read_rgba8(gl, t.shade_fbo, attachment, w, h) },
        false => [0u8, 0, 0, 255].repeat(w as usize * h as usize),
    };
    gl_check(gl, "reading back the compute frame")?;
    let active = |k: &u32| {
        let (x, j) = (k % w, k / w);
        result[((h - 1 - j) * w + x) as usize * 4 + HIT_DONE] == HIT_ACTIVE
    };
    let unfinished = (0..w * h).filter(active).collect();
    let frame = assemble((w, h), &result, &shade, None, coding);
    Ok((frame, unfinished))
}
