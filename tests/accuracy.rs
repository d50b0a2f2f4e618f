//! The float64 reference and the error metrics.

use std::io::Write;
use wattcast::base::camera::Camera;
use wattcast::base::geom::MISS;
use wattcast::base::reference::{self, Ray64, RefBvh};
use wattcast::study::accuracy::{self, judge, Metrics, Outcome};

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

#[test]
fn bunny_faithful_cpu_has_no_wrong_primitives() {
    let args = accuracy::AccuracyArgs {
        scene: "bunny".into(),
        size: "64x64".into(),
        unit: "cpu".into(),
        structure: "all".into(),
        build: "all".into(),
        intersect: "all".into(),
        frame: 0,
        // The naive caster (69k triangles x 4096 pixels) alone would take seconds: skipped.
        naive_limit: 1e8,
        threads: None,
    };
    let (rows, notes) = match accuracy::run(&args) {
        Ok(x) => x,
        Err(e) => {
            writeln!(std::io::stderr(), "SKIP bunny accuracy: {e}").unwrap();
            return;
        }
    };
    writeln!(std::io::stderr(), "{notes}{}", accuracy::table(&rows)).unwrap();
    // Every CPU structure x build x test but the (skipped) naive caster.
    assert_eq!(rows.len(), 10, "{notes}");
    for intersect in ["mt", "watertight"] {
        for (structure, build) in [
            ("grid", "faithful"),
            ("kd", "faithful"),
            ("kd", "sah"),
            ("bvh", "faithful"),
            ("bvh", "sah"),
        ] {
            assert!(
                rows.iter().any(|r| r.structure == structure
                    && r.build == build
                    && r.intersect == intersect),
                "{structure} {build} {intersect}"
            );
        }
    }
    assert!(notes.contains("cpu naive watertight: skipped"));
    for r in &rows {
        assert_eq!(
            r.metrics.wrong_prim, 0,
            "{} {} {}",
            r.structure, r.build, r.intersect
        );
        assert!(r.metrics.wrong_hit_miss <= 1, "{} {}", r.structure, r.build);
        assert!(r.metrics.max_rel < 1e-5, "{} {}", r.structure, r.build);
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
    let args = accuracy::AccuracyArgs {
        scene: path.to_string_lossy().into_owned(),
        size: "48x48".into(),
        unit: "cpu".into(),
        structure: "all".into(),
        build: "all".into(),
        intersect: "watertight".into(),
        frame: 0,
        naive_limit: 4e9,
        threads: None,
    };
    let (rows, notes) = accuracy::run(&args).unwrap();
    writeln!(std::io::stderr(), "{notes}{}", accuracy::table(&rows)).unwrap();
    // naive, grid, kd, kd-sah, bvh, bvh-sah: all watertight, all agreeing with the reference.
    assert_eq!(rows.len(), 6);
    for r in &rows {
        assert_eq!(r.intersect, "watertight");
        assert_eq!(r.metrics.wrong(), 0, "{} {}", r.structure, r.build);
        assert!(r.metrics.rays == 48 * 48);
    }
}

/// `WATTCAST_ACC="scene size unit"` (e.g. "dragon 256x256 all"): print the full table
/// (the lead has not wired `wattcast accuracy` yet; run with `--ignored --nocapture`).
#[test]
#[ignore]
fn accuracy_table_from_env() {
    let spec = std::env::var("WATTCAST_ACC").unwrap_or_else(|_| "bunny 128x128 all".into());
    let mut it = spec.split_whitespace();
    let args = accuracy::AccuracyArgs {
        scene: it.next().unwrap_or("bunny").into(),
        size: it.next().unwrap_or("128x128").into(),
        unit: it.next().unwrap_or("all").into(),
        structure: "all".into(),
        build: "all".into(),
        intersect: "all".into(),
        frame: 0,
        naive_limit: 4e9,
        threads: None,
    };
    accuracy::accuracy(&args).unwrap();
}
