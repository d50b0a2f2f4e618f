//! The uniform grid on the GPU (thesis section 4.1.3): its texture packing, the resume state
//! of its traversal pass (Figure 4-5), and a CPU decoder that walks the packed texels step
//! for step as `glsl/trace_grid.frag` does.
//!
//! ## Packing
//!
//! Uniforms: `u_grid_min`, `u_grid_max` (the scene box), `u_grid_res` (segments per axis)
//! and `u_grid_voxel` (voxel edge lengths), straight from [`Grid`].
//!
//! The cell texture (`u_grid_cells`) has one texel per voxel, voxel `v = x + y nx + z nx ny`
//! at texel `v` (X fastest, then the rows of a layer, then the layers; Equation 4-2):
//!
//! | channel        | meaning                                                          |
//! |----------------|------------------------------------------------------------------|
//! | `GRID_COUNT` r | number of triangles in the voxel                                 |
//! | `GRID_FIRST` g | triangle texel of its first triangle in the vertex textures      |
//! | b, a           | unused (0)                                                       |
//!
//! Counts, triangle texels, primitive ids and the state's voxel indices and `GRID_TRI` are
//! integers in the layout's [`IndexCoding`] (the thesis' floats unless the triangle count,
//! the triangle texels or the voxels reach 2^24; [`crate::gpu::layout::texels`]).
//!
//! The triangle vertex textures ([`TriTexels`]) hold `cell_tris` in order: each voxel's
//! triangles consecutively, a triangle repeated in every voxel it overlaps (the thesis
//! trades that memory for one less indirection).
//!
//! ## Resume state (Figure 4-5): two state textures
//!
//! | texture  | r, g, b                       | a                                          |
//! |----------|-------------------------------|--------------------------------------------|
//! | state 0  | tMax along X, Y, Z            | `GRID_STATUS`: `GRID_INIT`, `GRID_WALK`, `GRID_DONE` |
//! | state 1  | voxel indices X, Y, Z         | `GRID_TRI`: `GRID_STEP` (-1: the voxel's triangles are done, step next) or k >= 0 (test triangle k of the voxel next) |
//!
//! `GRID_INIT` is the state of a ray on the first pass (the raygen pass writes no structure
//! state; the traversal shader is told it is the first pass): the entry voxel comes from
//! Equation 4-1 and the tMax values are seeded. The tDelta values, step directions and the
//! box exit are recomputed from the ray on every pass.
//!
//! One loop iteration is one triangle test or one voxel step (the end-of-voxel check that
//! either finishes the ray or steps it), so a ray's iteration count equals the CPU's work
//! count (voxels visited plus triangle tests).
//!
//! ## Watertight (`--intersect watertight`, `WATERTIGHT` in the shader)
//!
//! The same texels and state (a grid built for the watertight test lists a triangle in the
//! voxels of its slightly padded box, `src/accel/grid/mod.rs`); triangles are tested with
//! [`crate::base::intersect::watertight`], the scene box with [`ray_box_conservative`], and a
//! voxel's hit ends the ray when `t <= tNext W`, `W` = [`T_WIDEN`] (pbrt-v4's
//! `1 + 2 gamma(3)`), exactly as the CPU grid's watertight traversal decides.

use crate::accel::grid::Grid;
use crate::base::error::Result;
use crate::base::geom::{keep_closer, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{ray_box, ray_box_conservative, Intersect, T_WIDEN};
use crate::gpu::layout::texels::{in_passes, IndexCoding, TexLayout, Texels, TriTexels, CHANNELS};
use crate::gpu::program::Uniform;

/// Cell texel channels.
pub const GRID_COUNT: usize = 0;
pub const GRID_FIRST: usize = 1;
/// State 0, alpha: the ray's status.
pub const GRID_STATUS: usize = 3;
pub const GRID_INIT: f32 = 0.0;
pub const GRID_WALK: f32 = 1.0;
pub const GRID_DONE: f32 = 2.0;
/// State 1, alpha: the next triangle of the voxel, or `GRID_STEP`.
pub const GRID_TRI: usize = 3;
pub const GRID_STEP: i32 = -1;

/// The grid's uniforms: the cell texture, then the box, voxel size and resolution.
pub const U_GRID_CELLS: Uniform = Uniform::sampler("u_grid_cells");
pub const U_GRID_MIN: Uniform = Uniform::value("u_grid_min");
pub const U_GRID_MAX: Uniform = Uniform::value("u_grid_max");
pub const U_GRID_VOXEL: Uniform = Uniform::value("u_grid_voxel");
pub const U_GRID_RES: Uniform = Uniform::value("u_grid_res");
pub const UNIFORMS: &[Uniform] = &[
    U_GRID_CELLS,
    U_GRID_MIN,
    U_GRID_MAX,
    U_GRID_VOXEL,
    U_GRID_RES,
];

/// The GLSL constants of this layout.
pub fn glsl_defines() -> String {
    format!(
        "#define GRID_COUNT {}\n#define GRID_FIRST {}\n#define GRID_STATUS {}\n#define GRID_INIT {:.1}\n#define GRID_WALK {:.1}\n#define GRID_DONE {:.1}\n#define GRID_TRI {}\n#define GRID_STEP {}\n",
        CHANNELS[GRID_COUNT],
        CHANNELS[GRID_FIRST],
        CHANNELS[GRID_STATUS],
        GRID_INIT,
        GRID_WALK,
        GRID_DONE,
        CHANNELS[GRID_TRI],
        GRID_STEP
    )
}

/// A grid packed into textures.
#[derive(Clone, Debug)]
pub struct GridPack {
    pub min: Vec3,
    pub max: Vec3,
    pub res: [u32; 3],
    pub voxel: Vec3,
    pub cells: Texels,
    pub tris: TriTexels,
    /// The shader variant the decoder runs (see "Watertight" above).
    pub intersect: Intersect,
}

/// The cell texel of a voxel of `count` triangles from triangle texel `first`.
pub fn cell_texel(count: usize, first: usize, coding: IndexCoding) -> Result<[f32; 4]> {
    let mut t = [0.0; 4];
    t[GRID_COUNT] = coding.put(count as i64, "grid voxel count")?;
    t[GRID_FIRST] = coding.put(first as i64, "grid triangle texel")?;
    Ok(t)
}

/// The (count, first triangle texel) of cell texel `t`, decoded as the shader does.
pub fn cell_of_texel(t: [f32; 4], coding: IndexCoding) -> (i32, i32) {
    (
        coding.get(t[GRID_COUNT]) as i32,
        coding.get(t[GRID_FIRST]) as i32,
    )
}

/// Pack `grid` built over `tris` (the mesh's triangles), with the thesis' float indices
/// where they are exact.
pub fn pack(grid: &Grid, tris: &[Triangle]) -> Result<GridPack> {
    pack_with(grid, tris, false)
}

/// As [`pack`], with the bit coding of indices even where floats would be exact when
/// `force_bits` is set.
pub fn pack_with(grid: &Grid, tris: &[Triangle], force_bits: bool) -> Result<GridPack> {
    let n = grid.res.iter().map(|&r| r as usize).product::<usize>();
    // Voxels (their indices, in the state), triangle texels and primitive ids.
    let max = n.max(grid.cell_tris.len()).max(tris.len());
    let coding = IndexCoding::for_max(max, force_bits, "grid")?;
    let mut cells = Texels::with_capacity(n);
    for v in 0..n {
        let (a, b) = (grid.cell_start[v] as usize, grid.cell_start[v + 1] as usize);
        cells.push(cell_texel(b - a, a, coding)?);
    }
    Ok(GridPack {
        min: grid.bounds.min,
        max: grid.bounds.max,
        res: grid.res,
        voxel: grid.voxel,
        cells,
        tris: TriTexels::pack(tris, &grid.cell_tris, coding, "grid triangles")?,
        intersect: Intersect::Mt,
    })
}

/// The resume state of one ray (the two state texels of Figure 4-5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridState {
    pub t_max: [f32; 3],
    pub status: f32,
    pub cell: [i32; 3],
    pub tri: i32,
}

impl Default for GridState {
    fn default() -> Self {
        GridState {
            t_max: [0.0; 3],
            status: GRID_INIT,
            cell: [0; 3],
            tri: 0,
        }
    }
}

impl GridPack {
    /// The decoder of the `mode` variant of the shader.
    pub fn with_intersect(mut self, mode: Intersect) -> Self {
        self.intersect = mode;
        self
    }

    fn cell_of(&self, p: Vec3) -> [i32; 3] {
        let mut c = [0i32; 3];
        for a in 0..3 {
            if self.voxel[a] > 0.0 {
                let f = ((p[a] - self.min[a]) / self.voxel[a]).floor();
                c[a] = f.clamp(0.0, (self.res[a] - 1) as f32) as i32;
            }
        }
        c
    }

    /// The cell texel of voxel `c`: (count, first).
    fn cell(&self, layout: TexLayout, c: [i32; 3]) -> (i32, i32) {
        let v = c[0] + c[1] * self.res[0] as i32 + c[2] * self.res[0] as i32 * self.res[1] as i32;
        cell_of_texel(self.cells.fetch(layout, v as u32), self.tris.coding)
    }

    /// The box interval of the grid along `ray` (conservative for the watertight variant).
    fn box_interval(&self, ray: &Ray) -> Option<(f32, f32)> {
        let root = crate::base::geom::Aabb::new(self.min, self.max);
        match self.intersect {
            Intersect::Mt => ray_box(ray, &root, 0.0, f32::INFINITY),
            Intersect::Watertight => ray_box_conservative(ray, &root, 0.0, f32::INFINITY),
        }
    }

    /// The step direction and tDelta along each axis (recomputed on every pass; none along
    /// an axis the ray does not move on).
    fn steps(&self, ray: &Ray) -> ([i32; 3], [f32; 3]) {
        let mut step = [0i32; 3];
        let mut t_delta = [f32::INFINITY; 3];
        for a in 0..3 {
            if ray.parallel[a] {
                continue;
            }
            if ray.d[a] > 0.0 {
                step[a] = 1;
                t_delta[a] = self.voxel[a] * ray.inv_d[a];
            } else {
                step[a] = -1;
                t_delta[a] = -self.voxel[a] * ray.inv_d[a];
            }
        }
        (step, t_delta)
    }

    /// The first pass: the entry voxel of Equation 4-1 at `t_enter` and the tMax values
    /// seeded, the ray walking.
    fn enter(&self, ray: &Ray, st: &mut GridState, t_enter: f32) {
        st.cell = self.cell_of(ray.at(t_enter));
        for a in 0..3 {
            st.t_max[a] = f32::INFINITY;
            if ray.parallel[a] {
                continue;
            }
            let lo = self.min[a] + self.voxel[a] * st.cell[a] as f32;
            st.t_max[a] = if ray.d[a] > 0.0 {
                (lo + self.voxel[a] - ray.o[a]) * ray.inv_d[a]
            } else {
                (lo - ray.o[a]) * ray.inv_d[a]
            };
        }
        st.tri = 0;
        st.status = GRID_WALK;
    }

    /// Step across the nearest face(s) (those whose tMax is `t_next`); a step out of the
    /// grid finishes the ray.
    fn step(&self, st: &mut GridState, t_next: f32, step: [i32; 3], t_delta: [f32; 3]) {
        for a in 0..3 {
            if st.t_max[a] == t_next {
                let nc = st.cell[a] + step[a];
                if nc < 0 || nc >= self.res[a] as i32 {
                    st.status = GRID_DONE;
                    break;
                }
                st.cell[a] = nc;
                st.t_max[a] += t_delta[a];
            }
        }
    }

    /// One traversal pass of at most `iters` loop iterations, exactly as the shader runs it;
    /// returns the iterations used. The ray is finished when `st.status == GRID_DONE`.
    pub fn trace(
        &self,
        layout: TexLayout,
        ray: &Ray,
        st: &mut GridState,
        best: &mut Option<Hit>,
        iters: u32,
    ) -> u32 {
        let wt = self.intersect == Intersect::Watertight;
        let bx = self.box_interval(ray);
        let t_exit = bx.map_or(0.0, |b| b.1);
        let (step, t_delta) = self.steps(ray);
        if st.status == GRID_INIT {
            match bx {
                None => {
                    st.status = GRID_DONE;
                    return 0;
                }
                Some((t_enter, _)) => self.enter(ray, st, t_enter),
            }
        }
        let (mut count, mut first) = (0, 0);
        if st.status == GRID_WALK {
            (count, first) = self.cell(layout, st.cell);
        }
        let mut it = 0;
        while it < iters && st.status == GRID_WALK {
            it += 1;
            if st.tri >= 0 && st.tri < count {
                // Step: test the voxel's next triangle.
                let (tri, prim) = self.tris.fetch(layout, (first + st.tri) as u32);
                if let Some(t) = self.intersect.hit(ray, &tri) {
                    keep_closer(best, Hit { t, prim });
                }
                st.tri += 1;
                continue;
            }
            // Step: the voxel is done; finish, or step across the nearest face(s).
            let t_next = st.t_max[0].min(st.t_max[1]).min(st.t_max[2]);
            let t_accept = if wt { t_next * T_WIDEN } else { t_next };
            if matches!(best, Some(h) if h.t <= t_accept) || t_next > t_exit {
                st.status = GRID_DONE;
                break;
            }
            self.step(st, t_next, step, t_delta);
            if st.status == GRID_WALK {
                st.tri = 0;
                (count, first) = self.cell(layout, st.cell);
            }
        }
        if st.status == GRID_WALK && st.tri >= count {
            st.tri = GRID_STEP;
        }
        it
    }

    /// The closest hit and the iteration count, in passes of `iters` iterations.
    pub fn intersect(&self, layout: TexLayout, ray: &Ray, iters: u32) -> (Option<Hit>, u64) {
        in_passes(
            |st, best| self.trace(layout, ray, st, best, iters),
            |st: &GridState| st.status == GRID_DONE,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::{Accel, BuildParams, Counters};
    use crate::gpu::testkit;

    #[test]
    fn decoder_matches_the_cpu_grid() {
        // One iteration per voxel step and per triangle test: the CPU's work.
        testkit::check_decoder(
            &[BuildParams::default()],
            &[4096, 5],
            testkit::Cost::CpuWork,
            |mesh, params| {
                let grid = Grid::build(mesh, params);
                let p = pack(&grid, &mesh.tris).unwrap();
                assert_eq!(p.cells.len(), grid.cell_start.len() - 1);
                (grid, p)
            },
            |p, l, ray| p.intersect(l, ray, u32::MAX),
        );
    }

    #[test]
    fn decoder_matches_the_cpu_grid_with_indices_as_bits() {
        testkit::check_decoder(
            &[BuildParams::default()],
            &[64],
            testkit::Cost::CpuWork,
            |mesh, params| {
                let grid = Grid::build(mesh, params);
                let p = pack_with(&grid, &mesh.tris, true).unwrap();
                assert_eq!(p.tris.coding, IndexCoding::Bits);
                (grid, p)
            },
            |p, l, ray| p.intersect(l, ray, 3),
        );
    }

    /// A cell texel with a count and a first triangle texel beyond 2^24 (coded alone, no
    /// grid of that size built) decodes to the same two integers.
    #[test]
    fn cell_texels_hold_indices_beyond_2_24() {
        use crate::gpu::layout::texels::{BITS_LIMIT, INDEX_LIMIT};
        for (count, first) in [
            (3, INDEX_LIMIT + 5),
            (INDEX_LIMIT, 1 << 30),
            (1, BITS_LIMIT - 1),
        ] {
            let t = cell_texel(count, first, IndexCoding::Bits).unwrap();
            assert_eq!(
                cell_of_texel(t, IndexCoding::Bits),
                (count as i32, first as i32)
            );
            assert!(cell_texel(count, first, IndexCoding::Float).is_err());
        }
        let t = cell_texel(3, 7, IndexCoding::Float).unwrap();
        assert_eq!((t[GRID_COUNT], t[GRID_FIRST]), (3.0, 7.0));
    }

    #[test]
    fn resuming_gives_the_same_answer_and_cost() {
        testkit::check_resume(
            |mesh| pack(&Grid::build(mesh, &BuildParams::default()), &mesh.tris).unwrap(),
            |p, l, ray, iters| p.intersect(l, ray, iters),
        );
    }

    /// The watertight decoder against the CPU grid's watertight traversal and the watertight
    /// test over every triangle, axis-parallel rays from voxel planes included; resuming
    /// changes nothing.
    #[test]
    fn watertight_decoder_matches_the_cpu_grid_and_naive() {
        let params = BuildParams {
            intersect: Intersect::Watertight,
            ..Default::default()
        };
        for mesh in testkit::meshes() {
            let grid = Grid::build(&mesh, &params);
            let p = pack(&grid, &mesh.tris)
                .unwrap()
                .with_intersect(Intersect::Watertight);
            let mut planes: [Vec<f32>; 3] = Default::default();
            for (a, pa) in planes.iter_mut().enumerate() {
                pa.extend((0..=grid.res[a]).map(|k| grid.bounds.min[a] + grid.voxel[a] * k as f32));
            }
            let l = TexLayout::new(5).unwrap();
            let mut rays = testkit::rays(&mesh);
            rays.extend(testkit::axis_rays(&planes));
            for ray in &rays {
                let mut c = Counters::default();
                let want = grid.intersect(ray, &mut c);
                let (got, cost) = p.intersect(l, ray, u32::MAX);
                assert_eq!(got, want, "{}: {ray:?}", mesh.name);
                assert_eq!(cost, c.work(), "{}: {ray:?}", mesh.name);
                let naive = testkit::naive_hit(Intersect::Watertight, &mesh, ray);
                assert!(
                    testkit::agree_with(Intersect::Watertight, &mesh, ray, naive, got),
                    "{}: {ray:?}: naive {naive:?} vs {got:?}",
                    mesh.name
                );
                assert_eq!(p.intersect(l, ray, 3), (got, cost));
            }
        }
    }
}
