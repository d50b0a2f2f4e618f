//! The naive caster, the thesis' "BasicAS": every ray against every triangle with area.

use super::{BuildParams, BuildStats, Counters};
use crate::base::geom::{keep_closer, Hit, Ray, Triangle};
use crate::base::intersect::{hit_by, Intersect};
use crate::scene::Mesh;
use std::sync::Arc;

pub struct Naive {
    tris: Arc<[Triangle]>,
    /// Ids of the triangles with area (the mesh's `active` list).
    pub ids: Vec<u32>,
    /// The ray–triangle test (`--intersect`).
    pub intersect: Intersect,
}

impl Naive {
    /// The thesis' caster (Möller–Trumbore).
    pub fn build(mesh: &Mesh) -> Naive {
        Naive {
            tris: mesh.tris.clone(),
            ids: mesh.active.clone(),
            intersect: Intersect::Mt,
        }
    }

    /// The caster with the ray–triangle test `params.intersect`.
    pub fn build_with(mesh: &Mesh, params: &BuildParams) -> Naive {
        Naive {
            intersect: params.intersect,
            ..Self::build(mesh)
        }
    }

    /// The scan with the test chosen at compile time (`WT`: watertight).
    #[inline(always)]
    fn trace<const WT: bool>(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        c.rays += 1;
        c.tri_tests += self.ids.len() as u64;
        let mut best = None;
        for &id in &self.ids {
            if let Some(t) = hit_by::<WT>(ray, &self.tris[id as usize]) {
                keep_closer(&mut best, Hit { t, prim: id });
            }
        }
        best
    }
}

accel!(Naive, "naive", |n| BuildStats {
    refs: n.ids.len(),
    bytes: n.ids.len() * 4,
    ..Default::default()
});
