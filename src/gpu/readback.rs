//! Reading a frame back: colour attachments into host memory, the result record and shade
//! image into a [`Frame`], and the wall clock around it (with the test-only delay).

use super::layout::texels::{as_bytes_mut, IndexCoding};
use super::record::{HIT_COST, HIT_PRIM, HIT_T};
use crate::base::error::{Error, Result};
use crate::base::geom::MISS;
use crate::base::output::Frame;
use glow::HasContext;

/// Read colour attachment `attachment` of `fbo` into `out` as `format` and `ty`, rows
/// bottom-up as GL stores them, rows packed to `align` bytes.
///
/// # Safety
/// `fbo` must be complete with such an attachment of `w` x `h`, and `out` its size.
pub(crate) unsafe fn read_pixels(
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
