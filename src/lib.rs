//! wattcast: primary-ray casting on the CPU and as GPGPU fragment shaders with the three
//! acceleration structures of the thesis (uniform grid, Kd-tree, BVH) plus the naive caster,
//! measured in seconds (and, where a meter can be read, joules) per frame.
//!
//! The modules are layers, each importing only from the layers listed before it (the table
//! is [`LAYERS`], checked by `tests/layers.rs`):
//! - [`base`]: errors, geometry, intersection tests, the camera, the float64 reference and
//!   the image writers.
//! - [`scene`]: the mesh, the OBJ and PLY loaders, the thesis' built-in scenes and random
//!   soups.
//! - [`accel`]: the four CPU structures behind one trait, their builds and packet traversals.
//! - [`cpu`], [`gpu`], [`energy`]: the CPU renderer; the GPU unit (EGL context, programs,
//!   passes and every structure's texture layout); the energy meters. None imports another.
//! - [`study`]: the configuration vocabulary and the studies: bench, figures, report,
//!   coverage, tradeoff, accuracy and stress.
//! - [`app`]: the command line, its commands and the viewer.

pub mod accel;
pub mod app;
pub mod base;
pub mod cpu;
pub mod energy;
pub mod gpu;
pub mod scene;
pub mod study;

/// The layer table: each entry is a rank and the top-level modules of that rank. A module
/// may import from modules of a lower rank and from itself, never from a higher rank or
/// from another module of its own rank.
pub const LAYERS: &[(u8, &[&str])] = &[
    (0, &["base"]),
    (1, &["scene"]),
    (2, &["accel"]),
    (3, &["cpu", "gpu", "energy"]),
    (4, &["study"]),
    (5, &["app"]),
];
