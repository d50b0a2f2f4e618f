//! The stress catalogue at its quick sizes: every "must" row passes; the table is printed.

use std::io::Write;
use std::time::Duration;
use wattcast::stress;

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
fn stress_must_cases_pass() {
    let cases = stress::catalogue(false);
    let t = std::time::Instant::now();
    let rows = stress::run_all(&cases, None, Duration::from_secs(20));
    let table = stress::table(&rows);
    writeln!(
        std::io::stderr(),
        "{table}\n({:.1} s)",
        t.elapsed().as_secs_f64()
    )
    .unwrap();
    if let Err(e) = stress::summarise(&rows) {
        panic!("{e}");
    }
}

#[test]
fn watertight_naive_equals_linear_scan() {
    // naive-wt switches to BVH candidates on large cases; check the two agree on a quad.
    use wattcast::reference::{Ray64, RefBvh};
    let cases = stress::catalogue(false);
    let case = cases.iter().find(|c| c.name == "quad-16").unwrap();
    let bvh = RefBvh::build(&case.mesh);
    for ray in &case.rays {
        let r = Ray64::from_ray(ray);
        let a = bvh
            .closest_by(&r, wattcast::reference::F32_SLACK, |_, t| {
                wattcast::intersect::watertight(ray, t).map(|t| t as f64)
            })
            .map(|h| h.prim);
        let mut best: Option<(u32, f32)> = None;
        for &id in &case.mesh.active {
            if let Some(t) = wattcast::intersect::watertight(ray, &case.mesh.tris[id as usize]) {
                if best.is_none_or(|(p, bt)| t < bt || (t == bt && id < p)) {
                    best = Some((id, t));
                }
            }
        }
        assert_eq!(a, best.map(|b| b.0));
    }
}

/// `WATTCAST_STRESS="full FILTER"` or `"quick FILTER"`: the catalogue at the sizes
/// (the lead has not wired `wattcast stress` yet; run with `--ignored --nocapture`).
#[test]
#[ignore]
fn stress_from_env() {
    let spec = std::env::var("WATTCAST_STRESS").unwrap_or_else(|_| "full".into());
    let mut it = spec.split_whitespace();
    let full = it.next() == Some("full");
    let filter = it.next();
    let cases = stress::catalogue(full);
    let rows = stress::run_all(&cases, filter, Duration::from_secs(120));
    writeln!(std::io::stderr(), "{}", stress::table(&rows)).unwrap();
    stress::summarise(&rows).unwrap();
}
