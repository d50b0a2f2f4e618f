//! The stress catalogue at its quick sizes: every "must" row passes on every CPU
//! configuration (watertight on every structure and build included); the table is printed.

mod common;

use common::{skip, Need};
use std::io::Write;
use std::time::Duration;
use wattcast::accel::{Kind, Method};
use wattcast::base::intersect::Intersect;
use wattcast::study::accuracy::Filters;
use wattcast::study::config::{Config, Unit};
use wattcast::study::stress::{self, KdRule, Report, Selection, Setup};

/// Print a run's table and notes to stderr, with `extra` after them (written to the
/// stream itself, not through `eprintln!`, so that the test harness shows them also when the
/// test passes).
fn show(report: &Report, extra: &str) {
    let mut err = std::io::stderr().lock();
    let notes = report.notes.join("\n");
    writeln!(err, "{}{notes}{extra}", stress::table(&report.rows)).unwrap();
}

#[test]
fn catalogue_has_twenty_cases_with_descriptions() {
    let cases = stress::catalogue(false);
    assert!(cases.len() >= 20, "{} cases", cases.len());
    for c in &cases {
        assert!(!c.construction.is_empty() && !c.exposes.is_empty() && !c.expected.is_empty());
        assert!(!c.rays.is_empty(), "{}", c.name);
    }
}

#[test]
fn configurations_cover_every_structure_build_and_test() {
    let all = Setup::all();
    for intersect in Intersect::ALL {
        for kind in Kind::ALL {
            for config in [Config::Cpu(kind), Config::Gpu(kind)] {
                assert!(all.iter().any(|c| c.config == config
                    && c.intersect == intersect
                    && c.kd_rule.is_none()));
            }
        }
        for kind in [Kind::Kd, Kind::Bvh] {
            assert!(all.iter().any(|c| c.config == Config::Cpu(kind)
                && c.method == Method::Sah
                && c.intersect == intersect));
        }
    }
    let sel = Selection {
        case: None,
        only: Filters {
            structure: Some(Kind::Kd),
            intersect: Some(Intersect::Watertight),
            ..Filters::cpu()
        },
        pipeline: Default::default(),
    };
    let cfgs = sel.configs();
    assert_eq!(cfgs.len(), 2, "{cfgs:?}");
}

#[test]
fn stress_must_cases_pass_on_every_cpu_configuration() {
    let cases = stress::catalogue(false);
    let t = std::time::Instant::now();
    let report = stress::run_all(&cases, &Selection::cpu(), Duration::from_secs(20)).unwrap();
    let rows = &report.rows;
    show(&report, &format!("\n({:.1} s)", t.elapsed().as_secs_f64()));
    // Every case ran on every CPU configuration, and the watertight rows of every
    // structure and build were musts on the watertight cases.
    let ncfg = Selection::cpu().configs().len();
    assert_eq!(rows.len(), cases.len() * ncfg);
    for kind in Kind::ALL {
        for method in [Method::Faithful, Method::Sah] {
            let musts = rows
                .iter()
                .filter(|r| {
                    r.setup.kind() == kind
                        && r.setup.method == method
                        && r.setup.kd_rule.is_none()
                        && r.setup.intersect == Intersect::Watertight
                        && r.must
                })
                .count();
            let has = rows
                .iter()
                .any(|r| r.setup.kind() == kind && r.setup.method == method);
            assert!(
                !has || musts >= 15,
                "{kind:?} {method:?}: {musts} must rows"
            );
        }
    }
    // The literal readings of the thesis' Kd rules are shown to fail (case 12).
    for rule in [
        KdRule::LiteralBehind,
        KdRule::LiteralEqual,
        KdRule::LiteralExit,
    ] {
        let bad: usize = rows
            .iter()
            .filter(|r| r.setup.kd_rule == Some(rule))
            .map(|r| r.wrong + r.unfinished)
            .sum();
        assert!(bad > 0, "{rule:?} shows nothing wrong");
    }
    assert!(report.notes.iter().any(|n| n.contains("kd-lit-equal")));
    if let Err(e) = stress::summarise(rows) {
        panic!("{e}");
    }
}

#[test]
fn gpu_watertight_must_cases_pass() {
    // The watertight-must cases (cracks) on every GPU structure, both tests (the
    // Möller–Trumbore rows are reported). Small cases only: llvmpipe is slow.
    let cases: Vec<_> = stress::catalogue(false)
        .into_iter()
        .filter(|c| {
            c.must == stress::Must::Watertight
                && (c.mesh.active.len() as f64 * c.rays.len() as f64) < 2e7
        })
        .collect();
    assert!(cases.len() >= 4, "{} cases", cases.len());
    let sel = Selection {
        case: None,
        only: Filters {
            unit: Some(Unit::Gpu),
            ..Default::default()
        },
        pipeline: Default::default(),
    };
    let report = stress::run_all(&cases, &sel, Duration::from_secs(60)).unwrap();
    show(&report, "");
    if report.rows.is_empty() {
        // No GL here (run_all fails instead under WATTCAST_REQUIRE_GPU=1).
        assert!(report.notes.iter().any(|n| n.contains("GPU UNAVAILABLE")));
        return skip(
            Need::Gpu,
            "gpu_watertight_must_cases_pass",
            &report.notes[0],
        );
    }
    assert_eq!(report.rows.len(), cases.len() * 8);
    let musts = report.rows.iter().filter(|r| r.must).count();
    assert_eq!(musts, cases.len() * 4);
    stress::summarise(&report.rows).unwrap();
}

#[test]
fn watertight_naive_equals_linear_scan() {
    // The naive casters switch to BVH candidates on large cases; check the two agree.
    use wattcast::base::reference::{Ray64, RefBvh};
    let cases = stress::catalogue(false);
    let case = cases.iter().find(|c| c.name == "quad-16").unwrap();
    let bvh = RefBvh::build(case.mesh.tris.clone(), &case.mesh.active);
    for ray in &case.rays {
        let r = Ray64::from_ray(ray);
        let a = bvh
            .closest_by(&r, wattcast::base::reference::F32_SLACK, |_, t| {
                wattcast::base::intersect::watertight(ray, t).map(|t| t as f64)
            })
            .map(|h| h.prim);
        let mut best: Option<(u32, f32)> = None;
        for &id in &case.mesh.active {
            if let Some(t) =
                wattcast::base::intersect::watertight(ray, &case.mesh.tris[id as usize])
            {
                if best.is_none_or(|(p, bt)| t < bt || (t == bt && id < p)) {
                    best = Some((id, t));
                }
            }
        }
        assert_eq!(a, best.map(|b| b.0));
    }
}

#[test]
fn kd_restart_matches_the_stack_traversal() {
    use wattcast::accel::{kdtree::KdTree, Accel, BuildParams, Counters};
    for (seed, n) in [(3u64, 300usize), (4, 2000)] {
        let mesh = wattcast::scene::soup::soup(seed, n, 0.1);
        let tree = KdTree::build(&mesh, &BuildParams::default());
        let restart = stress::KdRestart::new(
            KdTree::build(&mesh, &BuildParams::default()),
            &mesh.tris,
            KdRule::Restart,
        )
        .unwrap();
        for ray in wattcast::scene::soup::rays(seed, 2000) {
            let want = tree.intersect(&ray, &mut Counters::default());
            let got = restart.cast(&ray).expect("advances");
            assert_eq!(got.map(|h| h.prim), want.map(|h| h.prim), "{ray:?}");
        }
    }
}

/// `WATTCAST_STRESS="full FILTER"` or `"quick FILTER"`: the catalogue at the sizes
/// (or run `wattcast stress --full`; here with `--ignored --nocapture`).
#[test]
#[ignore]
fn stress_from_env() {
    let spec = std::env::var("WATTCAST_STRESS").unwrap_or_else(|_| "full".into());
    let mut it = spec.split_whitespace();
    let full = it.next() == Some("full");
    let sel = Selection {
        case: it.next().map(String::from),
        ..Default::default()
    };
    let cases = stress::catalogue(full);
    let report = stress::run_all(&cases, &sel, Duration::from_secs(120)).unwrap();
    show(&report, "");
    stress::summarise(&report.rows).unwrap();
}
