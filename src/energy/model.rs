//! A modelled energy per frame, from the CPU unit's work counters and a table of
//! per-operation energies. It is a model, not a measurement: every value it gives is
//! labelled so ([`LABEL`]) and kept in columns of its own, never mixed with measured joules.
//!
//! Per-operation energies (M. Horowitz, "Computing's energy problem (and what we can do
//! about it)", ISSCC 2014, 45 nm, 0.9 V):
//!
//! | operation                    | energy          |
//! |------------------------------|-----------------|
//! | 32-bit float add             | 0.9 pJ          |
//! | 32-bit float multiply        | 3.7 pJ          |
//! | 64-bit SRAM read, 8 KB       | 10 pJ           |
//! | 64-bit SRAM read, 32 KB      | 20 pJ           |
//! | 64-bit SRAM read, 1 MB       | 100 pJ          |
//! | 64-bit DRAM read             | 1.3 - 2.6 nJ    |
//!
//! Operations counted per unit of work (from `src/base/intersect.rs` and the traversals):
//!
//! | work                                   | adds | multiplies | 64-bit reads |
//! |----------------------------------------|------|------------|--------------|
//! | ray: generation and root box test      | 20   | 20         | 0            |
//! | triangle test (Möller–Trumbore, whole) | 29   | 28         | 5 (36 bytes + id) |
//! | grid voxel step                        | 6    | 0          | 1 (cell range) |
//! | Kd-tree node                           | 4    | 1          | 2 (16-byte node) |
//! | BVH child box test                     | 12   | 6          | 4 (32-byte node) |
//!
//! Comparisons count as adds, the one reciprocal of a triangle test as a multiply (the
//! table lists no divide), and a triangle test is counted whole although most rays leave it
//! early. Reads are priced by the structure's working set (its bytes plus the triangles'):
//! the smallest SRAM of the table that holds it, and at most the 1 MB price: the model
//! assumes the caches hold what a frame touches and leaves DRAM traffic out, so it is a
//! lower bound on the processor's energy, and it knows nothing of static power, the
//! memory system, the GPU or the rest of the machine.

use crate::accel::{Counters, Kind};

pub const LABEL: &str = "model: Horowitz (ISSCC 2014, 45 nm) per-operation energies times the CPU work counters; arithmetic and SRAM reads only, a lower bound, not a measurement";

pub const FADD_PJ: f64 = 0.9;
pub const FMUL_PJ: f64 = 3.7;
pub const SRAM_8K_PJ: f64 = 10.0;
pub const SRAM_32K_PJ: f64 = 20.0;
pub const SRAM_1M_PJ: f64 = 100.0;
pub const DRAM_PJ: (f64, f64) = (1300.0, 2600.0);

/// Operations of one unit of work.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ops {
    pub adds: f64,
    pub muls: f64,
    pub reads: f64,
}

impl Ops {
    /// `adds` additions, `muls` multiplications and `reads` 64-bit reads.
    pub const fn new(adds: f64, muls: f64, reads: f64) -> Ops {
        Ops { adds, muls, reads }
    }
}

pub const RAY: Ops = Ops::new(20.0, 20.0, 0.0);
pub const TRI_TEST: Ops = Ops::new(29.0, 28.0, 5.0);

/// What one count of `Counters::nodes` costs for a structure.
pub fn node_ops(kind: Kind) -> Ops {
    match kind {
        Kind::Naive => Ops::new(0.0, 0.0, 0.0),
        Kind::Grid => Ops::new(6.0, 0.0, 1.0),
        Kind::Kd => Ops::new(4.0, 1.0, 2.0),
        Kind::Bvh => Ops::new(12.0, 6.0, 4.0),
    }
}

/// The price of one 64-bit read from a working set of `bytes`.
pub fn read_pj(bytes: usize) -> f64 {
    if bytes <= 8 << 10 {
        SRAM_8K_PJ
    } else if bytes <= 32 << 10 {
        SRAM_32K_PJ
    } else {
        SRAM_1M_PJ
    }
}

/// The modelled joules of the work `c` done with structure `kind` over a working set of
/// `working_set_bytes`.
pub fn joules(kind: Kind, c: &Counters, working_set_bytes: usize) -> f64 {
    let rp = read_pj(working_set_bytes);
    let cost = |o: Ops| o.adds * FADD_PJ + o.muls * FMUL_PJ + o.reads * rp;
    let pj = c.rays as f64 * cost(RAY)
        + c.tri_tests as f64 * cost(TRI_TEST)
        + c.nodes as f64 * cost(node_ops(kind));
    pj * 1e-12
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn priced_from_the_table() {
        let c = Counters {
            rays: 1,
            nodes: 0,
            tri_tests: 1,
        };
        // One ray and one triangle test in an 8 KB working set.
        let pj = (20.0 * 0.9 + 20.0 * 3.7) + (29.0 * 0.9 + 28.0 * 3.7 + 5.0 * 10.0);
        assert!((joules(Kind::Naive, &c, 100) - pj * 1e-12).abs() < 1e-20);
        assert_eq!(read_pj(4096), 10.0);
        assert_eq!(read_pj(20_000), 20.0);
        assert_eq!(read_pj(50 << 20), 100.0);
        let more = Counters { nodes: 10, ..c };
        assert!(joules(Kind::Bvh, &more, 100) > joules(Kind::Grid, &more, 100));
    }
}
