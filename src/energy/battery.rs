//! Battery discharge through `/sys/class/power_supply/BAT*`: the thesis' own method (it read
//! the discharge rate through ACPI once per second, section 5.2).
//!
//! Per battery, in order of preference: `power_now` (microwatts), or `current_now` x
//! `voltage_now` (microamperes x microvolts), or the fall of `energy_now` (microwatt-hours,
//! a cumulative reading). Every battery whose `status` is `Discharging` is summed. The
//! battery measures the whole machine, screen and radios included, and only while the
//! machine runs on it: on mains power it reports charging, not consumption.

use super::{described, io_reason, read_text, read_u64, Availability, Domain, Meter, Sample};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The power-supply class directory.
pub const POWER_SUPPLY: &str = "/sys/class/power_supply";

/// How a battery's drain is read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    PowerNow,
    CurrentVoltage,
    EnergyNow,
}

#[derive(Clone, Debug)]
pub struct Battery {
    pub name: String,
    pub dir: PathBuf,
    pub source: Source,
    first_uwh: Option<u64>,
}

pub struct BatteryMeter {
    root: PathBuf,
    pub batteries: Vec<Battery>,
    availability: Availability,
    /// How often the readings update, as probed.
    period: Option<Duration>,
}

impl BatteryMeter {
    /// Find the batteries under `root` (normally [`POWER_SUPPLY`]).
    pub fn open_at(root: &Path) -> BatteryMeter {
        let mut m = BatteryMeter {
            root: root.to_path_buf(),
            batteries: Vec::new(),
            availability: Availability::Available,
            period: None,
        };
        if let Err(r) = m.setup() {
            m.availability = Availability::Unavailable(r);
        }
        m
    }

    fn setup(&mut self) -> Result<(), String> {
        let rd = std::fs::read_dir(&self.root).map_err(|e| io_reason(&self.root, &e))?;
        let mut entries: Vec<(String, PathBuf)> = rd
            .filter_map(|e| e.ok())
            .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
            .collect();
        entries.sort();
        // Mains adapters that are online mean the battery is not what powers the machine.
        for (name, dir) in &entries {
            let ty = read_text(&dir.join("type")).unwrap_or_default();
            if ty == "Mains" && read_text(&dir.join("online")).ok().as_deref() == Some("1") {
                return Err(format!(
                    "the power adapter {name} is online: the battery meter needs the machine on battery (unplug it)"
                ));
            }
        }
        let bats: Vec<&(String, PathBuf)> = entries
            .iter()
            .filter(|(n, d)| {
                n.starts_with("BAT")
                    || read_text(&d.join("type")).ok().as_deref() == Some("Battery")
            })
            .collect();
        if bats.is_empty() {
            return Err(format!(
                "no battery under {} (not a laptop, or a virtual machine)",
                self.root.display()
            ));
        }
        let mut not_discharging = Vec::new();
        for (name, dir) in bats {
            let status = read_text(&dir.join("status"))?;
            if status != "Discharging" {
                not_discharging.push(format!("{name} status is '{status}'"));
                continue;
            }
            let has = |f: &str| dir.join(f).exists();
            let source = if has("power_now") {
                Source::PowerNow
            } else if has("current_now") && has("voltage_now") {
                Source::CurrentVoltage
            } else if has("energy_now") {
                Source::EnergyNow
            } else {
                return Err(format!(
                    "{}: none of power_now, current_now and voltage_now, energy_now",
                    dir.display()
                ));
            };
            self.batteries.push(Battery {
                name: name.clone(),
                dir: dir.clone(),
                source,
                first_uwh: None,
            });
        }
        if self.batteries.is_empty() {
            return Err(format!(
                "{}: the battery meter needs the machine on battery (unplug it)",
                not_discharging.join(", ")
            ));
        }
        self.read().map(|_| ())
    }

    fn read(&mut self) -> Result<Sample, String> {
        let mut watts = 0.0;
        let mut joules = 0.0;
        let cumulative = self.batteries.iter().any(|b| b.source == Source::EnergyNow);
        if cumulative && self.batteries.iter().any(|b| b.source != Source::EnergyNow) {
            return Err(
                "batteries read in different ways (energy_now beside power_now) cannot be summed"
                    .into(),
            );
        }
        for b in &mut self.batteries {
            let status = read_text(&b.dir.join("status"))?;
            if status != "Discharging" {
                return Err(format!(
                    "{} stopped discharging (status '{status}'): the machine must stay on battery",
                    b.name
                ));
            }
            match b.source {
                Source::PowerNow => watts += read_u64(&b.dir.join("power_now"))? as f64 * 1e-6,
                Source::CurrentVoltage => {
                    let i = read_u64(&b.dir.join("current_now"))? as f64;
                    let v = read_u64(&b.dir.join("voltage_now"))? as f64;
                    watts += i * v * 1e-12;
                }
                Source::EnergyNow => {
                    let e = read_u64(&b.dir.join("energy_now"))?;
                    let first = *b.first_uwh.get_or_insert(e);
                    // Discharged since the meter opened: microwatt-hours to joules.
                    joules += first.saturating_sub(e) as f64 * 3.6e-3;
                }
            }
        }
        Ok(Sample::summed(cumulative, joules, watts))
    }
}

impl Meter for BatteryMeter {
    fn name(&self) -> &'static str {
        "battery"
    }

    fn domain(&self) -> Domain {
        Domain::Machine
    }

    fn update_period(&self) -> Option<Duration> {
        self.period
    }

    fn set_update_period(&mut self, period: Option<Duration>) {
        self.period = period;
    }

    fn describe(&self) -> String {
        let source = |s: Source| match s {
            Source::PowerNow => "power_now",
            Source::CurrentVoltage => "current_now x voltage_now",
            Source::EnergyNow => "fall of energy_now",
        };
        described(
            format!("battery discharge at {}", self.root.display()),
            "",
            (self.batteries.iter())
                .map(|b| format!("{} ({})", b.name, source(b.source)))
                .collect(),
        )
    }

    fn availability(&self) -> Availability {
        self.availability.clone()
    }

    fn sample(&mut self) -> Result<Sample, String> {
        self.availability.check()?;
        self.read()
    }

    fn caveats(&self) -> Vec<String> {
        vec![
            "the machine must run on battery for the whole run: on mains power the battery reports charging, not consumption".into(),
            "the battery measures the whole machine: dim the screen and switch off wireless as the thesis did (section 5.2)".into(),
            "ACPI refreshes battery readings every few seconds (the thesis saw 5 s on Windows): cells shorter than that see few independent readings, and an energy_now counter may not move at all".into(),
        ]
    }

    fn set_unavailable(&mut self, reason: String) {
        self.availability = Availability::Unavailable(reason);
    }
}
