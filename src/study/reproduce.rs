//! `wattcast reproduce [--quick]`: the whole study of chapters 5 and 6 on the built-in
//! scenes, with the thesis' settings.
//!
//! | setting            | reproduce                     | reproduce --quick                 |
//! |--------------------|-------------------------------|-----------------------------------|
//! | scenes             | the five built-in scenes      | the same                          |
//! | configurations     | all nine (naive where a frame can finish) | the same              |
//! | sizes              | 128, 256, 512, 768, 1024      | the same                          |
//! | frames per cell    | 300 s after 1 warm-up frame (the thesis) | 2 s, at least 2 frames, after 1 warm-up |
//! | idle baseline      | 60 s before and after         | 5 s before and after              |
//! | meter              | `--meter` (auto)              | the same                          |
//!
//! The full study takes about 185 cells x 300 s, some 15 hours; `--quick` about ten
//! minutes on two cores with no GPU (its numbers are noisier: a few frames per cell).

use super::bench::{self, BenchArgs, RunOptions};
use crate::base::error::Result;
use std::path::PathBuf;

/// `wattcast reproduce`: the thesis' study with its settings.
#[derive(clap::Args, Debug, Clone)]
pub struct ReproduceArgs {
    /// About ten minutes instead of about fifteen hours: 2 s (at least 2 frames) per cell
    /// instead of 300 s, the same matrix.
    #[arg(long)]
    pub quick: bool,
    /// Run directory (default runs/<UTC time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue an interrupted reproduce run in DIR.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Energy meter: auto, rapl, perf, nvml, battery or none.
    #[arg(long, default_value = "auto")]
    pub meter: String,
    /// Subtract the idle baseline's power from the energy.
    #[arg(long)]
    pub subtract_idle: bool,
    /// CPU threads (default: one per core; 1 reproduces the thesis' single core; at most 4
    /// per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
    /// GPU: one traversal pass per frame, as the thesis measured (its GPU Kd-tree failures).
    #[arg(long)]
    pub no_resume: bool,
}

/// The bench settings `reproduce` runs with.
pub fn bench_args(a: &ReproduceArgs) -> BenchArgs {
    let mut b = BenchArgs {
        scenes: "all".into(),
        configs: vec![bench::ConfigPick::All],
        sizes: bench::thesis_sizes(),
        out: a.out.clone(),
        resume: a.resume.clone(),
        meter: a.meter.clone(),
        subtract_idle: a.subtract_idle,
        threads: a.threads,
        ..BenchArgs::default()
    };
    b.gpu.no_resume = a.no_resume;
    if a.quick {
        b.duration = Some(2.0);
        b.min_frames = 2;
        b.warmup = 1;
        b.idle = 5.0;
    } else {
        b.duration = Some(300.0);
        b.min_frames = 1;
        b.warmup = 1;
        b.idle = 60.0;
    }
    b
}

/// The label a reproduce run records.
pub fn label(a: &ReproduceArgs) -> &'static str {
    if a.quick {
        "reproduce --quick"
    } else {
        "reproduce"
    }
}

/// The entry point of `wattcast reproduce`.
pub fn reproduce(a: &ReproduceArgs) -> Result<()> {
    bench::install_ctrl_c();
    let out = bench::run(&bench_args(a), &RunOptions::new(label(a)))?;
    bench::finish_message(&out)
}
