//! What each meter's joules cover, and a cell's energy by domain.
//!
//! Each meter reads one [`Domain`]: RAPL (powercap or perf) the CPU package, NVML the GPU
//! board, the battery the whole machine. A cell is charged with what its processing unit
//! draws, so its joule figure ([`Covers`]) is, in order:
//!
//! 1. the whole machine where a battery is read (the thesis' method);
//! 2. the CPU package and the GPU board summed (`total`) where both are read: both
//!    processing units are then covered;
//! 3. otherwise the domain of the unit that ran the cell, where it is metered: the CPU
//!    package for a CPU cell and for a GPU cell on a software renderer (llvmpipe runs the
//!    shaders on the CPU's cores), the GPU board for a GPU or raster cell on hardware;
//! 4. otherwise none: "only the GPU board is metered" (a CPU cell where NVML alone can be
//!    read), never the other unit's idle draw passed off as the cell's.
//!
//! The choice follows from the meters read, not from which of them happened to give a
//! reading for a cell, so that every cell of one unit in a run covers the same domain.
//!
//! A meter's counter updates every T (RAPL about 1 ms, NVML 20-100 ms): [`super::probe`]
//! measures T. A cell must span [`MIN_UPDATES`] updates of each meter it is charged with;
//! a shorter one (a fixed `--frames N`) has that domain's energy unavailable, naming the
//! frames, the seconds, T and the time it needed. `bench --duration` runs each cell until
//! the counters have updated that often ([`min_cell_seconds`]).

use super::{integrate, Energy, Meter, Trace};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::time::Duration;

/// A cell must last this many updates of each meter's counter.
pub const MIN_UPDATES: f64 = 10.0;

/// What one meter's joules cover.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Domain {
    /// The processor package (and DRAM where RAPL has a zone): `rapl`, `perf`.
    CpuPackage,
    /// The GPU board: `nvml`.
    GpuBoard,
    /// The whole machine, screen included: `battery`.
    Machine,
}

impl Domain {
    /// `cpu-package`, `gpu-board`, `machine`: the `energy_domain` value.
    pub fn name(self) -> &'static str {
        match self {
            Domain::CpuPackage => "cpu-package",
            Domain::GpuBoard => "gpu-board",
            Domain::Machine => "machine",
        }
    }
    /// "the CPU package", for sentences.
    pub fn noun(self) -> &'static str {
        match self {
            Domain::CpuPackage => "the CPU package",
            Domain::GpuBoard => "the GPU board",
            Domain::Machine => "the whole machine",
        }
    }
    /// "CPU package, RAPL": the domain and what reads it, for labels.
    pub fn label(self) -> &'static str {
        match self {
            Domain::CpuPackage => "CPU package, RAPL",
            Domain::GpuBoard => "GPU board, NVML",
            Domain::Machine => "whole machine, battery",
        }
    }
}

impl fmt::Display for Domain {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// What a cell's joule figure (`joules`, `joules_per_frame`, `watts`) covers: the
/// `energy_domain` column of `results.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Covers {
    /// The CPU package and the GPU board summed: both processing units.
    Total,
    /// The CPU package alone.
    CpuPackage,
    /// The GPU board alone.
    GpuBoard,
    /// The whole machine (a battery): both processing units and the rest.
    Machine,
}

impl Covers {
    /// `total`, `cpu-package`, `gpu-board`, `machine`.
    pub fn name(self) -> &'static str {
        match self {
            Covers::Total => "total",
            Covers::CpuPackage => "cpu-package",
            Covers::GpuBoard => "gpu-board",
            Covers::Machine => "machine",
        }
    }
    /// "GPU board, NVML": what the figure covers and what read it, for titles and axes.
    pub fn label(self) -> &'static str {
        match self {
            Covers::Total => "CPU package + GPU board, RAPL + NVML",
            Covers::CpuPackage => Domain::CpuPackage.label(),
            Covers::GpuBoard => Domain::GpuBoard.label(),
            Covers::Machine => Domain::Machine.label(),
        }
    }
    /// Whether the figure covers both processing units.
    pub fn both_units(self) -> bool {
        matches!(self, Covers::Total | Covers::Machine)
    }
    /// The domains summed into the figure.
    pub fn domains(self) -> &'static [Domain] {
        match self {
            Covers::Total => &[Domain::CpuPackage, Domain::GpuBoard],
            Covers::CpuPackage => &[Domain::CpuPackage],
            Covers::GpuBoard => &[Domain::GpuBoard],
            Covers::Machine => &[Domain::Machine],
        }
    }
}

impl From<Domain> for Covers {
    fn from(d: Domain) -> Covers {
        match d {
            Domain::CpuPackage => Covers::CpuPackage,
            Domain::GpuBoard => Covers::GpuBoard,
            Domain::Machine => Covers::Machine,
        }
    }
}

impl fmt::Display for Covers {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The domain of the unit that runs a cell: the GPU board for a GPU on hardware; the CPU
/// package for the CPU and for a GPU on a software renderer, whose shaders run on the
/// CPU's cores.
pub fn unit_domain(on_gpu: bool, software_renderer: bool) -> Domain {
    if on_gpu && !software_renderer {
        Domain::GpuBoard
    } else {
        Domain::CpuPackage
    }
}

/// What a cell's figure covers given the domains metered and the domain of the unit that
/// ran it (rules 1-4 of the module docs); `Err` says why it has none ("only the GPU board
/// is metered").
pub fn covers(metered: &[Domain], unit: Domain) -> Result<Covers, String> {
    let has = |d: Domain| metered.contains(&d);
    if has(Domain::Machine) {
        Ok(Covers::Machine)
    } else if has(Domain::CpuPackage) && has(Domain::GpuBoard) {
        Ok(Covers::Total)
    } else if has(unit) {
        Ok(unit.into())
    } else if metered.is_empty() {
        Err("no meter".into())
    } else {
        let nouns: Vec<&str> = metered.iter().map(|d| d.noun()).collect();
        Err(format!("only {} is metered", nouns.join(" and ")))
    }
}

/// The measured span of a cell: its frames and wall seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    pub frames: u64,
    pub seconds: f64,
}

/// Why a cell has no joule figure.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Missing {
    /// The unit's domain is not metered ("only the GPU board is metered").
    NotMetered(String),
    /// The meters that cover it gave no energy for the cell (a reading failed, the counter
    /// did not move, the cell was too short for the counter).
    Unavailable(String),
}

/// A cell's energy: each metered domain apart, and its figure.
#[derive(Clone, Debug, PartialEq)]
pub struct CellEnergy {
    /// Each domain metered, with its energy over the cell or why there is none.
    pub domains: Vec<(Domain, Result<Energy, String>)>,
    /// What the figure covers and its energy, or why the cell has none.
    pub figure: Result<(Covers, Energy), Missing>,
}

impl CellEnergy {
    /// The energy of `d` over the cell, where it was metered and measured.
    pub fn of(&self, d: Domain) -> Option<&Energy> {
        self.domains
            .iter()
            .find(|x| x.0 == d)
            .and_then(|x| x.1.as_ref().ok())
    }
}

/// Why a cell of `span` is too short for a counter that updates every `period`, or `None`
/// where it saw at least [`MIN_UPDATES`] updates.
pub fn too_short(meter: &str, period: Duration, span: Span) -> Option<String> {
    let t = period.as_secs_f64();
    let updates = span.seconds / t;
    (updates < MIN_UPDATES).then(|| {
        format!(
            "{meter}: the cell's {} frame(s) took {:.3} s, {updates:.1} update(s) of a counter that updates every {:.1} ms; {MIN_UPDATES} updates need {:.2} s (give --duration, or more --frames)",
            span.frames,
            span.seconds,
            t * 1e3,
            MIN_UPDATES * t
        )
    })
}

/// The energy one trace measured over a cell: unavailable where the cell is too short for
/// its counter ([`too_short`]) or [`integrate`] finds nothing.
pub fn trace_energy(t: &Trace, span: Span) -> Result<Energy, String> {
    if let Some(why) = t.period.and_then(|p| too_short(&t.meter, p, span)) {
        return Err(why);
    }
    integrate(t)
}

/// Each domain's energy over the cell: one trace per domain (two meters of one domain
/// would count its energy twice, and are not summed).
fn by_domain(traces: &[Trace], span: Span) -> Vec<(Domain, Result<Energy, String>)> {
    let mut out: Vec<(Domain, Result<Energy, String>)> = Vec::new();
    for t in traces {
        let e = trace_energy(t, span);
        match out.iter_mut().find(|x| x.0 == t.domain) {
            None => out.push((t.domain, e)),
            Some(x) => {
                let names: Vec<&str> = (traces.iter())
                    .filter(|u| u.domain == t.domain)
                    .map(|u| u.meter.as_str())
                    .collect();
                x.1 = Err(format!(
                    "{} each read {}: not summed",
                    names.join(" and "),
                    t.domain.noun()
                ));
            }
        }
    }
    out.sort_by_key(|x| x.0);
    out
}

/// The energy of a cell of `span` run on the unit whose domain is `unit`, from the
/// meters' `traces` over it (one per meter read).
pub fn cell_energy(traces: &[Trace], unit: Domain, span: Span) -> CellEnergy {
    let domains = by_domain(traces, span);
    let metered: Vec<Domain> = domains.iter().map(|x| x.0).collect();
    let figure = match covers(&metered, unit) {
        Err(why) => Err(Missing::NotMetered(why)),
        Ok(c) => sum(&domains, c)
            .map(|e| (c, e))
            .map_err(Missing::Unavailable),
    };
    CellEnergy { domains, figure }
}

/// The domains of `c` summed: all of them, or none (a partial sum would understate it).
fn sum(domains: &[(Domain, Result<Energy, String>)], c: Covers) -> Result<Energy, String> {
    let mut total: Option<Energy> = None;
    let mut errors = Vec::new();
    for d in c.domains() {
        match domains.iter().find(|x| x.0 == *d).map(|x| &x.1) {
            Some(Ok(e)) => {
                total = Some(match total {
                    None => e.clone(),
                    Some(s) => Energy {
                        joules: s.joules + e.joules,
                        seconds: s.seconds.max(e.seconds),
                        samples: s.samples.min(e.samples),
                    },
                })
            }
            Some(Err(r)) => errors.push(r.clone()),
            None => errors.push(format!("{} is not metered", d.noun())),
        }
    }
    if !errors.is_empty() {
        return Err(errors.join("; "));
    }
    total.ok_or_else(|| "no meter".into())
}

/// The shortest cell the meters allow: [`MIN_UPDATES`] updates of the slowest counter
/// (0 where no meter's update period is known).
pub fn min_cell_seconds(meters: &[Box<dyn Meter>]) -> f64 {
    meters
        .iter()
        .filter_map(|m| m.update_period())
        .map(|p| MIN_UPDATES * p.as_secs_f64())
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::Sample;

    /// A counter of `meter` over `domain` gaining `watts` for `seconds`, read every 0.1 s.
    fn counter(meter: &str, domain: Domain, watts: f64, seconds: f64) -> Trace {
        let n = (seconds / 0.1).round() as usize;
        Trace {
            meter: meter.into(),
            domain,
            period: Some(Duration::from_millis(1)),
            readings: (0..=n)
                .map(|k| {
                    let t = k as f64 * 0.1;
                    (t, Ok(Sample::Joules(watts * t)))
                })
                .collect(),
        }
    }

    const CELL: Span = Span {
        frames: 20,
        seconds: 2.0,
    };

    fn figure(e: &CellEnergy) -> (Covers, f64) {
        let (c, e) = e.figure.clone().unwrap();
        (c, e.joules)
    }

    #[test]
    fn nvml_alone_charges_gpu_cells_the_board_and_cpu_cells_nothing() {
        let nvml = [counter("nvml", Domain::GpuBoard, 50.0, 2.0)];
        let gpu = cell_energy(&nvml, Domain::GpuBoard, CELL);
        let (c, j) = figure(&gpu);
        assert_eq!(c, Covers::GpuBoard);
        assert!((j - 100.0).abs() < 1e-9, "{j}");
        assert_eq!(c.label(), "GPU board, NVML");
        let cpu = cell_energy(&nvml, Domain::CpuPackage, CELL);
        assert_eq!(
            cpu.figure,
            Err(Missing::NotMetered(
                "only the GPU board is metered".to_string()
            ))
        );
        // The board's energy is still recorded apart.
        assert!((cpu.of(Domain::GpuBoard).unwrap().joules - 100.0).abs() < 1e-9);
        assert!(cpu.of(Domain::CpuPackage).is_none());
    }

    #[test]
    fn rapl_alone_charges_cpu_and_software_gpu_cells_not_hardware_ones() {
        let rapl = [counter("rapl", Domain::CpuPackage, 20.0, 2.0)];
        // A CPU cell, and a GPU cell on llvmpipe: both run on the package.
        assert_eq!(unit_domain(true, true), Domain::CpuPackage);
        for unit in [unit_domain(false, false), unit_domain(true, true)] {
            let (c, j) = figure(&cell_energy(&rapl, unit, CELL));
            assert_eq!((c, (j * 1e6).round() / 1e6), (Covers::CpuPackage, 40.0));
        }
        let hw = cell_energy(&rapl, unit_domain(true, false), CELL);
        assert_eq!(
            hw.figure,
            Err(Missing::NotMetered(
                "only the CPU package is metered".to_string()
            ))
        );
    }

    #[test]
    fn rapl_and_nvml_give_every_cell_both_domains_and_their_sum() {
        let both = [
            counter("rapl", Domain::CpuPackage, 20.0, 2.0),
            counter("nvml", Domain::GpuBoard, 50.0, 2.0),
        ];
        for unit in [Domain::CpuPackage, Domain::GpuBoard] {
            let e = cell_energy(&both, unit, CELL);
            assert!((e.of(Domain::CpuPackage).unwrap().joules - 40.0).abs() < 1e-9);
            assert!((e.of(Domain::GpuBoard).unwrap().joules - 100.0).abs() < 1e-9);
            let (c, j) = figure(&e);
            assert_eq!(c, Covers::Total);
            assert!(c.both_units());
            assert!((j - 140.0).abs() < 1e-9, "{j}");
        }
        // One meter failing: no total, never the other's share alone.
        let mut broken = both.clone();
        broken[1].readings[3].1 = Err("NVML error 15".into());
        let e = cell_energy(&broken, Domain::CpuPackage, CELL);
        match &e.figure {
            Err(Missing::Unavailable(why)) => assert!(why.contains("NVML error 15"), "{why}"),
            other => panic!("{other:?}"),
        }
        assert!(e.of(Domain::CpuPackage).is_some());
    }

    #[test]
    fn a_battery_covers_the_whole_machine() {
        let bat = [counter("battery", Domain::Machine, 15.0, 2.0)];
        for unit in [Domain::CpuPackage, Domain::GpuBoard] {
            assert_eq!(figure(&cell_energy(&bat, unit, CELL)).0, Covers::Machine);
        }
    }

    #[test]
    fn a_cell_shorter_than_ten_counter_updates_has_no_energy() {
        let mut nvml = counter("nvml", Domain::GpuBoard, 50.0, 0.3);
        nvml.period = Some(Duration::from_millis(100));
        let short = Span {
            frames: 3,
            seconds: 0.3,
        };
        let e = cell_energy(std::slice::from_ref(&nvml), Domain::GpuBoard, short);
        let Err(Missing::Unavailable(why)) = &e.figure else {
            panic!("{:?}", e.figure)
        };
        for part in ["3 frame(s)", "0.300 s", "100.0 ms", "1.00 s"] {
            assert!(why.contains(part), "'{part}' not in: {why}");
        }
        assert!(e.of(Domain::GpuBoard).is_none(), "never 0 J");
        // Ten updates: measured.
        let long = counter("nvml", Domain::GpuBoard, 50.0, 1.0);
        let nvml = Trace {
            period: nvml.period,
            ..long
        };
        let span = Span {
            frames: 10,
            seconds: 1.0,
        };
        assert!(cell_energy(&[nvml], Domain::GpuBoard, span).figure.is_ok());
    }

    #[test]
    fn two_meters_of_one_domain_are_not_summed() {
        let two = [
            counter("rapl", Domain::CpuPackage, 20.0, 2.0),
            counter("perf", Domain::CpuPackage, 20.0, 2.0),
        ];
        let e = cell_energy(&two, Domain::CpuPackage, CELL);
        assert!(e.of(Domain::CpuPackage).is_none());
        assert!(matches!(e.figure, Err(Missing::Unavailable(ref w)) if w.contains("not summed")));
    }

    #[test]
    fn names_are_the_csv_values() {
        for c in [
            Covers::Total,
            Covers::CpuPackage,
            Covers::GpuBoard,
            Covers::Machine,
        ] {
            let json = serde_json::to_string(&c).unwrap();
            assert_eq!(json, format!("\"{}\"", c.name()));
            assert_eq!(serde_json::from_str::<Covers>(&json).unwrap(), c);
        }
        assert_eq!(
            serde_json::to_string(&Domain::GpuBoard).unwrap(),
            "\"gpu-board\""
        );
    }
}
