//! The fast CPU paths give the thesis' answers exactly: eight-ray packets through the BVH
//! (`--cpu-traversal packet`) against the scalar traversal pixel for pixel (primitive id,
//! distance bit for bit, shade) and against the naive caster, on the built-in scenes and on
//! random soups; the same for the Kd-tree's packets, whose per-pixel work must equal the
//! scalar traversal's too (each lane takes the scalar steps); the faster SAH build against
//! the SAH build it replaces.

use proptest::prelude::*;
use wattcast::accel::bvh::packet::{Packet, PacketBvh, LANES};
use wattcast::accel::bvh::{fast_build, sah, Bvh};
use wattcast::accel::kdtree::KdTree;
use wattcast::accel::{naive::Naive, Accel, BuildParams, Counters, Method};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::{Hit, Ray, Vec3};
use wattcast::base::intersect::moller_trumbore;
use wattcast::cpu::{self, CpuOptions, KdPackets};
use wattcast::scene::soup;
use wattcast::scene::{self, Mesh};

fn bvh(mesh: &Mesh, method: Method, leaf: usize) -> Bvh {
    Bvh::build_with(
        mesh,
        &BuildParams {
            method,
            sah_leaf_size: leaf,
            ..BuildParams::default()
        },
    )
}

/// Render `cam` through the scalar traversal and through packets; both frames must agree
/// in every pixel. Returns the packet frame's hit count.
fn same_frames(mesh: &Mesh, b: &Bvh, cam: &RayGen, opts: &CpuOptions, threads: usize) -> usize {
    let pool = cpu::pool(Some(threads)).unwrap();
    let want = cpu::render_with(b, &mesh.tris, cam, &pool, opts);
    let packets = PacketBvh::new(b);
    assert!(packets.is_packet() || !wattcast::accel::bvh::packet::avx2());
    let got = cpu::render_packets(&packets, &mesh.tris, cam, &pool, opts);
    let (w, g) = (&want.frame, &got.frame);
    for k in 0..w.prim.len() {
        let (i, j) = (k as u32 % cam.width, k as u32 / cam.width);
        assert_eq!(
            (w.prim[k], w.depth[k].to_bits()),
            (g.prim[k], g.depth[k].to_bits()),
            "{}: pixel ({i}, {j}) differs",
            mesh.name
        );
    }
    assert!(w.rgba == g.rgba, "{}: shades differ", mesh.name);
    assert_eq!(want.counters.rays, got.counters.rays);
    g.hits()
}

#[test]
fn packets_equal_scalar_on_the_builtin_scenes() {
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        for (method, leaf) in [(Method::Faithful, 2), (Method::Sah, 4), (Method::Sah, 1)] {
            let b = bvh(&mesh, method, leaf);
            for (deg, size) in [(0.0, (256, 256)), (33.0, (203, 117)), (250.0, (64, 65))] {
                let cam = Camera::default_for(&mesh.bounds)
                    .rotated(deg)
                    .raygen(size.0, size.1)
                    .unwrap();
                let hits = same_frames(&mesh, &b, &cam, &CpuOptions::faithful(), 2);
                assert!(hits > 0, "{name}: the view shows nothing");
                same_frames(&mesh, &b, &cam, &CpuOptions::skipping(mesh.bounds), 1);
            }
        }
    }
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

/// Packets of rays from `o` towards random points of the soup's box (some lanes empty, some
/// directions axis-parallel) against the scalar traversal (exactly) and the naive caster.
fn check_soup(seed: u64, n: usize, size: f32, method: Method) -> Result<(), String> {
    let mesh = soup::soup(seed, n, size);
    let b = bvh(&mesh, method, 4);
    let packets = PacketBvh::new(&b);
    let naive = Naive::build(&mesh);
    let mut rng = soup::Pcg::new(seed ^ 0x9e37);
    let c = mesh.bounds.center();
    for k in 0..40 {
        let o = c + rng.unit() * (mesh.bounds.radius() * rng.range(0.2, 3.0));
        let mut p = Packet {
            o,
            dx: [0.0; LANES],
            dy: [0.0; LANES],
            dz: [0.0; LANES],
            valid: (rng.next_u32() as u8) | if k % 3 == 0 { 0xFF } else { 0 },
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
        for l in 0..LANES {
            if p.valid & (1 << l) == 0 {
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
            let ray = Ray::new(o, Vec3::new(p.dx[l], p.dy[l], p.dz[l]));
            let reference = naive.intersect(&ray, &mut Counters::default());
            agrees(&mesh, &ray, reference, got.hit(l))
                .map_err(|e| format!("packet {k} lane {l}: {e}"))?;
        }
    }
    // A camera on the soup: whole frames.
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(seed as f64 % 360.0)
        .raygen(37, 21)
        .unwrap();
    same_frames(&mesh, &b, &cam, &CpuOptions::faithful(), 1);
    Ok(())
}

#[test]
fn soups_equal_scalar_and_naive() {
    for (seed, n, size) in [(1, 1, 0.5), (2, 10, 0.3), (3, 500, 0.2), (4, 3000, 0.05)] {
        for method in [Method::Faithful, Method::Sah] {
            check_soup(seed, n, size, method).unwrap();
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
        prop_assert_eq!(check_soup(seed, n, size, method), Ok(()));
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
    let b = bvh(&mesh, Method::Sah, 4);
    let packets = PacketBvh::new(&b);
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(10.0)
        .raygen(160, 99)
        .unwrap();
    let one = cpu::render_packets(
        &packets,
        &mesh.tris,
        &cam,
        &cpu::pool(Some(1)).unwrap(),
        &CpuOptions::faithful(),
    );
    let two = cpu::render_packets(
        &packets,
        &mesh.tris,
        &cam,
        &cpu::pool(Some(2)).unwrap(),
        &CpuOptions::faithful(),
    );
    assert!(one.frame.prim == two.frame.prim && one.frame.cost == two.frame.cost);
    assert_eq!(one.counters, two.counters);
}

fn kd(mesh: &Mesh, method: Method) -> KdTree {
    KdTree::build_with(
        mesh,
        &BuildParams {
            method,
            ..BuildParams::default()
        },
    )
}

/// Kd-tree: packet frames equal scalar frames in every pixel, cost map included.
fn same_kd_frames(mesh: &Mesh, k: &KdTree, cam: &RayGen, opts: &CpuOptions, threads: usize) {
    let pool = cpu::pool(Some(threads)).unwrap();
    let want = cpu::render_with(k, &mesh.tris, cam, &pool, opts);
    let packets = KdPackets::new(k);
    assert!(packets.describe() == "packet" || !wattcast::accel::bvh::packet::avx2());
    let got = cpu::render_kd_packets(&packets, &mesh.tris, cam, &pool, opts);
    let (w, g) = (&want.frame, &got.frame);
    for p in 0..w.prim.len() {
        let (i, j) = (p as u32 % cam.width, p as u32 / cam.width);
        assert_eq!(
            (w.prim[p], w.depth[p].to_bits(), w.cost[p]),
            (g.prim[p], g.depth[p].to_bits(), g.cost[p]),
            "{}: kd pixel ({i}, {j}) differs (prim, depth, cost)",
            mesh.name
        );
    }
    assert!(w.rgba == g.rgba, "{}: kd shades differ", mesh.name);
    assert_eq!(want.counters, got.counters);
}

#[test]
fn kd_packets_equal_scalar_on_the_builtin_scenes() {
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        for method in [Method::Faithful, Method::Sah] {
            let k = kd(&mesh, method);
            for (deg, size) in [(0.0, (256, 256)), (33.0, (203, 117)), (250.0, (64, 65))] {
                let cam = Camera::default_for(&mesh.bounds)
                    .rotated(deg)
                    .raygen(size.0, size.1)
                    .unwrap();
                same_kd_frames(&mesh, &k, &cam, &CpuOptions::faithful(), 2);
                same_kd_frames(&mesh, &k, &cam, &CpuOptions::skipping(mesh.bounds), 1);
            }
        }
    }
}

/// Kd-tree packets from random origins (inside the scene too), some lanes empty, some
/// directions axis-parallel, against the scalar traversal exactly and the naive caster.
fn check_kd_soup(seed: u64, n: usize, size: f32, method: Method) -> Result<(), String> {
    let mesh = soup::soup(seed, n, size);
    let k = kd(&mesh, method);
    let packets = KdPackets::new(&k);
    let naive = Naive::build(&mesh);
    let mut rng = soup::Pcg::new(seed ^ 0x51ed);
    let c = mesh.bounds.center();
    for q in 0..40 {
        let o = c + rng.unit() * (mesh.bounds.radius() * rng.range(0.0, 3.0));
        let mut p = Packet {
            o,
            dx: [0.0; LANES],
            dy: [0.0; LANES],
            dz: [0.0; LANES],
            valid: (rng.next_u32() as u8) | if q % 3 == 0 { 0xFF } else { 0 },
        };
        for l in 0..LANES {
            let to = rng.vec_in(mesh.bounds.min, mesh.bounds.max);
            let mut d = (to - o).normalize();
            if q % 11 == 5 && l == 3 {
                d = Vec3::new(0.0, d.y, d.z).normalize();
            }
            (p.dx[l], p.dy[l], p.dz[l]) = (d.x, d.y, d.z);
        }
        let got = packets.intersect(&p);
        let want = packets.intersect_scalar(&p);
        if got != want {
            return Err(format!("packet {q}: scalar {want:?}, packet {got:?}"));
        }
        for l in 0..LANES {
            if p.valid & (1 << l) == 0 {
                continue;
            }
            let ray = Ray::new(o, Vec3::new(p.dx[l], p.dy[l], p.dz[l]));
            let reference = naive.intersect(&ray, &mut Counters::default());
            agrees(&mesh, &ray, reference, got.hit(l))
                .map_err(|e| format!("kd packet {q} lane {l}: {e}"))?;
        }
    }
    let cam = Camera::default_for(&mesh.bounds)
        .rotated(seed as f64 % 360.0)
        .raygen(37, 21)
        .unwrap();
    same_kd_frames(&mesh, &k, &cam, &CpuOptions::faithful(), 1);
    Ok(())
}

#[test]
fn kd_soups_equal_scalar_and_naive() {
    for (seed, n, size) in [(1, 1, 0.5), (2, 10, 0.3), (3, 500, 0.2), (4, 3000, 0.05)] {
        for method in [Method::Faithful, Method::Sah] {
            check_kd_soup(seed, n, size, method).unwrap();
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, ..ProptestConfig::default() })]
    #[test]
    fn random_kd_soups_equal_scalar_and_naive(
        seed in 0u64..1_000_000,
        n in 1usize..600,
        size in 0.001f32..1.0,
        sah in any::<bool>(),
    ) {
        let method = if sah { Method::Sah } else { Method::Faithful };
        prop_assert_eq!(check_kd_soup(seed, n, size, method), Ok(()));
    }
}
