//! Build and trace of every structure x build (faithful, SAH) at about 1k, 10k and 100k
//! triangles (issue 6), one thread, with criterion; the SAH builds also on every core
//! (group `build-N-threads`).
//!
//! Scenes: a random soup of 1,000 triangles ([`wattcast::scene::soup::soup`], seed 1, edges up
//! to 0.1 in the unit cube), the built-in toy scene (11,141 triangles) and the built-in
//! Complex Scene (98,867 triangles). Trace: the primary rays of the scene's default camera
//! at 128x128 (16,384 rays), cast one after the other on the calling thread; throughput
//! is in rays (criterion prints `elem/s`). Build: throughput in triangles. The naive
//! caster is traced on the 1k soup only (at 100k it would test 1.6e9 triangles per
//! iteration).
//!
//! Group `primary-1024` (issue 15): the SAH BVH's primary rays at 1024 x 1024 on the bunny
//! and the dragon, one thread, every pixel cast ([`CpuOptions::faithful`]), through the
//! scalar traversal, the eight-ray packets, the 8 x 8 tiles and the eight-wide BVH (one ray
//! at a time); before criterion's samples it prints each one's Mrays/s over interleaved
//! rounds (the fastest frame of each) and the median ratios of tile to packet and to scalar
//! and of wide to scalar over the rounds.
//!
//! `cargo bench --bench structures` for the full run, `-- --quick` for a short one;
//! `cargo test --all-targets` runs each benchmark once (a few seconds).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use std::hint::black_box;
use std::time::Duration;
use wattcast::accel::bvh::Bvh;
use wattcast::accel::{self, BuildParams, Counters, Kind, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::Ray;
use wattcast::cpu::{self, Caster, CpuOptions, PacketBvh, TileBvh, WideBvh};
use wattcast::scene::{builtin, Mesh};

/// Image side of the traced frame.
const SIDE: u32 = 128;

fn scenes() -> Vec<(String, Mesh)> {
    let load = |n: &str| builtin::load(n).unwrap().expect("built-in scene");
    vec![
        (
            "soup-1k".to_string(),
            wattcast::scene::soup::soup(1, 1000, 0.1),
        ),
        ("toys-11k".to_string(), load("toys")),
        ("complex-99k".to_string(), load("complex")),
    ]
}

/// Every structure x build pair that exists.
const CONFIGS: [(Kind, Method); 6] = Kind::BUILDS;

fn name(kind: Kind, method: Method) -> String {
    format!("{}-{}", kind.name(), method.name())
}

fn rays(mesh: &Mesh) -> Vec<Ray> {
    let cam = Camera::default_for(&mesh.bounds)
        .raygen(SIDE, SIDE)
        .expect("a valid camera");
    (0..SIDE * SIDE)
        .map(|k| cam.ray(k % SIDE, k / SIDE))
        .collect()
}

/// Group `group`: the builds of every scene by the configurations `keep` picks, each on
/// `pool`; throughput in triangles.
fn builds(
    c: &mut Criterion,
    group: String,
    scenes: &[(String, Mesh)],
    pool: &rayon::ThreadPool,
    keep: fn(Kind, Method) -> bool,
) {
    let mut g = c.benchmark_group(group);
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    for (scene, mesh) in scenes {
        g.throughput(Throughput::Elements(mesh.tris.len() as u64));
        for (kind, method) in CONFIGS.into_iter().filter(|&(k, m)| keep(k, m)) {
            let params = BuildParams {
                method,
                ..Default::default()
            };
            g.bench_with_input(BenchmarkId::new(name(kind, method), scene), mesh, |b, m| {
                b.iter(|| pool.install(|| black_box(accel::build(kind, m, &params))))
            });
        }
    }
    g.finish();
}

fn benches(c: &mut Criterion) {
    let scenes = scenes();
    // Build: every structure on one thread (the SAH builds use rayon inside; a
    // one-thread pool keeps them to one core like the trace).
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    builds(c, "build".into(), &scenes, &one, |k, _| k != Kind::Naive);

    // The SAH builds again on every core (rayon's default pool): the issue's "under 50 ms
    // on two cores" figure for the complex scene.
    let all = rayon::ThreadPoolBuilder::new()
        .build()
        .expect("a pool of one thread per core");
    let group = format!("build-{}-threads", all.current_num_threads());
    builds(c, group, &scenes, &all, |_, m| m == Method::Sah);

    let mut g = c.benchmark_group("trace");
    g.sample_size(10).measurement_time(Duration::from_secs(3));
    for (scene, mesh) in &scenes {
        let rays = rays(mesh);
        g.throughput(Throughput::Elements(rays.len() as u64));
        for (kind, method) in CONFIGS {
            if kind == Kind::Naive && mesh.tris.len() > 2000 {
                continue;
            }
            let params = BuildParams {
                method,
                ..Default::default()
            };
            let a = one.install(|| accel::build(kind, mesh, &params));
            g.bench_with_input(
                BenchmarkId::new(name(kind, method), scene),
                &rays,
                |b, rays| {
                    b.iter(|| {
                        let mut c = Counters::default();
                        let mut hits = 0u32;
                        for r in rays {
                            hits += a.intersect(r, &mut c).is_some() as u32;
                        }
                        black_box((hits, c))
                    })
                },
            );
        }
    }
    g.finish();
}

/// Frames of `scene` through `caster`, interleaved: `rounds` rounds, each caster once per
/// round; the Mrays/s of each round, per caster.
fn interleaved(
    casters: &[(&str, Caster)],
    mesh: &Mesh,
    cam: &RayGen,
    rounds: usize,
) -> Vec<Vec<f64>> {
    let pool = cpu::pool(Some(1)).expect("a one-thread pool");
    let opts = CpuOptions::faithful();
    let rays = (cam.width * cam.height) as f64;
    let mut speed = vec![Vec::new(); casters.len()];
    for _ in 0..rounds {
        for (k, (_, c)) in casters.iter().enumerate() {
            let f = cpu::render_frame(*c, &mesh.tris, cam, &pool, &opts);
            speed[k].push(rays / f.trace_ms / 1e3);
        }
    }
    speed
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Group `primary-1024`: scalar, packet, tile and wide through the SAH BVH (module docs).
fn primary(c: &mut Criterion) {
    let full = std::env::args().any(|a| a == "--bench");
    let mut g = c.benchmark_group("primary-1024");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for scene in ["bunny", "dragon"] {
        let mesh = builtin::load(scene).unwrap().expect("built-in scene");
        let bvh = Bvh::build_with(
            &mesh,
            &BuildParams {
                method: Method::Sah,
                ..Default::default()
            },
        );
        let (packets, tiles, wide) = (PacketBvh::new(&bvh), TileBvh::new(&bvh), WideBvh::new(&bvh));
        let cam = Camera::default_for(&mesh.bounds)
            .raygen(1024, 1024)
            .expect("a valid camera");
        let casters = [
            ("scalar", Caster::Scalar(&bvh)),
            ("packet", Caster::Packet(&packets)),
            ("tile", Caster::Tile(&tiles)),
            ("wide", Caster::Scalar(&wide)),
        ];
        let speed = interleaved(&casters, &mesh, &cam, if full { 7 } else { 1 });
        let best = |k: usize| speed[k].iter().cloned().fold(0.0, f64::max);
        let ratio = |a: usize, b: usize| {
            median(
                (0..speed[a].len())
                    .map(|r| speed[a][r] / speed[b][r])
                    .collect(),
            )
        };
        println!(
            "{scene} 1024x1024, 1 thread, SAH BVH, {}, {}: scalar {:.2}, packet {:.2}, tile {:.2}, wide {:.2} Mrays/s (fastest of {} interleaved rounds); median ratio tile/packet {:.3}, tile/scalar {:.3}, wide/scalar {:.3}",
            tiles.describe(), wide.describe(), best(0), best(1), best(2), best(3), speed[0].len(), ratio(2, 1), ratio(2, 0), ratio(3, 0)
        );
        let pool = cpu::pool(Some(1)).expect("a one-thread pool");
        g.throughput(Throughput::Elements(1024 * 1024));
        for (name, caster) in casters {
            g.bench_function(BenchmarkId::new(name, scene), |b| {
                b.iter(|| {
                    black_box(
                        cpu::render_frame(caster, &mesh.tris, &cam, &pool, &CpuOptions::faithful())
                            .counters,
                    )
                })
            });
        }
    }
    g.finish();
}

criterion_group!(structures, benches, primary);
criterion_main!(structures);
