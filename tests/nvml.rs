//! The NVML meter's reading path against a stand-in library (`tests/data/fake_nvml.c`,
//! compiled here with the C compiler the Rust toolchain links with): it meters only the GPU
//! that renders, found by its PCI bus id, its UUID or its name, says which it could not
//! match, reads the energy counter or else power, reports a board in MIG mode as shared,
//! and never reports zero joules from a meter it cannot read.

mod common;

use common::fake_nvml;
use std::path::{Path, PathBuf};
use std::time::Duration;
use wattcast::energy::nvml::{GpuMatch, NvmlMeter};
use wattcast::energy::{select, Domain, Meter, MeterChoice, Roots, Sample};

/// Build the stand-in library into `dir`.
fn fake(dir: &Path) -> Option<PathBuf> {
    fake_nvml(dir, "libfake-nvml.so", &[])
}

fn want(bus: Option<&str>, name: Option<&str>) -> GpuMatch {
    GpuMatch {
        pci_bus_id: bus.map(str::to_string),
        uuid: None,
        name: name.map(str::to_string),
    }
}

/// Joules between two samples of `m`.
fn joules(m: &mut NvmlMeter) -> f64 {
    match (m.sample().unwrap(), m.sample().unwrap()) {
        (Sample::Joules(a), Sample::Joules(b)) => b - a,
        other => panic!("not an energy counter: {other:?}"),
    }
}

#[test]
fn nvml_meters_only_the_gpu_that_renders() {
    let dir = tempfile::tempdir().unwrap();
    let Some(lib) = fake(dir.path()) else {
        return;
    };
    let lib = lib.to_str().unwrap();
    // Every GPU, summed: 1 J + 5 J per reading.
    let mut all = NvmlMeter::open(lib, None);
    assert!(
        all.availability().is_available(),
        "{:?}",
        all.availability()
    );
    assert_eq!(all.gpus().len(), 2);
    assert!((joules(&mut all) - 6.0).abs() < 1e-9);
    drop(all);
    // The renderer's bus id (sysfs writes a 4-digit domain) picks GPU B alone.
    let mut b = NvmlMeter::open(lib, Some(&want(Some("0000:02:00.0"), Some("llvmpipe"))));
    assert_eq!(b.gpus(), vec![("Fake GPU B".to_string(), true)]);
    assert!((joules(&mut b) - 5.0).abs() < 1e-9);
    assert!(
        b.describe().contains("the rendering GPU alone"),
        "{}",
        b.describe()
    );
    drop(b);
    // Without a bus id, the GL renderer's name.
    let a = NvmlMeter::open(lib, Some(&want(None, Some("Fake GPU A/PCIe/SSE2"))));
    assert_eq!(a.gpus(), vec![("Fake GPU A".to_string(), true)]);
    drop(a);
    // A renderer NVML does not list: unavailable, naming what it looked for and found.
    let none = NvmlMeter::open(lib, Some(&want(None, Some("llvmpipe (LLVM 15)"))));
    let why = format!("{:?}", none.availability());
    assert!(!none.availability().is_available());
    assert!(
        why.contains("llvmpipe") && why.contains("Fake GPU A at 00000000:01:00.0"),
        "{why}"
    );
    assert_eq!(NvmlMeter::open(lib, None).domain(), Domain::GpuBoard);
}

#[test]
fn nvml_matches_the_uuid_where_the_bus_id_is_not_visible() {
    let dir = tempfile::tempdir().unwrap();
    let Some(lib) = fake(dir.path()) else {
        return;
    };
    let lib = lib.to_str().unwrap();
    // No bus id: the UUID (GL's 16 bytes in hex, no prefix, upper case) before the name,
    // which here names the other GPU.
    let by_uuid = GpuMatch {
        uuid: Some("00000000-0000-0000-0000-00000000000B".into()),
        ..want(None, Some("Fake GPU A"))
    };
    let b = NvmlMeter::open(lib, Some(&by_uuid));
    assert_eq!(b.gpus(), vec![("Fake GPU B".to_string(), true)]);
    drop(b);
    // A UUID NVML does not list: unavailable, naming the UUIDs it lists.
    let other = GpuMatch {
        uuid: Some("GPU-ffffffff-0000-0000-0000-000000000000".into()),
        ..want(None, Some("Fake GPU A"))
    };
    let none = NvmlMeter::open(lib, Some(&other));
    let why = none.availability().to_string();
    assert!(
        why.contains("UUID GPU-ffffffff")
            && why.contains("GPU-00000000-0000-0000-0000-00000000000a"),
        "{why}"
    );
    drop(none);
    // The bus id, where both sides see it, decides.
    let by_bus = GpuMatch {
        uuid: Some("GPU-00000000-0000-0000-0000-00000000000b".into()),
        ..want(Some("0000:01:00.0"), None)
    };
    let a = NvmlMeter::open(lib, Some(&by_bus));
    assert_eq!(a.gpus(), vec![("Fake GPU A".to_string(), true)]);
}

#[test]
fn nvml_reports_a_board_in_mig_mode_as_shared() {
    let dir = tempfile::tempdir().unwrap();
    let Some(plain) = fake(dir.path()) else {
        return;
    };
    let Some(mig) = fake_nvml(dir.path(), "libfake-nvml-mig.so", &["-DFAKE_NVML_MIG"]) else {
        return;
    };
    let plain = NvmlMeter::open(plain.to_str().unwrap(), None);
    assert!(plain.shared().is_none() && plain.mig_gpus().is_empty());
    drop(plain);
    let mut m = NvmlMeter::open(mig.to_str().unwrap(), None);
    assert!(m.availability().is_available(), "{}", m.availability());
    assert_eq!(m.mig_gpus(), ["Fake GPU B"]);
    let shared = m.shared().expect("MIG is reported");
    assert!(
        shared.contains("MIG") && shared.contains("Fake GPU B"),
        "{shared}"
    );
    assert!(m.describe().contains("MIG enabled"), "{}", m.describe());
    assert!(m.caveats().iter().any(|c| c.contains("MIG")));
    // Still read: the board's energy, labelled shared.
    assert!((joules(&mut m) - 6.0).abs() < 1e-9);
    drop(m);
    // GPU A alone (no MIG): not shared.
    let a = NvmlMeter::open(
        mig.to_str().unwrap(),
        Some(&want(Some("0000:01:00.0"), None)),
    );
    assert!(a.shared().is_none());
    drop(a);
    // The run's meters: labelled shared, and machine.json says why.
    let roots = Roots {
        nvml_lib: mig.to_str().unwrap().into(),
        ..Roots::default()
    };
    let m = select(MeterChoice::Nvml, &roots, Duration::from_millis(20));
    assert_eq!(m.label(), "nvml (shared: MIG)");
    let st = &m.status[0];
    assert!(
        st.used && st.shared.as_deref().is_some_and(|s| s.contains("MIG")),
        "{st:?}"
    );
    assert_eq!(st.domain, Some(Domain::GpuBoard));
    assert!(st.update_ms.is_some_and(|t| t > 0.0 && t < 20.0), "{st:?}");
}

#[test]
fn nvml_power_readings_when_there_is_no_energy_counter() {
    let dir = tempfile::tempdir().unwrap();
    let Some(lib) = fake(dir.path()) else {
        return;
    };
    // A child process: the stand-in reads FAKE_NVML_POWER, and the environment is shared.
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "power_child", "--nocapture", "--ignored"])
        .env("FAKE_NVML_POWER", "1")
        .env("FAKE_NVML_LIB", lib)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("1 passed"), "{text}");
}

/// Run by [`nvml_power_readings_when_there_is_no_energy_counter`] in a child process.
#[test]
#[ignore = "run by nvml_power_readings_when_there_is_no_energy_counter"]
fn power_child() {
    let lib = std::env::var("FAKE_NVML_LIB").unwrap();
    let mut b = NvmlMeter::open(&lib, Some(&want(Some("00000000:02:00.0"), None)));
    assert_eq!(b.gpus(), vec![("Fake GPU B".to_string(), false)]);
    // No counter: power, integrated by the sampler; never a zero energy reading.
    assert_eq!(b.sample().unwrap(), Sample::Watts(70.0));
}
