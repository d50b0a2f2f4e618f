//! Each energy meter against fake sysfs trees in a temp dir: normal readings, wrap-around,
//! permission denied, a counter that never moves, how often a counter updates; the NVML
//! path when the library is absent; the sampler thread and the meter selection; and bench
//! runs on fake meters, each cell charged by domain (RAPL and NVML together, NVML alone, a
//! counter too slow for a 3-frame cell).

mod common;

use common::{fake_nvml, no_gpu, skip, this_test, Need};
use std::io::Write;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use wattcast::energy::battery::BatteryMeter;
use wattcast::energy::nvml::NvmlMeter;
use wattcast::energy::perf::{PerfMeter, RawCounter};
use wattcast::energy::rapl::RaplMeter;
use wattcast::energy::{
    self, Availability, Covers, Domain, Meter, MeterChoice, Roots, Sample, Sampler,
};
use wattcast::study::bench::{self, BenchArgs, ConfigPick, RunOptions};
use wattcast::study::results::{Energy, Row, Run, Status};
use wattcast::study::Unit;

fn put(dir: &Path, rel: &str, text: &str) {
    let p = dir.join(rel);
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, text).unwrap();
}

fn joules(s: Sample) -> f64 {
    match s {
        Sample::Joules(j) => j,
        Sample::Watts(w) => panic!("expected joules, got {w} W"),
    }
}

fn watts(s: Sample) -> f64 {
    match s {
        Sample::Watts(w) => w,
        Sample::Joules(j) => panic!("expected watts, got {j} J"),
    }
}

fn reason(m: &dyn Meter) -> String {
    m.availability()
        .reason()
        .unwrap_or_else(|| panic!("{} should be unavailable", m.name()))
        .to_string()
}

/// A powercap tree: package-0 with core and dram sub-zones.
fn rapl_tree(root: &Path, max: u64) {
    put(root, "intel-rapl:0/name", "package-0\n");
    put(root, "intel-rapl:0/energy_uj", "1000000\n");
    put(
        root,
        "intel-rapl:0/max_energy_range_uj",
        &format!("{max}\n"),
    );
    put(root, "intel-rapl:0/intel-rapl:0:0/name", "core\n");
    put(root, "intel-rapl:0:0/name", "core\n");
    put(root, "intel-rapl:0:0/energy_uj", "500000\n");
    put(
        root,
        "intel-rapl:0:0/max_energy_range_uj",
        &format!("{max}\n"),
    );
    put(root, "intel-rapl:0:1/name", "dram\n");
    put(root, "intel-rapl:0:1/energy_uj", "200000\n");
    put(
        root,
        "intel-rapl:0:1/max_energy_range_uj",
        &format!("{max}\n"),
    );
    // The control-type directory has no zone files.
    std::fs::create_dir_all(root.join("intel-rapl")).unwrap();
}

#[test]
fn rapl_normal_readings_sum_package_and_dram() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 262_143_328_850);
    let mut m = RaplMeter::open_at(t.path());
    assert_eq!(
        m.availability(),
        Availability::Available,
        "{}",
        m.describe()
    );
    assert!(m.describe().contains("package-0") && m.describe().contains("dram"));
    assert_eq!(joules(m.sample().unwrap()), 0.0);
    put(t.path(), "intel-rapl:0/energy_uj", "3000000\n"); // +2 J
    put(t.path(), "intel-rapl:0:1/energy_uj", "700000\n"); // +0.5 J
    put(t.path(), "intel-rapl:0:0/energy_uj", "9000000\n"); // core: part of the package
    assert!((joules(m.sample().unwrap()) - 2.5).abs() < 1e-9);
    let summed: Vec<&str> = m
        .zones()
        .iter()
        .filter(|z| z.summed)
        .map(|z| z.name.as_str())
        .collect();
    assert_eq!(summed, ["package-0", "dram"]);
}

#[test]
fn rapl_prefers_psys() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1 << 40);
    put(t.path(), "intel-rapl:1/name", "psys\n");
    put(t.path(), "intel-rapl:1/energy_uj", "10\n");
    put(t.path(), "intel-rapl:1/max_energy_range_uj", "1000000000\n");
    let mut m = RaplMeter::open_at(t.path());
    m.sample().unwrap();
    put(t.path(), "intel-rapl:1/energy_uj", "1000010\n");
    put(t.path(), "intel-rapl:0/energy_uj", "99000000\n");
    assert!((joules(m.sample().unwrap()) - 1.0).abs() < 1e-9);
}

#[test]
fn rapl_wraps_at_max_energy_range() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1_000_000);
    put(t.path(), "intel-rapl:0/energy_uj", "900000\n");
    put(t.path(), "intel-rapl:0:1/energy_uj", "0\n");
    let mut m = RaplMeter::open_at(t.path());
    assert_eq!(m.availability(), Availability::Available);
    put(t.path(), "intel-rapl:0/energy_uj", "100000\n"); // wrapped: +200000 uJ
    assert!((joules(m.sample().unwrap()) - 0.2).abs() < 1e-9);
    put(t.path(), "intel-rapl:0/energy_uj", "400000\n"); // +300000 uJ
    assert!((joules(m.sample().unwrap()) - 0.5).abs() < 1e-9);
}

fn denied(p: &Path) -> std::io::Result<String> {
    if p.ends_with("energy_uj") {
        Err(std::io::Error::from(std::io::ErrorKind::PermissionDenied))
    } else {
        std::fs::read_to_string(p)
    }
}

#[test]
fn rapl_permission_denied_says_how_to_grant_access() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1 << 40);
    // Root reads any file whatever its mode, so the denial is injected at the reader.
    let mut m = RaplMeter::open_with(t.path(), denied);
    let r = reason(&m);
    assert!(r.contains("permission denied"), "{r}");
    assert!(r.contains("CVE-2020-8694") && r.contains("chmod"), "{r}");
    assert!(
        m.sample().is_err(),
        "an unreadable meter never reports joules"
    );

    // And with a real mode 000 file where this test does not run as root.
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        use std::os::unix::fs::PermissionsExt;
        let p = t.path().join("intel-rapl:0/energy_uj");
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o000)).unwrap();
        let m = RaplMeter::open_at(t.path());
        assert!(reason(&m).contains("permission denied"));
    } else {
        let _ = writeln!(
            std::io::stderr(),
            "rapl_permission_denied: running as root, which reads mode-000 files: the real-file half of this test is skipped (the injected denial above still ran)"
        );
    }
}

#[test]
fn rapl_counter_that_never_moves_is_unavailable() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1 << 40);
    let mut m = RaplMeter::open_at(t.path());
    let a = energy::probe(&mut m, Duration::from_millis(20));
    let r = a
        .reason()
        .expect("a still counter is unavailable")
        .to_string();
    assert!(r.contains("did not move"), "{r}");
    assert!(m.sample().is_err());
    assert!(!m.availability().is_available());
}

#[test]
fn rapl_missing_is_unavailable_with_the_reason() {
    let t = tempfile::tempdir().unwrap();
    let m = RaplMeter::open_at(&t.path().join("powercap"));
    assert!(reason(&m).contains("does not exist"));
    let m = RaplMeter::open_at(t.path());
    assert!(reason(&m).contains("no intel-rapl"));
}

/// A fake perf counter reading its count from a file.
struct FileCounter(std::path::PathBuf);

impl RawCounter for FileCounter {
    fn read(&mut self) -> std::io::Result<u64> {
        Ok(std::fs::read_to_string(&self.0)?.trim().parse().unwrap())
    }
}

/// 2^-32 J, the scale Intel processors report.
const SCALE: f64 = 2.328_306_436_538_696_3e-10;

fn perf_tree(root: &Path) {
    put(root, "type", "23\n");
    put(root, "cpumask", "0,4\n");
    put(root, "format/event", "config:0-7\n");
    for (n, ev) in [("pkg", 2), ("cores", 1), ("ram", 3)] {
        put(
            root,
            &format!("events/energy-{n}"),
            &format!("event=0x{ev:02x}\n"),
        );
        put(
            root,
            &format!("events/energy-{n}.scale"),
            &format!("{SCALE:e}\n"),
        );
        put(root, &format!("events/energy-{n}.unit"), "Joules\n");
    }
}

#[test]
fn perf_normal_readings_are_scaled_and_summed_over_packages() {
    let t = tempfile::tempdir().unwrap();
    let pmu = t.path().join("power");
    perf_tree(&pmu);
    let counts = t.path().join("counts");
    std::fs::create_dir_all(&counts).unwrap();
    for f in ["2-0", "2-4", "3-0", "3-4"] {
        put(&counts, f, "0\n");
    }
    let dir = counts.clone();
    let opener = move |ty: u32, config: u64, cpu: i32| -> std::io::Result<Box<dyn RawCounter>> {
        assert_eq!(ty, 23);
        Ok(Box::new(FileCounter(dir.join(format!("{config}-{cpu}")))))
    };
    let mut m = PerfMeter::open_with(&pmu, &opener);
    assert_eq!(
        m.availability(),
        Availability::Available,
        "{}",
        m.describe()
    );
    assert_eq!(m.cpus, [0, 4]);
    let summed: Vec<&str> = m
        .events
        .iter()
        .filter(|e| e.summed)
        .map(|e| e.name.as_str())
        .collect();
    assert_eq!(summed, ["energy-pkg", "energy-ram"]);
    assert_eq!(joules(m.sample().unwrap()), 0.0);
    // 2^32 counts of 2^-32 J: one joule per counter.
    for f in ["2-0", "2-4", "3-0", "3-4"] {
        put(&counts, f, "4294967296\n");
    }
    assert!((joules(m.sample().unwrap()) - 4.0).abs() < 1e-9);
}

#[test]
fn perf_counter_that_never_moves_is_unavailable() {
    let t = tempfile::tempdir().unwrap();
    let pmu = t.path().join("power");
    perf_tree(&pmu);
    // What this VM's perf power PMU does: every count reads zero.
    struct Zero;
    impl RawCounter for Zero {
        fn read(&mut self) -> std::io::Result<u64> {
            Ok(0)
        }
    }
    let opener =
        |_: u32, _: u64, _: i32| -> std::io::Result<Box<dyn RawCounter>> { Ok(Box::new(Zero)) };
    let mut m = PerfMeter::open_with(&pmu, &opener);
    assert!(m.availability().is_available());
    let a = energy::probe(&mut m, Duration::from_millis(10));
    assert!(a.reason().unwrap().contains("did not move"), "{a}");
    assert!(m.sample().is_err());
}

#[test]
fn perf_permission_denied_names_the_paranoia_setting() {
    let t = tempfile::tempdir().unwrap();
    let pmu = t.path().join("power");
    perf_tree(&pmu);
    let opener = |_: u32, _: u64, _: i32| -> std::io::Result<Box<dyn RawCounter>> {
        Err(std::io::Error::from_raw_os_error(libc::EACCES))
    };
    let m = PerfMeter::open_with(&pmu, &opener);
    let r = reason(&m);
    assert!(
        r.contains("permission denied") && r.contains("perf_event_paranoid"),
        "{r}"
    );
    assert!(r.contains("perf_event_open(power/energy-pkg/"), "{r}");
}

#[test]
fn perf_real_syscall_on_a_fake_pmu_fails_cleanly() {
    // The real perf_event_open(2) with a PMU type no kernel has: an error, never a reading.
    let t = tempfile::tempdir().unwrap();
    let pmu = t.path().join("power");
    perf_tree(&pmu);
    put(&pmu, "type", "987654\n");
    let m = PerfMeter::open_at(&pmu);
    assert!(reason(&m).contains("perf_event_open"), "{}", reason(&m));
    let m = PerfMeter::open_at(&t.path().join("absent"));
    assert!(reason(&m).contains("does not exist"));
}

#[test]
fn nvml_absent_is_unavailable_not_zero() {
    let mut m = NvmlMeter::open("libnvidia-ml-absent.so.1", None);
    assert!(reason(&m).starts_with("libnvidia-ml-absent.so.1 not found"));
    assert!(m.sample().is_err());
    // The real library name: absent on machines without the NVIDIA driver.
    let m = NvmlMeter::open("libnvidia-ml.so.1", None);
    match m.availability() {
        Availability::Unavailable(r) if r.starts_with("libnvidia-ml.so.1") => {
            let text = m.availability().to_string();
            assert!(
                text.starts_with("unavailable: libnvidia-ml.so.1 not found"),
                "{text}"
            );
        }
        other => {
            let _ = writeln!(
                std::io::stderr(),
                "nvml_absent: libnvidia-ml.so.1 loads on this machine ({other}; {}): the absent path was checked with another name only",
                m.describe()
            );
        }
    }
    // A library that is not NVML: its symbols are missing.
    let m = NvmlMeter::open("libc.so.6", None);
    assert!(reason(&m).contains("no nvmlInit_v2"), "{}", reason(&m));
}

fn battery(root: &Path, name: &str, files: &[(&str, &str)]) {
    put(root, &format!("{name}/type"), "Battery\n");
    for (f, v) in files {
        put(root, &format!("{name}/{f}"), &format!("{v}\n"));
    }
}

#[test]
fn battery_power_now_current_voltage_and_energy_now() {
    let t = tempfile::tempdir().unwrap();
    put(t.path(), "AC/type", "Mains\n");
    put(t.path(), "AC/online", "0\n");
    battery(
        t.path(),
        "BAT0",
        &[("status", "Discharging"), ("power_now", "15000000")],
    );
    let mut m = BatteryMeter::open_at(t.path());
    assert!(m.availability().is_available(), "{}", m.availability());
    assert!((watts(m.sample().unwrap()) - 15.0).abs() < 1e-9);
    assert!(m.caveats().iter().any(|c| c.contains("on battery")));

    let t = tempfile::tempdir().unwrap();
    battery(
        t.path(),
        "BAT1",
        &[
            ("status", "Discharging"),
            ("current_now", "1500000"),
            ("voltage_now", "11100000"),
        ],
    );
    let mut m = BatteryMeter::open_at(t.path());
    assert!((watts(m.sample().unwrap()) - 16.65).abs() < 1e-9);

    let t = tempfile::tempdir().unwrap();
    battery(
        t.path(),
        "BAT0",
        &[("status", "Discharging"), ("energy_now", "50000000")],
    );
    let mut m = BatteryMeter::open_at(t.path());
    assert_eq!(joules(m.sample().unwrap()), 0.0);
    put(t.path(), "BAT0/energy_now", "49999000\n"); // 1000 uWh = 3.6 J
    assert!((joules(m.sample().unwrap()) - 3.6).abs() < 1e-9);
    // Plugged in during the run: the readings stop being consumption.
    put(t.path(), "BAT0/status", "Charging\n");
    assert!(m.sample().unwrap_err().contains("stopped discharging"));
}

#[test]
fn battery_needs_the_machine_on_battery() {
    let t = tempfile::tempdir().unwrap();
    battery(
        t.path(),
        "BAT0",
        &[("status", "Charging"), ("power_now", "15000000")],
    );
    let m = BatteryMeter::open_at(t.path());
    let r = reason(&m);
    assert!(r.contains("'Charging'") && r.contains("unplug"), "{r}");

    let t = tempfile::tempdir().unwrap();
    put(t.path(), "AC/type", "Mains\n");
    put(t.path(), "AC/online", "1\n");
    battery(
        t.path(),
        "BAT0",
        &[("status", "Discharging"), ("power_now", "15000000")],
    );
    assert!(reason(&BatteryMeter::open_at(t.path())).contains("online"));

    let t = tempfile::tempdir().unwrap();
    assert!(reason(&BatteryMeter::open_at(t.path())).contains("no battery"));
}

#[test]
fn battery_reading_zero_is_unavailable() {
    let t = tempfile::tempdir().unwrap();
    battery(
        t.path(),
        "BAT0",
        &[("status", "Discharging"), ("power_now", "0")],
    );
    let mut m = BatteryMeter::open_at(t.path());
    let a = energy::probe(&mut m, Duration::from_millis(5));
    assert!(a.reason().unwrap().contains("0 W"), "{a}");
}

#[test]
fn sampler_buffers_readings_and_integrates_power() {
    let t = tempfile::tempdir().unwrap();
    battery(
        t.path(),
        "BAT0",
        &[("status", "Discharging"), ("power_now", "10000000")],
    );
    let m: Box<dyn Meter> = Box::new(BatteryMeter::open_at(t.path()));
    let s = Sampler::start(vec![m], 50.0);
    std::thread::sleep(Duration::from_millis(250));
    let (meters, traces) = s.stop();
    assert_eq!(meters.len(), 1, "the meter comes back");
    assert!(
        traces[0].readings.len() >= 5,
        "{} readings",
        traces[0].readings.len()
    );
    let e = energy::total(&traces).unwrap();
    assert!((e.watts() - 10.0).abs() < 1e-6, "{} W", e.watts());
    assert!((e.joules - 10.0 * e.seconds).abs() < 1e-6);
}

#[test]
fn sampler_over_a_still_counter_measures_nothing() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1 << 40);
    let m: Box<dyn Meter> = Box::new(RaplMeter::open_at(t.path()));
    let s = Sampler::start(vec![m], 100.0);
    std::thread::sleep(Duration::from_millis(60));
    let (_, traces) = s.stop();
    let err = energy::total(&traces).unwrap_err();
    assert!(err.contains("did not move"), "{err}");
}

fn fake_roots(t: &Path) -> Roots {
    Roots {
        powercap: t.join("powercap"),
        perf_pmu: t.join("power"),
        power_supply: t.join("power_supply"),
        nvml_lib: "libnvidia-ml-absent.so.1".into(),
        nvml_gpu: None,
    }
}

#[test]
fn select_reports_every_meter_and_reads_none_here() {
    let t = tempfile::tempdir().unwrap();
    let m = energy::select(
        MeterChoice::Auto,
        &fake_roots(t.path()),
        Duration::from_millis(5),
    );
    assert!(m.active.is_empty());
    assert_eq!(m.label(), "none");
    let names: Vec<&str> = m.status.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["battery", "rapl", "perf", "nvml"]);
    assert!(m
        .status
        .iter()
        .all(|s| s.availability.starts_with("unavailable: ")));
    let why = m.why_none();
    assert!(
        why.contains("rapl: unavailable") && why.contains("nvml: unavailable"),
        "{why}"
    );
    let none = energy::select(MeterChoice::None, &fake_roots(t.path()), Duration::ZERO);
    assert!(none.active.is_empty() && none.why_none().contains("--meter none"));
}

/// A fake RAPL package counter that gains 1 mJ every `every` on its own thread, until
/// dropped.
struct Ticker {
    stop: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Ticker {
    /// Tick the package counter of the powercap tree at `powercap` ([`rapl_tree`]).
    fn start(powercap: &Path, every: Duration) -> Ticker {
        let stop = Arc::new(AtomicBool::new(false));
        let (st, p) = (stop.clone(), powercap.join("intel-rapl:0/energy_uj"));
        let handle = std::thread::spawn(move || {
            let mut uj = 1_000_000u64;
            while !st.load(Ordering::SeqCst) {
                uj += 1000;
                // Renamed into place: a reader never sees a half-written file.
                let tmp = p.with_extension("tmp");
                let _ = std::fs::write(&tmp, format!("{uj}\n"));
                let _ = std::fs::rename(&tmp, &p);
                std::thread::sleep(every);
            }
        });
        Ticker {
            stop,
            handle: Some(handle),
        }
    }
}

impl Drop for Ticker {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[test]
fn select_auto_prefers_the_battery_then_rapl() {
    let t = tempfile::tempdir().unwrap();
    let roots = fake_roots(t.path());
    rapl_tree(&roots.powercap, 1 << 40);
    // A RAPL counter that moves while the meter is probed.
    let ticker = Ticker::start(&roots.powercap, Duration::from_millis(2));
    let m = energy::select(MeterChoice::Auto, &roots, Duration::from_millis(100));
    assert_eq!(m.label(), "rapl", "{:?}", m.status);
    battery(
        &roots.power_supply,
        "BAT0",
        &[("status", "Discharging"), ("power_now", "9000000")],
    );
    let m = energy::select(MeterChoice::Auto, &roots, Duration::from_millis(100));
    assert_eq!(m.label(), "battery", "{:?}", m.status);
    let rapl = m.status.iter().find(|s| s.name == "rapl").unwrap();
    assert!(
        !rapl.used && rapl.availability.starts_with("available, not read"),
        "{rapl:?}"
    );
    let m = energy::select(MeterChoice::Rapl, &roots, Duration::from_millis(100));
    assert_eq!(m.label(), "rapl");
    drop(ticker);
}

#[test]
fn probe_measures_how_often_a_counter_updates() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(t.path(), 1 << 40);
    let _tick = Ticker::start(t.path(), Duration::from_millis(100));
    let mut m = RaplMeter::open_at(t.path());
    assert_eq!(m.domain(), Domain::CpuPackage);
    let a = energy::probe(&mut m, Duration::from_millis(450));
    assert!(a.is_available(), "{a}");
    let p = m
        .update_period()
        .expect("the counter moved: its period is known");
    assert!(
        p >= Duration::from_millis(90) && p <= Duration::from_millis(200),
        "a counter ticking every 100 ms measured at {p:?}"
    );
    // A steady power reading: available, its update period unknown (never guessed).
    let b = tempfile::tempdir().unwrap();
    battery(
        b.path(),
        "BAT0",
        &[("status", "Discharging"), ("power_now", "9000000")],
    );
    let mut m = BatteryMeter::open_at(b.path());
    assert!(energy::probe(&mut m, Duration::from_millis(20)).is_available());
    assert_eq!((m.domain(), m.update_period()), (Domain::Machine, None));
}

/// Fake meter roots under `t`: the powercap tree at `t/powercap` (made by the caller),
/// NVML from `nvml` (absent when `None`), no perf PMU and no battery.
fn bench_roots(t: &Path, nvml: Option<&Path>) -> Roots {
    Roots {
        powercap: t.join("powercap"),
        perf_pmu: t.join("none"),
        power_supply: t.join("none"),
        nvml_lib: nvml.map_or("libnvidia-ml-absent.so.1".into(), |p| {
            p.to_string_lossy().into_owned()
        }),
        nvml_gpu: None,
    }
}

/// A bench of the Single Triangle at 16x16, no warm-up and no idle baseline, into `out`.
fn tiny(out: &Path, configs: &str) -> BenchArgs {
    BenchArgs {
        scenes: "triangle".into(),
        configs: configs
            .split(',')
            .map(|c| c.parse().unwrap())
            .collect::<Vec<ConfigPick>>(),
        sizes: vec!["16".parse().unwrap()],
        warmup: 0,
        idle: 0.0,
        no_figures: true,
        out: Some(out.to_path_buf()),
        ..BenchArgs::default()
    }
}

fn quiet(probe_ms: u64) -> RunOptions {
    let mut o = RunOptions::new("test");
    o.progress = false;
    o.probe = Duration::from_millis(probe_ms);
    o
}

/// `cpu-grid` and, where a GL context opens (`software`: only on a software renderer),
/// `gpu-grid` and `opengl`.
fn configs_here(software_only: bool) -> String {
    match wattcast::gpu::GpuSession::open() {
        Ok(g) if software_only && !g.info().software => {
            let _ = writeln!(
                std::io::stderr(),
                "{}: GPU cells left out: {} is a hardware GPU, which the fake NVML cannot match",
                this_test(),
                g.renderer()
            );
            "cpu-grid".into()
        }
        Ok(_) => "cpu-grid,gpu-grid,opengl".into(),
        Err(e) => {
            let why = format!("the GPU cells: {}", no_gpu(&e));
            skip(Need::Gpu, &this_test(), &why);
            "cpu-grid".into()
        }
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs())
}

/// The run's rows, every one run to its end.
fn ok_rows(out: &Path) -> Vec<Row> {
    let rows = Run::load(out).unwrap().rows;
    assert!(!rows.is_empty());
    for r in &rows {
        assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
    }
    rows
}

#[test]
fn bench_with_rapl_and_nvml_gives_every_cell_both_domains_and_their_sum() {
    let t = tempfile::tempdir().unwrap();
    let Some(lib) = fake_nvml(t.path(), "libfake-nvml.so", &[]) else {
        return;
    };
    rapl_tree(&t.path().join("powercap"), 1 << 40);
    let _tick = Ticker::start(&t.path().join("powercap"), Duration::from_millis(2));
    let mut opts = quiet(150);
    opts.roots = bench_roots(t.path(), Some(&lib));
    let out = t.path().join("run");
    let mut a = tiny(&out, &configs_here(false));
    a.duration = Some(0.05);
    a.no_figures = false;
    bench::run(&a, &opts).unwrap();
    for r in ok_rows(&out) {
        assert_eq!(r.meter, "rapl+nvml", "{}", r.id());
        assert_eq!(r.energy, Energy::Measured, "{}", r.id());
        assert_eq!(r.energy_domain, Some(Covers::Total), "{}", r.id());
        let (cpu, gpu) = (r.joules_cpu_package.unwrap(), r.joules_gpu_board.unwrap());
        assert!(cpu > 0.0 && gpu > 0.0, "{}: {cpu} J, {gpu} J", r.id());
        assert!(close(r.joules.unwrap(), cpu + gpu), "{}", r.id());
        assert!(r.joules_machine.is_none());
        let jpf = r.joules_per_frame.unwrap();
        assert!(
            close(jpf, r.watts.unwrap() * r.s_per_frame.unwrap()),
            "{}",
            r.id()
        );
    }
    // What the joules cover is on the figures' axes and in the report.
    let label = "J/frame (CPU package + GPU board, RAPL + NVML)";
    let svg = std::fs::read_to_string(out.join("figures/triangle_energy.svg")).unwrap();
    assert!(
        svg.contains(label),
        "the energy figure's axis lacks '{label}'"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "energy per frame (CPU package + GPU board, RAPL + NVML)",
        "cpu: total (CPU package + GPU board, RAPL + NVML)",
        "| rapl | yes | the CPU package |",
        "| nvml | yes | the GPU board |",
    ] {
        assert!(report.contains(needle), "report.md lacks '{needle}'");
    }
}

#[test]
fn bench_with_nvml_alone_gives_cpu_cells_no_joules() {
    let t = tempfile::tempdir().unwrap();
    let Some(lib) = fake_nvml(t.path(), "libfake-nvml.so", &[]) else {
        return;
    };
    let mut opts = quiet(20);
    opts.roots = bench_roots(t.path(), Some(&lib));
    let out = t.path().join("run");
    let mut a = tiny(&out, &configs_here(true));
    a.duration = Some(0.05);
    bench::run(&a, &opts).unwrap();
    for r in ok_rows(&out) {
        assert_eq!(r.meter, "nvml", "{}", r.id());
        // The board's energy is kept apart, never passed off as the CPU's: CPU cells, and
        // GPU cells on a software renderer (they run on the CPU), have no joules.
        assert!(r.joules_gpu_board.unwrap() > 0.0, "{}", r.id());
        assert_eq!(
            r.energy,
            Energy::NotMeasured("only the GPU board is metered".into()),
            "{} ({:?})",
            r.id(),
            r.unit
        );
        assert!(r.joules.is_none() && r.joules_per_frame.is_none() && r.watts.is_none());
        assert_eq!(r.energy_domain, None);
        assert!(matches!(r.unit, Unit::Cpu | Unit::Gpu | Unit::Raster));
    }
}

/// A run of the Single Triangle's CPU grid in `out` on a RAPL counter ticking every 100 ms
/// (`args` sets how long a cell runs): its row and the counter's measured period in seconds.
fn on_a_slow_counter(t: &Path, out: &Path, args: impl Fn(&mut BenchArgs)) -> (Row, f64) {
    let mut opts = quiet(350);
    opts.roots = bench_roots(t, None);
    let mut a = tiny(out, "cpu-grid");
    args(&mut a);
    bench::run(&a, &opts).unwrap();
    let run = Run::load(out).unwrap();
    let rapl = run
        .machine
        .meters
        .iter()
        .find(|m| m.name == "rapl")
        .unwrap();
    let period = rapl.update_ms.expect("the probe measured the period") * 1e-3;
    assert!((0.09..0.2).contains(&period), "{period} s");
    (ok_rows(out).remove(0), period)
}

#[test]
fn a_three_frame_cell_on_a_100_ms_counter_is_extended_or_marked() {
    let t = tempfile::tempdir().unwrap();
    rapl_tree(&t.path().join("powercap"), 1 << 40);
    let _tick = Ticker::start(&t.path().join("powercap"), Duration::from_millis(100));
    // --frames 3: a few milliseconds, under one update: no joules, and why.
    let (r, _) = on_a_slow_counter(t.path(), &t.path().join("frames"), |a| a.frames = Some(3));
    assert_eq!(r.frames, 3);
    let Energy::Unavailable(why) = &r.energy else {
        panic!("{}", r.energy)
    };
    for part in [
        "3 frame(s)",
        "updates every",
        "10 updates need",
        "--duration",
    ] {
        assert!(why.contains(part), "'{part}' not in: {why}");
    }
    assert!(
        r.joules.is_none() && r.joules_cpu_package.is_none(),
        "never 0 J"
    );
    // --duration: the cell runs on until the counter has updated ten times.
    let (r, period) = on_a_slow_counter(t.path(), &t.path().join("duration"), |a| {
        a.duration = Some(0.01)
    });
    let s = r.seconds.unwrap();
    assert!(
        s >= 10.0 * period,
        "{s} s for a counter updating every {period} s"
    );
    assert_eq!(r.energy, Energy::Measured, "{}", r.energy);
    assert_eq!(r.energy_domain, Some(Covers::CpuPackage));
    assert!(r.joules_cpu_package.unwrap() > 0.0);
}

#[test]
fn meter_names_parse_and_bad_ones_are_input_errors() {
    assert_eq!(MeterChoice::parse("nvml").unwrap(), MeterChoice::Nvml);
    let e = MeterChoice::parse("joulemeter").unwrap_err();
    assert_eq!(e.exit_code(), 2);
    assert!(e.to_string().contains("joulemeter"));
}
