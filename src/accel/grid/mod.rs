//! Uniform grid (thesis section 4.1), built and traversed as the thesis says.

use super::{BuildParams, BuildStats, Counters, StructId};
use crate::base::geom::{keep_closer, Aabb, Hit, Ray, Triangle, Vec3};
use crate::base::intersect::{hit_by, ray_box, ray_box_conservative, Intersect, T_WIDEN};
use crate::scene::Mesh;
use std::sync::Arc;

pub struct Grid {
    pub(crate) tris: Arc<[Triangle]>,
    /// The scene's bounding box.
    pub bounds: Aabb,
    /// Segments along X, Y, Z.
    pub res: [u32; 3],
    /// Voxel edge lengths (`extent / res`; 0 along an axis of zero extent).
    pub voxel: Vec3,
    /// Voxel `v = x + y nx + z nx ny` holds `cell_tris[cell_start[v] .. cell_start[v + 1]]`.
    pub cell_start: Vec<u32>,
    /// Primitive ids, voxel after voxel (a triangle appears in every voxel it overlaps).
    pub cell_tris: Vec<u32>,
    /// The ray–triangle test (`--intersect`); watertight also makes the traversal's own
    /// decisions conservative (see its traversal, `Grid::trace`).
    pub intersect: Intersect,
    /// This structure's identity ([`StructId`]).
    pub(crate) id: StructId,
}

impl Grid {
    /// This structure's identity, unique in the process.
    pub fn id(&self) -> StructId {
        self.id
    }

    /// Segments per axis from Havran et al.'s formula `floor(cbrt(d n) + 0.5)` (at least 1;
    /// exactly 1 along an axis of zero extent, where a finer split would divide by zero).
    pub fn segments(n: usize, density: f32) -> u32 {
        (((density as f64) * n as f64).cbrt() + 0.5)
            .floor()
            .max(1.0) as u32
    }

    /// Build as section 4.1.1 says: the same number of segments along every axis (voxels
    /// not forced square), each triangle placed by its bounding box and then kept only in
    /// the voxels that an exact triangle–box overlap test (Akenine-Möller) confirms. The
    /// overlap test uses the voxel widened by 1e-5 of its size on each side, so that a
    /// triangle touching a voxel boundary is never lost to rounding (it may be listed once
    /// more than strictly needed). With `--intersect watertight` the voxels a triangle is
    /// tested against are those its bounding box overlaps when padded the same way (the
    /// thesis' unpadded range lists a triangle whose box ends exactly on a voxel face on one
    /// side only, and a ray crossing that face where rounding puts it in the other voxel
    /// misses it: the `fan-vertex` stress case).
    pub fn build(mesh: &Mesh, params: &BuildParams) -> Grid {
        let bounds = mesh.bounds;
        let s = Self::segments(mesh.active.len(), params.grid_density);
        let ext = bounds.extent();
        let mut res = [s; 3];
        for a in 0..3 {
            if ext[a] <= 0.0 {
                res[a] = 1;
            }
        }
        let voxel = Vec3::new(
            ext.x / res[0] as f32,
            ext.y / res[1] as f32,
            ext.z / res[2] as f32,
        );
        let ncells = res[0] as usize * res[1] as usize * res[2] as usize;
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); ncells];
        let grid = GridGeom {
            min: bounds.min,
            voxel,
            res,
        };
        let pad = voxel * 1e-5;
        // Watertight: the candidate voxels are those of the padded bounding box too, so that
        // a triangle touching a voxel face is listed on both sides of it.
        let range_pad = if params.intersect == Intersect::Watertight {
            pad
        } else {
            Vec3::ZERO
        };
        for &id in &mesh.active {
            let tri = &mesh.tris[id as usize];
            let tb = tri.bounds();
            let lo = grid.cell_of(tb.min - range_pad);
            let hi = grid.cell_of(tb.max + range_pad);
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let vb = grid.voxel_bounds([x, y, z]);
                        let vb = Aabb::new(vb.min - pad, vb.max + pad);
                        if tri_box_overlap(tri, &vb) {
                            lists[grid.index([x, y, z])].push(id);
                        }
                    }
                }
            }
        }
        let mut cell_start = Vec::with_capacity(ncells + 1);
        let mut cell_tris = Vec::new();
        for l in &lists {
            cell_start.push(cell_tris.len() as u32);
            cell_tris.extend_from_slice(l);
        }
        cell_start.push(cell_tris.len() as u32);
        Grid {
            tris: mesh.tris.clone(),
            bounds,
            res,
            voxel,
            cell_start,
            cell_tris,
            id: StructId::fresh(),
            intersect: params.intersect,
        }
    }

    fn geom(&self) -> GridGeom {
        GridGeom {
            min: self.bounds.min,
            voxel: self.voxel,
            res: self.res,
        }
    }

    /// The primitive ids listed in voxel (x, y, z).
    pub fn cell(&self, c: [u32; 3]) -> &[u32] {
        let v = self.geom().index(c);
        &self.cell_tris[self.cell_start[v] as usize..self.cell_start[v + 1] as usize]
    }

    /// Amanatides–Woo traversal (section 4.1.2), its test chosen at compile time (`WT`):
    /// enter at the bounding-box entry point, find its voxel with Equation 4-1, then step to
    /// the neighbour across the nearest voxel face; when two or three faces are crossed at
    /// the same `t` (a voxel edge or corner) the ray steps along every tied axis at once,
    /// into the voxel further along the ray. A hit in a voxel ends the traversal when it
    /// lies no further than the voxel's exit.
    ///
    /// With `--intersect watertight` the triangles are tested with
    /// [`crate::base::intersect::watertight`], the scene box with [`ray_box_conservative`],
    /// and a hit ends the traversal when it lies no further than the voxel's exit widened by
    /// [`T_WIDEN`] (pbrt-v4's `1 + 2 gamma(3)`): a hit on the exit face, whose float `t` may
    /// round past the exit, ends the ray there instead of depending on the next voxel.
    #[inline(always)]
    fn trace<const WT: bool>(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        c.rays += 1;
        let (t_enter, t_exit) = if WT {
            ray_box_conservative(ray, &self.bounds, 0.0, f32::INFINITY)?
        } else {
            ray_box(ray, &self.bounds, 0.0, f32::INFINITY)?
        };
        let g = self.geom();
        let mut cell = g.cell_of(ray.at(t_enter));
        let mut step = [0i32; 3];
        let mut t_max = [f32::INFINITY; 3];
        let mut t_delta = [f32::INFINITY; 3];
        for a in 0..3 {
            if ray.parallel[a] {
                continue;
            }
            let lo = g.min[a] + g.voxel[a] * cell[a] as f32;
            if ray.d[a] > 0.0 {
                step[a] = 1;
                t_max[a] = (lo + g.voxel[a] - ray.o[a]) * ray.inv_d[a];
                t_delta[a] = g.voxel[a] * ray.inv_d[a];
            } else {
                step[a] = -1;
                t_max[a] = (lo - ray.o[a]) * ray.inv_d[a];
                t_delta[a] = -g.voxel[a] * ray.inv_d[a];
            }
        }
        let mut best: Option<Hit> = None;
        // Amanatides–Woo visits at most nx + ny + nz voxels; the cap guards against rounding.
        let cap = g.res.iter().sum::<u32>() as usize + 3;
        for _ in 0..cap {
            c.nodes += 1;
            let v = g.index(cell);
            for &id in &self.cell_tris[self.cell_start[v] as usize..self.cell_start[v + 1] as usize]
            {
                c.tri_tests += 1;
                if let Some(t) = hit_by::<WT>(ray, &self.tris[id as usize]) {
                    keep_closer(&mut best, Hit { t, prim: id });
                }
            }
            let t_next = t_max[0].min(t_max[1]).min(t_max[2]);
            let t_accept = if WT { t_next * T_WIDEN } else { t_next };
            if matches!(best, Some(h) if h.t <= t_accept) || t_next > t_exit {
                return best;
            }
            for a in 0..3 {
                if t_max[a] == t_next {
                    let nc = cell[a] as i64 + step[a] as i64;
                    if nc < 0 || nc >= g.res[a] as i64 {
                        return best;
                    }
                    cell[a] = nc as u32;
                    t_max[a] += t_delta[a];
                }
            }
        }
        best
    }
}

/// The grid's frame: its minimum corner, voxel size and resolution.
#[derive(Clone, Copy)]
struct GridGeom {
    min: Vec3,
    voxel: Vec3,
    res: [u32; 3],
}

impl GridGeom {
    /// Equation 4-1, `floor((p - MinExtent) / VoxelDimensions)`, clamped into the grid (and
    /// 0 along an axis of zero extent).
    #[inline]
    fn cell_of(&self, p: Vec3) -> [u32; 3] {
        let mut c = [0u32; 3];
        for a in 0..3 {
            if self.voxel[a] > 0.0 {
                let f = ((p[a] - self.min[a]) / self.voxel[a]).floor();
                c[a] = f.clamp(0.0, (self.res[a] - 1) as f32) as u32;
            }
        }
        c
    }

    #[inline]
    fn index(&self, c: [u32; 3]) -> usize {
        c[0] as usize
            + c[1] as usize * self.res[0] as usize
            + c[2] as usize * self.res[0] as usize * self.res[1] as usize
    }

    fn voxel_bounds(&self, c: [u32; 3]) -> Aabb {
        let lo = self.min + self.voxel * Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32);
        Aabb::new(lo, lo + self.voxel)
    }
}

accel!(Grid, "grid", |g| BuildStats {
    nodes: g.cell_start.len() - 1,
    leaves: g.cell_start.windows(2).filter(|w| w[1] > w[0]).count(),
    refs: g.cell_tris.len(),
    depth: 0,
    bytes: (g.cell_start.len() + g.cell_tris.len()) * 4,
});

/// Akenine-Möller's triangle–box overlap test (separating axes: the three box normals, the
/// triangle normal, and the nine edge cross products). Closed: touching counts.
pub fn tri_box_overlap(tri: &Triangle, b: &Aabb) -> bool {
    let c = b.center();
    let h = b.extent() * 0.5;
    let v = [tri.v[0] - c, tri.v[1] - c, tri.v[2] - c];
    // Box normals: the triangle's bounds against the box.
    for a in 0..3 {
        let lo = v[0][a].min(v[1][a]).min(v[2][a]);
        let hi = v[0][a].max(v[1][a]).max(v[2][a]);
        if lo > h[a] || hi < -h[a] {
            return false;
        }
    }
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    // Nine edge cross products.
    for edge in &e {
        for a in 0..3 {
            let mut axis = Vec3::ZERO;
            axis[a] = 1.0;
            let ax = axis.cross(*edge);
            if ax == Vec3::ZERO {
                continue;
            }
            let p = [ax.dot(v[0]), ax.dot(v[1]), ax.dot(v[2])];
            let r = h.x * ax.x.abs() + h.y * ax.y.abs() + h.z * ax.z.abs();
            let (lo, hi) = (p[0].min(p[1]).min(p[2]), p[0].max(p[1]).max(p[2]));
            if lo > r || hi < -r {
                return false;
            }
        }
    }
    // Triangle normal: the plane against the box.
    let n = e[0].cross(e[1]);
    let r = h.x * n.x.abs() + h.y * n.y.abs() + h.z * n.z.abs();
    let d = n.dot(v[0]);
    d.abs() <= r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::naive::Naive;
    use crate::accel::Accel;

    /// 64 triangles around the shared vertex (0.5, 0.5, 0.5), which lies exactly on a
    /// voxel corner of the 4 x 4 x 1 grid (the stress case `fan-vertex`).
    fn fan() -> Mesh {
        let c = Vec3::splat(0.5);
        let rim: Vec<Vec3> = (0..64)
            .map(|j| {
                let a = 2.0 * std::f32::consts::PI * j as f32 / 64.0;
                c + Vec3::new(a.cos(), a.sin(), 0.0) * 0.4
            })
            .collect();
        let tris = (0..64)
            .map(|j| Triangle::new(c, rim[j], rim[(j + 1) % 64]))
            .collect();
        Mesh::new("fan", "test", tris).unwrap()
    }

    #[test]
    fn watertight_grid_lists_triangles_touching_a_voxel_face_on_both_sides() {
        let mesh = fan();
        let wt = BuildParams {
            intersect: Intersect::Watertight,
            ..Default::default()
        };
        let grid = Grid::build(&mesh, &wt);
        assert_eq!(grid.res, [4, 4, 1]);
        // A ray through the shared vertex whose crossing rounds into voxel x = 1, while the
        // triangle it hits starts exactly at x = 0.5, the face to voxel x = 2.
        let ray = Ray::new(
            Vec3::new(0.5541123, 1.3724239, 0.98574543),
            Vec3::new(-0.054112308, -0.8724238, -0.4857454),
        );
        let naive = Naive::build_with(&mesh, &wt);
        let want = naive.intersect(&ray, &mut Counters::default());
        assert!(want.is_some());
        assert_eq!(grid.intersect(&ray, &mut Counters::default()), want);
        // The thesis' build lists the triangle on one side only: the faithful mode is kept.
        let mt = Grid::build(&mesh, &BuildParams::default());
        assert!(mt.cell_tris.len() < grid.cell_tris.len());
    }
}
