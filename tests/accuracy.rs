//! The float64 reference and the error metrics, and the README's accuracy figures: every
//! CPU and GPU configuration against the float64 reference at 512 x 512 on the bunny and the
//! dragon (the slowest test here, about 25 s on the 2-core VM).

mod common;

use common::{skip, Need};
use std::io::Write;
use wattcast::accel::{Kind, Method};
use wattcast::base::camera::Camera;
use wattcast::base::geom::MISS;
use wattcast::base::intersect::Intersect;
use wattcast::base::reference::{self, Ray64, RefBvh};
use wattcast::study::accuracy::{self, judge, AccuracyArgs, Filters, Metrics, Outcome};
use wattcast::study::config::{Config, Size, Unit};

/// The arguments of `wattcast accuracy --scene SCENE --size N` with `only`'s filters.
fn args(scene: &str, n: u32, only: Filters) -> AccuracyArgs {
    AccuracyArgs {
        scene: scene.into(),
        size: Size::square(n),
        only,
        frame: 0,
        naive_limit: 4e9,
        threads: None,
        device: Default::default(),
        pipeline: Default::default(),
    }
}

#[test]
fn reference_bvh_matches_exhaustive() {
    for (seed, n, size) in [(1u64, 50usize, 0.5f32), (2, 800, 0.1), (3, 3000, 0.05)] {
        let mesh = wattcast::scene::soup::soup(seed, n, size);
        let bvh = RefBvh::build(mesh.tris.clone(), &mesh.active);
        for ray in wattcast::scene::soup::rays(seed + 100, 1500) {
            let r = Ray64::from_ray(&ray);
            assert_eq!(
                bvh.closest(&r),
                reference::exhaustive(&mesh.tris, &mesh.active, &r),
                "seed {seed}"
            );
        }
        let cam = Camera::default_for(&mesh.bounds).raygen(24, 16).unwrap();
        let a = reference::render(mesh.tris.clone(), &mesh.active, &cam);
        let b = reference::render_exhaustive(&mesh.tris, &mesh.active, &cam);
        assert_eq!(a.prim, b.prim);
        assert_eq!(a.t, b.t);
    }
}

#[test]
fn metrics_count_a_known_wrong_pixel() {
    let mesh = wattcast::scene::soup::soup(5, 300, 0.3);
    let cam = Camera::default_for(&mesh.bounds).raygen(32, 32).unwrap();
    let want = reference::render(mesh.tris.clone(), &mesh.active, &cam);
    let mut frame = wattcast::base::output::Frame {
        width: 32,
        height: 32,
        prim: want.prim.clone(),
        depth: want.t.iter().map(|&t| t as f32).collect(),
        cost: vec![0; 1024],
        rgba: vec![0; 4096],
    };
    let m = accuracy::compare(&mesh, &cam, &want, &frame).unwrap();
    assert_eq!((m.wrong_hit_miss, m.wrong_prim, m.ties), (0, 0, 0));
    assert!(m.max_rel < 1e-6);
    // One hit made a miss, one miss made a hit, one hit moved to another primitive far away.
    let hits: Vec<usize> = (0..1024).filter(|&k| want.prim[k] != MISS).collect();
    let miss = (0..1024).find(|&k| want.prim[k] == MISS).unwrap();
    assert!(hits.len() > 3);
    frame.prim[hits[0]] = MISS;
    frame.depth[hits[0]] = f32::INFINITY;
    frame.prim[miss] = 0;
    frame.depth[miss] = 1.0;
    let k = hits[1];
    frame.prim[k] = (want.prim[k] + 1) % mesh.tris.len() as u32;
    frame.depth[k] = want.t[k] as f32 * 1.5;
    let m = accuracy::compare(&mesh, &cam, &want, &frame).unwrap();
    assert_eq!(m.wrong_hit_miss, 2);
    assert_eq!(m.wrong_prim, 1);
    assert!((m.max_rel - 0.5).abs() < 1e-6, "{}", m.max_rel);
    // The same primitive change at the same distance is a tie.
    frame.depth[k] = want.t[k] as f32;
    let m = accuracy::compare(&mesh, &cam, &want, &frame).unwrap();
    assert_eq!((m.wrong_prim, m.ties), (0, 1));
}

#[test]
fn judge_and_metrics_basics() {
    let mesh = wattcast::scene::soup::soup(6, 10, 0.3);
    let r = Ray64::from_ray(&wattcast::scene::soup::rays(1, 1)[0]);
    assert_eq!(judge(&mesh, &r, None, None).0, Outcome::Agree);
    assert_eq!(
        judge(&mesh, &r, None, Some((0, 1.0))).0,
        Outcome::WrongHitMiss
    );
    let mut m = Metrics::default();
    m.add(Outcome::Agree, Some(1e-7));
    m.add(Outcome::WrongPrim, Some(0.1));
    assert_eq!(m.wrong(), 1);
    assert!((m.mean_rel() - 0.05000005).abs() < 1e-9);
}

/// The largest relative distance error against the float64 reference over every
/// configuration, as (Möller–Trumbore, watertight): the README's figures (`wattcast
/// accuracy` at 512 x 512, the larger of the bunny's and the dragon's) ...
const README_512: (f64, f64) = (6.8e-6, 1.24e-6);
/// ... and the bunny's at 64 x 64, both as measured on the 2-core VM.
const BUNNY_64: (f64, f64) = (6.91e-7, 2.65e-7);
/// How much more the tests allow: another machine's float rounding or GL driver, and the
/// figures' rounding to three digits.
const SLACK: f64 = 1.05;

/// Every row: no wrong primitive beyond the float error bound, no hit/miss error, every ray
/// finished, and the relative distance error within `max_rel` (by test) and [`SLACK`].
fn check_rows(what: &str, rows: &[accuracy::Row], max_rel: (f64, f64)) {
    for r in rows {
        let (v, m) = (&r.variant, &r.metrics);
        assert_eq!(
            (m.wrong_prim, m.wrong_hit_miss),
            (0, 0),
            "{what} {v:?}: {m:?}"
        );
        assert_eq!(m.unfinished, 0, "{what} {v:?}: {m:?}");
        let bound = SLACK
            * match v.intersect {
                Intersect::Mt => max_rel.0,
                Intersect::Watertight => max_rel.1,
            };
        assert!(
            m.max_rel <= bound,
            "{what} {v:?}: relative distance error {:.3e} over {bound:.3e}",
            m.max_rel
        );
    }
}

#[test]
fn bunny_faithful_cpu_has_no_wrong_primitives() {
    let args = AccuracyArgs {
        // The naive caster (69k triangles x 4096 pixels) alone would take seconds: skipped.
        naive_limit: 1e8,
        ..args("bunny", 64, Filters::cpu())
    };
    let (rows, notes) = accuracy::run(&args).expect("the bunny's CPU accuracy table");
    writeln!(std::io::stderr(), "{notes}{}", accuracy::table(&rows)).unwrap();
    // Every CPU structure x build x test but the (skipped) naive caster.
    assert_eq!(rows.len(), 10, "{notes}");
    for intersect in Intersect::ALL {
        for (kind, method) in [
            (Kind::Grid, Method::Faithful),
            (Kind::Kd, Method::Faithful),
            (Kind::Kd, Method::Sah),
            (Kind::Bvh, Method::Faithful),
            (Kind::Bvh, Method::Sah),
        ] {
            let v = accuracy::Variant {
                config: Config::Cpu(kind),
                method,
                intersect,
            };
            assert!(rows.iter().any(|r| r.variant == v), "{v:?}");
        }
    }
    assert!(notes.contains("cpu naive watertight: skipped"));
    check_rows("bunny 64x64", &rows, BUNNY_64);
}

/// The README's figures: every configuration but the naive caster (skipped by the default
/// `--naive-limit` at this size), CPU and GPU, at 512 x 512 on the bunny and the dragon.
/// Slow: about 25 s on the 2-core VM (GPU rows on llvmpipe); it runs in the whole suite.
#[test]
fn readme_accuracy_figures_at_512_on_bunny_and_dragon() {
    let mut no_gpu = None;
    for scene in ["bunny", "dragon"] {
        let (rows, notes) = accuracy::run(&args(scene, 512, Filters::default()))
            .unwrap_or_else(|e| panic!("{scene}: {e}"));
        writeln!(
            std::io::stderr(),
            "{scene} 512x512\n{notes}{}",
            accuracy::table(&rows)
        )
        .unwrap();
        assert!(notes.contains("cpu naive mt: skipped"), "{notes}");
        let gpu = rows
            .iter()
            .filter(|r| r.variant.config.unit() == Unit::Gpu)
            .count();
        match notes.lines().find(|l| l.starts_with("gpu: UNAVAILABLE")) {
            Some(why) => no_gpu = Some(format!("the GPU rows: {why}")),
            None => assert_eq!(gpu, 10, "{notes}"),
        }
        assert_eq!(rows.len() - gpu, 10, "{notes}");
        check_rows(&format!("{scene} 512x512"), &rows, README_512);
    }
    if let Some(why) = no_gpu {
        skip(
            Need::Gpu,
            "readme_accuracy_figures_at_512_on_bunny_and_dragon",
            &why,
        );
    }
}

#[test]
fn every_cpu_structure_runs_watertight_on_a_soup() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("soup.obj");
    let mesh = wattcast::scene::soup::soup(9, 400, 0.2);
    let mut obj = String::new();
    for t in mesh.tris.iter() {
        for v in &t.v {
            obj.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
        }
    }
    for k in 0..mesh.tris.len() {
        obj.push_str(&format!("f {} {} {}\n", 3 * k + 1, 3 * k + 2, 3 * k + 3));
    }
    std::fs::write(&path, obj).unwrap();
    let only = Filters {
        intersect: Some(Intersect::Watertight),
        ..Filters::cpu()
    };
    let args = args(&path.to_string_lossy(), 48, only);
    let (rows, notes) = accuracy::run(&args).unwrap();
    writeln!(std::io::stderr(), "{notes}{}", accuracy::table(&rows)).unwrap();
    // naive, grid, kd, kd-sah, bvh, bvh-sah: all watertight, all agreeing with the reference.
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert_eq!(r.variant.intersect, Intersect::Watertight);
        assert_eq!(r.metrics.wrong(), 0, "{:?}", r.variant);
        assert!(r.metrics.rays == 48 * 48);
    }
}

/// `WATTCAST_ACC="scene size unit"` (e.g. "dragon 256x256 all"): print the full table
/// (or run `wattcast accuracy`; here with `--ignored --nocapture`).
#[test]
#[ignore]
fn accuracy_table_from_env() {
    let spec = std::env::var("WATTCAST_ACC").unwrap_or_else(|_| "bunny 128x128 all".into());
    let mut it = spec.split_whitespace();
    let scene = it.next().unwrap_or("bunny");
    let size = it.next().unwrap_or("128x128").parse().unwrap();
    let unit = match it.next() {
        Some("cpu") => Some(Unit::Cpu),
        Some("gpu") => Some(Unit::Gpu),
        _ => None,
    };
    let args = AccuracyArgs {
        size,
        ..args(
            scene,
            128,
            Filters {
                unit,
                ..Default::default()
            },
        )
    };
    accuracy::accuracy(&args).unwrap();
}
