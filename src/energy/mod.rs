//! Energy meters and the sampler thread (thesis section 5.2, "Measuring Energy Consumption").
//!
//! The thesis read the laptop battery's discharge rate through ACPI once per second,
//! buffered the readings in memory and processed them only after the test, "to avoid
//! additional processing and affecting the battery drain rate while testing". [`Sampler`]
//! does the same on its own thread at `--sample-hz` (default 1), for any of the meters of
//! this module, one file each:
//!
//! | meter     | file         | reads                                                           |
//! |-----------|--------------|-----------------------------------------------------------------|
//! | `rapl`    | `rapl.rs`    | RAPL through powercap sysfs (`intel-rapl:*`), cumulative joules |
//! | `perf`    | `perf.rs`    | RAPL through the perf `power` PMU (`energy-*`), cumulative joules|
//! | `nvml`    | `nvml.rs`    | NVIDIA GPUs: total energy (Volta and newer) or power            |
//! | `battery` | `battery.rs` | `/sys/class/power_supply/BAT*`: the thesis' own method          |
//! | model     | `model.rs`   | not a meter: a labelled estimate from work counters             |
//!
//! A meter that cannot be read, or whose counter does not move, is *unavailable* with a
//! reason; nothing here ever turns an unreadable meter into zero joules. Every sysfs path
//! is a parameter ([`Roots`]) so that the meters are tested against fake trees.
//!
//! Each meter covers one [`Domain`] (the CPU package, the GPU board, the whole machine),
//! and [`probe`] measures how often its reading updates; [`domain`] charges each cell with
//! the domains that cover the unit that ran it.

pub mod battery;
pub mod domain;
pub mod model;
pub mod nvml;
pub mod perf;
pub mod rapl;

pub use self::domain::{Covers, Domain};

use crate::base::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread;
use std::time::{Duration, Instant};

/// One reading of a meter.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Sample {
    /// A cumulative energy counter in joules since the meter was opened (wrap-around already
    /// unfolded): the energy of an interval is the difference of two readings.
    Joules(f64),
    /// An instantaneous power in watts: the energy of an interval is its integral.
    Watts(f64),
}

impl Sample {
    /// The reading of meters that sum several sources: their energy counters when every
    /// source has one (`cumulative`), else their summed power.
    pub fn summed(cumulative: bool, joules: f64, watts: f64) -> Sample {
        if cumulative {
            Sample::Joules(joules)
        } else {
            Sample::Watts(watts)
        }
    }
}

/// Whether a meter can be read, and if not, why.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Availability {
    Available,
    Unavailable(String),
}

impl Availability {
    pub fn is_available(&self) -> bool {
        matches!(self, Availability::Available)
    }
    /// `Ok` when the meter may be read, else the reason it cannot (the start of a
    /// meter's `sample`).
    pub fn check(&self) -> std::result::Result<(), String> {
        match self {
            Availability::Available => Ok(()),
            Availability::Unavailable(r) => Err(r.clone()),
        }
    }
    /// The reason a meter is unavailable, if it is.
    pub fn reason(&self) -> Option<&str> {
        match self {
            Availability::Available => None,
            Availability::Unavailable(r) => Some(r),
        }
    }
}

impl fmt::Display for Availability {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Availability::Available => f.write_str("available"),
            Availability::Unavailable(r) => write!(f, "unavailable: {r}"),
        }
    }
}

/// An energy meter.
pub trait Meter: Send {
    /// `rapl`, `perf`, `nvml` or `battery`.
    fn name(&self) -> &'static str;
    /// What its joules cover.
    fn domain(&self) -> Domain;
    /// How often its reading updates, as [`probe`] measured it (`None`: not measured, or a
    /// power reading that did not change while probed).
    fn update_period(&self) -> Option<Duration>;
    /// Set what [`probe`] measured.
    fn set_update_period(&mut self, period: Option<Duration>);
    /// Why its domain's energy is shared with work outside the run, if it is (NVML: a
    /// board in MIG mode is shared by its GPU instances).
    fn shared(&self) -> Option<String> {
        None
    }
    /// What it reads: the domains, devices or batteries summed.
    fn describe(&self) -> String;
    /// Whether it can be read now (set when it was opened, or by a failed probe).
    fn availability(&self) -> Availability;
    /// One reading; an error says why the meter could not be read.
    fn sample(&mut self) -> std::result::Result<Sample, String>;
    /// What a reader of the results should know about this meter.
    fn caveats(&self) -> Vec<String> {
        Vec::new()
    }
    /// Mark the meter unavailable (a probe found its counter still).
    fn set_unavailable(&mut self, reason: String);
}

/// A meter's description: what it reads, then `: <prefix><items>` (comma-separated) when
/// it found any.
pub(crate) fn described(what: String, prefix: &str, items: Vec<String>) -> String {
    if items.is_empty() {
        what
    } else {
        format!("{what}: {prefix}{}", items.join(", "))
    }
}

/// Where the meters look: the real sysfs locations by default, temp dirs in the tests.
#[derive(Clone, Debug)]
pub struct Roots {
    /// `/sys/class/powercap`.
    pub powercap: PathBuf,
    /// `/sys/bus/event_source/devices/power`.
    pub perf_pmu: PathBuf,
    /// `/sys/class/power_supply`.
    pub power_supply: PathBuf,
    /// The NVML library to load: `libnvidia-ml.so.1`.
    pub nvml_lib: String,
    /// The GPU that renders, for NVML to meter alone (`None`: every GPU).
    pub nvml_gpu: Option<nvml::GpuMatch>,
}

impl Default for Roots {
    fn default() -> Self {
        Roots {
            powercap: PathBuf::from(rapl::POWERCAP),
            perf_pmu: PathBuf::from(perf::POWER_PMU),
            power_supply: PathBuf::from(battery::POWER_SUPPLY),
            nvml_lib: nvml::LIBRARY.to_string(),
            nvml_gpu: None,
        }
    }
}

/// `--meter`: which meters to read.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum MeterChoice {
    /// The battery when the machine runs on it (the thesis' method), otherwise RAPL
    /// (powercap, or else the perf PMU) plus NVML where each can be read.
    Auto,
    Rapl,
    Perf,
    Nvml,
    Battery,
    /// No meter: time only (a modelled energy may still be given, labelled as such).
    None,
}

impl MeterChoice {
    pub fn name(self) -> &'static str {
        match self {
            MeterChoice::Auto => "auto",
            MeterChoice::Rapl => "rapl",
            MeterChoice::Perf => "perf",
            MeterChoice::Nvml => "nvml",
            MeterChoice::Battery => "battery",
            MeterChoice::None => "none",
        }
    }

    pub fn parse(s: &str) -> Result<MeterChoice> {
        [
            MeterChoice::Auto,
            MeterChoice::Rapl,
            MeterChoice::Perf,
            MeterChoice::Nvml,
            MeterChoice::Battery,
            MeterChoice::None,
        ]
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| {
            Error::input(format!(
                "--meter: unknown meter '{s}' (auto, rapl, perf, nvml, battery, none)"
            ))
        })
    }
}

/// What became of one meter that was tried: for machine.json and the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeterStatus {
    pub name: String,
    pub description: String,
    /// "available", or "unavailable: why".
    pub availability: String,
    /// Whether it is one of the meters read during the run.
    pub used: bool,
    pub caveats: Vec<String>,
    /// What its joules cover (absent in runs written before domains were kept).
    #[serde(default)]
    pub domain: Option<Domain>,
    /// How often its reading updated while probed, in milliseconds.
    #[serde(default)]
    pub update_ms: Option<f64>,
    /// Why its domain's energy is shared with work outside the run (NVML in MIG mode).
    #[serde(default)]
    pub shared: Option<String>,
}

/// The meters of a run: those read, and the status of every meter tried.
pub struct Meters {
    pub active: Vec<Box<dyn Meter>>,
    pub status: Vec<MeterStatus>,
}

impl Meters {
    /// "rapl+nvml", or "none".
    pub fn label(&self) -> String {
        label_of(&self.active)
    }

    /// Why no meter is read: every meter tried and its reason, on one line.
    pub fn why_none(&self) -> String {
        why_none(&self.status)
    }
}

/// The meters' names joined, a shared one marked: `rapl+nvml`, `nvml (shared: MIG)`.
fn label_of(m: &[Box<dyn Meter>]) -> String {
    if m.is_empty() {
        return "none".into();
    }
    let names = m.iter().map(|m| m.name()).collect::<Vec<_>>().join("+");
    match m.iter().any(|m| m.shared().is_some()) {
        true => format!("{names} (shared: MIG)"),
        false => names,
    }
}

/// Every meter tried and why it is unavailable, on one line ("--meter none" if none was).
pub fn why_none(status: &[MeterStatus]) -> String {
    if status.is_empty() {
        return "no meter requested (--meter none)".into();
    }
    status
        .iter()
        .filter(|s| !s.used)
        .map(|s| format!("{}: {}", s.name, s.availability))
        .collect::<Vec<_>>()
        .join("; ")
}

/// How often [`probe`] reads a meter while it watches it.
pub const PROBE_POLL: Duration = Duration::from_micros(500);

/// Check that a meter moves: readings over `wait` must differ (a counter) or be above zero
/// (a power reading), first against last. A meter that fails is marked unavailable. The
/// meter is read every [`PROBE_POLL`] meanwhile, and the times its reading changed give its
/// update period ([`Meter::set_update_period`]): the mean interval between the first and
/// the last change; with one change only, the time watched (the period is then at least
/// half of it); none, for a power reading that did not change.
pub fn probe(meter: &mut dyn Meter, wait: Duration) -> Availability {
    if let Availability::Unavailable(r) = meter.availability() {
        return Availability::Unavailable(r);
    }
    let verdict = (|| {
        let (a, b, period) = watch(meter, wait)?;
        match (a, b) {
            (Sample::Joules(x), Sample::Joules(y)) => {
                if !(x.is_finite() && y.is_finite()) {
                    Err(format!("the counter reads {x} then {y} J"))
                } else if y == x {
                    Err(format!(
                        "the counter did not move in {} ms (it reads {x} J)",
                        wait.as_millis()
                    ))
                } else if y < x {
                    Err(format!("the counter went backwards ({x} J then {y} J)"))
                } else {
                    Ok(period)
                }
            }
            (Sample::Watts(x), Sample::Watts(y)) => {
                if x.is_finite() && y.is_finite() && x > 0.0 && y > 0.0 {
                    Ok(period)
                } else {
                    Err(format!("the power reads {x} W then {y} W"))
                }
            }
            _ => Err("the meter switched between energy and power readings".into()),
        }
    })();
    match verdict {
        Ok(period) => {
            meter.set_update_period(period);
            Availability::Available
        }
        Err(r) => {
            meter.set_unavailable(r.clone());
            Availability::Unavailable(r)
        }
    }
}

/// Read `meter` every [`PROBE_POLL`] for `wait`: its first and last readings, and its
/// update period (see [`probe`]).
fn watch(
    meter: &mut dyn Meter,
    wait: Duration,
) -> std::result::Result<(Sample, Sample, Option<Duration>), String> {
    let first = meter.sample()?;
    let t0 = Instant::now();
    let mut last = first;
    let mut changes: Vec<Duration> = Vec::new();
    loop {
        let left = wait.saturating_sub(t0.elapsed());
        if left.is_zero() {
            break;
        }
        thread::sleep(PROBE_POLL.min(left));
        let s = meter.sample()?;
        if s != last {
            changes.push(t0.elapsed());
            last = s;
        }
    }
    let period = match changes.as_slice() {
        [] => None,
        [_] => Some(t0.elapsed()),
        [a, .., b] => Some((*b - *a) / (changes.len() as u32 - 1)),
    };
    Ok((first, last, period))
}

/// Open the meters `choice` names (every one of them for `auto`), probe each for `wait`,
/// and keep those that can be read.
pub fn select(choice: MeterChoice, roots: &Roots, wait: Duration) -> Meters {
    use MeterChoice as M;
    let want: &[M] = match choice {
        M::None => &[],
        M::Auto => &[M::Battery, M::Rapl, M::Perf, M::Nvml],
        M::Rapl => &[M::Rapl],
        M::Perf => &[M::Perf],
        M::Nvml => &[M::Nvml],
        M::Battery => &[M::Battery],
    };
    let mut opened: Vec<Box<dyn Meter>> = Vec::new();
    for m in want {
        let mut meter: Box<dyn Meter> = match m {
            M::Rapl => Box::new(rapl::RaplMeter::open_at(&roots.powercap)),
            M::Perf => Box::new(perf::PerfMeter::open_at(&roots.perf_pmu)),
            M::Nvml => Box::new(nvml::NvmlMeter::open(
                &roots.nvml_lib,
                roots.nvml_gpu.as_ref(),
            )),
            M::Battery => Box::new(battery::BatteryMeter::open_at(&roots.power_supply)),
            M::Auto | M::None => unreachable!("not a meter"),
        };
        probe(meter.as_mut(), wait);
        opened.push(meter);
    }
    let ok = |name: &str, v: &[Box<dyn Meter>]| {
        v.iter()
            .any(|m| m.name() == name && m.availability().is_available())
    };
    // Which of the available meters are read together.
    let used: Vec<&'static str> = if choice == M::Auto {
        if ok("battery", &opened) {
            // The whole machine on battery: what the thesis measured. RAPL and NVML would
            // count part of the same energy again.
            vec!["battery"]
        } else {
            let mut v = Vec::new();
            if ok("rapl", &opened) {
                v.push("rapl");
            } else if ok("perf", &opened) {
                // The same RAPL counters through perf: only when powercap cannot be read.
                v.push("perf");
            }
            if ok("nvml", &opened) {
                v.push("nvml");
            }
            v
        }
    } else {
        opened
            .iter()
            .filter(|m| m.availability().is_available())
            .map(|m| m.name())
            .collect()
    };
    let mut status = Vec::new();
    let mut active = Vec::new();
    for m in opened {
        let is_used = used.contains(&m.name());
        let availability = match (m.availability(), is_used) {
            (Availability::Available, false) => {
                "available, not read: auto reads the battery alone on battery power, and RAPL through powercap before perf".to_string()
            }
            (a, _) => a.to_string(),
        };
        status.push(MeterStatus {
            name: m.name().into(),
            description: m.describe(),
            availability,
            used: is_used,
            caveats: m.caveats(),
            domain: Some(m.domain()),
            update_ms: m.update_period().map(|p| p.as_secs_f64() * 1e3),
            shared: m.shared(),
        });
        if is_used {
            active.push(m);
        }
    }
    Meters { active, status }
}

/// The readings of one meter over an interval, seconds from the sampler's start.
#[derive(Clone, Debug)]
pub struct Trace {
    pub meter: String,
    /// What the meter's joules cover.
    pub domain: Domain,
    /// How often its reading updates ([`Meter::update_period`]).
    pub period: Option<Duration>,
    pub readings: Vec<(f64, std::result::Result<Sample, String>)>,
}

impl Trace {
    /// The trace of `meter`, with no reading yet.
    pub fn of(meter: &dyn Meter) -> Trace {
        Trace {
            meter: meter.name().to_string(),
            domain: meter.domain(),
            period: meter.update_period(),
            readings: Vec::new(),
        }
    }
}

/// The energy one meter measured over an interval.
#[derive(Clone, Debug, PartialEq)]
pub struct Energy {
    pub joules: f64,
    pub seconds: f64,
    pub samples: usize,
}

impl Energy {
    pub fn watts(&self) -> f64 {
        self.joules / self.seconds
    }
}

/// The energy of a trace: the counter's difference, or the trapezoidal integral of the power
/// readings. An error reading, fewer than two readings, a counter that did not move or a
/// power of zero make the interval unmeasured, with the reason.
pub fn integrate(trace: &Trace) -> std::result::Result<Energy, String> {
    let mut pts = Vec::with_capacity(trace.readings.len());
    for (t, r) in &trace.readings {
        match r {
            Ok(s) => pts.push((*t, *s)),
            Err(e) => return Err(format!("{}: {e}", trace.meter)),
        }
    }
    if pts.len() < 2 {
        return Err(format!(
            "{}: {} reading(s), at least two are needed",
            trace.meter,
            pts.len()
        ));
    }
    let seconds = pts[pts.len() - 1].0 - pts[0].0;
    if seconds <= 0.0 {
        return Err(format!("{}: readings span no time", trace.meter));
    }
    let mut joules = 0.0;
    match pts[0].1 {
        Sample::Joules(first) => {
            let mut prev = first;
            for (_, s) in &pts[1..] {
                let Sample::Joules(j) = s else {
                    return Err(format!("{}: mixed energy and power readings", trace.meter));
                };
                if *j < prev {
                    return Err(format!(
                        "{}: the counter went backwards ({prev} J then {j} J)",
                        trace.meter
                    ));
                }
                prev = *j;
            }
            joules = prev - first;
            if joules == 0.0 {
                return Err(format!(
                    "{}: the counter did not move in {seconds:.2} s ({} readings)",
                    trace.meter,
                    pts.len()
                ));
            }
        }
        Sample::Watts(_) => {
            for w in pts.windows(2) {
                let (Sample::Watts(a), Sample::Watts(b)) = (w[0].1, w[1].1) else {
                    return Err(format!("{}: mixed energy and power readings", trace.meter));
                };
                if !(a > 0.0 && b > 0.0 && a.is_finite() && b.is_finite()) {
                    return Err(format!("{}: the power read {a} W, {b} W", trace.meter));
                }
                joules += 0.5 * (a + b) * (w[1].0 - w[0].0);
            }
        }
    }
    if !joules.is_finite() {
        return Err(format!("{}: the energy is not finite", trace.meter));
    }
    Ok(Energy {
        joules,
        seconds,
        samples: pts.len(),
    })
}

/// The total of several meters' energies over one interval: all of them, or none (a partial
/// sum would understate the energy).
pub fn total(traces: &[Trace]) -> std::result::Result<Energy, String> {
    if traces.is_empty() {
        return Err("no meter".into());
    }
    let mut sum: Option<Energy> = None;
    let mut errors = Vec::new();
    for t in traces {
        match integrate(t) {
            Ok(e) => {
                sum = Some(match sum {
                    None => e,
                    Some(s) => Energy {
                        joules: s.joules + e.joules,
                        seconds: s.seconds.max(e.seconds),
                        samples: s.samples.min(e.samples),
                    },
                })
            }
            Err(r) => errors.push(r),
        }
    }
    if !errors.is_empty() {
        return Err(errors.join("; "));
    }
    sum.ok_or_else(|| "no meter".into())
}

enum Cmd {
    Stop,
}

/// The sampler thread: reads every meter once when started, then every `1 / hz` seconds,
/// and once more when stopped; the readings stay in memory until [`Sampler::stop`].
pub struct Sampler {
    tx: mpsc::Sender<Cmd>,
    handle: thread::JoinHandle<Sampled>,
}

/// The meters, handed back, and what each read.
pub type Sampled = (Vec<Box<dyn Meter>>, Vec<Trace>);

impl Sampler {
    /// Start sampling `meters` at `hz` readings per second. Returns once the first
    /// reading is taken, so that what follows lies inside the sampled interval.
    pub fn start(meters: Vec<Box<dyn Meter>>, hz: f64) -> Sampler {
        let (tx, rx) = mpsc::channel();
        let (ready_tx, ready_rx) = mpsc::channel::<()>();
        let period = Duration::from_secs_f64(1.0 / hz.max(1e-3));
        let handle = thread::Builder::new()
            .name("wattcast-sampler".into())
            .spawn(move || {
                let mut meters = meters;
                let t0 = Instant::now();
                let mut traces: Vec<Trace> = meters.iter().map(|m| Trace::of(&**m)).collect();
                let read_all = |meters: &mut Vec<Box<dyn Meter>>, traces: &mut Vec<Trace>| {
                    for (m, tr) in meters.iter_mut().zip(traces.iter_mut()) {
                        let r = m.sample();
                        tr.readings.push((t0.elapsed().as_secs_f64(), r));
                    }
                };
                read_all(&mut meters, &mut traces);
                let _ = ready_tx.send(());
                let mut next = t0 + period;
                loop {
                    let wait = next.saturating_duration_since(Instant::now());
                    match rx.recv_timeout(wait) {
                        Ok(Cmd::Stop) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                        Err(mpsc::RecvTimeoutError::Timeout) => {
                            read_all(&mut meters, &mut traces);
                            next += period;
                        }
                    }
                }
                read_all(&mut meters, &mut traces);
                (meters, traces)
            })
            .expect("spawn the sampler thread");
        let _ = ready_rx.recv();
        Sampler { tx, handle }
    }

    /// Stop sampling: the meters back, and what each read.
    pub fn stop(self) -> Sampled {
        let _ = self.tx.send(Cmd::Stop);
        self.handle
            .join()
            .unwrap_or_else(|_| (Vec::new(), Vec::new()))
    }
}

/// Read a sysfs file as trimmed text.
pub(crate) fn read_text(path: &std::path::Path) -> std::result::Result<String, String> {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .map_err(|e| io_reason(path, &e))
}

/// A one-line reason for an I/O error on `path`, naming permission problems plainly.
pub(crate) fn io_reason(path: &std::path::Path, e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::PermissionDenied => format!("{}: permission denied", path.display()),
        std::io::ErrorKind::NotFound => format!("{}: not found", path.display()),
        _ => format!("{}: {e}", path.display()),
    }
}

/// Read a sysfs file holding one unsigned integer.
pub(crate) fn read_u64(path: &std::path::Path) -> std::result::Result<u64, String> {
    let s = read_text(path)?;
    s.parse::<u64>()
        .map_err(|_| format!("{}: '{s}' is not a whole number", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(r: Vec<(f64, std::result::Result<Sample, String>)>) -> Trace {
        Trace {
            meter: "test".into(),
            domain: Domain::CpuPackage,
            period: None,
            readings: r,
        }
    }

    #[test]
    fn integrates_counters_and_power() {
        let t = trace(vec![
            (0.0, Ok(Sample::Joules(10.0))),
            (1.0, Ok(Sample::Joules(15.0))),
            (2.0, Ok(Sample::Joules(22.0))),
        ]);
        let e = integrate(&t).unwrap();
        assert_eq!(e.joules, 12.0);
        assert_eq!(e.watts(), 6.0);
        let t = trace(vec![
            (0.0, Ok(Sample::Watts(10.0))),
            (1.0, Ok(Sample::Watts(20.0))),
            (3.0, Ok(Sample::Watts(20.0))),
        ]);
        assert_eq!(integrate(&t).unwrap().joules, 15.0 + 40.0);
    }

    #[test]
    fn still_counter_zero_power_and_errors_are_unmeasured() {
        let still = trace(vec![
            (0.0, Ok(Sample::Joules(3.0))),
            (2.0, Ok(Sample::Joules(3.0))),
        ]);
        assert!(integrate(&still).unwrap_err().contains("did not move"));
        let zero = trace(vec![
            (0.0, Ok(Sample::Watts(0.0))),
            (1.0, Ok(Sample::Watts(0.0))),
        ]);
        assert!(integrate(&zero).is_err());
        let err = trace(vec![
            (0.0, Ok(Sample::Joules(1.0))),
            (1.0, Err("permission denied".into())),
        ]);
        assert!(integrate(&err).unwrap_err().contains("permission denied"));
        assert!(integrate(&trace(vec![(0.0, Ok(Sample::Joules(1.0)))])).is_err());
        // A partial sum is no sum.
        let good = trace(vec![
            (0.0, Ok(Sample::Joules(1.0))),
            (1.0, Ok(Sample::Joules(2.0))),
        ]);
        assert!(total(&[good.clone(), still]).is_err());
        assert_eq!(total(&[good.clone(), good]).unwrap().joules, 2.0);
    }
}
