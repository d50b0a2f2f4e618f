//! `report.md`: the machine, the meters, the cells, the figures, Table 7-1, and the thesis'
//! published findings (chapters 6 and 7) side by side with the measured numbers, each
//! marked *agrees*, *differs* or *not measured*.
//!
//! The findings are data: [`CLAIMS`] holds one [`Claim`] per finding (its section, the
//! thesis' words, the scene it needs, what its numbers are, and the check that measures
//! and judges it), and [`findings`] walks the list.
//!
//! How a finding is judged:
//! - "X is the most efficient": the smallest value among the ray casters (OpenGL, which
//!   rasterises, is not a candidate) of the cells that rendered every ray.
//! - An approximate number ("~1.6 times", "roughly 10 times", "at 50%") agrees when the
//!   measured ratio is within a factor of 1.5 of it; a stated range ("2 to 6 times") or
//!   bound ("less than half") is checked as stated.
//! - Where energy was not measured the same comparisons are made on seconds per frame, and
//!   the measured column says "(time)".
//! - The GPU Kd-tree failures are judged on the traversal passes a frame needed: the thesis
//!   ran one pass of 256 x 10 loop iterations (`--iters-per-pass 2560`), so a frame that
//!   needs more than one pass (or, with `--no-resume`, leaves rays unfinished) is one the
//!   thesis could not have rendered.

use super::figures::{scene_title, FigureInfo};
use super::results::{Idle, Machine, Row, Run, Settings, Status};
use super::table::{self, Measure, TableRow};
use super::{size_name, Config, Unit};
use crate::accel::{Kind, Method};
use crate::base::error::{Error, Result};
use crate::base::intersect::Intersect;
use crate::cpu::Traversal;
use crate::gpu::GpuPipeline;
use std::fmt::{self, Write as _};
use std::path::PathBuf;

/// A verdict on one finding.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Verdict {
    Agrees,
    Differs,
    NotMeasured(String),
}

impl Verdict {
    pub fn text(&self) -> String {
        match self {
            Verdict::Agrees => "agrees".into(),
            Verdict::Differs => "**differs**".into(),
            Verdict::NotMeasured(w) => format!("not measured ({w})"),
        }
    }
}

/// One of the thesis' findings, and what this run measured.
#[derive(Clone, Debug)]
pub struct Finding {
    pub section: &'static str,
    pub thesis: String,
    pub measured: String,
    pub verdict: Verdict,
    /// For a finding that differs: what about this run departs from the thesis' set-up and
    /// bears on it ([`reasons`]), each with the run's own figures.
    pub why: Vec<String>,
}

const CPU_GRID: Config = Config::Cpu(Kind::Grid);
const CPU_KD: Config = Config::Cpu(Kind::Kd);
const CPU_BVH: Config = Config::Cpu(Kind::Bvh);
const CPU_NAIVE: Config = Config::Cpu(Kind::Naive);
const GPU_GRID: Config = Config::Gpu(Kind::Grid);
const GPU_KD: Config = Config::Gpu(Kind::Kd);
const GPU_BVH: Config = Config::Gpu(Kind::Bvh);
const CPU_STRUCTS: [Config; 3] = [CPU_GRID, CPU_KD, CPU_BVH];
const GPU_STRUCTS: [Config; 3] = [GPU_GRID, GPU_KD, GPU_BVH];
const STRUCTS: [Config; 6] = [CPU_GRID, CPU_KD, CPU_BVH, GPU_GRID, GPU_KD, GPU_BVH];

/// The thesis' scenes (chapter 4), by their names in result rows.
const TRI: &str = "triangle";
const TOYS: &str = "toys";
const DRAGON: &str = "dragon";
const BUNNY: &str = "bunny";
const COMPLEX: &str = "complex";

/// Within a factor of 1.5 of `stated`.
pub fn near(x: f64, stated: f64) -> bool {
    x >= stated / 1.5 && x <= stated * 1.5
}

/// What a finding's numbers are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Basis {
    /// Energy per frame, or time per frame where energy was not measured (then "(time)"
    /// follows the numbers).
    Cost,
    /// The traversal passes a frame needed: neither energy nor time, never tagged.
    Passes,
}

/// A check's outcome: the measured text and whether it agrees with the thesis, or why
/// the run cannot say.
type Check = std::result::Result<(String, bool), String>;

/// One of the thesis' findings as data.
struct Claim {
    /// The thesis' section ("6.1.1", "abstract").
    section: &'static str,
    /// The finding, in the thesis' words.
    thesis: &'static str,
    /// The scene the finding is about: without its cells it is not measured.
    scene: Option<&'static str>,
    basis: Basis,
    /// Which units the finding compares (what a reason for a difference may be about).
    scope: Scope,
    /// Measures the finding on the run and judges it.
    check: fn(&Ev) -> Check,
}

/// The units a finding is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Scope {
    /// CPU structures against each other.
    Cpu,
    /// GPU structures, or GPU against CPU.
    Gpu,
}

/// A finding about `scene`, measured on energy (or time).
const fn on(
    section: &'static str,
    scene: &'static str,
    thesis: &'static str,
    check: fn(&Ev) -> Check,
) -> Claim {
    Claim {
        scene: Some(scene),
        ..over_all(section, thesis, check)
    }
}

/// A finding over the whole run, measured on energy (or time).
const fn over_all(section: &'static str, thesis: &'static str, check: fn(&Ev) -> Check) -> Claim {
    Claim {
        section,
        thesis,
        scene: None,
        basis: Basis::Cost,
        scope: Scope::Gpu,
        check,
    }
}

/// `c`, about the CPU's structures alone.
const fn cpu_only(c: Claim) -> Claim {
    Claim {
        scope: Scope::Cpu,
        ..c
    }
}

/// `c`, judged on the GPU Kd-tree's traversal passes instead.
const fn on_passes(c: Claim) -> Claim {
    Claim {
        basis: Basis::Passes,
        ..c
    }
}

/// Every finding of the thesis that a run can check, in the thesis' order.
const CLAIMS: &[Claim] = &[
    // 6.1.1 The Single Triangle.
    on("6.1.1", TRI, "Single Triangle: at 128x128 the CPU takes less energy per frame than the GPU", tri_cpu_wins_at_128),
    on("6.1.1", TRI, "Single Triangle: from 256x256 up the GPU is the more efficient unit", tri_gpu_wins_from_256),
    on("6.1.1", TRI, "Single Triangle: at 1024x1024 the CPU structures take roughly 10 times the energy of their GPU counterparts", tri_cpu_over_gpu_at_1024),
    cpu_only(on("6.1.1", TRI, "Single Triangle, CPU: the BasicAS and the BVH are the most efficient structures and the Kd-tree less so (no box test before the one triangle)", tri_cpu_order)),
    cpu_only(on("6.1.1", TRI, "Single Triangle, CPU: the BasicAS and the BVH reach 60% of the CPU grid's energy at best, the Kd-tree 90%", tri_cpu_best_shares)),
    on("6.1.1", TRI, "Single Triangle: at 128x128 the GPU ray casters take about 1.6 times the CPU grid's energy", tri_gpu_share_at_128),
    on("6.1.1", TRI, "Single Triangle: at 1024x1024 the GPU is more than 10 times as efficient as the CPU grid", tri_gpu_share_at_1024),
    on("6.1.1", TRI, "Single Triangle: OpenGL draws less power (~28 W) than the ray casters (36-47 W)", tri_opengl_power),
    // 6.1.2 The Toy Scene.
    on("6.1.2", TOYS, "Toy Scene: the BasicAS would not finish the scene within the five-minute test", toys_naive_too_slow),
    on("6.1.2", TOYS, "Toy Scene: the GPU Kd-tree takes 2 to 6 times the CPU grid's energy at every resolution", toys_gpu_kd_share),
    on("6.1.2", TOYS, "Toy Scene: the other GPU structures take ~1.6 times the CPU grid's energy at 128x128", |ev| toys_gpu_shares(ev, 128, 1.6)),
    on("6.1.2", TOYS, "Toy Scene: ...and are ~10 times more efficient than it at high resolutions (1024x1024)", |ev| toys_gpu_shares(ev, 1024, 0.1)),
    cpu_only(on("6.1.2", TOYS, "Toy Scene: where the CPU is the more efficient unit, the Kd-tree is its best structure", toys_cpu_best_is_kd)),
    on("6.1.2", TOYS, "Toy Scene: at high resolutions the GPU wins, the GPU grid slightly better than the GPU BVH", toys_gpu_grid_wins_largest),
    // 6.1.3 The Small Dragon.
    cpu_only(on("6.1.3", DRAGON, "Small Dragon: the CPU BVH and CPU Kd-tree take less than half the CPU grid's energy per frame", dragon_cpu_trees_share)),
    on("6.1.3", DRAGON, "Small Dragon: at small resolutions (128x128) the GPU structures take 1.1 to 3.25 times the CPU grid's energy", dragon_gpu_share_at_128),
    on("6.1.3", DRAGON, "Small Dragon: every GPU structure beats the CPU grid at 768x768 and above", dragon_gpu_wins_from_768),
    on("6.1.3", DRAGON, "Small Dragon: the GPU BVH is the best GPU structure, under 1/10 of the CPU grid's energy", dragon_gpu_bvh_best),
    on("6.1.3", DRAGON, "Small Dragon: most efficient are the CPU BVH and Kd-tree below 256x256, the GPU BVH at larger sizes", dragon_best_by_size),
    // 6.1.4 The Stanford Bunny.
    on_passes(on("6.1.4", BUNNY, "Stanford Bunny: the GPU Kd-tree could not render the bunny above 256x256 within the GPU's loop limit (one pass), and could at 256x256 and below", bunny_gpu_kd_passes)),
    on("6.1.4", BUNNY, "Stanford Bunny: at 128x128 every CPU structure beats every GPU structure", bunny_cpu_wins_at_128),
    on("6.1.4", BUNNY, "Stanford Bunny: at 128x128 the best is a CPU structure, the CPU BVH at 50% of the CPU grid (the thesis also names the CPU Kd-tree the most efficient there)", bunny_best_at_128),
    on("6.1.4", BUNNY, "Stanford Bunny: at 128x128 the GPU grid is the least efficient structure", bunny_worst_at_128),
    on("6.1.4", BUNNY, "Stanford Bunny: at 256x256 and above the GPU BVH is the most efficient", |ev| gpu_bvh_best_from_256(ev, BUNNY)),
    on("6.1.4", BUNNY, "Stanford Bunny: the GPU BVH takes 11% of the CPU grid's energy at 1024x1024", bunny_gpu_bvh_share),
    // 6.1.5 The Complex Scene.
    on_passes(on("6.1.5", COMPLEX, "Complex Scene: the GPU Kd-tree could not fully traverse the scene at any resolution", complex_gpu_kd_passes)),
    on("6.1.5", COMPLEX, "Complex Scene: the GPU BVH is the most efficient at 256x256 and above", |ev| gpu_bvh_best_from_256(ev, COMPLEX)),
    on("6.1.5", COMPLEX, "Complex Scene: the CPU Kd-tree is the most efficient at 128x128, at 42% of the CPU grid", complex_cpu_kd_best_at_128),
    on("6.1.5", COMPLEX, "Complex Scene: at 256x256 and above every structure (the GPU Kd-tree had no results) takes less than half the CPU grid's energy", complex_half_from_256),
    on("6.1.5", COMPLEX, "Complex Scene: the GPU BVH takes 20% of the CPU grid's energy at 256x256 and 6% at 1024x1024", complex_gpu_bvh_shares),
    // 6.2: the structure choice at each of the thesis' sizes.
    over_all("6.2.1", "At 128x128 the CPU Kd-tree is the most energy-efficient structure (its worst result over the scenes is the best)", |ev| chosen_at(ev, 128, CPU_KD)),
    over_all("6.2.1", "At 256x256 the GPU BVH is the most energy-efficient structure (its worst result over the scenes is the best)", |ev| chosen_at(ev, 256, GPU_BVH)),
    over_all("6.2.2", "At 512x512 the GPU BVH is the most energy-efficient structure (its worst result over the scenes is the best)", |ev| chosen_at(ev, 512, GPU_BVH)),
    over_all("6.2.3", "At 1024x1024 the GPU BVH is the most energy-efficient structure (its worst result over the scenes is the best)", |ev| chosen_at(ev, 1024, GPU_BVH)),
    over_all("6.2.1", "At 256x256 the GPU BVH's cost is almost constant across the scenes, unlike the GPU grid's", gpu_bvh_constant_at_256),
    // The abstract and section 6.1.
    over_all("abstract", "The choice of processing unit has the greatest effect on the cost per frame, then the viewport size, and the structure the least", effects_in_order),
    // Chapter 7.
    over_all("7", "At small resolutions (~128x128) the CPU is the most efficient processing unit", cpu_wins_at_128),
    over_all("7", "At 256x256 and higher the GPU is the most efficient processing unit", gpu_wins_from_256),
    cpu_only(over_all("7", "At small resolutions the Kd-tree and BVH are both more efficient than the uniform grid (CPU, 128x128)", cpu_trees_beat_grid_at_128)),
    over_all("7", "The uniform grid's cost per frame grows with the triangle count; the BVH's stays nearly constant (GPU, largest size)", grid_grows_bvh_constant),
];

/// Compute every finding.
pub fn findings(run: &Run) -> Vec<Finding> {
    let ev = Ev::of(run);
    CLAIMS
        .iter()
        .map(|c| {
            let mut f = judge(&ev, c);
            if f.verdict == Verdict::Differs {
                f.why = reasons(run, &ev, c);
            }
            f
        })
        .collect()
}

/// What about `run` departs from the thesis' set-up and bears on claim `c`: a software GPU
/// (for a finding about the GPU's cost), no energy meter (for one judged on energy), the CPU's
/// threads (the thesis' CPU caster ran on one core), and for the GPU Kd-tree's failures the
/// loop iterations its rays needed here against the thesis' limit of 2560 per pass. Empty
/// when none applies.
fn reasons(run: &Run, ev: &Ev, c: &Claim) -> Vec<String> {
    let mut why = Vec::new();
    let gpu = c.scope == Scope::Gpu;
    // The passes a ray needs are the algorithm's, not the renderer's speed.
    if let (true, Some(gl)) = (gpu && c.basis == Basis::Cost, &run.machine.gl) {
        if crate::gpu::context::software_renderer(&gl.renderer) {
            why.push(format!(
                "the GPU cells ran on {}, a software renderer on the CPU's own {} threads, not on a GPU: GPU against CPU compares two programs on one processor",
                gl.renderer, run.machine.logical_cpus
            ));
        }
    }
    if c.basis == Basis::Cost && !ev.m.is_energy() {
        let meters: Vec<String> = run
            .machine
            .meters
            .iter()
            .map(|m| format!("{}: {}", m.name, m.availability))
            .collect();
        why.push(format!(
            "no energy meter could be read ({}), so seconds per frame stand in for joules: the units' different power draw, which the thesis measured, is left out",
            if meters.is_empty() { "none was tried".to_string() } else { meters.join("; ") }
        ));
    }
    let threads = run.settings.threads.unwrap_or(run.machine.logical_cpus);
    if gpu && c.basis == Basis::Cost && threads > 1 {
        why.push(format!(
            "the CPU cells used {threads} threads; the thesis' CPU ray caster ran on one core (`--threads 1` reproduces it)"
        ));
    }
    if c.basis == Basis::Passes {
        why.extend(kd_iterations(run, c.scene));
    }
    why
}

/// The GPU Kd-tree's loop iterations per ray in `scene` at each size, against the
/// thesis' 2560 per pass.
fn kd_iterations(run: &Run, scene: Option<&str>) -> Option<String> {
    let cells: Vec<String> = run
        .rows
        .iter()
        .filter(|r| Some(r.scene.as_str()) == scene && r.config == GPU_KD && r.ok())
        .filter_map(|r| {
            let it = r.iterations_per_ray?;
            let most = r
                .iterations_max
                .map(|m| format!(", {m} at most"))
                .unwrap_or_default();
            Some(format!(
                "{}: {it:.0} per ray on average{most}, {} pass(es)",
                sz((r.width, r.height)),
                r.passes_max.unwrap_or(0)
            ))
        })
        .collect();
    (!cells.is_empty()).then(|| {
        format!(
            "our Kd-restart's rays needed these loop iterations (the thesis' loop limit: 2560 per pass, this run's --iters-per-pass {}): {}",
            run.settings.iters_per_pass,
            cells.join(", ")
        )
    })
}

/// One claim measured and judged on the run.
fn judge(ev: &Ev, c: &Claim) -> Finding {
    let res = match c.scene {
        Some(s) if !ev.has_scene(s) => Err(format!("no {s} cells")),
        _ => (c.check)(ev),
    };
    let (measured, verdict) = match res {
        Ok((text, ok)) => (
            match c.basis {
                Basis::Cost => format!("{text}{}", ev.tag()),
                Basis::Passes => text,
            },
            if ok {
                Verdict::Agrees
            } else {
                Verdict::Differs
            },
        ),
        Err(why) => ("—".to_string(), Verdict::NotMeasured(why)),
    };
    Finding {
        section: c.section,
        thesis: c.thesis.to_string(),
        measured,
        verdict,
        why: Vec::new(),
    }
}

/// What the ray casters are compared on: energy where every complete ray-casting cell
/// has it, otherwise time (the OpenGL baseline does not decide).
fn casters_measure(run: &Run) -> Measure {
    table::measure_for(
        run.rows.iter().filter(|r| r.unit != Unit::Raster),
        run.settings.subtract_idle,
    )
}

/// What the findings are computed from.
struct Ev<'a> {
    rows: &'a [Row],
    m: Measure,
    sizes: Vec<(u32, u32)>,
}

type Res<T> = std::result::Result<T, String>;

impl<'a> Ev<'a> {
    fn of(run: &'a Run) -> Ev<'a> {
        Ev {
            rows: &run.rows,
            m: casters_measure(run),
            sizes: table::sizes(&run.rows),
        }
    }
    fn tag(&self) -> &'static str {
        if self.m.is_energy() {
            ""
        } else {
            " (time)"
        }
    }
    fn has_scene(&self, s: &str) -> bool {
        self.rows.iter().any(|r| r.scene == s)
    }
    fn size(&self, n: u32) -> Res<(u32, u32)> {
        if self.sizes.contains(&(n, n)) {
            Ok((n, n))
        } else {
            Err(format!("no {n}x{n} cells"))
        }
    }
    fn largest(&self) -> Res<(u32, u32)> {
        self.sizes.last().copied().ok_or_else(|| "no cells".into())
    }
    fn at_least(&self, n: u32) -> Vec<(u32, u32)> {
        self.sizes
            .iter()
            .copied()
            .filter(|s| s.0 as u64 * s.1 as u64 >= n as u64 * n as u64)
            .collect()
    }
    /// [`Ev::at_least`], or why there is no such size.
    fn sizes_from(&self, n: u32) -> Res<Vec<(u32, u32)>> {
        let v = self.at_least(n);
        if v.is_empty() {
            return Err(format!("no size of {n}x{n} or more"));
        }
        Ok(v)
    }
    fn row(&self, scene: &str, c: Config, sz: (u32, u32)) -> Option<&'a Row> {
        table::find(self.rows, scene, c, sz)
    }
    fn val(&self, scene: &str, c: Config, s: (u32, u32)) -> Res<f64> {
        let r = self
            .row(scene, c, s)
            .ok_or_else(|| format!("no {} cell for {scene} at {}", c.name(), sz(s)))?;
        let cell = || format!("{scene} {} {}", c.name(), sz(s));
        if !r.ok() {
            return Err(format!("{}: {}", cell(), r.status));
        }
        if !r.complete() {
            return Err(format!("{}: rays unfinished", cell()));
        }
        self.m
            .value(r)
            .ok_or_else(|| format!("{}: no {}", cell(), self.m.unit()))
    }
    fn rel(&self, scene: &str, c: Config, sz: (u32, u32)) -> Res<f64> {
        Ok(self.val(scene, c, sz)? / self.val(scene, CPU_GRID, sz)?)
    }
    /// The most efficient ray caster for `scene` at `sz` among the complete cells.
    fn best(&self, scene: &str, sz: (u32, u32), among: &[Config]) -> Res<(Config, f64)> {
        among
            .iter()
            .filter_map(|&c| self.val(scene, c, sz).ok().map(|v| (c, v)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .ok_or_else(|| format!("no complete cell for {scene} at {}", size_name(sz.0, sz.1)))
    }
    /// The best CPU and the best GPU configuration, with their values.
    fn unit_best(&self, scene: &str, s: (u32, u32)) -> Res<(Config, f64, Config, f64)> {
        let (c, cv) = self.best(scene, s, &of_unit(Unit::Cpu))?;
        let (g, gv) = self.best(scene, s, &of_unit(Unit::Gpu))?;
        Ok((c, cv, g, gv))
    }
    /// The best ray caster at each of `sizes`.
    fn best_at(&self, scene: &str, sizes: &[(u32, u32)]) -> Res<Vec<((u32, u32), Config)>> {
        let mut v = Vec::new();
        for &s in sizes {
            v.push((s, self.best(scene, s, &casters())?.0));
        }
        if v.is_empty() {
            return Err("no such sizes".into());
        }
        Ok(v)
    }
    /// Each of `configs` relative to the CPU grid: all of them, or why not.
    fn rels(&self, scene: &str, configs: &[Config], s: (u32, u32)) -> Res<Vec<(Config, f64)>> {
        configs
            .iter()
            .map(|&c| self.rel(scene, c, s).map(|x| (c, x)))
            .collect()
    }
    /// Those of `configs` that have a value relative to the CPU grid.
    fn some_rels(&self, scene: &str, configs: &[Config], s: (u32, u32)) -> Vec<(Config, f64)> {
        configs
            .iter()
            .filter_map(|&c| self.rel(scene, c, s).ok().map(|x| (c, x)))
            .collect()
    }
    /// The GPU Kd-tree's passes per frame at most, and its unfinished rays.
    fn passes(&self, scene: &str, s: (u32, u32)) -> Res<(u32, u64)> {
        let r = self
            .row(scene, GPU_KD, s)
            .ok_or_else(|| format!("no gpu-kd cell at {}", sz(s)))?;
        if !r.ok() {
            return Err(format!("gpu-kd {}: {}", sz(s), r.status));
        }
        Ok((r.passes_max.unwrap_or(0), r.unfinished.unwrap_or(0)))
    }
}

/// The ray casters in legend order.
fn casters() -> Vec<Config> {
    Config::ALL.into_iter().filter(|c| c.casts_rays()).collect()
}

/// The configurations of `unit` in legend order.
fn of_unit(unit: Unit) -> Vec<Config> {
    Config::ALL
        .into_iter()
        .filter(|c| c.unit() == unit)
        .collect()
}

fn fmt_rel(x: f64) -> String {
    if x >= 10.0 {
        format!("{x:.1}")
    } else if x >= 0.1 {
        format!("{x:.2}")
    } else {
        format!("{x:.3}")
    }
}

fn sz(s: (u32, u32)) -> String {
    size_name(s.0, s.1)
}

/// "gpu-grid 1.20, gpu-bvh 0.90".
fn show_rels(v: &[(Config, f64)]) -> String {
    v.iter()
        .map(|(c, x)| format!("{} {}", c.name(), fmt_rel(*x)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// "256x256: gpu-bvh, 512x512: gpu-bvh".
fn show_best(v: &[((u32, u32), Config)]) -> String {
    v.iter()
        .map(|(s, c)| format!("{}: {}", sz(*s), c.name()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Largest over smallest.
fn spread(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max) / v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// Spearman's rank correlation (no ties expected).
fn spearman(a: &[f64], b: &[f64]) -> f64 {
    let rank = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (ra, rb) = (rank(a), rank(b));
    let n = a.len() as f64;
    let d2: f64 = ra.iter().zip(&rb).map(|(x, y)| (x - y).powi(2)).sum();
    1.0 - 6.0 * d2 / (n * (n * n - 1.0))
}

// 6.1.1 The Single Triangle.

fn tri_cpu_wins_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let (c, cv, g, gv) = ev.unit_best(TRI, s)?;
    Ok((
        format!(
            "best CPU {} {:.3e}, best GPU {} {:.3e} {}",
            c.name(),
            cv,
            g.name(),
            gv,
            ev.m.unit()
        ),
        cv < gv,
    ))
}

fn tri_gpu_wins_from_256(ev: &Ev) -> Check {
    let mut ok = true;
    let mut t = Vec::new();
    for s in ev.sizes_from(256)? {
        let (_, cv, _, gv) = ev.unit_best(TRI, s)?;
        ok &= gv < cv;
        t.push(format!("{}: GPU/CPU {}", sz(s), fmt_rel(gv / cv)));
    }
    Ok((t.join(", "), ok))
}

fn tri_cpu_over_gpu_at_1024(ev: &Ev) -> Check {
    let s = ev.size(1024)?;
    let mut r = Vec::new();
    for k in [Kind::Grid, Kind::Kd, Kind::Bvh] {
        let x = ev.val(TRI, Config::Cpu(k), s)? / ev.val(TRI, Config::Gpu(k), s)?;
        r.push((k.name(), x));
    }
    let gm = (r.iter().map(|x| x.1.ln()).sum::<f64>() / r.len() as f64).exp();
    let each: Vec<String> = r
        .iter()
        .map(|(k, x)| format!("{k} {}", fmt_rel(*x)))
        .collect();
    Ok((
        format!(
            "CPU/GPU: {} (geometric mean {})",
            each.join(", "),
            fmt_rel(gm)
        ),
        near(gm, 10.0),
    ))
}

fn tri_cpu_order(ev: &Ev) -> Check {
    let mut means = Vec::new();
    for c in [CPU_NAIVE, CPU_BVH, CPU_KD, CPU_GRID] {
        let v: Vec<f64> = ev
            .sizes
            .iter()
            .filter_map(|&s| ev.rel(TRI, c, s).ok())
            .collect();
        if v.is_empty() {
            return Err(format!("no {} cells", c.name()));
        }
        means.push((c, mean(&v)));
    }
    let g = |c: Config| {
        means
            .iter()
            .find(|m| m.0 == c)
            .map(|m| m.1)
            .unwrap_or(f64::NAN)
    };
    let ok = g(CPU_NAIVE).max(g(CPU_BVH)) < g(CPU_KD).min(g(CPU_GRID));
    Ok((
        format!("mean relative to the CPU grid: {}", show_rels(&means)),
        ok,
    ))
}

fn tri_cpu_best_shares(ev: &Ev) -> Check {
    let best = |c: Config| -> Res<f64> {
        ev.sizes
            .iter()
            .filter_map(|&s| ev.rel(TRI, c, s).ok())
            .reduce(f64::min)
            .ok_or_else(|| format!("no {} cells", c.name()))
    };
    let (n, b, k) = (best(CPU_NAIVE)?, best(CPU_BVH)?, best(CPU_KD)?);
    Ok((
        format!(
            "best relative: naive {}, bvh {}, kd {}",
            fmt_rel(n),
            fmt_rel(b),
            fmt_rel(k)
        ),
        near(n, 0.6) && near(b, 0.6) && near(k, 0.9),
    ))
}

fn tri_gpu_share_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let v: Vec<f64> = ev
        .some_rels(TRI, &GPU_STRUCTS, s)
        .into_iter()
        .map(|x| x.1)
        .collect();
    if v.is_empty() {
        return Err("no GPU cells at 128x128".into());
    }
    let m = mean(&v);
    Ok((
        format!(
            "GPU structures relative to the CPU grid: mean {}",
            fmt_rel(m)
        ),
        near(m, 1.6),
    ))
}

fn tri_gpu_share_at_1024(ev: &Ev) -> Check {
    let s = ev.size(1024)?;
    let v = ev.some_rels(TRI, &GPU_STRUCTS, s);
    if v.is_empty() {
        return Err("no GPU cells at 1024x1024".into());
    }
    Ok((
        show_rels(&v) + " of the CPU grid",
        v.iter().all(|x| x.1 < 0.1),
    ))
}

fn tri_opengl_power(ev: &Ev) -> Check {
    if !ev.m.is_energy() {
        return Err("power needs an energy meter".into());
    }
    let watts = |c: Config, s| {
        ev.row(TRI, c, s)
            .filter(|r| c == Config::Raster || r.complete())
            .and_then(|r| r.watts)
    };
    let mut ok = true;
    let mut t = Vec::new();
    for &s in &ev.sizes {
        let Some(o) = watts(Config::Raster, s) else {
            continue;
        };
        if let Some(mn) = casters()
            .into_iter()
            .filter_map(|c| watts(c, s))
            .reduce(f64::min)
        {
            ok &= o < mn;
            t.push(format!(
                "{}: OpenGL {o:.1} W, ray casters from {mn:.1} W",
                sz(s)
            ));
        }
    }
    if t.is_empty() {
        return Err("no OpenGL power".into());
    }
    Ok((t.join("; "), ok))
}

// 6.1.2 The Toy Scene.

fn toys_naive_too_slow(ev: &Ev) -> Check {
    let rs: Vec<&Row> = ev
        .rows
        .iter()
        .filter(|r| r.scene == TOYS && r.structure == Some(Kind::Naive))
        .collect();
    if rs.is_empty() {
        return Err("no naive cells".into());
    }
    let ran: Vec<&&Row> = rs.iter().filter(|r| r.ok()).collect();
    if ran.is_empty() {
        return Err("skipped by --naive-budget, not run".into());
    }
    let worst = ran.iter().filter_map(|r| r.s_per_frame).fold(0.0, f64::max);
    Ok((
        format!("naive ran, slowest frame {worst:.2} s"),
        worst > 300.0,
    ))
}

fn toys_gpu_kd_share(ev: &Ev) -> Check {
    let mut t = Vec::new();
    let mut ok = true;
    for &s in &ev.sizes {
        let r = ev.rel(TOYS, GPU_KD, s)?;
        ok &= (2.0..=6.0).contains(&r);
        t.push(format!("{}: {}", sz(s), fmt_rel(r)));
    }
    Ok((t.join(", "), ok))
}

/// The GPU grid and BVH at `n`x`n` near `stated` times the CPU grid's cost.
fn toys_gpu_shares(ev: &Ev, n: u32, stated: f64) -> Check {
    let v = ev.rels(TOYS, &[GPU_GRID, GPU_BVH], ev.size(n)?)?;
    Ok((show_rels(&v), v.iter().all(|x| near(x.1, stated))))
}

fn toys_cpu_best_is_kd(ev: &Ev) -> Check {
    let mut t = Vec::new();
    let mut ok = true;
    for &s in &ev.sizes {
        let (c, cv, _, gv) = ev.unit_best(TOYS, s)?;
        if cv < gv {
            ok &= c == CPU_KD;
            t.push(format!("{}: {}", sz(s), c.name()));
        }
    }
    if t.is_empty() {
        return Err("the CPU was the more efficient unit at no size".into());
    }
    Ok((format!("CPU wins at {}", t.join(", ")), ok))
}

fn toys_gpu_grid_wins_largest(ev: &Ev) -> Check {
    let s = ev.largest()?;
    let (best, _) = ev.best(TOYS, s, &casters())?;
    let (g, b) = (ev.val(TOYS, GPU_GRID, s)?, ev.val(TOYS, GPU_BVH, s)?);
    Ok((
        format!(
            "{}: best {}, gpu-grid/gpu-bvh {}",
            sz(s),
            best.name(),
            fmt_rel(g / b)
        ),
        matches!(best, Config::Gpu(_)) && g < b,
    ))
}

// 6.1.3 The Small Dragon.

fn dragon_cpu_trees_share(ev: &Ev) -> Check {
    let mut t = Vec::new();
    let mut ok = true;
    for &s in &ev.sizes {
        let (b, k) = (ev.rel(DRAGON, CPU_BVH, s)?, ev.rel(DRAGON, CPU_KD, s)?);
        ok &= b < 0.5 && k < 0.5;
        t.push(format!("{}: bvh {} kd {}", sz(s), fmt_rel(b), fmt_rel(k)));
    }
    Ok((t.join(", "), ok))
}

fn dragon_gpu_share_at_128(ev: &Ev) -> Check {
    let v = ev.rels(DRAGON, &GPU_STRUCTS, ev.size(128)?)?;
    Ok((show_rels(&v), v.iter().all(|x| (1.1..=3.25).contains(&x.1))))
}

fn dragon_gpu_wins_from_768(ev: &Ev) -> Check {
    let mut t = Vec::new();
    let mut ok = true;
    for s in ev.sizes_from(768)? {
        for c in GPU_STRUCTS {
            let r = ev.rel(DRAGON, c, s)?;
            ok &= r < 1.0;
            t.push(format!("{} {} {}", sz(s), c.name(), fmt_rel(r)));
        }
    }
    Ok((t.join(", "), ok))
}

fn dragon_gpu_bvh_best(ev: &Ev) -> Check {
    let s = ev.largest()?;
    let (g, _) = ev.best(DRAGON, s, &GPU_STRUCTS)?;
    let r = ev.rel(DRAGON, GPU_BVH, s)?;
    Ok((
        format!(
            "{}: best GPU {}, gpu-bvh {} of the CPU grid",
            sz(s),
            g.name(),
            fmt_rel(r)
        ),
        g == GPU_BVH && r < 0.1,
    ))
}

fn dragon_best_by_size(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let (b, _) = ev.best(DRAGON, s, &casters())?;
    let v = ev.best_at(DRAGON, &ev.at_least(512))?;
    let ok = (b == CPU_BVH || b == CPU_KD) && v.iter().all(|x| x.1 == GPU_BVH);
    Ok((format!("128x128: {}, {}", b.name(), show_best(&v)), ok))
}

// 6.1.4 The Stanford Bunny and 6.1.5 the Complex Scene: the GPU Kd-tree's passes.

/// Whether a frame with these passes and unfinished rays is one the thesis' single pass
/// could not render.
fn fails(p: (u32, u64)) -> bool {
    p.0 > 1 || p.1 > 0
}

/// The passes the GPU Kd-tree needed at every size, each judged by `ok`.
fn gpu_kd_passes(ev: &Ev, scene: &str, ok: fn((u32, u32), (u32, u64)) -> bool) -> Check {
    let mut t = Vec::new();
    let mut all = true;
    for &s in &ev.sizes {
        let p = ev.passes(scene, s)?;
        all &= ok(s, p);
        t.push(if p.1 > 0 {
            format!("{}: {} rays unfinished", sz(s), p.1)
        } else {
            format!("{}: {} pass(es)", sz(s), p.0)
        });
    }
    Ok((
        format!("passes of 2560 iterations needed: {}", t.join(", ")),
        all,
    ))
}

fn bunny_gpu_kd_passes(ev: &Ev) -> Check {
    gpu_kd_passes(ev, BUNNY, |s, p| {
        fails(p) == (s.0 as u64 * s.1 as u64 > 256 * 256)
    })
}

fn bunny_cpu_wins_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let worst_cpu = CPU_STRUCTS
        .iter()
        .map(|&c| ev.val(BUNNY, c, s))
        .collect::<Res<Vec<_>>>()?
        .into_iter()
        .fold(0.0, f64::max);
    let best_gpu = GPU_STRUCTS
        .iter()
        .filter_map(|&c| ev.val(BUNNY, c, s).ok())
        .fold(f64::INFINITY, f64::min);
    Ok((
        format!(
            "worst CPU {worst_cpu:.3e}, best GPU {best_gpu:.3e} {}",
            ev.m.unit()
        ),
        worst_cpu < best_gpu,
    ))
}

fn bunny_best_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let (b, _) = ev.best(BUNNY, s, &casters())?;
    let r = ev.rel(BUNNY, CPU_BVH, s)?;
    Ok((
        format!("best {}, cpu-bvh {} of the CPU grid", b.name(), fmt_rel(r)),
        (b == CPU_BVH || b == CPU_KD) && near(r, 0.5),
    ))
}

fn bunny_worst_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let worst = STRUCTS
        .iter()
        .filter_map(|&c| ev.val(BUNNY, c, s).ok().map(|v| (c, v)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .ok_or("no cells")?;
    Ok((
        format!("least efficient {}", worst.0.name()),
        worst.0 == GPU_GRID,
    ))
}

/// The GPU BVH the best ray caster at every size from 256x256.
fn gpu_bvh_best_from_256(ev: &Ev, scene: &str) -> Check {
    let v = ev.best_at(scene, &ev.at_least(256))?;
    Ok((show_best(&v), v.iter().all(|x| x.1 == GPU_BVH)))
}

fn bunny_gpu_bvh_share(ev: &Ev) -> Check {
    let r = ev.rel(BUNNY, GPU_BVH, ev.size(1024)?)?;
    Ok((format!("{} of the CPU grid", fmt_rel(r)), near(r, 0.11)))
}

// 6.1.5 The Complex Scene.

fn complex_gpu_kd_passes(ev: &Ev) -> Check {
    gpu_kd_passes(ev, COMPLEX, |_, p| fails(p))
}

fn complex_cpu_kd_best_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let (b, _) = ev.best(COMPLEX, s, &casters())?;
    let r = ev.rel(COMPLEX, CPU_KD, s)?;
    Ok((
        format!("best {}, cpu-kd {} of the CPU grid", b.name(), fmt_rel(r)),
        b == CPU_KD && near(r, 0.42),
    ))
}

fn complex_half_from_256(ev: &Ev) -> Check {
    let mut worst: Option<(Config, (u32, u32), f64)> = None;
    for s in ev.sizes_from(256)? {
        for c in [CPU_KD, CPU_BVH, GPU_GRID, GPU_BVH] {
            let r = ev.rel(COMPLEX, c, s)?;
            if worst.is_none_or(|w| r > w.2) {
                worst = Some((c, s, r));
            }
        }
    }
    let w = worst.expect("sizes checked");
    Ok((
        format!(
            "largest ratio {} ({} at {})",
            fmt_rel(w.2),
            w.0.name(),
            sz(w.1)
        ),
        w.2 < 0.5,
    ))
}

fn complex_gpu_bvh_shares(ev: &Ev) -> Check {
    let a = ev.rel(COMPLEX, GPU_BVH, ev.size(256)?)?;
    let b = ev.rel(COMPLEX, GPU_BVH, ev.size(1024)?)?;
    Ok((
        format!("256x256: {}, 1024x1024: {}", fmt_rel(a), fmt_rel(b)),
        near(a, 0.2) && near(b, 0.06),
    ))
}

// 6.2: the structure choice.

/// Section 6.2's choice at `n`x`n` is `want`.
fn chosen_at(ev: &Ev, n: u32, want: Config) -> Check {
    let s = ev.size(n)?;
    let net = matches!(ev.m, Measure::Energy { net: true, .. });
    let ch = table::choose(ev.rows, s, &|_| true, net);
    let best = ch
        .best()
        .ok_or("no configuration has complete results on every scene")?;
    Ok((
        format!(
            "chosen: {} (worst {:.3e} {} on {})",
            best.config.name(),
            best.worst,
            ch.measure,
            best.worst_scene
        ),
        best.config == want,
    ))
}

fn gpu_bvh_constant_at_256(ev: &Ev) -> Check {
    let s = ev.size(256)?;
    let spread_of = |c: Config| -> Res<f64> {
        let v: Vec<f64> = table::scenes(ev.rows)
            .iter()
            .filter(|x| x.1 > 1)
            .map(|x| ev.val(&x.0, c, s))
            .collect::<Res<_>>()?;
        if v.len() < 2 {
            return Err("fewer than two scenes".into());
        }
        Ok(spread(&v))
    };
    let (b, g) = (spread_of(GPU_BVH)?, spread_of(GPU_GRID)?);
    Ok((
        format!(
            "largest/smallest over the scenes: gpu-bvh {}, gpu-grid {}",
            fmt_rel(b),
            fmt_rel(g)
        ),
        b < g,
    ))
}

// The abstract and section 6.1.

/// The log factors between units, between sizes and between structures of a unit, over
/// every scene, structure and size where both sides were measured.
fn effect_logs(ev: &Ev) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let (mut unit, mut size, mut structure) = (Vec::new(), Vec::new(), Vec::new());
    let vals = |scene: &str, cs: &[Config], s| -> Vec<f64> {
        cs.iter()
            .filter_map(|&c| ev.val(scene, c, s).ok())
            .collect()
    };
    for (scene, _) in &table::scenes(ev.rows) {
        for k in [Kind::Grid, Kind::Kd, Kind::Bvh] {
            for &s in &ev.sizes {
                if let [c, g] = vals(scene, &[Config::Cpu(k), Config::Gpu(k)], s)[..] {
                    unit.push((c / g).ln().abs());
                }
            }
            for c in [Config::Cpu(k), Config::Gpu(k)] {
                let v: Vec<f64> = ev
                    .sizes
                    .iter()
                    .filter_map(|&s| ev.val(scene, c, s).ok())
                    .collect();
                if v.len() >= 2 {
                    size.push(spread(&v).ln());
                }
            }
        }
        for &s in &ev.sizes {
            for of_unit in [CPU_STRUCTS, GPU_STRUCTS] {
                let v = vals(scene, &of_unit, s);
                if v.len() >= 2 {
                    structure.push(spread(&v).ln());
                }
            }
        }
    }
    (unit, size, structure)
}

fn effects_in_order(ev: &Ev) -> Check {
    let (unit, size, structure) = effect_logs(ev);
    if unit.is_empty() || size.is_empty() || structure.is_empty() {
        return Err("needs CPU and GPU cells at two sizes or more".into());
    }
    let (u, z, st) = (mean(&unit).exp(), mean(&size).exp(), mean(&structure).exp());
    Ok((
        format!(
            "typical factor between units {}, between the smallest and largest size {}, between structures of a unit {}",
            fmt_rel(u),
            fmt_rel(z),
            fmt_rel(st)
        ),
        u > z && z > st,
    ))
}

// Chapter 7.

fn cpu_wins_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let mut t = Vec::new();
    let mut ok = true;
    for (scene, _) in table::scenes(ev.rows) {
        let (c, cv, g, gv) = ev.unit_best(&scene, s)?;
        ok &= cv < gv;
        t.push(format!(
            "{scene}: {}",
            if cv < gv { c.name() } else { g.name() }
        ));
    }
    Ok((format!("best at 128x128: {}", t.join(", ")), ok))
}

fn gpu_wins_from_256(ev: &Ev) -> Check {
    let mut lose = Vec::new();
    let mut n = 0;
    for s in ev.sizes_from(256)? {
        for (scene, _) in table::scenes(ev.rows) {
            let (c, cv, _, gv) = ev.unit_best(&scene, s)?;
            n += 1;
            if cv <= gv {
                lose.push(format!("{scene} {} ({})", sz(s), c.name()));
            }
        }
    }
    Ok((
        if lose.is_empty() {
            format!("GPU best in all {n} scene-size pairs")
        } else {
            format!("CPU best in {} of {n}: {}", lose.len(), lose.join(", "))
        },
        lose.is_empty(),
    ))
}

fn cpu_trees_beat_grid_at_128(ev: &Ev) -> Check {
    let s = ev.size(128)?;
    let mut t = Vec::new();
    let mut ok = true;
    for (scene, n) in table::scenes(ev.rows) {
        if n <= 1 {
            continue;
        }
        let (k, b) = (ev.rel(&scene, CPU_KD, s)?, ev.rel(&scene, CPU_BVH, s)?);
        ok &= k < 1.0 && b < 1.0;
        t.push(format!("{scene}: kd {} bvh {}", fmt_rel(k), fmt_rel(b)));
    }
    if t.is_empty() {
        return Err("no scene beyond the Single Triangle".into());
    }
    Ok((format!("relative to the CPU grid: {}", t.join(", ")), ok))
}

fn grid_grows_bvh_constant(ev: &Ev) -> Check {
    let s = ev.largest()?;
    let scenes: Vec<(String, u64)> = table::scenes(ev.rows)
        .into_iter()
        .filter(|x| x.1 > 1)
        .collect();
    if scenes.len() < 3 {
        return Err("fewer than three scenes beyond the Single Triangle".into());
    }
    let vals = |c: Config| -> Res<Vec<f64>> { scenes.iter().map(|x| ev.val(&x.0, c, s)).collect() };
    let (g, b) = (vals(GPU_GRID)?, vals(GPU_BVH)?);
    let tris: Vec<f64> = scenes.iter().map(|x| x.1 as f64).collect();
    let rho = spearman(&tris, &g);
    Ok((
        format!(
            "{}: gpu-grid rank correlation with triangles {rho:.2}; largest/smallest gpu-grid {}, gpu-bvh {}",
            sz(s),
            fmt_rel(spread(&g)),
            fmt_rel(spread(&b))
        ),
        rho > 0.0 && spread(&b) < spread(&g),
    ))
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "—".into())
}

fn sci(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "—".into())
}

/// Write `report.md` into the run directory.
pub fn write(run: &Run, figs: &[FigureInfo], table71: &[TableRow]) -> Result<PathBuf> {
    let text = render(run, figs, table71)
        .map_err(|e| Error::other(format!("report.md: cannot format: {e}")))?;
    let p = run.dir.join("report.md");
    super::results::atomic_write(&p, text.as_bytes())?;
    Ok(p)
}

/// `report.md`'s text, section by section.
fn render(
    run: &Run,
    figs: &[FigureInfo],
    table71: &[TableRow],
) -> std::result::Result<String, fmt::Error> {
    let mut o = String::new();
    head(&mut o, run)?;
    settings(&mut o, &run.settings)?;
    machine(&mut o, &run.machine)?;
    meters(&mut o, &run.machine, &run.idle)?;
    cells(&mut o, run)?;
    results(&mut o, &run.rows)?;
    figures(&mut o, figs)?;
    table_7_1(&mut o, run, table71)?;
    side_by_side(&mut o, run)?;
    iterations(&mut o, &run.rows)?;
    model(&mut o, &run.rows)?;
    Ok(o)
}

/// The title, and the warnings: energy not measured, GPU cells on a software rasteriser.
fn head(o: &mut String, run: &Run) -> fmt::Result {
    let s = &run.settings;
    writeln!(o, "# wattcast: {}", s.label)?;
    writeln!(o)?;
    writeln!(
        o,
        "The thesis' energy and time study (chapters 5 and 6) as run on this machine. Created {}; directory `{}`.",
        s.created,
        run.dir.display()
    )?;
    writeln!(o)?;
    if !casters_measure(run).is_energy() {
        let why = if run.rows.iter().any(|r| r.joules_per_frame.is_some()) {
            let casters = run.rows.iter().filter(|r| r.unit != Unit::Raster);
            format!(
                "some cells have no energy, or not of one domain: {}",
                table::energy_reason(casters)
            )
        } else {
            crate::energy::why_none(&run.machine.meters)
        };
        writeln!(
            o,
            "> **Energy was not measured on this run** ({why}). The figures, Table 7-1 and the comparison with the thesis below are drawn from **time per frame** instead, and say so. No energy figure here is a measurement unless its column says `measured`."
        )?;
        writeln!(o)?;
    }
    if let Some(gl) = &run.machine.gl {
        let r = gl.renderer.to_lowercase();
        if r.contains("llvmpipe") || r.contains("softpipe") {
            writeln!(
                o,
                "> **The GPU configurations ran on `{}`, Mesa's software rasteriser on the CPU**, not on a graphics processor: their numbers measure the fragment-shader algorithms on CPU cores, and the CPU-against-GPU comparisons of the thesis do not carry over.",
                gl.renderer
            )?;
            writeln!(o)?;
        }
    }
    Ok(())
}

/// "## Settings": what was asked for.
fn settings(o: &mut String, s: &Settings) -> fmt::Result {
    let sizes: Vec<String> = s.sizes.iter().map(|z| size_name(z[0], z[1])).collect();
    let frames = format!(
        "{}{}, at least {}, after {} warm-up frame(s); camera turning 1 degree per frame (the thesis: 300 s per cell)",
        s.duration_s.map(|d| format!("{d} s")).unwrap_or_default(),
        s.frames
            .map(|f| format!("{}{f} frames", if s.duration_s.is_some() { " or " } else { "" }))
            .unwrap_or_default(),
        s.min_frames,
        s.warmup
    );
    let meter = format!(
        "{} at {} readings per second; idle baseline {} s before and after{}",
        s.meter,
        s.sample_hz,
        s.idle_s,
        if s.subtract_idle { ", subtracted" } else { "" }
    );
    let resume = if s.gpu_resume {
        "unfinished rays resume in further passes"
    } else {
        "one pass per frame (--no-resume, as the thesis measured)"
    };
    let gpu = format!(
        "{resume}; {} loop iterations per pass, at most {} passes; data textures at most {} wide",
        s.iters_per_pass, s.max_passes, s.max_tex_width
    );
    let cpu = s
        .threads
        .map(|t| format!("{t} threads"))
        .unwrap_or_else(|| "one thread per core".into());
    let depth = s
        .kd_max_depth
        .map(|d| d.to_string())
        .unwrap_or_else(|| "round(8 + 1.3 log2 n)".into());
    let structures = format!(
        "grid density {}, Kd-tree leaves of at most {} triangles, Kd-tree depth {depth}",
        s.grid_density, s.kd_leaf_size
    );
    let naive = format!(
        "only where triangles x pixels <= {} ray-triangle tests per frame",
        s.naive_budget
    );
    writeln!(o, "## Settings")?;
    writeln!(o)?;
    writeln!(o, "| setting | value |")?;
    key_values(
        o,
        &[
            ("scenes", s.scenes.join(", ")),
            ("configurations", names(&s.configs)),
            ("viewport sizes", sizes.join(", ")),
            ("frames per cell", frames),
            ("meter", meter),
            ("GPU", gpu),
            ("GPU pipeline", pipelines(s)),
            ("CPU", cpu),
            ("structures", structures),
            ("naive caster", naive),
            ("builds and traversals", builds(s)),
        ],
    )
}

/// The settings' GPU pipelines: "fragment (the thesis')", or each of several side by side,
/// with the fragment pipeline's tiles.
fn pipelines(s: &Settings) -> String {
    let tiles = match s.gpu_tiles {
        1 => "one quad per pass (the thesis')".to_string(),
        t => format!("the quad split into {t}x{t} tiles (--gpu-tiles)"),
    };
    let named: Vec<String> = s
        .gpu_pipeline
        .iter()
        .map(|p| match p {
            GpuPipeline::Fragment => format!("fragment ({tiles})"),
            GpuPipeline::Compute => "compute (one dispatch per frame)".to_string(),
        })
        .collect();
    match &named[..] {
        [one] => one.clone(),
        more => format!(
            "{}, side by side: each GPU configuration's cells once per pipeline; the comparisons with the thesis use the fragment pipeline's",
            more.join(" and ")
        ),
    }
}

/// A two-column table's rule and rows, and the blank line after it.
fn key_values(o: &mut String, rows: &[(&str, String)]) -> fmt::Result {
    writeln!(o, "|---|---|")?;
    for (k, v) in rows {
        writeln!(o, "| {k} | {v} |")?;
    }
    writeln!(o)
}

/// Configurations as the settings list them: `cpu-grid, gpu-bvh, opengl`.
fn names(configs: &[Config]) -> String {
    let v: Vec<String> = configs.iter().map(|c| c.name()).collect();
    v.join(", ")
}

/// The settings' builds and traversals: the thesis' or not.
fn builds(s: &Settings) -> String {
    let thesis = s.build == Method::Faithful
        && s.cpu_traversal == Traversal::Scalar
        && s.gpu_traversal == "thesis"
        && s.intersect == Intersect::Mt
        && !s.skip;
    let intersect = match s.intersect {
        Intersect::Mt => String::new(),
        t => format!(", --intersect {}", t.name()),
    };
    format!(
        "{}: --build {}, --cpu-traversal {}, --gpu-traversal {}{intersect}, {}",
        if thesis {
            "the thesis'"
        } else {
            "NOT the thesis' (faster options beside it; the thesis' findings below were measured with its own)"
        },
        s.build.name(),
        s.cpu_traversal.name(),
        s.gpu_traversal,
        if s.skip {
            "--skip (no ray outside the scene's screen rectangle)"
        } else {
            "every pixel cast"
        }
    )
}

/// "## Machine": the CPU, the system, the GL context, the build.
fn machine(o: &mut String, m: &Machine) -> fmt::Result {
    let memory = m
        .memory_gib
        .map(|g| format!("{g:.1} GiB"))
        .unwrap_or_else(|| "unknown".into());
    let mut rows = vec![
        (
            "CPU",
            format!("{} ({} logical CPUs)", m.cpu_model, m.logical_cpus),
        ),
        ("memory", memory),
        ("system", format!("{}, {}", m.os, m.kernel)),
    ];
    match (&m.gl, &m.gl_unavailable) {
        (Some(gl), _) => rows.extend([
            ("GL renderer", gl.renderer.clone()),
            ("GL vendor", gl.vendor.clone()),
            (
                "GL version (driver)",
                format!("{} (GLSL {})", gl.version, gl.glsl),
            ),
            ("EGL device", gl.egl_device.clone()),
        ]),
        (None, Some(r)) => rows.push((
            "GL",
            format!("no context: {r} (GPU and OpenGL cells skipped)"),
        )),
        _ => rows.push(("GL", "not opened (no GPU configuration)".into())),
    }
    rows.push((
        "wattcast",
        format!("{} (commit {})", m.crate_version, m.git_commit),
    ));
    rows.push(("recorded", m.recorded.clone()));
    writeln!(o, "## Machine")?;
    writeln!(o)?;
    writeln!(o, "| | |")?;
    key_values(o, &rows)
}

/// "## Energy meters": each meter tried, its caveats, and the idle baselines.
fn meters(o: &mut String, m: &Machine, idle: &[Idle]) -> fmt::Result {
    writeln!(o, "## Energy meters")?;
    writeln!(o)?;
    if m.meters.is_empty() {
        writeln!(o, "No meter was tried (`--meter none`).")?;
    } else {
        writeln!(
            o,
            "| meter | read | covers | updates every | availability | what |"
        )?;
        writeln!(o, "|---|---|---|---|---|---|")?;
        for ms in &m.meters {
            writeln!(
                o,
                "| {} | {} | {} | {} | {} | {} |",
                ms.name,
                if ms.used { "yes" } else { "no" },
                ms.domain.map_or("—", |d| d.noun()),
                ms.update_ms.map_or("—".into(), |t| format!("{t:.1} ms")),
                ms.availability.replace('|', "\\|"),
                ms.description.replace('|', "\\|")
            )?;
        }
        for ms in m.meters.iter().filter(|x| x.used) {
            for c in &ms.caveats {
                writeln!(o, "- {}: {c}", ms.name)?;
            }
        }
        writeln!(o)?;
        writeln!(o, "Each cell's joules are kept by domain in `results.csv` (`joules_cpu_package`, `joules_gpu_board`, `joules_machine`). Its `joules`, `joules_per_frame` and `watts` cover what `energy_domain` says: `machine` (a battery) or `total` (the CPU package and the GPU board summed) where both processing units are metered, otherwise the domain of the unit that ran the cell alone (a GPU cell on a software renderer runs on the CPU package), otherwise none. A cell shorter than ten updates of a meter's counter has no energy from it.")?;
    }
    writeln!(o)?;
    writeln!(o, "### Idle baseline (thesis Figure 5-6)")?;
    writeln!(o)?;
    if idle.is_empty() {
        let none = if m.meters.iter().any(|x| x.used) {
            ""
        } else {
            ": no meter could be read"
        };
        writeln!(o, "None taken{none}.")?;
    }
    for i in idle {
        let w = match (i.watts, &i.reason) {
            (Some(w), _) => format!("{w:.2} W"),
            (None, Some(r)) => format!("not measured: {r}"),
            _ => "not measured".into(),
        };
        writeln!(o, "- {} ({}, {:.1} s): {w}", i.when, i.started, i.seconds)?;
    }
    writeln!(o)
}

/// "## Cells": how many ran, and why the others did not or their energy is missing.
fn cells(o: &mut String, run: &Run) -> fmt::Result {
    let rows = &run.rows;
    let n = |st: Status| rows.iter().filter(|r| r.status == st).count();
    let inc = rows.iter().filter(|r| r.ok() && !r.complete()).count();
    writeln!(o, "## Cells")?;
    writeln!(o)?;
    writeln!(
        o,
        "{} cells: {} measured ({} with unfinished rays), {} skipped, {} failed. Energy: {} cells measured.",
        rows.len(),
        n(Status::Ok),
        inc,
        n(Status::Skipped),
        n(Status::Failed),
        rows.iter().filter(|r| r.joules_per_frame.is_some()).count()
    )?;
    writeln!(o)?;
    let notok: Vec<&Row> = rows.iter().filter(|r| !r.ok() || !r.complete()).collect();
    if !notok.is_empty() {
        let (naive, others): (Vec<&Row>, Vec<&Row>) = notok
            .into_iter()
            .partition(|r| r.status == Status::Skipped && r.reason.starts_with("naive:"));
        writeln!(o, "| cell | status | reason |")?;
        writeln!(o, "|---|---|---|")?;
        naive_skips(o, run, &naive)?;
        for r in others {
            not_measured(o, r)?;
        }
        writeln!(o)?;
    }
    energy_missing(o, rows)
}

/// The naive cells skipped by `--naive-budget`: one line per scene.
fn naive_skips(o: &mut String, run: &Run, skipped: &[&Row]) -> fmt::Result {
    /// Per scene: the configurations, the sizes, the fewest tests per frame.
    struct Skips<'a> {
        scene: &'a str,
        configs: Vec<Config>,
        sizes: Vec<(u32, u32)>,
        least: u64,
    }
    let mut naive: Vec<Skips> = Vec::new();
    for r in skipped {
        let tests = r.triangles * r.pixels;
        let k = match naive.iter().position(|x| x.scene == r.scene) {
            Some(k) => k,
            None => {
                naive.push(Skips {
                    scene: &r.scene,
                    configs: Vec::new(),
                    sizes: Vec::new(),
                    least: tests,
                });
                naive.len() - 1
            }
        };
        let x = &mut naive[k];
        if !x.configs.contains(&r.config) {
            x.configs.push(r.config);
        }
        if !x.sizes.contains(&r.size()) {
            x.sizes.push(r.size());
        }
        x.least = x.least.min(tests);
    }
    let all_sizes = table::sizes(&run.rows);
    for x in &naive {
        let at = if x.sizes.len() == all_sizes.len() {
            "at every size".to_string()
        } else {
            let v: Vec<String> = x.sizes.iter().map(|&z| sz(z)).collect();
            format!("at {}", v.join(", "))
        };
        let configs: Vec<String> = x.configs.iter().map(|c| c.name()).collect();
        writeln!(
            o,
            "| {}: {} {at} | skipped | naive: at least {} ray-triangle tests per frame, over --naive-budget {} (the thesis' BasicAS did not finish the 11k-triangle Toy Scene in its 5 minutes) |",
            x.scene,
            configs.join(", "),
            x.least,
            run.settings.naive_budget
        )?;
    }
    Ok(())
}

/// A cell that was skipped, failed, or left rays unfinished.
fn not_measured(o: &mut String, r: &Row) -> fmt::Result {
    let (st, why) = if r.ok() {
        (
            "incomplete".to_string(),
            format!(
                "{} rays unfinished over {} frames",
                r.unfinished.unwrap_or(0),
                r.unfinished_frames.unwrap_or(0)
            ),
        )
    } else {
        (r.status.to_string(), r.reason.clone())
    };
    writeln!(
        o,
        "| {} {} {}x{} | {st} | {} |",
        r.scene,
        r.config,
        r.width,
        r.height,
        why.replace('|', "\\|")
    )
}

/// Why the measured cells without energy have none.
fn energy_missing(o: &mut String, rows: &[Row]) -> fmt::Result {
    let energies: Vec<&Row> = rows
        .iter()
        .filter(|r| r.ok() && r.joules_per_frame.is_none())
        .collect();
    if energies.is_empty() {
        return Ok(());
    }
    let mut reasons: Vec<String> = energies.iter().map(|r| r.energy.why()).collect();
    reasons.sort();
    reasons.dedup();
    writeln!(
        o,
        "Energy of {} measured cells is unavailable: {}.",
        energies.len(),
        reasons.join("; ")
    )?;
    writeln!(o)
}

/// A table's header row and rule: `| a | b | c1 | c2 |` and `|---|---|---|---|`.
fn table_head(o: &mut String, first: &[&str], columns: &[String]) -> fmt::Result {
    write!(o, "|")?;
    for c in first
        .iter()
        .copied()
        .chain(columns.iter().map(String::as_str))
    {
        write!(o, " {c} |")?;
    }
    writeln!(o)?;
    writeln!(o, "|{}", "---|".repeat(first.len() + columns.len()))
}

/// "## Results": seconds (and joules) per frame, a table per scene.
fn results(o: &mut String, rows: &[Row]) -> fmt::Result {
    let energy_any = rows.iter().any(|r| r.joules_per_frame.is_some());
    writeln!(o, "## Results")?;
    writeln!(o)?;
    writeln!(o, "Seconds per frame{} per cell; `—` where the cell was skipped, failed or left rays unfinished. All columns are in `results.csv`; per-frame records in `frames/`.", if energy_any { " and joules per frame" } else { "" })?;
    writeln!(o)?;
    if energy_any {
        writeln!(
            o,
            "Joules per frame cover, by unit: {}.",
            domains_by_unit(rows)
        )?;
        writeln!(o)?;
    }
    let lines = table::lines(rows);
    let several = table::several_pipelines(rows);
    let names: Vec<String> = lines.iter().map(|l| l.name(several)).collect();
    for (scene, tris) in table::scenes(rows) {
        writeln!(
            o,
            "### {} ({tris} triangle{})",
            scene_title(&scene),
            if tris == 1 { "" } else { "s" }
        )?;
        writeln!(o)?;
        table_head(o, &["size"], &names)?;
        for szv in table::sizes(rows) {
            write!(o, "| {} |", sz(szv))?;
            for &l in &lines {
                let cell = table::find_line(rows, &scene, l, szv);
                write!(o, " {} |", result_cell(cell)?)?;
            }
            writeln!(o)?;
        }
        writeln!(o)?;
    }
    Ok(())
}

/// What the joules per frame of each unit's cells cover: "cpu: total (CPU package + GPU
/// board, RAPL + NVML); gpu: GPU board, NVML", several where a resumed run mixed them.
fn domains_by_unit(rows: &[Row]) -> String {
    let mut units: Vec<Unit> = rows.iter().map(|r| r.unit).collect();
    units.sort_by_key(|u| u.name());
    units.dedup();
    let parts: Vec<String> = units
        .into_iter()
        .map(|u| {
            let mut v: Vec<String> = (rows.iter())
                .filter(|r| r.unit == u && r.joules_per_frame.is_some())
                .map(|r| match r.energy_domain {
                    Some(c) => format!("{} ({})", c.name(), c.label()),
                    None => "not recorded".into(),
                })
                .collect();
            v.sort();
            v.dedup();
            if v.is_empty() {
                let why: Vec<String> = (rows.iter())
                    .filter(|r| r.unit == u && r.ok())
                    .map(|r| r.energy.to_string())
                    .take(1)
                    .collect();
                v.push(format!("none ({})", why.join("")));
            }
            format!("{}: {}", u.name(), v.join(", "))
        })
        .collect();
    parts.join("; ")
}

/// One cell of a results table: "0.0123 s, 1.234 J (3 passes)", or "—".
fn result_cell(r: Option<&Row>) -> std::result::Result<String, fmt::Error> {
    let Some(r) = r.filter(|r| r.complete()) else {
        return Ok("—".into());
    };
    let mut t = format!("{:.4} s", r.s_per_frame.unwrap_or(f64::NAN));
    if let Some(j) = r.joules_per_frame {
        write!(t, ", {j:.3} J")?;
    }
    if r.passes_max.unwrap_or(1) > 1 {
        write!(t, " ({} passes)", r.passes_max.unwrap_or(0))?;
    }
    Ok(t)
}

/// "## Figures": each figure with its title.
fn figures(o: &mut String, figs: &[FigureInfo]) -> fmt::Result {
    writeln!(o, "## Figures")?;
    writeln!(o)?;
    writeln!(o, "PNG and SVG in `figures/`. OpenGL: blue dot on a dashed blue line; CPU: green square; GPU: purple triangle; grid orange, Kd-tree green, BVH blue, naive pink; a GPU configuration's compute-pipeline cells in the lighter shade of its colour. The `_passes` figures stack a GPU frame's time by pass kind (ray generation, traversal, finished-ray marks, shading).")?;
    writeln!(o)?;
    for f in figs {
        writeln!(o, "### {}", f.title)?;
        writeln!(o)?;
        writeln!(
            o,
            "![{}]({}) ([SVG]({}))",
            f.thesis.as_deref().unwrap_or("figure"),
            f.png(),
            f.svg()
        )?;
        writeln!(o)?;
    }
    Ok(())
}

/// "## Table 7-1": the devices, and the choice at each size with every candidate.
fn table_7_1(o: &mut String, run: &Run, table71: &[TableRow]) -> fmt::Result {
    writeln!(o, "## Table 7-1: expected cost on devices (Equation 6-1)")?;
    writeln!(o)?;
    writeln!(o, "For each device the test size nearest its pixel count; the configuration whose worst result over the scenes is best (section 6.2); its mean over the scenes other than the Single Triangle scaled by pixels (Equation 6-1). The thesis' own values are beside ours; they were measured on the battery of the thesis' Dell Inspiron E1705 laptop (Intel T2300 at 1.66 GHz, GeForce Go 7800).")?;
    writeln!(o)?;
    writeln!(o, "| device | screen | test size | chosen (by) | J/frame | frames/s | thesis: structure, J/frame, frames/s | note |")?;
    writeln!(o, "|---|---|---|---|---|---|---|---|")?;
    for t in table71 {
        device(o, t)?;
    }
    writeln!(o)?;
    writeln!(
        o,
        "The choice at each size, with every candidate's worst result:"
    )?;
    writeln!(o)?;
    for szv in table::sizes(&run.rows) {
        choice(
            o,
            &table::choose(&run.rows, szv, &|_| true, run.settings.subtract_idle),
        )?;
    }
    writeln!(o)
}

/// One device's row of Table 7-1.
fn device(o: &mut String, t: &TableRow) -> fmt::Result {
    let thesis = if t.thesis_structure.is_empty() {
        "—".to_string()
    } else {
        format!(
            "{}, {}, {}",
            t.thesis_structure,
            opt(t.thesis_joules_per_frame, 2),
            opt(t.thesis_fps, 2)
        )
    };
    writeln!(
        o,
        "| {} ({}) | {} | {} | {} ({}) | {} | {} | {thesis} | {} |",
        t.device,
        t.era,
        t.screen,
        t.test_size,
        if t.structure.is_empty() {
            "—"
        } else {
            &t.structure
        },
        t.chosen_by,
        opt(t.joules_per_frame, 2),
        opt(t.fps, 2),
        t.note
    )
}

/// One size's choice: "- 128x128 (J/frame): cpu-kd 1.2e0 (bunny), ...; left out: ...".
fn choice(o: &mut String, ch: &table::Choice) -> fmt::Result {
    let ranking: Vec<String> = ch
        .ranking
        .iter()
        .map(|r| format!("{} {:.3e} ({})", r.config, r.worst, r.worst_scene))
        .collect();
    let left_out = if ch.excluded.is_empty() {
        String::new()
    } else {
        let v: Vec<String> = ch
            .excluded
            .iter()
            .map(|(c, w)| format!("{c} ({w})"))
            .collect();
        format!("; left out: {}", v.join(", "))
    };
    writeln!(
        o,
        "- {} ({}): {}{left_out}",
        sz(ch.size),
        ch.measure,
        ranking.join(", ")
    )
}

/// "## The thesis' findings, side by side": the counts and one row per finding.
fn side_by_side(o: &mut String, run: &Run) -> fmt::Result {
    let measure = casters_measure(run);
    let f = findings(run);
    let agree = f.iter().filter(|x| x.verdict == Verdict::Agrees).count();
    let differ = f.iter().filter(|x| x.verdict == Verdict::Differs).count();
    writeln!(o, "## The thesis' findings, side by side")?;
    writeln!(o)?;
    writeln!(
        o,
        "Compared on {}{}. An approximate number agrees within a factor of 1.5; ranges and bounds are checked as stated; \"best\" is among the ray casters whose frames rendered every ray. {agree} agree, {differ} differ, {} could not be compared.",
        measure.noun(),
        if measure.is_energy() { "" } else { " (energy was not measured: every measured value below is time)" },
        f.len() - agree - differ
    )?;
    writeln!(o)?;
    writeln!(
        o,
        "| § | the thesis | measured here | verdict | why it may differ here |"
    )?;
    writeln!(o, "|---|---|---|---|---|")?;
    for x in &f {
        let why = match (&x.verdict, x.why.is_empty()) {
            (Verdict::Differs, true) => {
                "nothing in this run's set-up departs from the thesis' for this finding".to_string()
            }
            _ => x.why.join("; "),
        };
        writeln!(
            o,
            "| {} | {} | {} | {} | {} |",
            x.section,
            x.thesis.replace('|', "\\|"),
            x.measured.replace('|', "\\|"),
            x.verdict.text(),
            why.replace('|', "\\|")
        )?;
    }
    writeln!(o)
}

/// "## Loop iterations per ray against the thesis' limit": for each scene and size, the
/// GPU grid's, Kd-restart's and BVH's median, 99th percentile and largest loop iterations
/// per ray (summed over passes: what one pass would need), and whether the thesis' single
/// pass of 2560 finishes the Kd-tree's every ray (sections 6.1.4 and 6.1.5: its
/// failures appear at the limit the largest ray needs).
fn iterations(o: &mut String, rows: &[Row]) -> fmt::Result {
    let gpu = [Config::Gpu(Kind::Grid), GPU_KD, GPU_BVH];
    let has = |r: &&Row| r.iterations_max.is_some() && gpu.contains(&r.config);
    if !rows.iter().any(|r| has(&r)) {
        return Ok(());
    }
    writeln!(o, "## Loop iterations per ray against the thesis' limit")?;
    writeln!(o)?;
    writeln!(o, "Median / 99th percentile / largest loop iterations per ray, summed over passes (so what a single pass would need); the largest of each over the cell's frames. The thesis ran one pass of 2560 (256 x 10): a Kd-tree cell whose largest ray needs more is one the thesis could not render, and that number is the loop limit at which its failures appear.")?;
    writeln!(o)?;
    table_head(
        o,
        &["scene", "size"],
        &[
            "gpu-grid".to_string(),
            "gpu-kd".to_string(),
            "gpu-bvh".to_string(),
            "gpu-kd in one pass of 2560".to_string(),
        ],
    )?;
    for (scene, _) in table::scenes(rows) {
        for szv in table::sizes(rows) {
            let cell = |c: Config| table::find(rows, &scene, c, szv).filter(|r| has(r));
            if gpu.iter().all(|&c| cell(c).is_none()) {
                continue;
            }
            write!(o, "| {scene} | {} |", sz(szv))?;
            for &c in &gpu {
                match cell(c) {
                    Some(r) => write!(
                        o,
                        " {} / {} / {} |",
                        r.iterations_p50.unwrap_or(0),
                        r.iterations_p99.unwrap_or(0),
                        r.iterations_max.unwrap_or(0)
                    )?,
                    None => write!(o, " — |")?,
                }
            }
            let kd = cell(GPU_KD).and_then(|r| r.iterations_max);
            match kd {
                Some(m) if m <= 2560 => writeln!(o, " finishes (largest ray {m}) |")?,
                Some(m) => writeln!(o, " **fails**: needs a limit of {m} |")?,
                None => writeln!(o, " — |")?,
            }
        }
    }
    writeln!(o)
}

/// "## Modelled energy": the model's joules per frame beside the measured ones, CPU cells
/// only.
fn model(o: &mut String, rows: &[Row]) -> fmt::Result {
    if !rows.iter().any(|r| r.model_joules_per_frame.is_some()) {
        return Ok(());
    }
    writeln!(o, "## Modelled energy (not a measurement)")?;
    writeln!(o)?;
    writeln!(o, "{}. In `results.csv` as `model_joules_per_frame`, CPU cells only, never mixed with measured joules.", crate::energy::model::LABEL)?;
    writeln!(o)?;
    let cpu: Vec<Config> = table::configs(rows)
        .into_iter()
        .filter(|c| c.unit() == Unit::Cpu)
        .collect();
    let columns: Vec<String> = cpu
        .iter()
        .map(|c| format!("{} model J/frame (measured)", c.name()))
        .collect();
    table_head(o, &["scene", "size"], &columns)?;
    for (scene, _) in table::scenes(rows) {
        for szv in table::sizes(rows) {
            write!(o, "| {scene} | {} |", sz(szv))?;
            for &c in &cpu {
                let cell = table::find(rows, &scene, c, szv)
                    .filter(|r| r.model_joules_per_frame.is_some())
                    .map(|r| {
                        format!(
                            "{} ({})",
                            sci(r.model_joules_per_frame),
                            sci(r.joules_per_frame)
                        )
                    })
                    .unwrap_or_else(|| "—".into());
                write!(o, " {cell} |")?;
            }
            writeln!(o)?;
        }
    }
    writeln!(o)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bands_and_ranks() {
        assert!(near(1.6, 1.6) && near(2.3, 1.6) && !near(2.5, 1.6) && !near(1.0, 1.6));
        assert!((spearman(&[1.0, 2.0, 3.0], &[10.0, 20.0, 30.0]) - 1.0).abs() < 1e-12);
        assert!((spearman(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]) + 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_structure_choices_name_their_configurations() {
        // The 6.2 claims spell out the configuration their check wants.
        for (n, want) in [
            (128, CPU_KD),
            (256, GPU_BVH),
            (512, GPU_BVH),
            (1024, GPU_BVH),
        ] {
            let text = format!(
                "At {n}x{n} the {} is the most energy-efficient structure (its worst result over the scenes is the best)",
                want.label()
            );
            assert_eq!(
                CLAIMS.iter().filter(|c| c.thesis == text).count(),
                1,
                "{text}"
            );
        }
        assert_eq!(CLAIMS.len(), 40);
    }
}
