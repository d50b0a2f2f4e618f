//! The naive caster, the thesis' "BasicAS": every ray against every triangle with area.

use super::{Accel, BuildStats, Counters};
use crate::geom::{keep_closer, Hit, Ray, Triangle};
use crate::intersect::moller_trumbore;
use crate::scene::Mesh;
use std::sync::Arc;

pub struct Naive {
    tris: Arc<[Triangle]>,
    /// Ids of the triangles with area (the mesh's `active` list).
    pub ids: Vec<u32>,
}

impl Naive {
    pub fn build(mesh: &Mesh) -> Naive {
        Naive {
            tris: mesh.tris.clone(),
            ids: mesh.active.clone(),
        }
    }
}

impl Accel for Naive {
    fn name(&self) -> &'static str {
        "naive"
    }

    fn intersect(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        c.rays += 1;
        c.tri_tests += self.ids.len() as u64;
        let mut best = None;
        for &id in &self.ids {
            if let Some(t) = moller_trumbore(ray, &self.tris[id as usize]) {
                keep_closer(&mut best, Hit { t, prim: id });
            }
        }
        best
    }

    fn stats(&self) -> BuildStats {
        BuildStats {
            refs: self.ids.len(),
            bytes: self.ids.len() * 4,
            ..Default::default()
        }
    }
}
