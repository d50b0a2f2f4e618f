//! `wattcast coverage`: the sweep of frame cost against screen coverage. These tests check
//! what the rows say (rays cast, rectangles, frame sizes), not how fast anything ran: speed
//! is measured by the command itself. GPU rows are skipped by the rule of `common::skip`
//! when no EGL device can be opened (a failure under CI or `WATTCAST_REQUIRE_GPU=1`).

mod common;

use common::{skip, wattcast, Need};
use wattcast::accel::{Kind, Method};
use wattcast::study::config::{Size, Unit};
use wattcast::study::coverage::{run, CoverageArgs, Hold, Mode, Row};

fn args(csv: &std::path::Path, units: &[Unit], hold: Hold) -> CoverageArgs {
    CoverageArgs {
        scenes: "triangle,toys".into(),
        units: units.to_vec(),
        structure: Kind::Bvh,
        build: Method::Faithful,
        size: Size::square(32),
        widen: vec![1.0, 1.5, 2.0],
        modes: vec![Mode::Skip, Mode::NoSkip, Mode::Faithful],
        hold,
        frames: 1,
        rounds: 2,
        threads: Some(2),
        tolerance: 0.1,
        csv: csv.to_path_buf(),
        device: Default::default(),
        pipeline: Default::default(),
    }
}

fn check_rows(rows: &[Row], unit: Unit, hold_rays: bool) {
    let these: Vec<&Row> = rows.iter().filter(|r| r.unit == unit).collect();
    // 2 scenes x 3 modes x 3 factors.
    assert_eq!(these.len(), 18, "{unit:?}: {these:?}");
    for r in &these {
        let px = r.width as u64 * r.height as u64;
        assert!(r.ms > 0.0 && r.ms.is_finite(), "{r:?}");
        assert!(r.rect_px > 0 && r.rect_px <= px, "{r:?}");
        assert!(
            (r.coverage - r.rect_px as f64 / px as f64).abs() < 1e-12,
            "{r:?}"
        );
        match r.mode {
            // Skipping casts exactly the rectangle's rays; the others every pixel's.
            Mode::Skip => assert_eq!(r.rays, r.rect_px, "{r:?}"),
            _ => assert_eq!(r.rays, px, "{r:?}"),
        }
        if hold_rays {
            // The frame grows with the view: 32, 48, 64 pixels.
            assert_eq!(r.width, (32.0 * r.widen) as u32, "{r:?}");
        } else {
            assert_eq!((r.width, r.height), (32, 32), "{r:?}");
        }
        assert!(
            (r.vs_proportional - r.rel_cost / r.rel_rect).abs() < 1e-12,
            "{r:?}"
        );
        if unit == Unit::Gpu {
            assert!(!r.renderer.is_empty(), "a GPU row names its renderer");
        }
    }
    for scene in ["triangle", "toys"] {
        let skip: Vec<&&Row> = these
            .iter()
            .filter(|r| r.scene == scene && r.mode == Mode::Skip)
            .collect();
        assert_eq!(skip.len(), 3);
        // Coverage falls as the view widens.
        assert!(skip[0].coverage > skip[1].coverage && skip[1].coverage > skip[2].coverage);
        assert_eq!(skip[0].rel_cost, 1.0);
        if hold_rays {
            // The same rays reach the scene: the rectangle keeps its pixel count up to
            // the two-pixel rounding margin of RayGen::screen_rect.
            for r in &skip {
                let ratio = r.rect_px as f64 / skip[0].rect_px as f64;
                assert!((0.7..1.4).contains(&ratio), "{scene}: {r:?}");
            }
        } else {
            assert!(skip[2].rect_px < skip[0].rect_px / 2, "{scene}: {skip:?}");
        }
    }
}

#[test]
fn cpu_rows_hold_rays_and_hold_size() {
    let dir = tempfile::tempdir().unwrap();
    for hold in [Hold::Rays, Hold::Size] {
        let csv = dir.path().join(format!("{hold:?}.csv"));
        let rows = run(&args(&csv, &[Unit::Cpu], hold)).unwrap();
        check_rows(&rows, Unit::Cpu, hold == Hold::Rays);
        let text = std::fs::read_to_string(&csv).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert!(lines[0].starts_with("scene,unit,mode,widen,width,height"));
        assert_eq!(lines.len(), 1 + rows.len(), "one CSV line per row");
        assert!(lines[1..].iter().all(|l| l.contains(",cpu,")));
    }
}

#[test]
fn gpu_rows_name_their_renderer() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("gpu.csv");
    let rows = run(&args(&csv, &[Unit::Gpu], Hold::Rays)).unwrap();
    if rows.is_empty() {
        return skip(
            Need::Gpu,
            "gpu_rows_name_their_renderer",
            "coverage wrote no GPU rows: no GL context",
        );
    }
    check_rows(&rows, Unit::Gpu, true);
}

#[test]
fn bad_options_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("c.csv");
    let csv = csv.to_str().unwrap();
    for (bad, want) in [
        (vec!["--widen", "1,-2"], "--widen"),
        (vec!["--widen", "1,1.5", "--size", "30x20"], "--hold size"),
        (vec!["--hold", "pixels"], "--hold"),
        (vec!["--modes", "skip,fast"], "--modes"),
        (vec!["--units", "tpu"], "--units"),
        (vec!["--structure", "octree"], "octree"),
        (vec!["--size", "0x5"], "'0x5' has a zero side"),
        (vec!["--units", "raster"], "--units"),
        (vec!["--frames", "0"], "--frames"),
        (vec!["--rounds", "0"], "--rounds"),
        (vec!["--widen", "1,1000"], "179 degrees"),
    ] {
        let mut a = vec!["coverage", "--scenes", "triangle", "--csv", csv];
        if !bad.contains(&"--units") {
            a.extend(["--units", "cpu"]);
        }
        a.extend(bad.iter());
        let out = wattcast(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{bad:?}: {err}");
        assert!(err.contains(want), "{bad:?}: {err}");
    }
}
