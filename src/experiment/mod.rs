//! The thesis' energy and time study (chapters 5 and 6), from scenes to figures and
//! Table 7-1 in one command.
//!
//! - [`bench`]: the matrix of cells (scenes x configurations x viewport sizes), warm-up,
//!   frames with the camera turning 1 degree per frame, energy sampled on its own thread,
//!   resume and Ctrl-C (`wattcast bench`).
//! - [`results`]: the run directory: settings, machine, `results.csv`, per-frame CSVs, all
//!   written atomically.
//! - [`figures`]: Figures 5-7, 5-8 and 6-1 to 6-21 in the thesis' conventions (`wattcast
//!   figures DIR`).
//! - [`table`]: Equation 6-1, the structure choice of section 6.2 and Table 7-1.
//! - [`report`]: `report.md`, with the thesis' published findings side by side.
//! - [`coverage`]: frame cost against screen coverage, skipping on and off (`wattcast
//!   coverage`).
//! - [`reproduce`]: the whole study with the thesis' settings (`wattcast reproduce`).

pub mod bench;
pub mod coverage;
pub mod figures;
pub mod report;
pub mod reproduce;
pub mod results;
pub mod table;
pub mod tradeoff;

pub use bench::{bench, BenchArgs};
pub use figures::{figures, FiguresArgs};
pub use reproduce::{reproduce, ReproduceArgs};

use crate::accel::Kind;
use crate::error::{Error, Result};

/// The thesis' viewport sizes (square).
pub const THESIS_SIZES: [u32; 5] = [128, 256, 512, 768, 1024];

/// One configuration: a processing unit and a structure, or the OpenGL raster baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Config {
    Cpu(Kind),
    Gpu(Kind),
    OpenGl,
}

impl Config {
    /// Every configuration in the order of the figures' legends: the thesis' seven, then the
    /// naive caster on both units.
    pub const ALL: [Config; 9] = [
        Config::Cpu(Kind::Grid),
        Config::Cpu(Kind::Kd),
        Config::Cpu(Kind::Bvh),
        Config::Gpu(Kind::Grid),
        Config::Gpu(Kind::Kd),
        Config::Gpu(Kind::Bvh),
        Config::OpenGl,
        Config::Cpu(Kind::Naive),
        Config::Gpu(Kind::Naive),
    ];

    /// `cpu-grid`, `gpu-bvh`, `opengl`.
    pub fn name(self) -> String {
        match self {
            Config::Cpu(k) => format!("cpu-{}", k.name()),
            Config::Gpu(k) => format!("gpu-{}", k.name()),
            Config::OpenGl => "opengl".into(),
        }
    }

    /// "CPU uniform grid", "GPU BVH", "OpenGL": the thesis' words.
    pub fn label(self) -> String {
        let s = |k: Kind| match k {
            Kind::Naive => "BasicAS (naive)",
            Kind::Grid => "uniform grid",
            Kind::Kd => "Kd-tree",
            Kind::Bvh => "BVH",
        };
        match self {
            Config::Cpu(k) => format!("CPU {}", s(k)),
            Config::Gpu(k) => format!("GPU {}", s(k)),
            Config::OpenGl => "OpenGL".into(),
        }
    }

    pub fn parse(s: &str) -> Result<Config> {
        Config::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                Error::input(format!(
                    "--configs: unknown configuration '{s}' ({})",
                    Config::ALL.map(|c| c.name()).join(", ")
                ))
            })
    }

    /// `cpu`, `gpu` or `opengl`.
    pub fn unit(self) -> &'static str {
        match self {
            Config::Cpu(_) => "cpu",
            Config::Gpu(_) => "gpu",
            Config::OpenGl => "opengl",
        }
    }

    /// The structure's name, or `raster` for OpenGL.
    pub fn structure(self) -> &'static str {
        match self {
            Config::Cpu(k) | Config::Gpu(k) => k.name(),
            Config::OpenGl => "raster",
        }
    }

    pub fn kind(self) -> Option<Kind> {
        match self {
            Config::Cpu(k) | Config::Gpu(k) => Some(k),
            Config::OpenGl => None,
        }
    }

    /// Whether it needs the GL context.
    pub fn on_gpu(self) -> bool {
        !matches!(self, Config::Cpu(_))
    }

    /// A ray caster (everything but the raster baseline).
    pub fn casts_rays(self) -> bool {
        !matches!(self, Config::OpenGl)
    }
}

/// "128" (square) or "240x320", for `--sizes`.
pub fn parse_size(s: &str) -> Result<(u32, u32)> {
    let t = s.trim().to_ascii_lowercase();
    let bad = |why: &str| Error::input(format!("--sizes: '{s}' {why}"));
    let (w, h) = match t.split_once('x') {
        Some((a, b)) => (a.trim().to_string(), b.trim().to_string()),
        None => (t.clone(), t.clone()),
    };
    let num = |v: &str| {
        v.parse::<u32>()
            .map_err(|_| bad("is not N or WxH with whole numbers"))
    };
    let (w, h) = (num(&w)?, num(&h)?);
    if w == 0 || h == 0 {
        return Err(bad("has a zero side"));
    }
    if w > crate::cli::MAX_SIDE
        || h > crate::cli::MAX_SIDE
        || w as u64 * h as u64 > crate::cli::MAX_PIXELS
    {
        return Err(bad(&format!(
            "is too large (at most {} per side and {} pixels)",
            crate::cli::MAX_SIDE,
            crate::cli::MAX_PIXELS
        )));
    }
    Ok((w, h))
}

/// "WxH".
pub fn size_name(w: u32, h: u32) -> String {
    format!("{w}x{h}")
}
