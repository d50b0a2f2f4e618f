//! Equation 6-1, the structure choice of section 6.2, and Table 7-1.
//!
//! Section 6.2: "we find the viewport resolutions used during testing that most closely
//! matches the screen resolution of the target device. Given the set of test results that
//! correspond to the resolution, we compare each acceleration structure and processing unit
//! over the set of test scenes. The energy-efficient acceleration structure for that
//! resolution is found by comparing the worst result for each of the structures. The
//! structure whose worst result is better than the other structures' is labeled the most
//! energy-efficient." Then Equation 6-1:
//!
//! ```text
//! ExpectedPerformance = AverageTestResultForTheEfficientStructure * PixelsInDevice / PixelsInTestResolution
//! ```
//!
//! applied to joules per frame, and inversely to frames per second (the thesis' 15.56 fps
//! at 128x128 becomes 12.45 fps on a 128x160 phone).
//!
//! Choices made here where the thesis is loose:
//! - The nearest test size is the one whose pixel count is nearest in ratio (|log|).
//! - Candidates are the ray casters (OpenGL rasterises; the thesis chose among structures);
//!   a device without a programmable GPU (the thesis' 128x160 phone) gets CPU ones only.
//! - A candidate needs a complete result (measured, every ray finished) on every scene at
//!   that size, "assuming the implementation can fully render the scene" (chapter 7).
//! - The average of Equation 6-1 is over the scenes other than the Single Triangle, as the
//!   thesis averaged at 256x256 and above (at 128x128 its 2.76 J included the triangle).
//! - Where energy was not measured for every candidate cell at that size, or the cells'
//!   joules cover different domains (one the GPU board's, another the total), the choice
//!   and the averages use seconds per frame instead, and say so.
//! - In a run of several GPU pipelines (`bench --gpu-pipeline fragment,compute`), the
//!   thesis' comparisons ([`find`], [`configs`], [`choose`]) are made on the thesis'
//!   fragment pipeline's GPU cells ([`primary_pipeline`]); the figures and the report's
//!   result tables show every pipeline's cells as lines of their own ([`Line`]).

use super::results::{Row, Run};
use super::{size_name, Config};
use crate::energy::Covers;
use crate::gpu::GpuPipeline;
use serde::Serialize;

/// What the comparisons are made on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Measure {
    /// Joules per frame (`net`: less the idle baseline), every one covering `covers`
    /// (`None`: cells written before the domain was recorded).
    Energy { net: bool, covers: Option<Covers> },
    /// Seconds per frame.
    Time,
}

impl Measure {
    pub fn value(self, r: &Row) -> Option<f64> {
        match self {
            Measure::Energy { net: false, .. } => r.joules_per_frame,
            Measure::Energy { net: true, .. } => r.net_joules_per_frame,
            Measure::Time => r.s_per_frame,
        }
        .filter(|v| v.is_finite())
    }
    /// "J/frame (GPU board, NVML)", "J/frame", "s/frame".
    pub fn unit(self) -> String {
        match self {
            Measure::Energy {
                covers: Some(c), ..
            } => format!("J/frame ({})", c.label()),
            Measure::Energy { covers: None, .. } => "J/frame".into(),
            Measure::Time => "s/frame".into(),
        }
    }
    /// "energy per frame (GPU board, NVML)", "time per frame".
    pub fn noun(self) -> String {
        let of = |c: Option<Covers>| c.map_or(String::new(), |c| format!(" ({})", c.label()));
        match self {
            Measure::Energy { net: false, covers } => format!("energy per frame{}", of(covers)),
            Measure::Energy { net: true, covers } => {
                format!("energy per frame{} less the idle baseline", of(covers))
            }
            Measure::Time => "time per frame".into(),
        }
    }
    pub fn is_energy(self) -> bool {
        matches!(self, Measure::Energy { .. })
    }
}

/// Energy if every complete row of `rows` has it, covering one domain, otherwise time.
pub fn measure_for<'a>(rows: impl IntoIterator<Item = &'a Row>, net: bool) -> Measure {
    let mut covers: Option<Option<Covers>> = None;
    for r in rows.into_iter().filter(|r| r.complete()) {
        let e = Measure::Energy {
            net,
            covers: r.energy_domain,
        };
        if e.value(r).is_none() || covers.is_some_and(|c| c != r.energy_domain) {
            return Measure::Time;
        }
        covers = Some(r.energy_domain);
    }
    match covers {
        Some(covers) => Measure::Energy { net, covers },
        None => Measure::Time,
    }
}

/// Why energy was not used: the first reason the rows give, or the domains the cells'
/// joules cover where they differ.
pub fn energy_reason<'a>(rows: impl IntoIterator<Item = &'a Row>) -> String {
    let complete: Vec<&Row> = rows.into_iter().filter(|r| r.complete()).collect();
    if let Some(r) = complete.iter().find(|r| r.joules_per_frame.is_none()) {
        return r.energy.why();
    }
    let mut domains: Vec<&str> = (complete.iter())
        .map(|r| r.energy_domain.map_or("unrecorded", Covers::name))
        .collect();
    domains.sort();
    domains.dedup();
    if domains.len() > 1 {
        return format!(
            "the cells' joules cover different domains ({})",
            domains.join(", ")
        );
    }
    "no measured cell".into()
}

/// A reason short enough for a figure's title: "no meter could be read (battery, rapl,
/// perf, nvml)" for the list [`crate::energy::why_none`] gives, the reason itself when short.
pub fn short_reason(reason: &str) -> String {
    let parts: Vec<&str> = reason.split("; ").collect();
    let names: Vec<&str> = parts
        .iter()
        .filter_map(|p| p.split_once(": unavailable").map(|(n, _)| n))
        .collect();
    if names.len() == parts.len() && !names.is_empty() {
        return format!("no meter could be read: {}", names.join(", "));
    }
    if reason.chars().count() <= 70 {
        return reason.to_string();
    }
    let cut: String = reason.chars().take(67).collect();
    format!("{cut}...")
}

/// The row of one cell; a GPU configuration's in the run's [`primary_pipeline`].
pub fn find<'a>(rows: &'a [Row], scene: &str, config: Config, size: (u32, u32)) -> Option<&'a Row> {
    let line = Line {
        config,
        pipeline: matches!(config, Config::Gpu(_)).then(|| primary_pipeline(rows)),
    };
    find_line(rows, scene, line, size)
}

/// The GPU pipeline whose cells the thesis' comparisons use: the thesis' fragment pipeline
/// where the run has fragment cells (or none at all), else the one its GPU cells ran.
pub fn primary_pipeline(rows: &[Row]) -> GpuPipeline {
    let mut ran = rows.iter().filter_map(Row::pipeline);
    let first = ran.next();
    match first {
        Some(p) if p != GpuPipeline::Fragment && ran.all(|q| q == p) => p,
        _ => GpuPipeline::Fragment,
    }
}

/// One line of a figure or column of a result table: a configuration and, for a GPU one,
/// the pipeline its cells ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Line {
    pub config: Config,
    pub pipeline: Option<GpuPipeline>,
}

impl Line {
    /// A configuration that has no pipeline of its own (CPU, OpenGL), or a GPU one in the
    /// fragment pipeline.
    pub fn thesis(config: Config) -> Line {
        Line {
            config,
            pipeline: matches!(config, Config::Gpu(_)).then_some(GpuPipeline::Fragment),
        }
    }

    /// Whether `r` is a cell of this line.
    pub fn has(self, r: &Row) -> bool {
        r.config == self.config && r.pipeline() == self.pipeline
    }

    /// `gpu-bvh`, or `gpu-bvh (compute)` where `several` pipelines ran.
    pub fn name(self, several: bool) -> String {
        self.with_pipeline(self.config.name(), several)
    }

    /// "GPU BVH", or "GPU BVH (compute)" where `several` pipelines ran.
    pub fn label(self, several: bool) -> String {
        self.with_pipeline(self.config.label(), several)
    }

    fn with_pipeline(self, s: String, several: bool) -> String {
        match self.pipeline {
            Some(p) if several => format!("{s} ({})", p.name()),
            _ => s,
        }
    }
}

/// Whether the run's GPU cells ran in more than one pipeline.
pub fn several_pipelines(rows: &[Row]) -> bool {
    let mut ran = rows.iter().filter_map(Row::pipeline);
    ran.next().is_some_and(|p| ran.any(|q| q != p))
}

/// The run's lines in legend order, each GPU configuration once per pipeline it ran.
pub fn lines(rows: &[Row]) -> Vec<Line> {
    let mut v = Vec::new();
    for config in Config::ALL {
        let pipelines: Vec<Option<GpuPipeline>> = match config {
            Config::Gpu(_) => GpuPipeline::ALL.into_iter().map(Some).collect(),
            _ => vec![None],
        };
        for pipeline in pipelines {
            let line = Line { config, pipeline };
            if rows.iter().any(|r| line.has(r)) {
                v.push(line);
            }
        }
    }
    v
}

/// The row of one cell of `line`.
pub fn find_line<'a>(
    rows: &'a [Row],
    scene: &str,
    line: Line,
    size: (u32, u32),
) -> Option<&'a Row> {
    rows.iter()
        .find(|r| r.scene == scene && line.has(r) && r.size() == size)
}

/// The run's scenes, fewest triangles first.
pub fn scenes(rows: &[Row]) -> Vec<(String, u64)> {
    let mut v: Vec<(String, u64)> = Vec::new();
    for r in rows {
        if !v.iter().any(|s| s.0 == r.scene) {
            v.push((r.scene.clone(), r.triangles));
        }
    }
    v.sort_by_key(|s| (s.1, s.0.clone()));
    v
}

/// The run's sizes, fewest pixels first.
pub fn sizes(rows: &[Row]) -> Vec<(u32, u32)> {
    let mut v: Vec<(u32, u32)> = Vec::new();
    for r in rows {
        if !v.contains(&r.size()) {
            v.push(r.size());
        }
    }
    v.sort_by_key(|&(w, h)| (w as u64 * h as u64, w));
    v
}

/// The run's configurations in legend order.
pub fn configs(rows: &[Row]) -> Vec<Config> {
    Config::ALL
        .into_iter()
        .filter(|c| rows.iter().any(|r| r.config == *c))
        .collect()
}

/// Equation 6-1: a per-frame result at the test size scaled to the device's pixels.
pub fn equation_6_1(test_result: f64, test_pixels: u64, device_pixels: u64) -> f64 {
    test_result * device_pixels as f64 / test_pixels as f64
}

/// Equation 6-1 for a rate: frames per second at the test size on the device.
pub fn equation_6_1_rate(test_fps: f64, test_pixels: u64, device_pixels: u64) -> f64 {
    test_fps * test_pixels as f64 / device_pixels as f64
}

/// The test size whose pixel count is nearest `pixels` in ratio (ties: the larger).
pub fn nearest_size(sizes: &[(u32, u32)], pixels: u64) -> Option<(u32, u32)> {
    sizes.iter().copied().min_by(|a, b| {
        let d = |s: &(u32, u32)| ((s.0 as f64 * s.1 as f64) / pixels as f64).ln().abs();
        d(a).total_cmp(&d(b))
            .then((b.0 as u64 * b.1 as u64).cmp(&(a.0 as u64 * a.1 as u64)))
    })
}

/// One candidate's worst result.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Ranked {
    pub config: Config,
    pub worst: f64,
    pub worst_scene: String,
    /// Mean over the scenes (Single Triangle excluded where others exist).
    pub mean: f64,
    pub mean_fps: f64,
}

/// The structure choice of section 6.2 at one size.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Choice {
    pub size: (u32, u32),
    pub measure: String,
    pub energy: bool,
    pub scenes: Vec<String>,
    /// Candidates best first (smallest worst result).
    pub ranking: Vec<Ranked>,
    /// Candidates without a complete result on every scene, and why.
    pub excluded: Vec<(Config, String)>,
}

impl Choice {
    pub fn best(&self) -> Option<&Ranked> {
        self.ranking.first()
    }
}

/// Choose, at `size`, the configuration whose worst result over the scenes is best, among
/// the ray casters `allow` admits.
pub fn choose(rows: &[Row], size: (u32, u32), allow: &dyn Fn(Config) -> bool, net: bool) -> Choice {
    let scene_list: Vec<String> = scenes(rows)
        .into_iter()
        .filter(|(s, _)| rows.iter().any(|r| r.scene == *s && r.size() == size))
        .map(|s| s.0)
        .collect();
    let cands: Vec<Config> = configs(rows)
        .into_iter()
        .filter(|c| c.casts_rays() && allow(*c))
        .collect();
    let primary = primary_pipeline(rows);
    let at: Vec<&Row> = rows
        .iter()
        .filter(|r| r.size() == size && cands.contains(&r.config))
        .filter(|r| r.pipeline().is_none_or(|p| p == primary))
        .collect();
    let m = measure_for(at.iter().copied(), net);
    let mut ranking = Vec::new();
    let mut excluded = Vec::new();
    'cands: for c in cands {
        let mut vals = Vec::new();
        for s in &scene_list {
            let why = match find(rows, s, c, size) {
                None => "no cell".to_string(),
                Some(r) if !r.ok() => format!("{}: {}", r.status, r.reason),
                Some(r) if !r.complete() => format!(
                    "{} rays unfinished (one pass, --no-resume)",
                    r.unfinished.unwrap_or(0)
                ),
                Some(r) => match m.value(r) {
                    Some(v) => {
                        vals.push((s.clone(), v, r.fps.unwrap_or(f64::NAN), r.triangles));
                        continue;
                    }
                    None => "no value".to_string(),
                },
            };
            excluded.push((c, format!("{s}: {why}")));
            continue 'cands;
        }
        if vals.is_empty() {
            continue;
        }
        let worst = vals
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("not empty");
        let avg_over: Vec<&(String, f64, f64, u64)> = if vals.iter().any(|v| v.3 > 1) {
            vals.iter().filter(|v| v.3 > 1).collect()
        } else {
            vals.iter().collect()
        };
        let n = avg_over.len() as f64;
        ranking.push(Ranked {
            config: c,
            worst: worst.1,
            worst_scene: worst.0.clone(),
            mean: avg_over.iter().map(|v| v.1).sum::<f64>() / n,
            mean_fps: avg_over.iter().map(|v| v.2).sum::<f64>() / n,
        });
    }
    ranking.sort_by(|a, b| a.worst.total_cmp(&b.worst));
    Choice {
        size,
        measure: m.unit(),
        energy: m.is_energy(),
        scenes: scene_list,
        ranking,
        excluded,
    }
}

/// A device of Table 7-1.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Device {
    pub name: &'static str,
    pub width: u32,
    pub height: u32,
    /// A programmable GPU (the thesis' common phone had none).
    pub gpu: bool,
    /// "thesis" or "today".
    pub era: &'static str,
    /// The thesis' Table 7-1 row: structure, joules per frame, frames per second.
    pub thesis: Option<(&'static str, f64, f64)>,
}

/// The thesis' four devices (Table 7-1) and four of today's.
pub const DEVICES: [Device; 8] = [
    Device {
        name: "Cell phone",
        width: 128,
        height: 160,
        gpu: false,
        era: "thesis",
        thesis: Some(("CPU Kd-tree", 3.45, 12.44)),
    },
    Device {
        name: "Cell phone with GPU",
        width: 240,
        height: 320,
        gpu: true,
        era: "thesis",
        thesis: Some(("GPU BVH", 9.45, 4.61)),
    },
    Device {
        name: "PDA",
        width: 480,
        height: 640,
        gpu: true,
        era: "thesis",
        thesis: Some(("GPU BVH", 18.07, 2.60)),
    },
    Device {
        name: "Laptop (17\")",
        width: 1440,
        height: 900,
        gpu: true,
        era: "thesis",
        thesis: Some(("GPU BVH", 46.21, 1.42)),
    },
    Device {
        name: "Phone",
        width: 1080,
        height: 2400,
        gpu: true,
        era: "today",
        thesis: None,
    },
    Device {
        name: "Tablet",
        width: 2048,
        height: 1536,
        gpu: true,
        era: "today",
        thesis: None,
    },
    Device {
        name: "Laptop",
        width: 2560,
        height: 1600,
        gpu: true,
        era: "today",
        thesis: None,
    },
    Device {
        name: "Desktop",
        width: 3840,
        height: 2160,
        gpu: true,
        era: "today",
        thesis: None,
    },
];

/// One row of Table 7-1 as measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TableRow {
    /// The device's name: "Cell phone".
    pub device: String,
    /// "thesis" (the thesis' Table 7-1) or "today".
    pub era: String,
    /// The device's screen: "128x160".
    pub screen: String,
    /// The test size nearest the screen in pixels: "128x128".
    pub test_size: String,
    /// The configuration chosen, empty when none had complete results.
    pub structure: String,
    /// `J/frame` or `s/frame`: what the choice was made on.
    pub chosen_by: String,
    /// Equation 6-1: joules per frame on the device, where energy was measured...
    pub joules_per_frame: Option<f64>,
    /// ...seconds per frame...
    pub seconds_per_frame: Option<f64>,
    /// ...and frames per second (inversely scaled).
    pub fps: Option<f64>,
    /// The thesis' own row of Table 7-1, for the thesis' devices: structure, joules per
    /// frame and frames per second.
    pub thesis_structure: String,
    pub thesis_joules_per_frame: Option<f64>,
    pub thesis_fps: Option<f64>,
    /// What the numbers rest on: energy not measured, CPU configurations only.
    pub note: String,
}

/// Table 7-1 from a run.
pub fn table_7_1(run: &Run) -> Vec<TableRow> {
    let rows = &run.rows;
    let net = run.settings.subtract_idle;
    let sz = sizes(rows);
    let mut out = Vec::new();
    for d in DEVICES {
        let dp = d.width as u64 * d.height as u64;
        let mut t = TableRow {
            device: d.name.into(),
            era: d.era.into(),
            screen: size_name(d.width, d.height),
            thesis_structure: d.thesis.map(|t| t.0.to_string()).unwrap_or_default(),
            thesis_joules_per_frame: d.thesis.map(|t| t.1),
            thesis_fps: d.thesis.map(|t| t.2),
            ..TableRow::default()
        };
        let Some(size) = nearest_size(&sz, dp) else {
            t.note = "no cells".into();
            out.push(t);
            continue;
        };
        t.test_size = size_name(size.0, size.1);
        let gpu = d.gpu;
        let allow = move |c: Config| gpu || matches!(c, Config::Cpu(_));
        let ch = choose(rows, size, &allow, net);
        t.chosen_by = ch.measure.clone();
        match ch.best() {
            None => t.note = "no configuration has complete results on every scene".into(),
            Some(best) => {
                let tp = size.0 as u64 * size.1 as u64;
                t.structure = best.config.label();
                t.fps = Some(equation_6_1_rate(best.mean_fps, tp, dp));
                if ch.energy {
                    t.joules_per_frame = Some(equation_6_1(best.mean, tp, dp));
                    // Time from the same cells.
                    t.seconds_per_frame = t.fps.map(|f| 1.0 / f);
                } else {
                    t.seconds_per_frame = Some(equation_6_1(best.mean, tp, dp));
                    t.note = "energy not measured: chosen and scaled on time".into();
                }
                if !gpu {
                    t.note = [
                        t.note.as_str(),
                        "no programmable GPU: CPU configurations only",
                    ]
                    .iter()
                    .filter(|s| !s.is_empty())
                    .copied()
                    .collect::<Vec<_>>()
                    .join("; ");
                }
            }
        }
        out.push(t);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equation_6_1_reproduces_table_7_1() {
        // Section 6.2.1: 2.76 J/frame and 15.56 fps at 128x128, on a 128x160 phone.
        let (tp, dp) = (128 * 128, 128 * 160);
        assert!((equation_6_1(2.76, tp, dp) - 3.45).abs() < 0.005);
        assert!((equation_6_1_rate(15.56, tp, dp) - 12.45).abs() < 0.005);
        // Section 6.2.3: 37.39 J/frame at 1024x1024 on a 1440x900 laptop.
        assert!((equation_6_1(37.39, 1024 * 1024, 1440 * 900) - 46.21).abs() < 0.005);
        // Section 6.2.2: 15.42 J/frame at 512x512 on a 480x640 PDA.
        assert!((equation_6_1(15.42, 512 * 512, 480 * 640) - 18.07).abs() < 0.005);
    }

    #[test]
    fn nearest_sizes_as_the_thesis_chose() {
        let s: Vec<(u32, u32)> = super::super::THESIS_SIZES.map(|n| (n, n)).to_vec();
        let pick = |w: u64, h: u64| nearest_size(&s, w * h).unwrap().0;
        assert_eq!(pick(128, 160), 128);
        assert_eq!(pick(240, 320), 256);
        assert_eq!(pick(480, 640), 512);
        assert_eq!(pick(1440, 900), 1024);
        assert_eq!(pick(3840, 2160), 1024);
    }
}
