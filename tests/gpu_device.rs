//! Devices chosen and named: `info --devices` lists every EGL device with its renderer and
//! whether it is software; `--gpu-device` picks one by number or name (a bad one is an input
//! error naming the devices there are); `--require-hardware` and
//! `WATTCAST_REQUIRE_HARDWARE=1` refuse a software renderer with one line naming it.

mod common;

use common::{wattcast, with_gpu};

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The device number a line of `info --devices` starts with ("#3 ...: ").
fn device_number(line: &str) -> Option<usize> {
    line.strip_prefix('#')?.split(' ').next()?.parse().ok()
}

/// `info --devices` lists every device, in EGL's order, on at least one line each (one per
/// API tried; how many is the driver's business): the lines' device numbers run 0, 1, ...
/// with none left out. The session's device `used` is among them, each of its lines saying
/// whether it is software as the session found, one of them naming its renderer.
fn check_listing(list: &str, used: &str, software: bool, renderer: &str) {
    let numbers: Vec<usize> = list
        .lines()
        .map(|l| device_number(l).unwrap_or_else(|| panic!("a line names no device: {l}")))
        .collect();
    let mut devices = numbers.clone();
    devices.dedup();
    assert!(!devices.is_empty(), "{list}");
    assert_eq!(devices, (0..devices.len()).collect::<Vec<_>>(), "{list}");
    let mine: Vec<&str> = list
        .lines()
        .filter(|l| l.starts_with(&format!("{used}: ")))
        .collect();
    assert!(!mine.is_empty(), "{used} is not listed: {list}");
    let kind = if software { "software" } else { "hardware" };
    assert!(
        mine.iter()
            .all(|l| l.starts_with(&format!("{used}: {kind}; "))),
        "{list}"
    );
    assert!(mine.iter().any(|l| l.contains(renderer)), "{list}");
}

#[test]
fn devices_are_listed_picked_and_software_refused_when_asked() {
    with_gpu(|gpu| {
        let software = gpu.info().software;
        let renderer = gpu.info().renderer.clone();
        let out = wattcast(&["info", "--devices"]);
        assert!(out.status.success(), "{}", text(&out.stderr));
        let list = text(&out.stdout);
        check_listing(&list, &gpu.info().egl_device, software, &renderer);

        let picked = wattcast(&["info", "--gpu-device", "0"]);
        assert!(picked.status.success(), "{}", text(&picked.stderr));
        let first = list
            .lines()
            .next()
            .unwrap()
            .split(':')
            .next()
            .unwrap()
            .to_string();
        assert!(text(&picked.stdout).contains(&format!("EGL device:        {first}")));
        for bad in ["99", "no-such-gpu"] {
            let out = wattcast(&["info", "--gpu-device", bad]);
            assert_eq!(out.status.code(), Some(2), "{bad}");
            let e = text(&out.stderr);
            assert_eq!(e.lines().count(), 1, "{e}");
            assert!(e.contains(bad) && e.contains("#0"), "{e}");
        }

        let strict = [
            "render", "--unit", "gpu", "--scene", "triangle", "--size", "8",
        ];
        let by_flag = wattcast(&[&strict[..], &["--require-hardware"]].concat());
        let by_env = std::process::Command::new(common::bin())
            .args(strict)
            .env("WATTCAST_REQUIRE_HARDWARE", "1")
            .output()
            .unwrap();
        for out in [by_flag, by_env] {
            if software {
                assert_eq!(out.status.code(), Some(1));
                let e = text(&out.stderr);
                assert_eq!(e.lines().count(), 1, "{e}");
                assert!(e.contains(&renderer) && e.contains("software"), "{e}");
            } else {
                assert!(out.status.success(), "{}", text(&out.stderr));
            }
        }
    });
}

/// The mediump probe measures what a renderer's mediump arithmetic keeps: the 23 bits of
/// float32 in desktop GL (whose GLSL ignores precision qualifiers), and in OpenGL ES at
/// least the 10 bits the ES specification requires and at most float32's; `info` prints
/// the measurement beside what `glGetShaderPrecisionFormat` reports.
#[test]
fn mediump_probe_measures_the_renderers_arithmetic() {
    for (name, sel) in common::profiles()
        .into_iter()
        .filter(|(n, _)| !n.contains("perturbed"))
    {
        common::with_gpu_as(&sel, |gpu| {
            let bits = gpu.mediump_bits().unwrap();
            match gpu.info().es {
                false => assert_eq!(bits, 23, "{name}"),
                true => assert!((10..=23).contains(&bits), "{name}: {bits}"),
            }
            let applies = gpu.mediump_applies();
            assert_eq!(
                applies.is_ok(),
                gpu.info().es && bits < 23,
                "{name}: {applies:?}"
            );
        });
    }
    let es = text(&wattcast(&["info", "--gl", "es"]).stdout);
    assert!(
        es.contains("mediump measured:  ") && es.contains("(as reported)"),
        "{es}"
    );
}

/// `--gl core|es|auto` on the commands that open a GL context: `info --gl es` names an
/// OpenGL ES context, `info --devices` lists each API it tried, `--require-hardware` refuses
/// a software ES renderer too, and a bad `WATTCAST_GL` is one line naming it (exit 2).
#[test]
fn gl_api_is_chosen_listed_and_checked() {
    with_gpu(|gpu| {
        let software = gpu.info().software;
        let es = wattcast(&["info", "--gl", "es"]);
        assert!(es.status.success(), "{}", text(&es.stderr));
        let info = text(&es.stdout);
        assert!(info.contains("GL version:        OpenGL ES 3"), "{info}");
        assert!(info.contains("shader float64:    no"), "{info}");
        assert!(info.contains("GL profile:        OpenGL ES"), "{info}");
        // The profile as the context reports it (GL_CONTEXT_PROFILE_MASK), whatever its
        // GL_VERSION says ("4.5 (Core Profile) Mesa ...", "4.6.0 NVIDIA ...").
        let core = wattcast(&["info", "--gl", "core"]);
        assert!(
            text(&core.stdout).contains("GL profile:        core\n"),
            "{}",
            text(&core.stdout)
        );
        let list = text(&wattcast(&["info", "--devices", "--gl", "auto"]).stdout);
        assert!(
            list.contains("--gl core: ") && list.contains("--gl es: "),
            "{list}"
        );
        let only = text(&wattcast(&["info", "--devices", "--gl", "es"]).stdout);
        assert!(
            !only.contains("--gl core") && only.contains("OpenGL ES"),
            "{only}"
        );
        let strict = wattcast(&[
            "render",
            "--unit",
            "gpu",
            "--gl",
            "es",
            "--scene",
            "triangle",
            "--size",
            "8",
            "--require-hardware",
        ]);
        assert_eq!(
            strict.status.success(),
            !software,
            "{}",
            text(&strict.stderr)
        );
        let bad = std::process::Command::new(common::bin())
            .args(["info"])
            .env("WATTCAST_GL", "vulkan")
            .output()
            .unwrap();
        assert_eq!(bad.status.code(), Some(2));
        let e = text(&bad.stderr);
        assert!(
            e.lines().count() == 1 && e.contains("WATTCAST_GL=vulkan"),
            "{e}"
        );
    });
}
