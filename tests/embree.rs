//! Agreement with an independent ray caster: Intel Embree through the project's reference
//! script `tools/embree-reference` (or `$WATTCAST_EMBREE_REF`), which casts the same camera
//! convention in its own code. For every built-in scene and two meshes wattcast has never
//! seen (a PLY and an OBJ file), at 512 x 512 from the default view, the grid, Kd-tree and
//! BVH (and the naive caster on meshes of at most 4,000 triangles) must give Embree's
//! primitive id on every pixel but ties (both hit, distances within a relative 1e-6) and the
//! few pixels [`ALLOWED`] counts, which the two intersection tests decide differently.
//!
//! Needs python3 with numpy and embreex (tools/setup installs them); without them the test
//! skips by the rule of `common::skip`: it fails under CI or `WATTCAST_REQUIRE_EMBREE=1`.

mod common;

use common::{skip, Need};
use std::path::PathBuf;
use std::process::Command;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::Camera;
use wattcast::base::geom::MISS;
use wattcast::base::output::read_npy;
use wattcast::base::reference::{self, Ray64};
use wattcast::cpu;
use wattcast::scene::{self, Mesh};

/// The reference script: the project's own, or `$WATTCAST_EMBREE_REF`.
fn script() -> PathBuf {
    let p = std::env::var_os("WATTCAST_EMBREE_REF")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tools/embree-reference")
        });
    assert!(
        p.is_file(),
        "the Embree reference script {} is missing",
        p.display()
    );
    p
}

/// Pixels per structure allowed to differ from Embree beyond ties, by mesh name; on the
/// other meshes none. The failure message gives each such pixel with the float64 answer.
/// - the coarse bunny: one silhouette pixel where two triangles lie 2.6e-6 apart (relative)
///   along the ray; wattcast gives the float64 reference's triangle, Embree the other;
/// - the soup: one ray grazing an edge that float32 Möller–Trumbore counts as a hit and both
///   Embree and the float64 reference miss.
const ALLOWED: &[(&str, usize)] = &[("bun_zipper_res4", 1), ("soup", 1)];

fn embree_available() -> bool {
    Command::new("python3")
        .args(["-c", "import numpy, embreex"])
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

/// Embree's prim ids and depths for `mesh` at `size` squared from the default view.
fn embree(script: &PathBuf, mesh: &Mesh, size: u32, dir: &std::path::Path) -> (Vec<u32>, Vec<f32>) {
    let obj = dir.join(format!("{}.obj", mesh.name));
    scene::write_obj(mesh, &obj).unwrap();
    let (prim, depth) = (dir.join("prim.npy"), dir.join("depth.npy"));
    let cam = Camera::default_for(&mesh.bounds);
    let v = |v: glam::DVec3| format!("{},{},{}", v.x, v.y, v.z);
    let out = Command::new("python3")
        .arg(script)
        .arg(&obj)
        .args(["--size", &format!("{size}x{size}"), "--repeat", "1"])
        .arg(format!("--eye={}", v(cam.eye)))
        .arg(format!("--target={}", v(cam.target)))
        .arg("--prim-out")
        .arg(&prim)
        .arg("--depth-out")
        .arg(&depth)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "embree-reference failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    (
        read_npy::<u32>(&prim).unwrap().0,
        read_npy::<f32>(&depth).unwrap().0,
    )
}

#[test]
fn structures_agree_with_embree() {
    let script = script();
    if !embree_available() {
        return skip(
            Need::Embree,
            "structures_agree_with_embree",
            "python3 cannot import numpy and embreex (run tools/setup)",
        );
    }
    let dir = tempfile::tempdir().unwrap();
    let size = 512;
    let pool = cpu::pool(None).unwrap();
    let mut meshes: Vec<Mesh> = scene::builtin::NAMES
        .iter()
        .map(|n| scene::resolve(n).unwrap())
        .collect();
    // A mesh wattcast has never seen: the 948-triangle bunny, loaded from its PLY file.
    meshes.push(
        scene::resolve(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenes/bun_zipper_res4.ply"
        ))
        .unwrap(),
    );
    // And an OBJ file: a random soup written out and read back through the OBJ loader.
    let soup_obj = dir.path().join("soup.obj");
    scene::write_obj(&wattcast::scene::soup::soup(11, 3000, 0.15), &soup_obj).unwrap();
    meshes.push(scene::resolve(soup_obj.to_str().unwrap()).unwrap());
    for mesh in &meshes {
        let (eprim, edepth) = embree(&script, mesh, size, dir.path());
        let cam = Camera::default_for(&mesh.bounds)
            .raygen(size, size)
            .unwrap();
        for kind in Kind::ALL {
            if kind == Kind::Naive && mesh.tris.len() > 4000 {
                continue; // the naive caster is checked against the others in crosscheck.rs
            }
            let acc = accel::build(kind, mesh, &BuildParams::default());
            let f = cpu::render(acc.as_ref(), &mesh.tris, &cam, &pool).frame;
            let (mut wrong, mut ties) = (Vec::new(), 0usize);
            for p in 0..f.pixels() {
                let (a, b) = (f.prim[p], eprim[p]);
                if a == b {
                    continue;
                }
                let tie =
                    a != MISS && b != MISS && (f.depth[p] - edepth[p]).abs() <= 1e-6 * edepth[p];
                if tie {
                    ties += 1;
                } else {
                    let (i, j) = (p as u32 % size, p as u32 / size);
                    let r = Ray64::from_ray(&cam.ray(i, j));
                    let exact = reference::exhaustive(&mesh.tris, &mesh.active, &r);
                    wrong.push(format!(
                        "pixel ({i}, {j}): prim {a} at {} against Embree's {b} at {} (float64: {exact:?})",
                        f.depth[p], edepth[p]
                    ));
                }
            }
            let allowed = ALLOWED
                .iter()
                .find(|(n, _)| *n == mesh.name)
                .map_or(0, |&(_, a)| a);
            eprintln!(
                "{} {}: of {} pixels, {ties} are ties and {} differ from Embree (allowed {allowed}) {wrong:?}",
                mesh.name,
                kind.name(),
                f.pixels(),
                wrong.len(),
            );
            assert!(
                wrong.len() <= allowed,
                "{} {}: {} pixels differ from Embree beyond ties (allowed {allowed}): {wrong:?}",
                mesh.name,
                kind.name(),
                wrong.len(),
            );
        }
    }
}

/// The skip rule (`common::skip`) on this test: with no python3 on the PATH the cross-check
/// cannot run; it then fails under CI and under `WATTCAST_REQUIRE_EMBREE=1`, and otherwise
/// passes with a SKIPPED line, recording itself in `WATTCAST_SKIP_LOG` either way.
#[test]
fn without_embree_the_cross_check_fails_under_ci_and_is_logged_otherwise() {
    let dir = tempfile::tempdir().unwrap();
    let run = |env: &[(&str, &str)]| {
        let log = dir.path().join("skipped");
        let _ = std::fs::remove_file(&log);
        let mut c = Command::new(std::env::current_exe().unwrap());
        c.args(["--exact", "structures_agree_with_embree", "--nocapture"])
            .env("PATH", dir.path().join("no-such-dir"))
            .env("WATTCAST_SKIP_LOG", &log)
            .env_remove("CI")
            .env_remove("WATTCAST_REQUIRE_EMBREE");
        for (k, v) in env {
            c.env(k, v);
        }
        let out = c.output().unwrap();
        let logged = std::fs::read_to_string(&log).unwrap_or_default();
        (out, logged)
    };
    let want = "embree::structures_agree_with_embree: python3 cannot import numpy and embreex";
    let (out, logged) = run(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains(&format!("SKIPPED {want}")), "{err}");
    assert!(
        logged.starts_with(want) && logged.lines().count() == 1,
        "{logged}"
    );
    for env in [
        &[("CI", "true")][..],
        &[("CI", "1")],
        &[("WATTCAST_REQUIRE_EMBREE", "1")],
        &[("CI", "false"), ("WATTCAST_REQUIRE_EMBREE", "1")],
    ] {
        let (out, logged) = run(env);
        let text = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{env:?}: passed: {text}");
        assert!(
            text.contains("fails instead of skipping"),
            "{env:?}: {text}"
        );
        assert!(logged.starts_with(want), "{env:?}: {logged}");
    }
    for env in [&[("CI", "false")][..], &[("CI", "0")], &[("CI", "")]] {
        let (out, _) = run(env);
        assert!(out.status.success(), "{env:?}");
    }
}
