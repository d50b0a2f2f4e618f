//! The passes of one frame: ray generation, traversal, mark, renumbering and shading.

use super::super::context::GlInfo;
use super::super::gl::quad;
use super::super::layout::texels::RAY_D;
use super::super::program::{Program, ProgramSpec, Value};
use super::super::programs::{
    set_camera, Programs, FILL, MARK, RAYGEN, SHADE, U_EYE, U_FIRST, U_HIT_IN, U_ITERS, U_NORMALS,
    U_RAYS, U_RESULT, U_STATE_IN, U_TEX_WIDTH,
};
use super::super::record::OUT_STATE0;
use super::super::targets::{color_attachments, Targets};
use super::super::texture::GlTexture;
use super::super::{GpuOptions, PassKind};
use super::ring::{occlusion_target, PassClock, Passes, Tile, TileRun};
use super::timing::PassTimer;
use super::Cast;
use crate::base::camera::RayGen;
use crate::base::error::Result;
use glow::HasContext;

/// The 8-bit stencil value at which active rays are renumbered before it wraps.
const STENCIL_WRAP: i32 = 255;

/// The GL objects one frame's passes draw with.
pub(super) struct Pipeline<'a> {
    pub(super) gl: &'a glow::Context,
    pub(super) info: &'a GlInfo,
    pub(super) progs: &'a mut Programs,
    pub(super) t: &'a Targets,
    /// The counters between passes (`timing`), where the context has timestamps.
    pub(super) timer: Option<PassTimer>,
}

impl Pipeline<'_> {
    /// The program `spec`, current.
    fn use_(&mut self, spec: &'static ProgramSpec) -> Result<&Program> {
        self.progs.use_(self.gl, self.info, spec)
    }

    /// A timer counter after a pass of `kind` (nothing without a timer).
    fn stamp(&mut self, kind: PassKind) {
        if let Some(t) = &mut self.timer {
            t.stamp(self.gl, Some(kind));
        }
    }

    /// The ray generation pass: the ray textures from the camera `cam`.
    ///
    /// # Safety
    /// Called inside [`cast`] with its GL state.
    pub(super) unsafe fn raygen(&mut self, cam: &RayGen) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        unsafe { gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.ray_fbo)) };
        let p = self.use_(&RAYGEN)?;
        p.set(gl, U_EYE, Value::Vec3(cam.eye.to_array()))?;
        set_camera(gl, p, cam)?;
        unsafe { quad(gl, vao) };
        self.stamp(PassKind::RayGen);
        Ok(())
    }

    /// Traversal passes and their mark passes while rays stay active and passes are
    /// allowed, over each of `tiles` (every ray of a tile active at first where `visible`).
    /// Each mark pass's count is read `opts.query_lag` passes after it was issued (0: before
    /// the tile's next pass, the thesis' loop), so that many passes stay queued; a pass
    /// issued after every ray of its tile finished runs no fragment (the stencil masks them
    /// all) and is counted idle.
    ///
    /// With more than one tile (`tiled`: each tile's draws scissored to it), the tiles are
    /// **interleaved**: each round issues the passes of every tile still going, then reads
    /// one count of each, so that the GPU always has every tile's next pass queued before
    /// the CPU waits on a count, and a tile whose rays have finished drops out of the
    /// rounds while the others go on. (Running each tile to completion in turn would wait
    /// on every count of every tile with nothing else queued: with `--query-lag 0` the
    /// GPU would idle between all of a frame's passes, not only between rounds.)
    ///
    /// # Safety
    /// Called inside [`super::cast`] with its GL state.
    pub(super) unsafe fn traverse(
        &mut self,
        c: &Cast<'_>,
        opts: &GpuOptions,
        tiles: &[Tile],
        visible: bool,
    ) -> Result<(Passes, u32)> {
        let gl = self.gl;
        // Stencil: every ray active at value 0.
        unsafe {
            gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(self.t.mark_fbo));
            gl.stencil_mask(0xFF);
            gl.clear_stencil(0);
            gl.clear(glow::STENCIL_BUFFER_BIT);
            gl.enable(glow::STENCIL_TEST);
            if tiles.len() > 1 {
                // Each tile's draws are scissored to it (`cast` restores the frame's
                // scissor after).
                gl.enable(glow::SCISSOR_TEST);
            }
        }
        let mut runs = TileRun::new(gl, tiles, opts.query_lag, visible)?;
        let out = unsafe { self.rounds(c, opts, &mut runs, tiles.len() > 1) };
        let passes = TileRun::passes(&runs);
        TileRun::delete(gl, runs);
        unsafe { gl.disable(glow::STENCIL_TEST) };
        Ok((passes, out?))
    }

    /// The rounds of [`Pipeline::traverse`]: the passes' splits by the pass time limit.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`]; `runs`' queries of this context.
    unsafe fn rounds(
        &mut self,
        c: &Cast<'_>,
        opts: &GpuOptions,
        runs: &mut [TileRun],
        tiled: bool,
    ) -> Result<u32> {
        let gl = self.gl;
        let mut iters = opts.iters_per_pass.clamp(1, i32::MAX as u32) as i32;
        let mut limit = PassClock::new(opts.pass_limit.ms(self.info.software), opts.resume);
        let max_passes = if opts.resume {
            opts.max_passes.max(1)
        } else {
            1
        };
        let lag = opts.query_lag;
        while runs.iter().any(|r| r.ring.go_on(max_passes)) {
            for r in runs
                .iter_mut()
                .filter(|r| r.ring.may_issue(max_passes, lag))
            {
                if tiled {
                    let t = r.tile;
                    unsafe { gl.scissor(t.x, t.y, t.w, t.h) };
                }
                while r.ring.may_issue(max_passes, lag) {
                    unsafe { self.trace_pass(c, r.ring.issued, r.cur, iters)? };
                    unsafe { self.mark(r.cur, r.queries.get(r.ring.issued))? };
                    r.ring.issued += 1;
                    r.cur += 1;
                    // Without a count yet (lag), renumber whenever the value would wrap:
                    // with no ray active it changes nothing that is read.
                    if r.cur == STENCIL_WRAP && r.ring.may_need_more(max_passes) {
                        unsafe { self.renumber()? };
                        r.cur = 1;
                    }
                }
            }
            for r in runs.iter_mut().filter(|r| r.ring.go_on(max_passes)) {
                let q = r.queries.get(r.ring.read);
                r.ring
                    .read(unsafe { gl.get_query_parameter_u32(q, glow::QUERY_RESULT) } as u64);
            }
            iters = limit.next_iters(iters);
        }
        Ok(limit.splits)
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
        self.stamp(PassKind::Trace);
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
        self.stamp(PassKind::Mark);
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
        self.stamp(PassKind::Mark);
        Ok(())
    }

    /// The shading pass: the shade target from the result record and `normals`.
    ///
    /// # Safety
    /// As [`Pipeline::traverse`].
    pub(super) unsafe fn shade(&mut self, normals: &GlTexture, tex_width: u32) -> Result<()> {
        let (gl, t, vao) = (self.gl, self.t, self.progs.vao);
        unsafe { gl.bind_framebuffer(glow::DRAW_FRAMEBUFFER, Some(t.shade_fbo)) };
        let p = self.use_(&SHADE)?;
        p.bind(gl, U_RESULT, t.result)?;
        p.bind(gl, U_RAYS[RAY_D], t.rays[RAY_D])?;
        p.bind(gl, U_NORMALS, normals.tex)?;
        p.set(gl, U_TEX_WIDTH, Value::I32(tex_width as i32))?;
        unsafe { quad(gl, vao) };
        self.stamp(PassKind::Shade);
        Ok(())
    }
}
