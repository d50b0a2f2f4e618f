//! The bookkeeping of the traversal loop: the mark passes' occlusion queries, the counts
//! read from them, and the pass time limit.

use super::super::context::GlInfo;
use crate::base::error::{Error, Result};
use glow::HasContext;

/// The occlusion queries of one frame's mark passes: `lag + 1` of them, used in turn.
pub(super) struct Queries {
    q: Vec<glow::Query>,
}

impl Queries {
    pub(super) fn new(gl: &glow::Context, lag: u32) -> Result<Queries> {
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
    /// The query of mark pass number `pass`.
    pub(super) fn get(&self, pass: u32) -> glow::Query {
        self.q[pass as usize % self.q.len()]
    }
    pub(super) fn delete(self, gl: &glow::Context) {
        for q in self.q {
            // SAFETY: a query of this context, no longer used.
            unsafe { gl.delete_query(q) };
        }
    }
}

/// The bookkeeping of [`Pipeline::traverse`]: passes issued, counts read, and the rays
/// still active by the latest count read.
pub(super) struct Ring {
    pub(super) issued: u32,
    pub(super) read: u32,
    active: u64,
    /// The passes up to and including the first whose count read 0 (the thesis' pass
    /// count), once that count is read.
    needed: Option<u32>,
}

/// What a frame's traversal passes did.
#[derive(Debug, PartialEq, Eq)]
pub(super) struct Passes {
    /// Passes until no ray was active, or all that ran when rays stayed active: the thesis'
    /// loop's count, whatever the lag.
    pub(super) needed: u32,
    /// Passes issued after that, which ran no fragment (only with a lag).
    pub(super) idle: u32,
    /// Rays still active after the last needed pass.
    pub(super) active: u64,
}

impl Ring {
    pub(super) fn new(active: u64) -> Ring {
        Ring {
            issued: 0,
            read: 0,
            active,
            needed: (active == 0).then_some(0),
        }
    }
    /// Whether no count has read 0 yet and a count is still to be read or a pass to be
    /// issued. (Once one reads 0, the later passes are idle: their counts are not read.)
    pub(super) fn go_on(&self, max_passes: u32) -> bool {
        self.needed.is_none() && (self.read < self.issued || self.issued < max_passes)
    }
    /// Whether a pass may still find an active ray: none has read 0 yet, and passes remain.
    pub(super) fn may_need_more(&self, max_passes: u32) -> bool {
        self.needed.is_none() && self.issued < max_passes
    }
    /// Whether another pass goes in now: it may be needed and fewer than `lag + 1` counts
    /// are unread.
    pub(super) fn may_issue(&self, max_passes: u32, lag: u32) -> bool {
        self.may_need_more(max_passes) && self.issued - self.read <= lag
    }
    /// The count of the oldest unread mark pass.
    pub(super) fn read(&mut self, count: u64) {
        self.read += 1;
        if self.needed.is_none() {
            self.active = count;
            if count == 0 {
                self.needed = Some(self.read);
            }
        }
    }
    pub(super) fn passes(&self) -> Passes {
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
pub(super) fn occlusion_target(info: &GlInfo) -> u32 {
    match info.sample_counts {
        true => glow::SAMPLES_PASSED,
        false => glow::ANY_SAMPLES_PASSED,
    }
}

/// The pass time limit of one frame ([`crate::gpu::PassLimit`]): the time from one
/// occlusion count read to the next, and the iterations for the passes issued after it.
pub(super) struct PassClock {
    limit_ms: Option<f64>,
    /// Passes may be split (resume is on: a split pass is finished by the next).
    resume: bool,
    last: std::time::Instant,
    /// Times the iterations were halved.
    pub(super) splits: u32,
    warned: bool,
}

impl PassClock {
    pub(super) fn new(limit_ms: Option<f64>, resume: bool) -> PassClock {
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
    pub(super) fn next_iters(&mut self, iters: i32) -> i32 {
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

/// A tile of the frame's quad (`GpuOptions::tiles`): a scissor rectangle in GL pixels
/// (`x`, `y` from the bottom-left, `w`, `h`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Tile {
    pub(super) x: i32,
    pub(super) y: i32,
    pub(super) w: i32,
    pub(super) h: i32,
}

impl Tile {
    pub(super) fn pixels(&self) -> u64 {
        self.w as u64 * self.h as u64
    }
}

/// `area` cut into `n` x `n` tiles (Purcell et al.'s smaller quads, thesis section 7.1):
/// columns and rows of as equal widths as integers allow (the first `w mod n` one pixel
/// wider), left to right, bottom to top; the empty ones (`n` beyond the area's width or
/// height) left out. The tiles cover `area` exactly, without overlap.
pub(super) fn split(area: Tile, n: u32) -> Vec<Tile> {
    let cuts = |start: i32, len: i32| -> Vec<(i32, i32)> {
        let n = n as i32;
        (0..n)
            .map(|k| {
                let a = start + k * (len / n) + k.min(len % n);
                let b = a + len / n + i32::from(k < len % n);
                (a, b - a)
            })
            .filter(|&(_, l)| l > 0)
            .collect()
    };
    let (cols, rows) = (cuts(area.x, area.w), cuts(area.y, area.h));
    rows.iter()
        .flat_map(|&(y, h)| cols.iter().map(move |&(x, w)| Tile { x, y, w, h }))
        .collect()
}

/// One tile's traversal loop: its rays' count, its occlusion queries, its stencil value.
pub(super) struct TileRun {
    pub(super) tile: Tile,
    pub(super) ring: Ring,
    pub(super) queries: Queries,
    /// The stencil value of the tile's active rays (see the module comment of
    /// `fragment`).
    pub(super) cur: i32,
}

impl TileRun {
    /// The runs of `tiles`, each with `lag + 1` queries and every ray active (none where
    /// `visible` is false).
    pub(super) fn new(
        gl: &glow::Context,
        tiles: &[Tile],
        lag: u32,
        visible: bool,
    ) -> Result<Vec<TileRun>> {
        let mut runs = Vec::with_capacity(tiles.len());
        for &tile in tiles {
            match Queries::new(gl, lag) {
                Ok(queries) => runs.push(TileRun {
                    tile,
                    ring: Ring::new(if visible { tile.pixels() } else { 0 }),
                    queries,
                    cur: 0,
                }),
                Err(e) => {
                    TileRun::delete(gl, runs);
                    return Err(e);
                }
            }
        }
        Ok(runs)
    }

    pub(super) fn delete(gl: &glow::Context, runs: Vec<TileRun>) {
        for r in runs {
            r.queries.delete(gl);
        }
    }

    /// What the tiles' passes did, as one frame's: the passes of the tile that needed the
    /// most (so one tile gives the thesis' count), the idle passes and the rays still
    /// active summed over the tiles.
    pub(super) fn passes(runs: &[TileRun]) -> Passes {
        let each: Vec<Passes> = runs.iter().map(|r| r.ring.passes()).collect();
        Passes {
            needed: each.iter().map(|p| p.needed).max().unwrap_or(0),
            idle: each.iter().map(|p| p.idle).sum(),
            active: each.iter().map(|p| p.active).sum(),
        }
    }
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

    #[test]
    fn tiles_cover_the_area_once() {
        use super::{split, Tile};
        for (w, h) in [(128, 128), (7, 5), (1, 1), (100, 3), (513, 512)] {
            for n in [1, 2, 3, 7, 8, 64] {
                let area = Tile { x: 3, y: 9, w, h };
                let tiles = split(area, n);
                let mut hit = vec![0u8; (w * h) as usize];
                for t in &tiles {
                    assert!(t.w > 0 && t.h > 0);
                    for y in t.y..t.y + t.h {
                        for x in t.x..t.x + t.w {
                            hit[((y - 9) * w + (x - 3)) as usize] += 1;
                        }
                    }
                }
                assert!(hit.iter().all(|&c| c == 1), "{w}x{h} in {n}");
                let per_side = |len: i32| (n as i32).min(len) as usize;
                assert_eq!(tiles.len(), per_side(w) * per_side(h), "{w}x{h} in {n}");
            }
        }
        let one = Tile {
            x: 0,
            y: 0,
            w: 10,
            h: 4,
        };
        assert_eq!(split(one, 1), vec![one]);
    }
}
