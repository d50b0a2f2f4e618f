//! The fast CPU paths give the thesis' answers exactly: eight-ray packets through the BVH
//! (`--cpu-traversal packet`) against the scalar traversal pixel for pixel (primitive id,
//! distance bit for bit, shade) and against the naive caster, on the built-in scenes and on
//! random soups; the same for the Kd-tree's packets, whose per-pixel work must equal the
//! scalar traversal's too (each lane takes the scalar steps); the faster SAH build against
//! the SAH build it replaces.

mod common;

use proptest::prelude::*;
use wattcast::accel::bvh::{fast_build, sah, Bvh};
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::packet::{avx2, Packet, PacketCast, Packets, LANES};
use wattcast::accel::{naive::Naive, Accel, BuildParams, Counters, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::{Hit, Ray, Vec3};
use wattcast::base::intersect::moller_trumbore;
use wattcast::cpu::{self, Caster, CpuOptions};
use wattcast::scene::soup;
use wattcast::scene::{self, Mesh};

/// A structure with packets, as the checks build and cast it.
trait Packeted: PacketCast {
    /// Whether each lane's work equals its scalar ray's: the Kd-tree's lanes take the scalar
    /// steps; the BVH's packet visits children in the packet's order, not each ray's.
    const SAME_WORK: bool;
    /// Salt of the random packets' seed, and the nearest their origins come to the centre
    /// (in bounding radii).
    const RNG: (u64, f32);
    fn make(mesh: &Mesh, method: Method, leaf: usize) -> Self;
    fn caster<'a>(p: &'a Packets<'a, Self>) -> Caster<'a>;
}

fn params(method: Method, leaf: usize) -> BuildParams {
    BuildParams {
        method,
        sah_leaf_size: leaf,
        ..BuildParams::default()
    }
}

impl Packeted for Bvh {
    const SAME_WORK: bool = false;
    const RNG: (u64, f32) = (0x9e37, 0.2);
    fn make(mesh: &Mesh, method: Method, leaf: usize) -> Self {
        Bvh::build_with(mesh, &params(method, leaf))
    }
    fn caster<'a>(p: &'a Packets<'a, Self>) -> Caster<'a> {
        Caster::Packet(p)
    }
}

impl Packeted for KdTree {
    const SAME_WORK: bool = true;
    const RNG: (u64, f32) = (0x51ed, 0.0);
    fn make(mesh: &Mesh, method: Method, leaf: usize) -> Self {
        KdTree::build_with(mesh, &params(method, leaf))
    }
    fn caster<'a>(p: &'a Packets<'a, Self>) -> Caster<'a> {
        Caster::KdPacket(p)
    }
}

/// Render `cam` through the scalar traversal and through packets; both frames must agree
/// in every pixel (and in its work, where the lanes take the scalar steps). Returns the
/// packet frame's hit count.
fn same_frames<A: Packeted>(
    mesh: &Mesh,
    a: &A,
    cam: &RayGen,
    opts: &CpuOptions,
    threads: usize,
) -> usize {
    let pool = cpu::pool(Some(threads)).unwrap();
    let want = cpu::render_with(a, &mesh.tris, cam, &pool, opts);
    let packets = Packets::new(a);
    assert!(packets.is_packet() || !avx2());
    assert!(packets.describe() == "packet" || !avx2());
    let got = cpu::render_frame(A::caster(&packets), &mesh.tris, cam, &pool, opts);
    let (w, g) = (&want.frame, &got.frame);
    let work = |f: &wattcast::base::output::Frame, k: usize| A::SAME_WORK.then_some(f.cost[k]);
    for k in 0..w.prim.len() {
        let (i, j) = (k as u32 % cam.width, k as u32 / cam.width);
        assert_eq!(
            (w.prim[k], w.depth[k].to_bits(), work(w, k)),
            (g.prim[k], g.depth[k].to_bits(), work(g, k)),
            "{} {}: pixel ({i}, {j}) differs (prim, depth, cost)",
            mesh.name,
            a.name()
        );
    }
    assert!(
        w.rgba == g.rgba,
        "{} {}: shades differ",
        mesh.name,
        a.name()
    );
    if A::SAME_WORK {
        assert_eq!(want.counters, got.counters);
    } else {
        assert_eq!(want.counters.rays, got.counters.rays);
    }
    g.hits()
}

/// Packets equal the scalar traversal on every built-in scene, three views each, with and
/// without skipping, for each `(build, SAH leaf size)`.
fn builtin_scenes<A: Packeted>(builds: &[(Method, usize)]) {
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        for &(method, leaf) in builds {
            let a = A::make(&mesh, method, leaf);
            for (deg, size) in [(0.0, (256, 256)), (33.0, (203, 117)), (250.0, (64, 65))] {
                let cam = Camera::default_for(&mesh.bounds)
                    .rotated(deg)
                    .raygen(size.0, size.1)
                    .unwrap();
                let hits = same_frames(&mesh, &a, &cam, &CpuOptions::faithful(), 2);
                assert!(hits > 0, "{name}: the view shows nothing");
                same_frames(&mesh, &a, &cam, &CpuOptions::skipping(mesh.bounds), 1);
            }
        }
    }
}

#[test]
fn packets_equal_scalar_on_the_builtin_scenes() {
    builtin_scenes::<Bvh>(&[(Method::Faithful, 2), (Method::Sah, 4), (Method::Sah, 1)]);
}

#[test]
fn kd_packets_equal_scalar_on_the_builtin_scenes() {
    builtin_scenes::<KdTree>(&[(Method::Faithful, 4), (Method::Sah, 4)]);
}

/// `Ok` when `got` is the naive caster's `want`, or an exact tie the naive caster broke the
/// same way (it never does otherwise: both keep the least (t, id)).
fn agrees(mesh: &Mesh, ray: &Ray, want: Option<Hit>, got: Option<Hit>) -> Result<(), String> {
    match (want, got) {
        (None, None) => Ok(()),
        (Some(w), Some(g)) if w.prim == g.prim && w.t.to_bits() == g.t.to_bits() => Ok(()),
        (Some(w), Some(g)) => {
            let tg = moller_trumbore(ray, &mesh.tris[g.prim as usize]);
            if tg == Some(g.t) && (g.t - w.t).abs() <= 1e-6 * w.t.abs() {
                Ok(())
            } else {
                Err(format!("naive {w:?}, packet {g:?}"))
            }
        }
        (w, g) => Err(format!("naive {w:?}, packet {g:?}")),
    }
}

/// Packets of rays from random origins towards random points of the soup's box (some lanes
/// empty, some directions axis-parallel) against the scalar traversal (exactly: every
/// lane's hit, and its work where the lanes take the scalar steps; no work in an empty lane)
/// and the naive caster; then a whole frame.
fn check_soup<A: Packeted>(seed: u64, n: usize, size: f32, method: Method) -> Result<(), String> {
    let mesh = soup::soup(seed, n, size);
    let a = A::make(&mesh, method, 4);
    let packets = Packets::new(&a);
    let naive = Naive::build(&mesh);
    let (salt, near) = A::RNG;
    let mut rng = soup::Pcg::new(seed ^ salt);
    let c = mesh.bounds.center();
    for k in 0..40 {
        let o = c + rng.unit() * (mesh.bounds.radius() * rng.range(near, 3.0));
        let mut p = Packet {
            valid: (rng.next_u32() as u8 | if k % 3 == 0 { 0xFF } else { 0 }) as u64,
            ..Packet::empty(o)
        };
        for l in 0..LANES {
            let to = rng.vec_in(mesh.bounds.min, mesh.bounds.max);
            let mut d = (to - o).normalize();
            if k % 11 == 5 && l == 3 {
                d = Vec3::new(0.0, d.y, d.z).normalize();
            }
            (p.dx[l], p.dy[l], p.dz[l]) = (d.x, d.y, d.z);
        }
        let got = packets.intersect(&p);
        let want = packets.intersect_scalar(&p);
        if A::SAME_WORK && got != want {
            return Err(format!("packet {k}: scalar {want:?}, packet {got:?}"));
        }
        for l in 0..LANES {
            if !p.has(l) {
                if got.hit(l).is_some() || got.nodes[l] + got.tri_tests[l] > 0 {
                    return Err(format!("packet {k}: empty lane {l} did work"));
                }
                continue;
            }
            if (got.prim[l], got.t[l].to_bits()) != (want.prim[l], want.t[l].to_bits()) {
                return Err(format!(
                    "packet {k} lane {l}: scalar {:?}, packet {:?}",
                    want.hit(l),
                    got.hit(l)
                ));
            }
            let ray = Ray::new(o, p.dir(l));
            let reference = naive.intersect(&ray, &mut Counters::default());
            agrees(&mesh, &ray, reference, got.hit(l))
                .map_err(|e| format!("{} packet {k} lane {l}: {e}", a.name()))?;
        }
    }
    // A camera on the soup: whole frames.
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(seed as f64 % 360.0)
        .raygen(37, 21)
        .unwrap();
    same_frames(&mesh, &a, &cam, &CpuOptions::faithful(), 1);
    Ok(())
}

#[test]
fn soups_equal_scalar_and_naive() {
    for (seed, n, size) in [(1, 1, 0.5), (2, 10, 0.3), (3, 500, 0.2), (4, 3000, 0.05)] {
        for method in [Method::Faithful, Method::Sah] {
            check_soup::<Bvh>(seed, n, size, method).unwrap();
            check_soup::<KdTree>(seed, n, size, method).unwrap();
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]
    #[test]
    fn random_soups_equal_scalar_and_naive(
        seed in 0u64..1_000_000,
        n in 1usize..600,
        size in 0.001f32..1.0,
        sah in any::<bool>(),
    ) {
        let method = if sah { Method::Sah } else { Method::Faithful };
        prop_assert_eq!(check_soup::<Bvh>(seed, n, size, method), Ok(()));
        prop_assert_eq!(check_soup::<KdTree>(seed, n, size, method), Ok(()));
    }

    #[test]
    fn fast_build_is_the_sah_build(seed in 0u64..1_000_000, n in 1usize..3000, size in 0.001f32..1.0, leaf in 1usize..9) {
        let mesh = soup::soup(seed, n, size);
        let (a, b) = (sah::build(&mesh, leaf), fast_build::build(&mesh, leaf));
        prop_assert!(a.nodes == b.nodes);
        prop_assert_eq!(&a.prims, &b.prims);
    }
}

#[test]
fn threads_do_not_change_packet_frames() {
    let mesh = scene::resolve("dragon").unwrap();
    let b = Bvh::make(&mesh, Method::Sah, 4);
    let packets = Packets::new(&b);
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(10.0)
        .raygen(160, 99)
        .unwrap();
    let render = |threads| {
        let pool = cpu::pool(Some(threads)).unwrap();
        cpu::render_frame(
            Caster::Packet(&packets),
            &mesh.tris,
            &cam,
            &pool,
            &CpuOptions::faithful(),
        )
    };
    let (one, two) = (render(1), render(2));
    assert!(one.frame.prim == two.frame.prim && one.frame.cost == two.frame.cost);
    assert_eq!(one.counters, two.counters);
}

/// `render --no-skip` casts every pixel (the counters count a ray per pixel), keeps the
/// packet traversal, and gives the same ids as the default (skipping) render.
#[test]
fn no_skip_casts_every_pixel_and_keeps_the_other_options() {
    let dir = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], name: &str| {
        let prim = dir.path().join(name);
        let args = [
            &[
                "render",
                "--scene",
                "bunny",
                "--size",
                "40x30",
                "--json",
                "--prim-out",
            ][..],
            &[prim.to_str().unwrap()],
            extra,
        ]
        .concat();
        let r = common::wattcast_json(&args);
        let ids = wattcast::base::output::read_npy::<u32>(&prim).unwrap().0;
        (r, ids)
    };
    let (skip, a) = run(&[], "a.npy");
    let (all, b) = run(&["--no-skip"], "b.npy");
    assert_eq!(a, b);
    assert_eq!(
        (skip["skipping"].as_bool(), all["skipping"].as_bool()),
        (Some(true), Some(false))
    );
    assert_eq!(all["counters"]["rays"], 40 * 30);
    assert!(skip["counters"]["rays"].as_u64().unwrap() < 40 * 30);
    assert_eq!(all["cpu_traversal"], skip["cpu_traversal"]);
    assert_ne!(all["cpu_traversal"], "scalar");
}

/// `render --trace-only` reports the kernel beside the whole frame (which keeps its figures),
/// with the frame's ids and distances, for every CPU traversal, skipping or not; the GPU
/// unit and adaptive sampling refuse it with one line and exit 2.
#[test]
fn trace_only_reports_the_kernel_beside_the_frame() {
    for trav in ["scalar", "packet", "tile"] {
        for extra in [&[][..], &["--no-skip"]] {
            let args = [
                &[
                    "render",
                    "--scene",
                    "bunny",
                    "--size",
                    "37x29",
                    "--structure",
                    "bvh",
                    "--build",
                    "sah",
                    "--json",
                    "--trace-only",
                    "--repeat",
                    "2",
                    "--cpu-traversal",
                    trav,
                ][..],
                extra,
            ]
            .concat();
            let r = common::wattcast_json(&args);
            assert_eq!(r["trace_only_same_hits"], true, "{args:?}: {r}");
            for k in [
                "trace_only_ms",
                "trace_only_mrays_per_s",
                "trace_ms",
                "mrays_per_s",
            ] {
                assert!(r[k].as_f64().is_some_and(|x| x > 0.0), "{args:?}: {k}: {r}");
            }
        }
    }
    for bad in [&["--unit", "gpu"][..], &["--adaptive", "4"]] {
        let out = common::wattcast(
            &[
                &[
                    "render",
                    "--scene",
                    "bunny",
                    "--size",
                    "8x8",
                    "--trace-only",
                ][..],
                bad,
            ]
            .concat(),
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad:?}: {err}");
        assert!(
            err.contains("--trace-only") && err.trim().lines().count() == 1,
            "{bad:?}: {err}"
        );
    }
}

/// On the GPU `--no-skip` turns the scissor off and keeps the tuned iterations per pass.
#[test]
fn no_skip_unscissors_the_gpu() {
    common::with_gpu(|_| {
        let base = [
            "render", "--scene", "toys", "--size", "32", "--unit", "gpu", "--json",
        ];
        let skip = common::wattcast_json(&base);
        let all = common::wattcast_json(&[&base[..], &["--no-skip"]].concat());
        assert_eq!(
            (skip["scissor"].as_bool(), all["scissor"].as_bool()),
            (Some(true), Some(false))
        );
        assert_eq!(all["iters_per_pass"], skip["iters_per_pass"]);
        assert_eq!(all["hits"], skip["hits"]);
    });
}
