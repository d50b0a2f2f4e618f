//! The core every other layer stands on: errors, geometry, the intersection tests, the
//! camera, the float64 reference caster and the image writers. It imports nothing from the
//! crate outside itself.
//!
//! - [`error`]: the one error type, input errors (exit 2) and the rest.
//! - [`geom`]: rays, boxes, triangles, hits.
//! - [`intersect`]: Möller–Trumbore (thesis section 3.1), the watertight test and the Woo slab test.
//! - [`camera`]: the pinhole camera convention every unit shares.
//! - [`reference`]: the float64 caster the accuracy and stress studies measure against.
//! - [`output`]: frames and their PNG, `.npy` and cost-map writers.
//! - [`upscale`]: a frame filled from one cast at fewer pixels (`render --upscale`).
//! - [`system`]: the machine's memory, cores and thread cap, peak memory, and the checks on
//!   files read and written.

pub mod camera;
pub mod error;
pub mod geom;
pub mod intersect;
pub mod output;
pub mod reference;
pub mod system;
pub mod upscale;
