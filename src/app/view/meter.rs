//! Watts and joules per frame for the status line, from the bench's energy meters
//! ([`crate::energy`]): the meters `--meter` picks (auto: battery on battery power, else RAPL
//! plus NVML where readable) are read at most [`SAMPLE_EVERY`] while frames finish, and the
//! status shows the mean power over the last [`WINDOW`] and that energy divided by the frames
//! finished in it. Like the thesis' battery readings this is the whole machine's (or the
//! package's, for RAPL) energy while the viewer renders continuously, not one frame's in
//! isolation. The viewer sums every meter read ([`energy::total`]: all meters or none);
//! the bench charges each cell by domain instead ([`energy::domain`]).

use crate::energy::{self, Meter, Trace};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// Readings at most this often (the thesis found more than twice a second disturbed its
/// measurements; sysfs and NVML reads are cheap, but there is no need for more).
pub const SAMPLE_EVERY: Duration = Duration::from_millis(500);
/// The power shown is the mean over this much time.
pub const WINDOW: Duration = Duration::from_secs(3);

/// What the status shows.
#[derive(Clone, Debug, PartialEq)]
pub struct Power {
    pub watts: f64,
    /// `None` until a frame has finished inside the window.
    pub joules_per_frame: Option<f64>,
}

struct Reading {
    t: Instant,
    frames: u64,
    samples: Vec<std::result::Result<energy::Sample, String>>,
}

/// The meters and their recent readings.
pub struct PowerWindow {
    meters: Vec<Box<dyn Meter>>,
    /// "rapl+nvml".
    pub label: String,
    start: Instant,
    frames: u64,
    hist: VecDeque<Reading>,
}

impl PowerWindow {
    /// `None` without meters.
    pub fn new(meters: Vec<Box<dyn Meter>>) -> Option<PowerWindow> {
        if meters.is_empty() {
            return None;
        }
        let label = meters
            .iter()
            .map(|m| m.name())
            .collect::<Vec<_>>()
            .join("+");
        Some(PowerWindow {
            meters,
            label,
            start: Instant::now(),
            frames: 0,
            hist: VecDeque::new(),
        })
    }

    /// A frame finished at `now`: count it, and read the meters if it is time.
    pub fn frame_done(&mut self, now: Instant) {
        self.frames += 1;
        self.tick(now);
    }

    /// Read the meters if [`SAMPLE_EVERY`] has passed since the last reading.
    pub fn tick(&mut self, now: Instant) {
        if self
            .hist
            .back()
            .is_some_and(|r| now.duration_since(r.t) < SAMPLE_EVERY)
        {
            return;
        }
        let samples = self.meters.iter_mut().map(|m| m.sample()).collect();
        self.hist.push_back(Reading {
            t: now,
            frames: self.frames,
            samples,
        });
        // Keep the newest reading at least WINDOW old as the window's start.
        while self.hist.len() > 2 && now.duration_since(self.hist[1].t) >= WINDOW {
            self.hist.pop_front();
        }
    }

    /// Mean power over the window and the energy per frame finished in it; `Err` says why
    /// there is no figure (too few readings, a meter that failed or did not move).
    pub fn power(&self) -> std::result::Result<Power, String> {
        if self.hist.len() < 2 {
            return Err("reading".into());
        }
        let traces: Vec<Trace> = self
            .meters
            .iter()
            .enumerate()
            .map(|(k, m)| Trace {
                readings: self
                    .hist
                    .iter()
                    .map(|r| {
                        (
                            r.t.duration_since(self.start).as_secs_f64(),
                            r.samples[k].clone(),
                        )
                    })
                    .collect(),
                ..Trace::of(&**m)
            })
            .collect();
        let e = energy::total(&traces)?;
        let frames = self.hist.back().map_or(0, |r| r.frames) - self.hist[0].frames;
        Ok(Power {
            watts: e.watts(),
            joules_per_frame: (frames > 0).then(|| e.joules / frames as f64),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::energy::{Availability, Sample};

    /// A counter that gains `watts` joules per call (one call a second in the test).
    struct Fake {
        j: f64,
        watts: f64,
        power: bool,
    }

    impl Meter for Fake {
        fn name(&self) -> &'static str {
            if self.power {
                "battery"
            } else {
                "rapl"
            }
        }
        fn domain(&self) -> crate::energy::Domain {
            crate::energy::Domain::CpuPackage
        }
        fn update_period(&self) -> Option<std::time::Duration> {
            None
        }
        fn set_update_period(&mut self, _: Option<std::time::Duration>) {}
        fn describe(&self) -> String {
            "fake".into()
        }
        fn availability(&self) -> Availability {
            Availability::Available
        }
        fn sample(&mut self) -> std::result::Result<Sample, String> {
            if self.power {
                return Ok(Sample::Watts(self.watts));
            }
            self.j += self.watts * SAMPLE_EVERY.as_secs_f64();
            Ok(Sample::Joules(self.j))
        }
        fn set_unavailable(&mut self, _: String) {}
    }

    #[test]
    fn mean_power_and_joules_per_frame_over_the_window() {
        assert!(PowerWindow::new(vec![]).is_none());
        let mut p = PowerWindow::new(vec![
            Box::new(Fake {
                j: 0.0,
                watts: 20.0,
                power: false,
            }),
            Box::new(Fake {
                j: 0.0,
                watts: 5.0,
                power: true,
            }),
        ])
        .unwrap();
        assert_eq!(p.label, "rapl+battery");
        let t0 = Instant::now();
        p.tick(t0);
        assert!(p.power().is_err(), "one reading is not a rate");
        // Four frames per reading interval.
        for step in 1..=20u32 {
            for f in 0..4u32 {
                p.frame_done(t0 + SAMPLE_EVERY * step - Duration::from_millis(40) * (3 - f));
            }
        }
        let w = p.power().unwrap();
        assert!((w.watts - 25.0).abs() < 1e-6, "{w:?}");
        // 4 frames per SAMPLE_EVERY at 25 W.
        let want = 25.0 * SAMPLE_EVERY.as_secs_f64() / 4.0;
        assert!((w.joules_per_frame.unwrap() - want).abs() < 1e-6, "{w:?}");
        // The window is bounded.
        assert!(p.hist.len() <= (WINDOW.as_millis() / SAMPLE_EVERY.as_millis()) as usize + 2);
    }

    #[test]
    fn readings_are_throttled() {
        let mut p = PowerWindow::new(vec![Box::new(Fake {
            j: 0.0,
            watts: 1.0,
            power: false,
        })])
        .unwrap();
        let t0 = Instant::now();
        for k in 0..100 {
            p.frame_done(t0 + Duration::from_millis(k));
        }
        assert_eq!(p.hist.len(), 1);
        assert!(p.power().is_err());
    }
}
