//! Small OpenGL helpers every pass uses: the screen-aligned quad and the error check.

use crate::base::error::{Error, Result};
use glow::HasContext;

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
