//! Agreement with an independent ray caster: Intel Embree through the reference script in
//! `../shared/tools/embree-reference` (or `$WATTCAST_EMBREE_REF`), which casts the same
//! camera convention in its own code. For every built-in scene and a mesh wattcast has never
//! seen, at 512 x 512, the four structures' primitive ids must agree with Embree's on at
//! least 99.99% of pixels, the rest being ties (both hit, distances within a relative 1e-6)
//! or single-pixel edge cases the two intersection tests decide differently.
//!
//! Needs python3 with numpy and embreex (tools/setup installs them); without them the test
//! says so loudly and passes, unless WATTCAST_REQUIRE_EMBREE=1.

use std::path::PathBuf;
use std::process::Command;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::Camera;
use wattcast::base::geom::MISS;
use wattcast::base::output::read_npy;
use wattcast::cpu;
use wattcast::scene::{self, Mesh};

fn script() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("WATTCAST_EMBREE_REF") {
        return Some(PathBuf::from(p));
    }
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/tools/embree-reference");
    p.exists().then_some(p)
}

fn skip(why: &str) {
    if std::env::var("WATTCAST_REQUIRE_EMBREE").as_deref() == Ok("1") {
        panic!("the Embree cross-check cannot run: {why}");
    }
    // Written to the process's stderr directly: the test harness captures eprintln!.
    use std::io::Write;
    let _ = writeln!(
        std::io::stderr(),
        "\n*** SKIPPED: Embree cross-check: {why} ***\n"
    );
}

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
    let Some(script) = script() else {
        return skip("../shared/tools/embree-reference not found (set WATTCAST_EMBREE_REF)");
    };
    if !embree_available() {
        return skip("python3 cannot import numpy and embreex (run tools/setup)");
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
            let (mut wrong, mut ties) = (0usize, 0usize);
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
                    wrong += 1;
                }
            }
            let share = wrong as f64 / f.pixels() as f64;
            eprintln!(
                "{} {}: of {} pixels, {ties} are ties and {wrong} differ from Embree",
                mesh.name,
                kind.name(),
                f.pixels()
            );
            assert!(
                share <= 1e-4,
                "{} {}: {wrong} pixels ({:.4}%) differ from Embree",
                mesh.name,
                kind.name(),
                share * 100.0
            );
        }
    }
}
