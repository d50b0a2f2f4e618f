//! The bit-exactness probe (`glsl/probe_exact.frag`, `wattcast::gpu::probe`) on a real
//! OpenGL context, in every profile of `common::profiles`:
//!
//! - it runs when a session opens and checks float32 division, reciprocal, sqrt and
//!   normalize, and float64 division and sqrt where the context has float64;
//! - perturbed division (`WATTCAST_GPU_PERTURB=1`) puts every case of the three perturbed
//!   operations off and leaves sqrt and float64 as they were, so the session is not
//!   bit-exact;
//! - on Mesa's software renderers (llvmpipe, softpipe: IEEE arithmetic on the CPU) the
//!   unperturbed probe says exact;
//! - `wattcast info` prints the answer: exact on those renderers, not exact with
//!   `WATTCAST_GPU_PERTURB=1`, naming what is off.
//!
//! With no EGL device every test skips by the rule of `common::skip`.

mod common;

use std::collections::HashMap;
use wattcast::gpu::context::{selection, software_renderer, GlInfo, Selection};
use wattcast::gpu::probe::{Check, Exactness, Op, CASES};

/// A software renderer whose float arithmetic is the CPU's IEEE arithmetic (Mesa's
/// llvmpipe and softpipe), where the probe must find every case exact. The only renderer
/// names any test asserts on.
fn ieee_software(info: &GlInfo) -> bool {
    let r = info.renderer.to_ascii_lowercase();
    software_renderer(&r) && (r.contains("llvmpipe") || r.contains("softpipe"))
}

/// The probe's checks of a session, which must have run.
fn checks(name: &str, info: &GlInfo) -> Vec<Check> {
    match &info.exactness {
        Exactness::Measured { checks, float64 } => {
            assert_eq!(*float64, info.fp64, "{name}");
            checks.clone()
        }
        other => panic!("{name}: the probe did not run: {other}"),
    }
}

#[test]
fn the_probe_measures_and_catches_perturbed_division() {
    let mut found: HashMap<&str, Vec<Check>> = HashMap::new();
    for (name, sel) in common::profiles() {
        common::with_gpu_as(&sel, |gpu| {
            let info = gpu.info();
            eprintln!("{name}: {}", info.exactness);
            let c = checks(name, info);
            let ops: Vec<Op> = c.iter().map(|c| c.op).collect();
            let want: Vec<Op> = Op::ALL
                .into_iter()
                .filter(|o| info.fp64 || !o.fp64())
                .collect();
            assert_eq!(ops, want, "{name}");
            assert!(c.iter().all(|c| c.cases == CASES), "{name}");
            assert!(
                c.iter().all(|c| (c.wrong > 0) == c.example.is_some()),
                "{name}"
            );
            if sel.perturb {
                assert!(!info.exactness.exact() && !info.bit_exact(), "{name}");
            } else if ieee_software(info) {
                assert!(info.exactness.exact(), "{name}: {}", info.exactness);
                assert_eq!(info.bit_exact(), info.fp64_rays(), "{name}");
            }
            found.insert(name, c);
        });
    }
    // Perturbation flips the last bit of every division, reciprocal and normalize: every
    // case is off; sqrt and float64 are untouched, so they are as the unperturbed session's.
    for api in ["core", "es"] {
        let perturbed = format!("{api} perturbed");
        let (Some(plain), Some(pert)) = (found.get(api), found.get(perturbed.as_str())) else {
            continue;
        };
        for (a, b) in plain.iter().zip(pert) {
            match a.op {
                Op::F32Div | Op::F32Rcp | Op::F32Normalize => {
                    assert_eq!(b.wrong, b.cases, "{perturbed}: {:?}", b.op)
                }
                _ => assert_eq!(a.wrong, b.wrong, "{perturbed}: {:?}", b.op),
            }
        }
    }
}

#[test]
fn info_prints_the_probes_answer() {
    // The selection `info` runs with below (WATTCAST_GL and the device from the
    // environment), unperturbed.
    let sel = Selection {
        perturb: false,
        ..selection().unwrap()
    };
    common::with_gpu_as(&sel, |gpu| {
        let info = gpu.info().clone();
        let run = |perturb: &str| {
            let out = std::process::Command::new(common::bin())
                .arg("info")
                .env("WATTCAST_GPU_PERTURB", perturb)
                .env("RUST_LOG", "error")
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            String::from_utf8_lossy(&out.stdout).into_owned()
        };
        let plain = run("0");
        let line = |text: &str| {
            text.lines()
                .find(|l| l.starts_with("bit-exact probe:   "))
                .map(str::to_string)
                .unwrap_or_else(|| panic!("no probe line: {text}"))
        };
        assert_eq!(
            line(&plain),
            format!(
                "bit-exact probe:   {} (glsl/probe_exact.frag)",
                info.exactness
            )
        );
        if ieee_software(&info) {
            let ops = match info.fp64 {
                true => "f32 div, rcp, sqrt, normalize; f64 div, sqrt",
                false => "f32 div, rcp, sqrt, normalize; no float64",
            };
            assert!(line(&plain).contains(&format!("exact ({ops})")), "{plain}");
            let bit = if info.fp64_rays() {
                "CPU bit for bit:   yes"
            } else {
                "CPU bit for bit:   no: float32 ray generation"
            };
            assert!(plain.contains(bit), "{plain}");
        }
        let perturbed = run("1");
        let l = line(&perturbed);
        for off in ["f32 div", "f32 rcp", "f32 normalize"] {
            assert!(
                l.contains(&format!("{off} off on {CASES} of {CASES} cases")),
                "{l}"
            );
            assert!(
                perturbed.contains(&format!("  first off:       {off}: ")),
                "{perturbed}"
            );
        }
        assert!(l.starts_with("bit-exact probe:   not exact: "), "{l}");
        assert!(
            perturbed.contains("CPU bit for bit:   no: the bit-exactness probe does not say exact"),
            "{perturbed}"
        );
    });
}
