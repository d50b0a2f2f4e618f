//! RAPL through the perf `power` PMU: `/sys/bus/event_source/devices/power`.
//!
//! The PMU directory holds `type` (the PMU's perf type number), `cpumask` (one CPU per
//! package: the counters are opened on each), `format/*` (where each event term goes in
//! `config`) and `events/energy-{pkg,cores,gpu,ram,psys}` (`event=0x02`) with their
//! `.scale` (joules per count, e.g. `2.3283064365386962890625e-10`) and `.unit` (`Joules`).
//! The counters are opened system-wide with `perf_event_open(2)` (a raw system call through
//! `libc`), which needs `CAP_PERFMON` (or root) or `kernel.perf_event_paranoid <= 0`.
//! perf unfolds the 32-bit hardware counter into 64 bits, so there is no wrap to handle.
//!
//! What is summed: `energy-psys` alone where it exists, otherwise `energy-pkg` plus
//! `energy-ram` (cores and gpu are parts of the package).

use super::{io_reason, read_text, Availability, Domain, Meter, Sample};
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The power PMU's directory.
pub const POWER_PMU: &str = "/sys/bus/event_source/devices/power";

/// One hardware counter, read as a raw count.
pub trait RawCounter: Send {
    fn read(&mut self) -> io::Result<u64>;
}

/// Opens the counter of PMU type `ty`, `config`, on `cpu`.
pub type Opener = dyn Fn(u32, u64, i32) -> io::Result<Box<dyn RawCounter>> + Send;

/// One `energy-*` event of the PMU.
#[derive(Clone, Debug, PartialEq)]
pub struct PerfEvent {
    /// `energy-pkg`.
    pub name: String,
    pub config: u64,
    /// Joules per count.
    pub scale: f64,
    pub unit: String,
    pub summed: bool,
}

pub struct PerfMeter {
    dir: PathBuf,
    pub events: Vec<PerfEvent>,
    pub cpus: Vec<i32>,
    counters: Vec<(usize, Box<dyn RawCounter>)>,
    availability: Availability,
    /// How often the counters update, as probed.
    period: Option<Duration>,
}

impl PerfMeter {
    /// Open the PMU at `dir` (normally [`POWER_PMU`]) with `perf_event_open(2)`.
    pub fn open_at(dir: &Path) -> PerfMeter {
        Self::open_with(dir, &syscall_opener)
    }

    /// [`PerfMeter::open_at`] with the counters opened by `opener` (tests use fake ones).
    pub fn open_with(dir: &Path, opener: &Opener) -> PerfMeter {
        let mut m = PerfMeter {
            dir: dir.to_path_buf(),
            events: Vec::new(),
            cpus: Vec::new(),
            counters: Vec::new(),
            availability: Availability::Available,
            period: None,
        };
        if let Err(r) = m.setup(opener) {
            m.counters.clear();
            m.availability = Availability::Unavailable(r);
        }
        m
    }

    fn setup(&mut self, opener: &Opener) -> Result<(), String> {
        if !self.dir.exists() {
            return Err(format!(
                "{} does not exist (the kernel has no RAPL power PMU here: not an Intel or AMD processor with RAPL, or a virtual machine)",
                self.dir.display()
            ));
        }
        let ty: u32 = {
            let p = self.dir.join("type");
            let s = read_text(&p)?;
            s.parse()
                .map_err(|_| format!("{}: '{s}' is not a PMU type number", p.display()))?
        };
        self.cpus = match read_text(&self.dir.join("cpumask")) {
            Ok(s) => parse_cpu_list(&s).ok_or_else(|| {
                format!(
                    "{}: '{s}' is not a CPU list",
                    self.dir.join("cpumask").display()
                )
            })?,
            Err(_) => vec![0],
        };
        let events_dir = self.dir.join("events");
        let rd = std::fs::read_dir(&events_dir).map_err(|e| io_reason(&events_dir, &e))?;
        let mut names: Vec<String> = rd
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("energy-") && !n.contains('.'))
            .collect();
        names.sort();
        if names.is_empty() {
            return Err(format!("{}: no energy-* events", events_dir.display()));
        }
        for name in names {
            let p = events_dir.join(&name);
            let spec = read_text(&p)?;
            let config = parse_event(&spec, &self.dir.join("format"))
                .ok_or_else(|| format!("{}: cannot parse '{spec}'", p.display()))?;
            let sp = events_dir.join(format!("{name}.scale"));
            let scale_s = read_text(&sp)?;
            let scale: f64 = scale_s
                .parse()
                .ok()
                .filter(|s: &f64| s.is_finite() && *s > 0.0)
                .ok_or_else(|| format!("{}: '{scale_s}' is not a positive scale", sp.display()))?;
            let unit = read_text(&events_dir.join(format!("{name}.unit")))
                .unwrap_or_else(|_| "Joules".into());
            if unit != "Joules" {
                return Err(format!("{}.unit: '{unit}', expected Joules", p.display()));
            }
            self.events.push(PerfEvent {
                name,
                config,
                scale,
                unit,
                summed: false,
            });
        }
        let has_psys = self.events.iter().any(|e| e.name == "energy-psys");
        for e in &mut self.events {
            e.summed = if has_psys {
                e.name == "energy-psys"
            } else {
                e.name == "energy-pkg" || e.name == "energy-ram"
            };
        }
        if !self.events.iter().any(|e| e.summed) {
            return Err(format!(
                "{}: no energy-pkg, energy-ram or energy-psys event",
                events_dir.display()
            ));
        }
        for (k, e) in self.events.iter().enumerate() {
            if !e.summed {
                continue;
            }
            for &cpu in &self.cpus {
                let c = opener(ty, e.config, cpu).map_err(|err| {
                    let why = match err.raw_os_error() {
                        Some(libc::EACCES) | Some(libc::EPERM) => format!(
                            "permission denied: system-wide perf counters need CAP_PERFMON (or root) or kernel.perf_event_paranoid <= 0 (it is {})",
                            read_text(Path::new("/proc/sys/kernel/perf_event_paranoid"))
                                .unwrap_or_else(|_| "unknown".into())
                        ),
                        _ => err.to_string(),
                    };
                    format!("perf_event_open(power/{}/, cpu {cpu}): {why}", e.name)
                })?;
                self.counters.push((k, c));
            }
        }
        self.read_all()?;
        Ok(())
    }

    fn read_all(&mut self) -> Result<f64, String> {
        let mut j = 0.0;
        for (k, c) in &mut self.counters {
            let e = &self.events[*k];
            let n = c
                .read()
                .map_err(|err| format!("reading power/{}/: {err}", e.name))?;
            j += n as f64 * e.scale;
        }
        Ok(j)
    }
}

/// "0", "0,36", "0-3,8": the CPUs of a cpumask file.
pub fn parse_cpu_list(s: &str) -> Option<Vec<i32>> {
    let mut v = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (i32, i32) = (a.parse().ok()?, b.parse().ok()?);
                if b < a {
                    return None;
                }
                v.extend(a..=b);
            }
            None => v.push(part.parse().ok()?),
        }
    }
    (!v.is_empty()).then_some(v)
}

/// "event=0x02" (terms joined by commas) into a `config` value, each term placed where the
/// PMU's `format/<term>` file says ("config:0-7"); `event` defaults to bits 0-7.
pub fn parse_event(spec: &str, format_dir: &Path) -> Option<u64> {
    let mut config = 0u64;
    for term in spec.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        let (k, v) = term.split_once('=').unwrap_or((term, "1"));
        let v = match v.strip_prefix("0x") {
            Some(h) => u64::from_str_radix(h, 16).ok()?,
            None => v.parse().ok()?,
        };
        let shift = match std::fs::read_to_string(format_dir.join(k)) {
            Ok(f) => {
                let bits = f.trim().strip_prefix("config:")?;
                let lo = bits.split('-').next()?;
                lo.parse::<u32>().ok()?
            }
            Err(_) if k == "event" => 0,
            Err(_) => return None,
        };
        config |= v.checked_shl(shift)?;
    }
    Some(config)
}

/// A perf counter file descriptor.
struct PerfFd(libc::c_int);

impl RawCounter for PerfFd {
    fn read(&mut self) -> io::Result<u64> {
        let mut v: u64 = 0;
        // SAFETY: reads 8 bytes into `v` from a descriptor this struct owns.
        let n = unsafe { libc::read(self.0, (&mut v as *mut u64).cast(), 8) };
        if n == 8 {
            Ok(v)
        } else if n < 0 {
            Err(io::Error::last_os_error())
        } else {
            Err(io::Error::other(format!("short read of {n} bytes")))
        }
    }
}

impl Drop for PerfFd {
    fn drop(&mut self) {
        // SAFETY: closes the descriptor this struct owns, once.
        unsafe { libc::close(self.0) };
    }
}

/// `struct perf_event_attr` up to `PERF_ATTR_SIZE_VER0` (64 bytes), zero-padded.
#[repr(C)]
struct PerfEventAttr {
    ty: u32,
    size: u32,
    config: u64,
    rest: [u64; 14],
}

/// `PERF_FLAG_FD_CLOEXEC` from `linux/perf_event.h`.
const PERF_FLAG_FD_CLOEXEC: libc::c_ulong = 8;

/// Open a system-wide counting event with `perf_event_open(2)`.
pub fn syscall_opener(ty: u32, config: u64, cpu: i32) -> io::Result<Box<dyn RawCounter>> {
    let attr = PerfEventAttr {
        ty,
        size: 64,
        config,
        rest: [0; 14],
    };
    // SAFETY: `attr` is a valid, zero-initialised perf_event_attr of the size it states;
    // pid -1 with a cpu counts every process on that CPU; no group; close-on-exec.
    let fd = unsafe {
        libc::syscall(
            libc::SYS_perf_event_open,
            &attr as *const PerfEventAttr,
            -1 as libc::pid_t,
            cpu as libc::c_int,
            -1 as libc::c_int,
            PERF_FLAG_FD_CLOEXEC,
        )
    };
    if fd < 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(Box::new(PerfFd(fd as libc::c_int)))
}

impl Meter for PerfMeter {
    fn name(&self) -> &'static str {
        "perf"
    }

    fn domain(&self) -> Domain {
        Domain::CpuPackage
    }

    fn update_period(&self) -> Option<Duration> {
        self.period
    }

    fn set_update_period(&mut self, period: Option<Duration>) {
        self.period = period;
    }

    fn describe(&self) -> String {
        let summed: Vec<&str> = self
            .events
            .iter()
            .filter(|e| e.summed)
            .map(|e| e.name.as_str())
            .collect();
        if summed.is_empty() {
            format!("RAPL through the perf power PMU at {}", self.dir.display())
        } else {
            format!(
                "RAPL through the perf power PMU at {}: sums {} on CPU(s) {:?}",
                self.dir.display(),
                summed.join(", "),
                self.cpus
            )
        }
    }

    fn availability(&self) -> Availability {
        self.availability.clone()
    }

    fn sample(&mut self) -> Result<Sample, String> {
        self.availability.check()?;
        self.read_all().map(Sample::Joules)
    }

    fn caveats(&self) -> Vec<String> {
        vec!["the perf power PMU reads the same RAPL counters as powercap: the processor package (and DRAM), not the whole machine".into()]
    }

    fn set_unavailable(&mut self, reason: String) {
        self.counters.clear();
        self.availability = Availability::Unavailable(reason);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists() {
        assert_eq!(parse_cpu_list("0"), Some(vec![0]));
        assert_eq!(parse_cpu_list("0,36\n"), Some(vec![0, 36]));
        assert_eq!(parse_cpu_list("0-2,8"), Some(vec![0, 1, 2, 8]));
        assert_eq!(parse_cpu_list("x"), None);
        assert_eq!(parse_cpu_list(""), None);
    }

    #[test]
    fn event_terms() {
        let none = Path::new("/nonexistent-format-dir");
        assert_eq!(parse_event("event=0x02", none), Some(2));
        assert_eq!(parse_event("event=0x3", none), Some(3));
        assert_eq!(parse_event("umask=0x1", none), None);
    }
}
