//! Every program of the GPU unit and its uniforms ([`ProgramSpec`]s, looked up when a
//! program is linked; the samplers get their texture units from their place in the list),
//! the traversal passes of each structure ([`TracePass`]), every layout constant as GLSL
//! (`all_defines`), and the cache of compiled program variants ([`Programs`]).

use super::context::GlInfo;
use super::gl::{gl_check, quad};
use super::layout::texels::{IndexCoding, RAY_D, RAY_INV, RAY_O, U_TRI};
use super::layout::{bvh, grid, kd, naive};
use super::program::{Program, ProgramSpec, Uniform, Value};
use super::readback::read_f32;
use super::record::watertight_defines;
use super::targets::{new_fbo, new_target, R32F};
use super::texture::GlTexture;
use super::FloatPrecision;
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use glow::HasContext;
use std::collections::HashMap;

/// The GLSL constants of the programs' uniform arrays.
pub fn glsl_defines() -> String {
    format!("#define BASIS64 {BASIS64}\n")
}

/// Every layout constant of the crate, as GLSL `#define`s.
pub fn all_defines() -> String {
    [
        super::layout::texels::glsl_defines(),
        super::record::glsl_defines(),
        glsl_defines(),
        raster_defines(),
        naive::glsl_defines(),
        grid::glsl_defines(),
        kd::glsl_defines(),
        bvh::glsl_defines(),
        super::layout::kd_shortstack::glsl_defines(),
    ]
    .concat()
}

/// The camera of the ray generation pass (glsl/raygen.frag) and the raster baseline's eye.
pub const U_EYE: Uniform = Uniform::value("u_eye");
pub(crate) const U_SIZE: Uniform = Uniform::value("u_size");
/// The float64 basis, declared only where the GPU has float64 (`HAVE_FP64`).
pub(crate) const U_BASIS64: Uniform = Uniform::value("u_basis64").optional();
/// The float32 basis (right, up2, forward) and tan(fov / 2): read only without
/// `HAVE_FP64` (the float64 path reads `u_basis64`).
pub(crate) const U_BASIS32: [Uniform; 3] = [
    Uniform::value("u_right").optional(),
    Uniform::value("u_up2").optional(),
    Uniform::value("u_forward").optional(),
];
pub(crate) const U_TAN_HALF: Uniform = Uniform::value("u_tan_half").optional();
/// Values of the basis: right, up2 and forward xyz, then tan(fov / 2) (the length of
/// `u_basis64` in glsl/raygen.frag).
pub const BASIS64: usize = 10;

/// Float64 `x` as the (low, high) 32-bit words `packDouble2x32` takes (the order
/// `glsl/camera.glsl` unpacks).
fn f64_words(x: f64) -> [u32; 2] {
    let b = x.to_bits();
    [b as u32, (b >> 32) as u32]
}

/// The camera's image size and basis on the current program `p`, which includes
/// `glsl/camera.glsl` (the ray generation pass, the compute cast and its shading).
pub(crate) fn set_camera(
    gl: &glow::Context,
    p: &Program,
    cam: &crate::base::camera::RayGen,
) -> Result<()> {
    let mut basis = Vec::with_capacity(2 * BASIS64);
    for v in [cam.right, cam.up2, cam.forward] {
        for c in v.to_array() {
            basis.extend_from_slice(&f64_words(c));
        }
    }
    basis.extend_from_slice(&f64_words(cam.tan_half));
    debug_assert_eq!(basis.len(), 2 * BASIS64);
    let size = [cam.width as i32, cam.height as i32];
    p.set(gl, U_SIZE, Value::IVec2(size))?;
    p.set(gl, U_BASIS64, Value::UVec2s(&basis))?;
    let basis32 = [cam.right, cam.up2, cam.forward].map(|v| v.as_vec3().to_array());
    for (u, v) in U_BASIS32.iter().zip(basis32) {
        p.set(gl, *u, Value::Vec3(v))?;
    }
    p.set(gl, U_TAN_HALF, Value::F32(cam.tan_half as f32))
}

/// The ray textures, indexed by `RAY_O`, `RAY_D`, `RAY_INV` (glsl/common.glsl).
pub(crate) const U_RAYS: [Uniform; 3] = [
    Uniform::sampler("u_ray_o"),
    Uniform::sampler("u_ray_d"),
    Uniform::sampler("u_ray_inv"),
];
pub(crate) const U_HIT_IN: Uniform = Uniform::sampler("u_hit_in");
/// The state textures read back, by state (1, or 2 for the grid and the short stack).
pub(crate) const U_STATE_IN: [Uniform; 2] = [
    Uniform::sampler("u_state0_in"),
    Uniform::sampler("u_state1_in"),
];
pub(crate) const U_FIRST: Uniform = Uniform::value("u_first");
pub(crate) const U_ITERS: Uniform = Uniform::value("u_iters");
/// Equation 3-1's width (glsl/texfetch.glsl): unused where the width is a power of two
/// (`TEX_SHIFT`: a mask and a shift instead).
pub(crate) const U_TEX_WIDTH: Uniform = Uniform::value("u_tex_width").optional();
/// The result record (the mark and shading passes) and the normals (shading).
pub(crate) const U_RESULT: Uniform = Uniform::sampler("u_result");
pub(crate) const U_NORMALS: Uniform = Uniform::sampler("u_normals");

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
    /// The include holding the traversal loop both pipelines run (`glsl/traverse_*.glsl`).
    pub traverse: &'static str,
    /// The compute pipeline's cast over the same data (`glsl/compute_*.comp`).
    pub cast: &'static str,
}

impl TracePass {
    /// The pass of `frag` over the screen-aligned quad, its loop in `traverse` and its
    /// compute counterpart `cast`, reading `uniforms` and writing `states` state textures.
    const fn new(
        [frag, traverse, cast]: [&'static str; 3],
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
            traverse,
            cast,
        }
    }
}

pub const TRACE_NAIVE: TracePass = TracePass::new(
    [
        "trace_naive.frag",
        "traverse_naive.glsl",
        "compute_naive.comp",
    ],
    &[TRACE_INPUTS, TRI_TEXTURES, naive::UNIFORMS],
    1,
);
pub const TRACE_GRID: TracePass = TracePass::new(
    ["trace_grid.frag", "traverse_grid.glsl", "compute_grid.comp"],
    &[TRACE_INPUTS, SECOND_STATE, grid::UNIFORMS, TRI_TEXTURES],
    2,
);
pub const TRACE_KD: TracePass = TracePass::new(
    ["trace_kd.frag", "traverse_kd.glsl", "compute_kd.comp"],
    &[TRACE_INPUTS, kd::UNIFORMS, TRI_TEXTURES],
    1,
);
/// The Kd-tree's node texels under the short stack (src/gpu/layout/kd_shortstack.rs).
pub const TRACE_KD_SHORTSTACK: TracePass = TracePass::new(
    [
        "trace_kd_shortstack.frag",
        "traverse_kd_shortstack.glsl",
        "compute_kd_shortstack.comp",
    ],
    &[TRACE_INPUTS, SECOND_STATE, kd::UNIFORMS, TRI_TEXTURES],
    2,
);
pub const TRACE_BVH: TracePass = TracePass::new(
    ["trace_bvh.frag", "traverse_bvh.glsl", "compute_bvh.comp"],
    &[TRACE_INPUTS, bvh::UNIFORMS],
    1,
);
/// The octant-threaded layout of the nearer-child-first walk, with the escape layout's
/// uniforms (src/gpu/layout/bvh_ordered.rs).
pub const TRACE_BVH_ORDERED: TracePass = TracePass::new(
    [
        "trace_bvh_ordered.frag",
        "traverse_bvh_ordered.glsl",
        "compute_bvh_ordered.comp",
    ],
    &[TRACE_INPUTS, bvh::UNIFORMS],
    1,
);

pub(crate) const RAYGEN: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "raygen.frag",
    uniforms: &[&[U_EYE, U_SIZE, U_BASIS64, U_TAN_HALF], &U_BASIS32],
};
pub(crate) const MARK: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "mark.frag",
    uniforms: &[&[U_RESULT]],
};
pub(crate) const FILL: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "fill.frag",
    uniforms: &[],
};
pub(crate) const SHADE: ProgramSpec = ProgramSpec {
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
    &RASTER,
    &RASTER_COUNT,
    &RASTER_COUNT_BITS,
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

// ---------------------------------------------------------------------------------------
// The raster baseline's programs (src/gpu/raster.rs draws them).

/// The vertex attributes (`layout(location = ...)` in glsl/raster.vert), in `STRIDE`'s
/// order.
pub const ATTR_POS: u32 = 0;
pub const ATTR_PRIM: u32 = 1;
pub const ATTR_NORMAL: u32 = 2;

pub(crate) const U_MVP: Uniform = Uniform::value("u_mvp");

pub const RASTER: ProgramSpec = ProgramSpec {
    vert: "raster.vert",
    frag: "raster.frag",
    uniforms: &[&[U_MVP, U_EYE]],
};
pub const RASTER_COUNT: ProgramSpec = ProgramSpec {
    vert: "raster.vert",
    frag: "raster_count.frag",
    uniforms: &[&[U_MVP]],
};
/// The stencil value's bits into the RGBA8 count (without float blending).
pub const RASTER_COUNT_BITS: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "raster_count_bits.frag",
    uniforms: &[],
};

/// The GLSL constants of the raster baseline's vertex attributes.
pub fn raster_defines() -> String {
    format!("#define ATTR_POS {ATTR_POS}\n#define ATTR_PRIM {ATTR_PRIM}\n#define ATTR_NORMAL {ATTR_NORMAL}\n")
}

// ---------------------------------------------------------------------------------------
// The program cache.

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
    pub(crate) fn use_(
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
