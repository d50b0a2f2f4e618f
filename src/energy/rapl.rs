//! RAPL through the powercap sysfs interface: `/sys/class/powercap/intel-rapl:*`.
//!
//! Each zone directory holds `name` (`package-0`, `core`, `uncore`, `dram`, `psys`),
//! `energy_uj` (a counter in microjoules) and `max_energy_range_uj` (the counter wraps to 0
//! after this value). Top-level zones are `intel-rapl:N`, their sub-zones `intel-rapl:N:M`.
//! AMD processors expose their RAPL counters under the same names.
//!
//! What is summed: the `psys` zone alone where there is one (the whole platform: package,
//! graphics and memory controller), otherwise every `package-*` zone plus every `dram`
//! zone. `core` and `uncore` are parts of their package and are never added to it.
//!
//! Since November 2020 (CVE-2020-8694, "PLATYPUS") `energy_uj` is readable by root only on
//! most kernels; the meter then says so, and how to grant access.

use super::{io_reason, Availability, Domain, Meter, Sample};
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The powercap class directory.
pub const POWERCAP: &str = "/sys/class/powercap";

/// What a reader of the RAPL files must do to grant access.
pub const PERMISSION_HINT: &str = "since November 2020 (CVE-2020-8694) the RAPL counters are readable by root only: run as root, or grant read access until the next boot with `sudo chmod a+r /sys/class/powercap/intel-rapl:*/energy_uj /sys/class/powercap/intel-rapl:*:*/energy_uj`";

/// How the meter reads a file: `std::fs::read_to_string` except in tests that need an
/// error root cannot get from a real file (permission denied).
pub type ReadFn = fn(&Path) -> io::Result<String>;

/// One RAPL zone.
#[derive(Clone, Debug)]
pub struct Zone {
    /// `intel-rapl:0`.
    pub id: String,
    /// `package-0`, `core`, `dram`, `psys`.
    pub name: String,
    pub energy_path: PathBuf,
    pub max_range_uj: u64,
    /// Whether the zone is part of the total.
    pub summed: bool,
    last_uj: Option<u64>,
    total_uj: u128,
}

pub struct RaplMeter {
    root: PathBuf,
    zones: Vec<Zone>,
    read: ReadFn,
    availability: Availability,
    /// How often the counters update, as probed.
    period: Option<Duration>,
}

fn read_with(read: ReadFn, path: &Path) -> Result<String, String> {
    read(path)
        .map(|s| s.trim().to_string())
        .map_err(|e| io_reason(path, &e))
}

impl RaplMeter {
    /// Open the RAPL zones under `root` (normally [`POWERCAP`]).
    pub fn open_at(root: &Path) -> RaplMeter {
        Self::open_with(root, |p| std::fs::read_to_string(p))
    }

    /// [`RaplMeter::open_at`] with the file reader given.
    pub fn open_with(root: &Path, read: ReadFn) -> RaplMeter {
        let mut m = RaplMeter {
            root: root.to_path_buf(),
            zones: Vec::new(),
            read,
            availability: Availability::Available,
            period: None,
        };
        if let Err(r) = m.discover() {
            m.availability = Availability::Unavailable(r);
        }
        m
    }

    /// The zones found, summed or not.
    pub fn zones(&self) -> &[Zone] {
        &self.zones
    }

    fn discover(&mut self) -> Result<(), String> {
        let dir = std::fs::read_dir(&self.root).map_err(|e| match e.kind() {
            io::ErrorKind::NotFound => format!(
                "{} does not exist (no powercap driver: not an Intel or AMD processor with RAPL, a virtual machine, or the intel_rapl_common module is not loaded)",
                self.root.display()
            ),
            _ => io_reason(&self.root, &e),
        })?;
        let mut ids: Vec<String> = dir
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| {
                n.strip_prefix("intel-rapl:")
                    .is_some_and(|rest| rest.split(':').all(|p| p.parse::<u32>().is_ok()))
            })
            .collect();
        ids.sort();
        if ids.is_empty() {
            return Err(format!(
                "{} has no intel-rapl:* zones (no RAPL on this machine)",
                self.root.display()
            ));
        }
        for id in ids {
            let d = self.root.join(&id);
            let name = read_with(self.read, &d.join("name")).unwrap_or_else(|_| id.clone());
            let max_path = d.join("max_energy_range_uj");
            let max_range_uj = read_with(self.read, &max_path)
                .and_then(|s| {
                    s.parse::<u64>()
                        .map_err(|_| format!("{}: '{s}' is not a whole number", max_path.display()))
                })
                .map_err(|r| {
                    if r.contains("permission denied") {
                        format!("{r}: {PERMISSION_HINT}")
                    } else {
                        r
                    }
                })?;
            self.zones.push(Zone {
                id,
                name,
                energy_path: d.join("energy_uj"),
                max_range_uj,
                summed: false,
                last_uj: None,
                total_uj: 0,
            });
        }
        let has_psys = self.zones.iter().any(|z| z.name == "psys");
        for z in &mut self.zones {
            z.summed = if has_psys {
                z.name == "psys"
            } else {
                z.name.starts_with("package") || z.name == "dram"
            };
        }
        if !self.zones.iter().any(|z| z.summed) {
            return Err(format!(
                "{}: no package, dram or psys zone among {}",
                self.root.display(),
                self.zones
                    .iter()
                    .map(|z| z.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        // A first reading: the counters must be readable now.
        self.read_all()?;
        Ok(())
    }

    fn read_all(&mut self) -> Result<f64, String> {
        let read = self.read;
        for z in self.zones.iter_mut().filter(|z| z.summed) {
            let s = read_with(read, &z.energy_path).map_err(|r| {
                if r.contains("permission denied") {
                    format!("{r}: {PERMISSION_HINT}")
                } else {
                    r
                }
            })?;
            let now: u64 = s
                .parse()
                .map_err(|_| format!("{}: '{s}' is not a whole number", z.energy_path.display()))?;
            if let Some(last) = z.last_uj {
                z.total_uj += wrapped_delta(last, now, z.max_range_uj) as u128;
            }
            z.last_uj = Some(now);
        }
        let uj: u128 = self.zones.iter().map(|z| z.total_uj).sum();
        Ok(uj as f64 * 1e-6)
    }
}

/// The counter's advance from `last` to `now`: it counts up to `max` and wraps to 0.
pub fn wrapped_delta(last: u64, now: u64, max: u64) -> u64 {
    if now >= last {
        now - last
    } else {
        max.saturating_sub(last) + now
    }
}

impl Meter for RaplMeter {
    fn name(&self) -> &'static str {
        "rapl"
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
        if self.zones.is_empty() {
            return format!("RAPL through powercap at {}", self.root.display());
        }
        let list = |summed: bool| {
            self.zones
                .iter()
                .filter(|z| z.summed == summed)
                .map(|z| format!("{} ({})", z.name, z.id))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let other = list(false);
        format!(
            "RAPL through powercap at {}: sums {}{}",
            self.root.display(),
            list(true),
            if other.is_empty() {
                String::new()
            } else {
                format!("; not added (parts of the above): {other}")
            }
        )
    }

    fn availability(&self) -> Availability {
        self.availability.clone()
    }

    fn sample(&mut self) -> Result<Sample, String> {
        self.availability.check()?;
        self.read_all().map(Sample::Joules)
    }

    fn caveats(&self) -> Vec<String> {
        let mut v = vec![
            "RAPL counts the processor package (and DRAM where it has a zone), not the whole machine: screen, disks and the power supply's losses are outside it".to_string(),
        ];
        if self.zones.iter().any(|z| z.name == "psys" && z.summed) {
            v.push("psys covers the whole platform as the processor sees it".into());
        }
        v
    }

    fn set_unavailable(&mut self, reason: String) {
        self.availability = Availability::Unavailable(reason);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_around() {
        assert_eq!(wrapped_delta(100, 250, 1000), 150);
        assert_eq!(wrapped_delta(900, 100, 1000), 200);
        assert_eq!(wrapped_delta(5, 5, 1000), 0);
    }
}
