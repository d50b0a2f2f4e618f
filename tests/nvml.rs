//! The NVML meter's reading path against a stand-in library (`tests/data/fake_nvml.c`,
//! compiled here with the C compiler the Rust toolchain links with): it meters only the GPU
//! that renders, found by its PCI bus id or its name, says which it could not match, reads
//! the energy counter or else power, and never reports zero joules from a meter it cannot
//! read.

mod common;

use common::{skip, this_test, Need};
use std::path::{Path, PathBuf};
use wattcast::energy::nvml::{GpuMatch, NvmlMeter};
use wattcast::energy::{Meter, Sample};

/// Build the stand-in library into `dir`, or `None` (skipped, loudly) without a compiler.
fn fake_nvml(dir: &Path) -> Option<PathBuf> {
    let src = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/fake_nvml.c");
    let lib = dir.join("libfake-nvml.so");
    let out = std::process::Command::new("cc")
        .args(["-shared", "-fPIC", "-O1", "-o"])
        .arg(&lib)
        .arg(src)
        .output();
    match out {
        Ok(o) if o.status.success() => Some(lib),
        Ok(o) => panic!("cc failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => {
            skip(
                Need::Tool,
                &this_test(),
                &format!("no C compiler (cc): {e}"),
            );
            None
        }
    }
}

fn want(bus: Option<&str>, name: Option<&str>) -> GpuMatch {
    GpuMatch {
        pci_bus_id: bus.map(str::to_string),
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
    let Some(lib) = fake_nvml(dir.path()) else {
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
}

#[test]
fn nvml_power_readings_when_there_is_no_energy_counter() {
    let dir = tempfile::tempdir().unwrap();
    let Some(lib) = fake_nvml(dir.path()) else {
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
