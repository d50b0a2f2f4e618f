//! The thesis' energy and time study (chapters 5 and 6), from scenes to figures and
//! Table 7-1 in one command.
//!
//! - [`bench`]: the matrix of cells (scenes x configurations x viewport sizes), warm-up,
//!   frames with the camera turning 1 degree per frame, energy sampled on its own thread,
//!   resume, Ctrl-C and SIGTERM (`wattcast bench`).
//! - [`results`]: the run directory: settings, machine, `results.csv`, per-frame CSVs, all
//!   written atomically.
//! - [`lock`]: the lock a process holds on the run directory it writes.
//! - [`figures`]: Figures 5-7, 5-8 and 6-1 to 6-21 in the thesis' conventions (`wattcast
//!   figures DIR`).
//! - [`table`]: Equation 6-1, the structure choice of section 6.2 and Table 7-1.
//! - [`report`]: `report.md`, with the thesis' published findings side by side.
//! - [`coverage`]: frame cost against screen coverage, skipping on and off (`wattcast
//!   coverage`).
//! - [`reproduce`]: the whole study with the thesis' settings (`wattcast reproduce`).

pub mod accuracy;
pub mod bench;
pub mod config;
pub mod coverage;
pub mod figures;
pub mod lock;
pub mod report;
pub mod reproduce;
pub mod results;
pub mod stress;
pub mod table;
pub mod tradeoff;

pub use bench::{bench, BenchArgs};
pub use figures::{figures, FiguresArgs};
pub use reproduce::{reproduce, ReproduceArgs};

pub use config::{parse_size, Config, Size, Unit};

/// The thesis' viewport sizes (square).
pub const THESIS_SIZES: [u32; 5] = [128, 256, 512, 768, 1024];

/// "WxH".
pub fn size_name(w: u32, h: u32) -> String {
    format!("{w}x{h}")
}
