//! Running the bit-exactness probe of [`super::probe`] on a context: its cases in an
//! RGBA32UI texture, `glsl/probe_exact.frag` over one quad, the GPU's bits read back and
//! compared with the CPU's.

use super::probe::{cases, Case, Check, Exactness, Op, CASES};
use crate::base::error::{Error, Result};
use crate::gpu::context::GlInfo;
use crate::gpu::program::{Program, ProgramSpec, Uniform};
use crate::gpu::texture::{new_texture, TexFormat};
use glow::HasContext;

const U_CASES: Uniform = Uniform::sampler("u_cases");

const PROBE_EXACT: ProgramSpec = ProgramSpec {
    vert: "quad.vert",
    frag: "probe_exact.frag",
    uniforms: &[&[U_CASES]],
};

/// The operations a context checks: float64's only where it has float64.
fn ops_for(info: &GlInfo) -> Vec<Op> {
    Op::ALL
        .into_iter()
        .filter(|o| info.fp64 || !o.fp64())
        .collect()
}

/// The probe's `#define`s: each check's row, and `PROBE_FP64` where the context has float64
/// (whether or not the ray generation uses it).
fn defines(info: &GlInfo) -> String {
    let mut s = format!("#define PROBE_CASES {CASES}\n");
    for op in Op::ALL {
        s.push_str(&format!("#define {} {}\n", op.define(), op.row()));
    }
    if info.fp64 {
        s.push_str("#define PROBE_FP64 1\n");
    }
    s
}

const RGBA32UI: TexFormat = TexFormat {
    internal: glow::RGBA32UI,
    format: glow::RGBA_INTEGER,
    ty: glow::UNSIGNED_INT,
};

/// Run the probe on the current context (`vao`: an empty vertex array for the quad).
pub fn run(gl: &glow::Context, info: &GlInfo, vao: glow::VertexArray) -> Exactness {
    match measure(gl, info, vao) {
        Ok(checks) => Exactness::Measured {
            checks,
            float64: info.fp64,
        },
        Err(e) => Exactness::Failed(e.to_string()),
    }
}

fn measure(gl: &glow::Context, info: &GlInfo, vao: glow::VertexArray) -> Result<Vec<Check>> {
    let ops = ops_for(info);
    let cases: Vec<Vec<Case>> = ops.iter().map(|&o| cases(o)).collect();
    let (w, h) = (CASES as u32, ops.len() as u32);
    // Row r of the input texture is the check Op::ALL[r]; `ops` is a prefix of Op::ALL.
    let input: Vec<u8> = cases
        .iter()
        .flatten()
        .flat_map(|c| c.input)
        .flat_map(u32::to_ne_bytes)
        .collect();
    let prog = Program::build(gl, info, &defines(info), &PROBE_EXACT, None)?;
    // SAFETY: objects of the current context, deleted before returning.
    let out = unsafe {
        let out = draw(gl, &prog, vao, (w, h), &input);
        prog.delete(gl);
        out?
    };
    Ok(ops
        .iter()
        .zip(&cases)
        .enumerate()
        .map(|(r, (&op, cs))| {
            let got = |k: usize| {
                let at = (r * CASES + k) * 4;
                [out[at], out[at + 1], out[at + 2], out[at + 3]]
            };
            let wrong: Vec<usize> = (0..cs.len()).filter(|&k| !cs[k].matches(&got(k))).collect();
            Check {
                op,
                cases: cs.len(),
                wrong: wrong.len(),
                example: wrong.first().map(|&k| {
                    let c = &cs[k];
                    format!(
                        "{} gave {}, the CPU {}",
                        c.operands(),
                        c.result(&got(k)),
                        c.result(&c.want[0])
                    )
                }),
            }
        })
        .collect())
}

/// Draw the probe over a `w` x `h` RGBA32UI target reading the input texels `input`, and
/// read the target back (rows bottom-up, as the input's).
///
/// # Safety
/// `prog` and `vao` are objects of the current context.
unsafe fn draw(
    gl: &glow::Context,
    prog: &Program,
    vao: glow::VertexArray,
    (w, h): (u32, u32),
    input: &[u8],
) -> Result<Vec<u32>> {
    unsafe {
        let tex = new_texture(gl, w, h, RGBA32UI, Some(input))
            .map_err(|e| Error::other(format!("the probe's input texture: {e}")))?;
        let target = new_texture(gl, w, h, RGBA32UI, None)
            .map_err(|e| Error::other(format!("the probe's render target: {e}")))?;
        let fbo = super::targets::new_fbo(gl, &[target], None, "bit-exactness probe");
        let out = fbo.map(|fbo| {
            prog.use_(gl);
            let bound = prog.bind(gl, U_CASES, tex);
            gl.bind_framebuffer(glow::FRAMEBUFFER, Some(fbo));
            gl.viewport(0, 0, w as i32, h as i32);
            gl.disable(glow::STENCIL_TEST);
            gl.disable(glow::SCISSOR_TEST);
            gl.disable(glow::BLEND);
            super::gl::quad(gl, vao);
            let mut bytes = vec![0u8; w as usize * h as usize * 16];
            let how = (glow::RGBA_INTEGER, glow::UNSIGNED_INT, 4);
            super::readback::read_pixels(
                gl,
                (fbo, glow::COLOR_ATTACHMENT0),
                (w, h),
                how,
                &mut bytes,
            );
            gl.bind_framebuffer(glow::FRAMEBUFFER, None);
            gl.delete_framebuffer(fbo);
            bound.map(|()| {
                bytes
                    .chunks_exact(4)
                    .map(|b| u32::from_ne_bytes([b[0], b[1], b[2], b[3]]))
                    .collect::<Vec<u32>>()
            })
        });
        gl.delete_texture(tex);
        gl.delete_texture(target);
        super::gl::gl_check(gl, "the bit-exactness probe")?;
        out?
    }
}
