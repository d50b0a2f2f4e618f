//! wattcast: primary-ray casting on the CPU and as GPGPU fragment shaders with the three
//! acceleration structures of the thesis (uniform grid, Kd-tree, BVH) plus the naive caster,
//! measured in seconds (and, where a meter can be read, joules) per frame.
//!
//! Module map:
//! - [`geom`]: rays, boxes, triangles, hits; [`intersect`]: Möller–Trumbore and the Woo slab test.
//! - [`camera`]: the pinhole camera convention every unit shares.
//! - [`scene`]: OBJ/PLY loaders and the thesis' five built-in scenes.
//! - [`accel`]: the four structures behind one trait, one file each.
//! - [`cpu`]: the multithreaded CPU renderer and its per-frame work counters.
//! - [`gpu`]: the EGL context and the multipass fragment-shader ray caster.
//! - [`output`]: PNG, `.npy` and cost-map writers.
//! - [`cli`]: the command line.

pub mod accel;
pub mod accuracy;
pub mod camera;
pub mod cli;
pub mod cpu;
pub mod energy;
pub mod error;
pub mod experiment;
pub mod geom;
pub mod gpu;
pub mod intersect;
pub mod output;
pub mod reference;
pub mod scene;
pub mod soup;
pub mod stress;
pub mod view;
