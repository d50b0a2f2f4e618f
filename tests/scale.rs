//! Any scale: the toys scene (the naive caster: the 948-triangle bunny) scaled by 1e-30 to 1e30 (not powers of two, so each scaling
//! rounds the float32 coordinates once) casts the same primitive ids as at unit size on at
//! least 99.9% of pixels, on every CPU structure, build and ray-triangle test, every GPU
//! structure and the raster baseline; its distances scale with it. A mesh whose coordinates
//! reach outside 2^-20..2^20 is rescaled inside by a power of two (see `Mesh::new`), so only
//! the one rounding of the user's own scaling can change a pixel.

mod common;

use common::{wattcast_json, with_gpu};
use wattcast::accel::{BuildParams, Built, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::{Triangle, MISS};
use wattcast::base::intersect::Intersect;
use wattcast::base::output::{read_npy, Frame};
use wattcast::cpu::{self, CpuCaster, CpuOptions, Traversal};
use wattcast::gpu::{GpuOptions, GpuTarget};
use wattcast::scene::{self, Mesh};

const SCALES: [f32; 5] = [1e-30, 1e-15, 1.0, 1e15, 1e30];
const UNIT: usize = 2;
const SIZE: u32 = 64;

fn scaled(mesh: &Mesh, s: f32) -> Mesh {
    let tris: Vec<Triangle> = mesh
        .tris
        .iter()
        .map(|t| Triangle::new(t.v[0] * s, t.v[1] * s, t.v[2] * s))
        .collect();
    Mesh::new(format!("{}-{s:e}", mesh.name), "scaled", tris).expect("area at any scale")
}

fn camera(mesh: &Mesh) -> RayGen {
    Camera::default_for(&mesh.bounds)
        .raygen(SIZE, SIZE)
        .unwrap()
}

/// Distances of `f` in the user's units of `mesh`.
fn user_depth(mesh: &Mesh, f: &Frame) -> Vec<f64> {
    f.depth.iter().map(|&t| t as f64 * mesh.scale).collect()
}

/// `got` (at scale `s`) against `unit` (at scale 1): ids on 99.9% of pixels, and the
/// distances of the equal hits `s` times as long within a relative 1e-4.
fn compare(what: &str, s: f32, unit: (&Mesh, &Frame), got: (&Mesh, &Frame)) {
    let (du, dg) = (user_depth(unit.0, unit.1), user_depth(got.0, got.1));
    let n = unit.1.prim.len();
    let mut differ = 0;
    for k in 0..n {
        let (a, b) = (unit.1.prim[k], got.1.prim[k]);
        if a != b {
            differ += 1;
            continue;
        }
        if a != MISS {
            let want = du[k] * s as f64;
            assert!(
                (dg[k] - want).abs() <= 1e-4 * want,
                "{what} at {s:e}: pixel {k}: distance {} for {want}",
                dg[k]
            );
        }
    }
    assert!(
        unit.1.hits() > n / 8,
        "{what}: the view hits the scene ({} hits)",
        unit.1.hits()
    );
    assert!(
        differ * 1000 <= n,
        "{what} at {s:e}: {differ} of {n} pixels have another primitive than at unit size"
    );
}

fn cpu_frame(mesh: &Mesh, kind: Kind, params: &BuildParams, pool: &rayon::ThreadPool) -> Frame {
    let built = Built::try_new(kind, mesh, params).unwrap();
    let caster = CpuCaster::new(&built, Traversal::Packet);
    let cam = camera(mesh);
    cpu::render_frame(
        caster.caster(),
        &mesh.tris,
        &cam,
        pool,
        &CpuOptions::faithful(),
    )
    .frame
}

/// The scene scaled by every one of [`SCALES`].
fn scaled_all(name: &str) -> Vec<Mesh> {
    let m = scene::resolve(name).unwrap();
    let meshes: Vec<Mesh> = SCALES.iter().map(|&s| scaled(&m, s)).collect();
    for (k, sm) in meshes.iter().enumerate() {
        let rescaled = !(1e-6..=1e6).contains(&SCALES[k]);
        assert_eq!(sm.scale != 1.0, rescaled, "{}: scale {}", sm.name, sm.scale);
        assert_eq!(sm.active.len(), m.active.len(), "{}: zero-area", sm.name);
    }
    meshes
}

/// The small bunny (948 triangles) for the naive caster, which tests every triangle.

#[test]
fn every_cpu_structure_casts_the_same_ids_at_any_scale() {
    let small_path = common::root().join("scenes/bun_zipper_res4.ply");
    let (toys, small) = (
        scaled_all("toys"),
        scaled_all(&small_path.to_string_lossy()),
    );
    let pool = cpu::pool(None).unwrap();
    for (kind, method) in Kind::BUILDS {
        let meshes = if kind == Kind::Naive { &small } else { &toys };
        let unit = &meshes[UNIT];
        for test in Intersect::ALL {
            let params = BuildParams {
                method,
                intersect: test,
                ..Default::default()
            };
            let what = format!("cpu {} {} {}", kind.name(), method.name(), test.name());
            let want = cpu_frame(unit, kind, &params, &pool);
            for (m, &s) in meshes.iter().zip(&SCALES) {
                let got = cpu_frame(m, kind, &params, &pool);
                compare(&what, s, (unit, &want), (m, &got));
            }
        }
    }
}

#[test]
fn every_gpu_structure_and_the_raster_baseline_cast_the_same_ids_at_any_scale() {
    let meshes = scaled_all("toys");
    let unit = &meshes[UNIT];
    with_gpu(|gpu| {
        let opts = GpuOptions::default();
        let kinds = [
            None,
            Some(Kind::Naive),
            Some(Kind::Grid),
            Some(Kind::Kd),
            Some(Kind::Bvh),
        ];
        for kind in kinds {
            let frame = |gpu: &mut wattcast::gpu::GpuSession, m: &Mesh| {
                let built = kind.map(|k| Built::try_new(k, m, &BuildParams::default()).unwrap());
                let target = built.as_ref().map_or(GpuTarget::Raster, GpuTarget::from);
                gpu.render(m, target, &camera(m), &opts).unwrap().frame
            };
            let what = format!("gpu {}", kind.map_or("raster", Kind::name));
            let want = frame(gpu, unit);
            for (m, &s) in meshes.iter().zip(&SCALES) {
                let got = frame(gpu, m);
                compare(&what, s, (unit, &want), (m, &got));
            }
        }
    });
}

/// A scaled OBJ through the binary: loaded (not "no triangles with area"), the same ids,
/// and `--depth-out`, `--eye` and `--target` in the file's own units.
#[test]
fn a_scaled_file_renders_in_its_own_units() {
    let dir = tempfile::tempdir().unwrap();
    let toys = scene::resolve("toys").unwrap();
    let cam = Camera::default_for(&toys.bounds);
    let v = |p: glam::DVec3| format!("{},{},{}", p.x, p.y, p.z);
    let mut depths = Vec::new();
    for s in [1.0f32, 1e-12, 1e30] {
        let m = scaled(&toys, s);
        let obj = dir.path().join(format!("toys-{s:e}.obj"));
        scene::write_obj(&m, &obj).unwrap();
        let (prim, depth) = (dir.path().join("p.npy"), dir.path().join("d.npy"));
        let eye = format!("--eye={}", v(cam.eye * s as f64));
        let target = format!("--target={}", v(cam.target * s as f64));
        let r = wattcast_json(&[
            "render",
            "--scene",
            obj.to_str().unwrap(),
            "--size",
            "48",
            &eye,
            &target,
            "--prim-out",
            prim.to_str().unwrap(),
            "--depth-out",
            depth.to_str().unwrap(),
            "--json",
        ]);
        assert_eq!(r["zero_area"], toys.degenerate(), "{s:e}: {r}");
        let (p, d) = (
            read_npy::<u32>(&prim).unwrap().0,
            read_npy::<f32>(&depth).unwrap().0,
        );
        depths.push((s, p, d));
    }
    let (_, p1, d1) = &depths[0];
    for (s, p, d) in &depths[1..] {
        let same = p.iter().zip(p1).filter(|(a, b)| a == b).count();
        assert!(
            same * 1000 >= p.len() * 999,
            "{s:e}: {same} of {} ids",
            p.len()
        );
        for k in 0..p.len() {
            if p[k] == p1[k] && p[k] != MISS {
                let want = d1[k] as f64 * *s as f64;
                assert!(
                    (d[k] as f64 - want).abs() <= 1e-4 * want,
                    "{s:e}: {} for {want}",
                    d[k]
                );
            }
        }
    }
}
