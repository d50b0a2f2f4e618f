//! The naive caster, the thesis' "BasicAS": every ray against every triangle with area.

use super::{Accel, BuildParams, BuildStats, Counters};
use crate::base::geom::{keep_closer, Hit, Ray, Triangle};
use crate::base::intersect::{moller_trumbore, watertight, Intersect};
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
    fn scan<const WT: bool>(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        c.rays += 1;
        c.tri_tests += self.ids.len() as u64;
        let mut best = None;
        for &id in &self.ids {
            let tri = &self.tris[id as usize];
            let t = if WT {
                watertight(ray, tri)
            } else {
                moller_trumbore(ray, tri)
            };
            if let Some(t) = t {
                keep_closer(&mut best, Hit { t, prim: id });
            }
        }
        best
    }
}

impl Accel for Naive {
    fn name(&self) -> &'static str {
        "naive"
    }

    fn intersect(&self, ray: &Ray, c: &mut Counters) -> Option<Hit> {
        match self.intersect {
            Intersect::Mt => self.scan::<false>(ray, c),
            Intersect::Watertight => self.scan::<true>(ray, c),
        }
    }

    fn stats(&self) -> BuildStats {
        BuildStats {
            refs: self.ids.len(),
            bytes: self.ids.len() * 4,
            ..Default::default()
        }
    }
}
