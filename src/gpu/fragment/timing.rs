//! Where a frame's GPU time goes ([`PassTimes`]): a `GL_TIMESTAMP` counter
//! (`glQueryCounter`) issued at the start of the passes and after each pass, read only at
//! the end of the frame, after the frame's `glFinish`, so that no pass waits on a timer.
//! The time between two counters is the pass's that the later one follows, summed by
//! [`PassKind`]; the kinds' sum is the span from the first counter to the last, which the
//! frame's own timer (`context::FrameClock`, issued just outside these) brackets. State
//! changes and clears between two passes fall to the later one (the stencil clear before
//! the first traversal pass to [`PassKind::Trace`]); the stencil renumbering passes count
//! as [`PassKind::Mark`].
//!
//! Only where the context's frame timer is [`TimerKind::Timestamp`]: a `GL_TIME_ELAPSED`
//! query cannot nest inside the frame's own, so elsewhere there are no pass times (None).

use super::super::context::{query_u64, GlInfo, TimerKind};
use super::super::{PassKind, PassTimes};
use glow::HasContext;

/// The counters of one frame, in the order issued, each with the kind of the pass it ends
/// (the first, the start, with none).
pub(super) struct PassTimer {
    stamps: Vec<(Option<PassKind>, glow::Query)>,
    /// A query could not be created: no pass times this frame.
    failed: bool,
}

impl PassTimer {
    /// The timer of a frame on `info`'s context, its start counter issued (None without
    /// timestamps).
    pub(super) fn start(gl: &glow::Context, info: &GlInfo) -> Option<PassTimer> {
        if !info.timer_query || info.timer != TimerKind::Timestamp {
            return None;
        }
        let mut t = PassTimer {
            stamps: Vec::new(),
            failed: false,
        };
        t.stamp(gl, None);
        Some(t)
    }

    /// A counter after a pass of `kind` (the start where `kind` is None).
    pub(super) fn stamp(&mut self, gl: &glow::Context, kind: Option<PassKind>) {
        // SAFETY: a query object of the current context, issued at once.
        match unsafe { gl.create_query() } {
            Ok(q) => {
                unsafe { gl.query_counter(q, glow::TIMESTAMP) };
                self.stamps.push((kind, q));
            }
            Err(_) => self.failed = true,
        }
    }

    /// The times by kind, once the frame has finished (after its `glFinish`); the queries
    /// deleted. None where a query failed or the counters went backwards.
    pub(super) fn read(self, gl: &glow::Context) -> Option<PassTimes> {
        // SAFETY: every counter has been issued, and the frame has finished.
        let ns: Vec<u64> = self
            .stamps
            .iter()
            .map(|&(_, q)| unsafe { query_u64(gl, q) })
            .collect();
        for &(_, q) in &self.stamps {
            // SAFETY: a query of this context, read above.
            unsafe { gl.delete_query(q) };
        }
        if self.failed {
            return None;
        }
        let mut times = PassTimes::default();
        for (k, w) in ns.windows(2).enumerate() {
            let kind = self.stamps[k + 1].0?;
            times.add(kind, w[1].checked_sub(w[0])? as f64 * 1e-6);
        }
        Some(times)
    }
}
