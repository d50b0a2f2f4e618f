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
//!
//! The hit record's channels are those of [`super::record`]; the programs and uniforms
//! those of [`super::programs`]; the targets those of [`super::targets`]. This module holds
//! the frame ([`cast`]); `ring` the occlusion queries' bookkeeping and the pass time
//! limit and the tiles; `pipeline` the passes themselves; `timing` the GPU time of each
//! pass kind ([`super::PassTimes`]).

mod pipeline;
mod ring;
mod timing;

use super::context::{FrameClock, GlInfo};
use super::gl::gl_check;
use super::layout::texels::IndexCoding;
use super::programs::{Programs, TraceData, FILL, MARK, RAYGEN, SHADE};
use super::readback::{assemble, read_f32, read_rgba8, timed_read_back};
use super::record::{miss_record, watertight_available, HIT_ACTIVE, HIT_DONE, OUT_RESULT};
use super::targets::Targets;
use super::texture::GlTexture;
use super::{GpuFrame, GpuOptions};
use crate::base::camera::RayGen;
use crate::base::error::Result;
use crate::base::intersect::Intersect;
use crate::base::output::Frame;
use glow::HasContext;
use pipeline::Pipeline;
use ring::{Passes, Tile};
use timing::PassTimer;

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
    let mut p = Pipeline {
        gl,
        info,
        progs,
        t,
        timer: None,
    };
    // SAFETY: all objects belong to this context; the programs were built above.
    unsafe {
        let clock = FrameClock::start(gl, info);
        p.timer = PassTimer::start(gl, info);
        let visible = begin(gl, w, h, opts.scissor, c.rect);
        // Pass 1: ray generation (none for given rays: `GpuSession::trace_rays` has written
        // the ray textures).
        if let Some(cam) = c.cam {
            p.raygen(cam)?;
        }
        let tiles = ring::split(area(w, h, opts.scissor, c.rect), opts.tiles);
        let run = p.traverse(c, opts, &tiles, visible);
        if tiles.len() > 1 {
            begin(gl, w, h, opts.scissor, c.rect);
        }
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
        // Read after the frame's glFinish: no pass waited on its counter.
        let pass_times = p.timer.take().and_then(|tm| tm.read(gl));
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
            pass_times: pass_times.filter(|_| gpu_ms.is_some()),
        })
    }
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
        watertight_available(c.data.pass.traverse)?;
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

/// What the tiles split (GL pixels): the scene's screen rectangle under `scissor` (none
/// when it is off screen), else the image.
fn area(w: u32, h: u32, scissor: bool, rect: Option<(u32, u32, u32, u32)>) -> Tile {
    match (scissor, rect) {
        (true, Some((i0, j0, i1, j1))) => Tile {
            x: i0 as i32,
            y: (h - j1) as i32,
            w: (i1 - i0) as i32,
            h: (j1 - j0) as i32,
        },
        (true, None) => Tile {
            x: 0,
            y: 0,
            w: 0,
            h: 0,
        },
        (false, _) => Tile {
            x: 0,
            y: 0,
            w: w as i32,
            h: h as i32,
        },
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
