//! Adaptive sampling (`render --adaptive B`, a `tradeoff` approximation): "skipping what a
//! scene doesn't need" inside the image. The frame is cut into blocks of `B` x `B` pixels
//! whose corners lie on a lattice of every `B`-th pixel (the last row and column of the
//! image added where `B` does not divide it), and only the lattice is cast first. A block
//! whose corner rays agree ([`Agree`]) is filled from them: every pixel takes the corners'
//! primitive, its own ray's distance to that triangle's plane and its own shade (or stays a
//! miss where all corners miss); any other block casts every pixel. A triangle or a gap
//! smaller than a block that no corner sees is lost; `tradeoff` measures how many pixels
//! that costs against the float64 reference.
//!
//! Each block owns the pixels from its top-left corner up to, not including, the next
//! block's (the last block of a row or column up to the image's edge), so the pixels on a
//! shared edge are decided once. The cost map counts the rays cast: 0 on a filled pixel.

use super::CpuFrame;
use crate::accel::{Accel, Counters};
use crate::base::camera::{RayGen, RayTable};
use crate::base::geom::{Hit, Triangle, MISS};
use crate::base::output::{Frame, Rows};
use crate::base::upscale::plane_distance;
use rayon::prelude::*;
use std::time::Instant;

/// When a block's corners agree (`--adaptive-agree`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum Agree {
    /// The four corners hit the same primitive, or all four miss.
    #[default]
    Corners,
    /// As `corners`, and the block's centre ray (cast for the purpose) too: a feature
    /// smaller than the block that no corner sees is found when it covers the centre.
    Centre,
}

impl Agree {
    pub fn name(self) -> &'static str {
        match self {
            Agree::Corners => "corners",
            Agree::Centre => "centre",
        }
    }
}

/// Block size and agreement rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Adaptive {
    /// Block side in pixels (at least 2).
    pub block: u32,
    pub agree: Agree,
}

/// The lattice along an axis of `n` pixels: every `b`-th pixel, then the last one; at least
/// two entries (a one-pixel axis repeats its pixel), so that there is at least one block.
fn lattice(n: u32, b: u32) -> Vec<u32> {
    let mut v: Vec<u32> = (0..n).step_by(b as usize).collect();
    if *v.last().expect("n >= 1") != n - 1 || v.len() == 1 {
        v.push(n - 1);
    }
    v
}

/// The block (index into the lattice's gaps) that owns pixel `x`.
fn block_of(x: u32, b: u32, blocks: usize) -> usize {
    ((x / b) as usize).min(blocks - 1)
}

/// What a block decided: fill from its top-left corner's hit (a miss where all corners
/// miss), or cast every pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Block {
    Fill(Option<Hit>),
    Cast,
}

/// One ray's answer and its work.
fn cast_one(accel: &dyn Accel, cam: &RayGen, (i, j): (u32, u32)) -> (Option<Hit>, Counters) {
    let mut c = Counters::default();
    let hit = accel.intersect(&cam.ray(i, j), &mut c);
    (hit, c)
}

fn sum(mut a: Counters, b: Counters) -> Counters {
    a.add(&b);
    a
}

/// The lattice of one frame and what it cast.
struct Lattice {
    xs: Vec<u32>,
    ys: Vec<u32>,
    /// Row by row, each lattice pixel's answer and work.
    hits: Vec<(Option<Hit>, Counters)>,
    block: u32,
}

impl Lattice {
    /// Cast the lattice of `cam` with blocks of `block` pixels.
    fn cast(accel: &dyn Accel, cam: &RayGen, block: u32) -> Lattice {
        let (xs, ys) = (lattice(cam.width, block), lattice(cam.height, block));
        let hits = ys
            .par_iter()
            .flat_map_iter(|&y| xs.iter().map(move |&x| cast_one(accel, cam, (x, y))))
            .collect();
        Lattice {
            xs,
            ys,
            hits,
            block,
        }
    }

    /// Blocks across and down.
    fn blocks(&self) -> (usize, usize) {
        (self.xs.len() - 1, self.ys.len() - 1)
    }

    fn prim(&self, ix: usize, iy: usize) -> u32 {
        self.hits[iy * self.xs.len() + ix]
            .0
            .map_or(MISS, |h| h.prim)
    }

    /// The lattice index of pixel `(x, y)`, if it is on the lattice.
    fn index(&self, x: u32, y: u32) -> Option<usize> {
        let at = |v: u32, line: &[u32]| match v % self.block == 0 {
            true => Some((v / self.block) as usize),
            false => (Some(&v) == line.last()).then(|| line.len() - 1),
        };
        Some(at(y, &self.ys)? * self.xs.len() + at(x, &self.xs)?)
    }

    /// Every block's decision under `agree` (row by row), and the work of the centre rays.
    fn decide(&self, accel: &dyn Accel, cam: &RayGen, agree: Agree) -> (Vec<Block>, Counters) {
        let (bx, by) = self.blocks();
        let decided: Vec<(Block, Counters)> = (0..bx * by)
            .into_par_iter()
            .map(|k| {
                let (ix, iy) = (k % bx, k / bx);
                let p = self.prim(ix, iy);
                let corners = [(ix + 1, iy), (ix, iy + 1), (ix + 1, iy + 1)];
                if corners.iter().any(|&(a, b)| self.prim(a, b) != p) {
                    return (Block::Cast, Counters::default());
                }
                let fill = Block::Fill(self.hits[iy * self.xs.len() + ix].0);
                if agree == Agree::Corners {
                    return (fill, Counters::default());
                }
                let c = (
                    (self.xs[ix] + self.xs[ix + 1]) / 2,
                    (self.ys[iy] + self.ys[iy + 1]) / 2,
                );
                let (h, work) = cast_one(accel, cam, c);
                match h.map_or(MISS, |h| h.prim) == p {
                    true => (fill, work),
                    false => (Block::Cast, work),
                }
            })
            .collect();
        let work = decided.iter().fold(Counters::default(), |a, d| sum(a, d.1));
        (decided.into_iter().map(|d| d.0).collect(), work)
    }
}

/// The frame of `cam` through `accel`, sampled adaptively with `opts` (see the module
/// comment), on the rayon pool `pool`.
pub fn render(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    pool: &rayon::ThreadPool,
    opts: Adaptive,
) -> CpuFrame {
    let start = Instant::now();
    let (frame, counters) = pool.install(|| {
        let l = Lattice::cast(accel, cam, opts.block.max(2));
        let (blocks, centres) = l.decide(accel, cam, opts.agree);
        let mut f = Frame::blank(cam.width, cam.height);
        let table = cam.table();
        let h = cam.height as usize;
        let work = f
            .par_bands(0..h, 1)
            .map(|(y, mut px)| fill_row(accel, tris, cam, (&l, &blocks, &table), y as u32, &mut px))
            .reduce(Counters::default, sum);
        let lattice = l.hits.iter().fold(Counters::default(), |a, h| sum(a, h.1));
        (f, sum(sum(work, centres), lattice))
    });
    CpuFrame {
        frame,
        counters,
        trace_ms: start.elapsed().as_secs_f64() * 1e3,
    }
}

/// Row `y`: lattice pixels from the lattice, the pixels of filled blocks from their corner's
/// triangle, the others cast; the work of the rays cast here.
fn fill_row(
    accel: &dyn Accel,
    tris: &[Triangle],
    cam: &RayGen,
    (l, blocks, table): (&Lattice, &[Block], &RayTable),
    y: u32,
    px: &mut Rows,
) -> Counters {
    let (bx, by) = l.blocks();
    let iy = block_of(y, l.block, by);
    let mut work = Counters::default();
    for x in 0..cam.width {
        let d = table.dir(x, y);
        let (hit, cost) = match (l.index(x, y), blocks[iy * bx + block_of(x, l.block, bx)]) {
            (Some(k), _) => (l.hits[k].0, l.hits[k].1.work()),
            (None, Block::Fill(None)) => (None, 0),
            (None, Block::Fill(Some(h))) => {
                let t = plane_distance(&tris[h.prim as usize], cam, d).unwrap_or(h.t);
                (Some(Hit { t, prim: h.prim }), 0)
            }
            (None, Block::Cast) => {
                let (h, c) = cast_one(accel, cam, (x, y));
                work.add(&c);
                (h, c.work())
            }
        };
        px.put(x as usize, tris, d, hit, cost);
    }
    work
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{self, BuildParams, Kind};
    use crate::base::camera::Camera;
    use crate::base::geom::Vec3;
    use crate::base::output::Frame;
    use crate::scene::Mesh;

    #[test]
    fn the_lattice_ends_at_the_last_pixel() {
        assert_eq!(lattice(9, 4), [0, 4, 8]);
        assert_eq!(lattice(10, 4), [0, 4, 8, 9]);
        assert_eq!(lattice(4, 4), [0, 3]);
        assert_eq!(lattice(1, 4), [0, 0]);
        assert_eq!(block_of(8, 4, 2), 1);
        assert_eq!(block_of(9, 4, 3), 2);
        assert_eq!(block_of(3, 4, 2), 0);
    }

    /// A wall filling the view and a small triangle in front of it, between lattice rays.
    fn wall_and_chip(chip: f32) -> (Mesh, RayGen) {
        let wall = Triangle::new(
            Vec3::new(-100.0, -100.0, 0.0),
            Vec3::new(100.0, -100.0, 0.0),
            Vec3::new(0.0, 100.0, 0.0),
        );
        // Around pixel (8, 8) of a 33 x 33 view from z = 2: the centre of the first block
        // of 16, away from every lattice ray.
        let c = Vec3::new(-0.301, 0.301, 0.5);
        let chip = Triangle::new(
            c + Vec3::new(-chip, -chip, 0.0),
            c + Vec3::new(chip, -chip, 0.0),
            c + Vec3::new(0.0, chip, 0.0),
        );
        let mesh = Mesh::new("wall", "test", vec![wall, chip]).unwrap();
        let cam = Camera {
            eye: glam::DVec3::new(0.0, 0.0, 2.0),
            target: glam::DVec3::ZERO,
            up: glam::DVec3::Y,
            fov: 45.0,
        };
        (mesh, cam.raygen(33, 33).unwrap())
    }

    fn frames(mesh: &Mesh, cam: &RayGen, opts: Adaptive) -> (Frame, Frame) {
        let pool = crate::cpu::pool(Some(2)).unwrap();
        let a = accel::build(Kind::Bvh, mesh, &BuildParams::default());
        let exact = crate::cpu::render(a.as_ref(), &mesh.tris, cam, &pool).frame;
        (
            exact,
            render(a.as_ref(), &mesh.tris, cam, &pool, opts).frame,
        )
    }

    #[test]
    fn agreeing_blocks_are_filled_and_the_others_cast() {
        // A chip of a few pixels in the middle, no lattice ray on it at blocks of 16.
        let (mesh, cam) = wall_and_chip(0.05);
        let corners = Adaptive {
            block: 16,
            agree: Agree::Corners,
        };
        let (exact, got) = frames(&mesh, &cam, corners);
        let chip = exact.prim.iter().filter(|&&p| p == 1).count();
        assert!(chip > 0 && exact.prim[8 * 33 + 8] == 1, "{chip}");
        // Lost: every corner sees the wall.
        assert!(got.prim.iter().all(|&p| p == 0));
        assert_eq!(
            got.cost.iter().filter(|&&c| c > 0).count(),
            9,
            "only the lattice is cast"
        );
        // The wall's pixels: its own ray's distance to the plane, within rounding.
        for k in 0..exact.prim.len() {
            if exact.prim[k] == 0 {
                let (a, b) = (exact.depth[k], got.depth[k]);
                assert!((a - b).abs() <= 1e-6 * a, "pixel {k}: {a} {b}");
                assert_eq!(exact.rgba[k * 4], got.rgba[k * 4], "pixel {k}");
            }
        }
        // The centre rule casts the blocks whose centre sees the chip: the chip is back.
        let centre = Adaptive {
            agree: Agree::Centre,
            ..corners
        };
        let (_, got) = frames(&mesh, &cam, centre);
        assert_eq!(got.prim, exact.prim);
        // Blocks of 2: the lattice sees the chip, and every pixel is the exact frame's id.
        let (_, got) = frames(
            &mesh,
            &cam,
            Adaptive {
                block: 2,
                agree: Agree::Corners,
            },
        );
        assert_eq!(got.prim, exact.prim);
    }

    #[test]
    fn misses_stay_misses_and_one_pixel_frames_work() {
        let (mesh, _) = wall_and_chip(0.05);
        let away = Camera::default_for(&mesh.bounds).rotated(180.0);
        for (w, h) in [(1, 1), (5, 3), (40, 2)] {
            let cam = away.raygen(w, h).unwrap();
            let (exact, got) = frames(
                &mesh,
                &cam,
                Adaptive {
                    block: 4,
                    agree: Agree::Centre,
                },
            );
            assert_eq!(got.prim, exact.prim, "{w}x{h}");
        }
    }
}
