//! Every structure must return the naive caster's closest hit: on random rays through random
//! triangle soups, and on the primary rays of every built-in scene, with either ray–triangle
//! test (`mt`, `watertight`: the naive caster then uses the same test). A different
//! primitive is allowed only on an exact tie: both hits within a relative 1e-6 in t.

use proptest::prelude::*;
use wattcast::accel::{self, naive::Naive, Accel, BuildParams, Counters, Kind, Method};
use wattcast::base::camera::Camera;
use wattcast::base::geom::{Hit, Ray};
use wattcast::base::intersect::Intersect;
use wattcast::scene::soup;
use wattcast::scene::{self, Mesh};

const STRUCTURES: [Kind; 3] = [Kind::Grid, Kind::Kd, Kind::Bvh];

/// `Ok` when `got` matches the reference `want` (same primitive, or a tie in t).
fn agrees(
    mesh: &Mesh,
    ray: &Ray,
    test: Intersect,
    want: Option<Hit>,
    got: Option<Hit>,
) -> Result<(), String> {
    match (want, got) {
        (None, None) => Ok(()),
        (Some(w), Some(g)) if w.prim == g.prim && w.t == g.t => Ok(()),
        (Some(w), Some(g)) => {
            // A tie: the other primitive is really hit at (nearly) the same distance.
            let tg = test.hit(ray, &mesh.tris[g.prim as usize]);
            if tg == Some(g.t) && ((g.t - w.t).abs() <= 1e-6 * w.t.abs()) {
                Ok(())
            } else {
                Err(format!("want {w:?}, got {g:?}"))
            }
        }
        (w, g) => Err(format!("want {w:?}, got {g:?}")),
    }
}

fn check_rays(mesh: &Mesh, rays: &[Ray], params: &BuildParams) -> Result<(), String> {
    let naive = Naive::build_with(mesh, params);
    let reference: Vec<Option<Hit>> = rays
        .iter()
        .map(|r| naive.intersect(r, &mut Counters::default()))
        .collect();
    for kind in STRUCTURES {
        let acc = accel::build(kind, mesh, params);
        for (k, (ray, want)) in rays.iter().zip(&reference).enumerate() {
            let got = acc.intersect(ray, &mut Counters::default());
            agrees(mesh, ray, params.intersect, *want, got).map_err(|e| {
                format!(
                    "{}: {} {} ray {k} {ray:?}: {e}",
                    mesh.name,
                    kind.name(),
                    params.intersect.name()
                )
            })?;
        }
    }
    Ok(())
}

#[test]
fn soups_agree_with_naive() {
    for (seed, n, size) in [
        (1, 1, 0.5),
        (2, 10, 0.3),
        (3, 200, 0.2),
        (4, 2000, 0.05),
        (5, 5000, 0.5),
    ] {
        let mesh = soup::soup(seed, n, size);
        check_rays(&mesh, &soup::rays(seed, 3000), &BuildParams::default()).unwrap();
    }
}

#[test]
fn soups_agree_with_naive_under_other_parameters() {
    let mesh = soup::soup(7, 3000, 0.1);
    for params in [
        BuildParams {
            kd_leaf_size: 1,
            ..Default::default()
        },
        BuildParams {
            kd_max_depth: Some(3),
            ..Default::default()
        },
        BuildParams {
            grid_density: 9.0,
            ..Default::default()
        },
        BuildParams {
            grid_density: 0.01,
            ..Default::default()
        },
        with_method(Method::Sah),
        BuildParams {
            sah_leaf_size: 1,
            ..with_method(Method::Sah)
        },
    ] {
        check_rays(&mesh, &soup::rays(7, 2000), &params).unwrap();
    }
}

/// The default build parameters but for the build method.
fn with_method(method: Method) -> BuildParams {
    BuildParams {
        method,
        ..Default::default()
    }
}

fn watertight(method: Method) -> BuildParams {
    BuildParams {
        intersect: Intersect::Watertight,
        ..with_method(method)
    }
}

/// Every built-in scene's primary rays (512 x 512, every `stride`-th pixel on scenes of
/// more than 1000 triangles) through both builds of `params`, checked against naive.
fn check_builtin_scenes(stride: usize, params: fn(Method) -> BuildParams) {
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        let stride = if mesh.tris.len() > 1000 { stride } else { 1 };
        for method in [Method::Faithful, Method::Sah] {
            check_rays(&mesh, &primary_rays(&mesh, 512, stride), &params(method)).unwrap();
        }
    }
}

#[test]
fn watertight_soups_agree_with_naive_watertight() {
    for (seed, n, size) in [(1, 1, 0.5), (3, 200, 0.2), (4, 2000, 0.05), (5, 5000, 0.5)] {
        let mesh = soup::soup(seed, n, size);
        for method in [Method::Faithful, Method::Sah] {
            check_rays(&mesh, &soup::rays(seed, 2000), &watertight(method)).unwrap();
        }
    }
    // Other build parameters, watertight.
    let mesh = soup::soup(7, 3000, 0.1);
    for params in [
        BuildParams {
            kd_leaf_size: 1,
            ..watertight(Method::Faithful)
        },
        BuildParams {
            grid_density: 9.0,
            ..watertight(Method::Faithful)
        },
        BuildParams {
            sah_leaf_size: 1,
            ..watertight(Method::Sah)
        },
    ] {
        check_rays(&mesh, &soup::rays(7, 1500), &params).unwrap();
    }
}

#[test]
fn watertight_builtin_scenes_agree_with_naive_watertight() {
    // Sparser than the Möller–Trumbore test: the naive watertight caster is slower.
    check_builtin_scenes(211, watertight);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]
    #[test]
    fn random_soups_agree(seed in 0u64..1_000_000, n in 1usize..400, size in 0.001f32..1.0) {
        let mesh = soup::soup(seed, n, size);
        prop_assert_eq!(check_rays(&mesh, &soup::rays(seed, 300), &BuildParams::default()), Ok(()));
    }

    #[test]
    fn random_soups_agree_watertight(seed in 0u64..1_000_000, n in 1usize..400, size in 0.001f32..1.0) {
        let mesh = soup::soup(seed, n, size);
        prop_assert_eq!(check_rays(&mesh, &soup::rays(seed, 300), &watertight(Method::Faithful)), Ok(()));
    }
}

/// Primary rays of a scene's default view at `size`, every `stride`-th pixel.
fn primary_rays(mesh: &Mesh, size: u32, stride: usize) -> Vec<Ray> {
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(30.0)
        .raygen(size, size)
        .unwrap();
    (0..(size * size) as usize)
        .step_by(stride)
        .map(|p| cam.ray(p as u32 % size, p as u32 / size))
        .collect()
}

#[test]
fn builtin_scenes_agree_with_naive() {
    // Subsampled primary rays keep the naive caster affordable on the 100k-triangle scenes.
    check_builtin_scenes(61, with_method);
}

#[test]
fn builtin_scenes_structures_agree_at_512() {
    // All 512 x 512 primary rays: the three structures agree with each other on at least
    // 99.99% of pixels, the rest being ties.
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        let rays = primary_rays(&mesh, 512, 1);
        let accs: Vec<Box<dyn Accel>> = STRUCTURES
            .iter()
            .map(|&k| accel::build(k, &mesh, &BuildParams::default()))
            .chain(
                [Kind::Kd, Kind::Bvh]
                    .into_iter()
                    .map(|k| accel::build(k, &mesh, &with_method(Method::Sah))),
            )
            .collect();
        let mut differ = 0usize;
        for ray in &rays {
            let hits: Vec<Option<Hit>> = accs
                .iter()
                .map(|a| a.intersect(ray, &mut Counters::default()))
                .collect();
            for h in &hits[1..] {
                if let Err(e) = agrees(&mesh, ray, Intersect::Mt, hits[0], *h) {
                    panic!("{name}: {e}");
                }
                if h.map(|h| h.prim) != hits[0].map(|h| h.prim) {
                    differ += 1;
                }
            }
        }
        assert!(
            differ as f64 <= 1e-4 * rays.len() as f64,
            "{name}: {differ} tie differences in {} rays",
            rays.len()
        );
    }
}

#[test]
fn bvh_invariants_hold() {
    for seed in 0..20 {
        let mesh = soup::soup(seed, 1 + seed as usize * 37, 0.2);
        accel::bvh::Bvh::build(&mesh).validate(&mesh).unwrap();
    }
    let bunny = scene::resolve("bunny").unwrap();
    accel::bvh::Bvh::build(&bunny).validate(&bunny).unwrap();
    for leaf in [1, 4] {
        accel::bvh::sah::build(&bunny, leaf)
            .validate(&bunny)
            .unwrap();
        let copies =
            wattcast::scene::Mesh::new("copies", "copies", vec![bunny.tris[0]; 5000]).unwrap();
        let b = accel::bvh::sah::build(&copies, leaf);
        b.validate(&copies).unwrap();
        assert!(b.stats().depth <= 64, "depth {}", b.stats().depth);
    }
}

#[test]
fn skipping_rays_outside_the_scene_changes_nothing_but_the_work() {
    let pool = wattcast::cpu::pool(None).unwrap();
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        let acc = accel::build(Kind::Bvh, &mesh, &BuildParams::default());
        for deg in [0.0, 45.0, 170.0] {
            let cam = Camera::default_for(&mesh.bounds)
                .rotated(deg)
                .raygen(160, 120)
                .unwrap();
            let all = wattcast::cpu::render(acc.as_ref(), &mesh.tris, &cam, &pool);
            let some = wattcast::cpu::render_with(
                acc.as_ref(),
                &mesh.tris,
                &cam,
                &pool,
                &wattcast::cpu::CpuOptions::skipping(mesh.bounds),
            );
            assert_eq!(all.frame.prim, some.frame.prim, "{name} at {deg} degrees");
            assert_eq!(all.frame.depth, some.frame.depth, "{name} at {deg} degrees");
            assert_eq!(all.frame.rgba, some.frame.rgba, "{name} at {deg} degrees");
            assert!(some.counters.rays <= all.counters.rays);
        }
    }
}

/// Early termination (`--cpu-traversal first-hit`) on the BVH and the Kd-tree, each build
/// and test: the same hit/miss decision as the closest hit, a hit no nearer than it (the
/// same `t` where it is the same primitive), and a primitive the ray really hits there.
fn first_hit_is_a_real_hit_no_nearer(mesh: &Mesh, rays: &[Ray]) -> Result<(), String> {
    for (kind, method) in [Kind::Bvh, Kind::Kd]
        .into_iter()
        .flat_map(|k| [Method::Faithful, Method::Sah].map(|m| (k, m)))
    {
        for test in Intersect::ALL {
            let params = BuildParams {
                method,
                intersect: test,
                ..Default::default()
            };
            let built = accel::Built::new(kind, mesh, &params);
            let early = accel::FirstHit(&built);
            for (k, ray) in rays.iter().enumerate() {
                let c = &mut Counters::default();
                let (want, got) = (built.accel().intersect(ray, c), early.intersect(ray, c));
                let what = || {
                    format!(
                        "{} {method:?} {test:?} ray {k}: {want:?} {got:?}",
                        kind.name()
                    )
                };
                match (want, got) {
                    (None, None) => {}
                    (Some(w), Some(g)) => {
                        let real = test.hit(ray, &mesh.tris[g.prim as usize]) == Some(g.t);
                        if g.t < w.t || !real || (g.prim == w.prim && g.t != w.t) {
                            return Err(what());
                        }
                    }
                    _ => return Err(what()),
                }
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]
    #[test]
    fn first_hit_on_random_soups(seed in 0u64..1_000_000, n in 1usize..400, size in 0.001f32..1.0) {
        let mesh = soup::soup(seed, n, size);
        prop_assert_eq!(first_hit_is_a_real_hit_no_nearer(&mesh, &soup::rays(seed, 300)), Ok(()));
    }
}

#[test]
fn first_hit_on_the_toys_errs_only_farther() {
    let mesh = scene::resolve("toys").unwrap();
    let rays = primary_rays(&mesh, 96, 1);
    assert_eq!(first_hit_is_a_real_hit_no_nearer(&mesh, &rays), Ok(()));
    // And it is an approximation there: some rays end on a farther triangle.
    let built = accel::Built::new(Kind::Bvh, &mesh, &BuildParams::default());
    let early = accel::FirstHit(&built);
    let c = &mut Counters::default();
    let farther = rays
        .iter()
        .filter(|r| built.accel().intersect(r, c) != early.intersect(r, c))
        .count();
    assert!(farther > 0);
}
