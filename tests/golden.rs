//! Golden CPU renders of every built-in scene (96 x 96, frame 20 of the default turn).
//!
//! Tolerance: the primitive ids must equal the golden ones on at least 99.9% of pixels and
//! the grey levels may differ by more than 2 on at most 0.1% of pixels (room for a
//! different float rounding on another CPU, nothing more). Regenerate with
//! `WATTCAST_BLESS=1 cargo test --test golden` after a deliberate change, and look at the
//! images before committing them.

mod common;

use std::path::PathBuf;
use wattcast::accel::{self, BuildParams, Kind};
use wattcast::base::camera::Camera;
use wattcast::cpu;
use wattcast::scene;

/// `tests/golden` of the checkout, or of `WATTCAST_TEST_ROOT` (a GPU bundle's folder: the
/// bundle's tests run on machines without the build tree).
fn golden_dir() -> PathBuf {
    common::root().join("tests/golden")
}

#[test]
fn cpu_renders_match_golden() {
    let bless = std::env::var("WATTCAST_BLESS").as_deref() == Ok("1");
    let pool = cpu::pool(None).unwrap();
    let size = 96;
    for name in scene::builtin::NAMES {
        let mesh = scene::resolve(name).unwrap();
        let cam = Camera::default_for(&mesh.bounds)
            .rotated(20.0)
            .raygen(size, size)
            .unwrap();
        // Every structure renders the same image; the golden file is the BVH's.
        let frames: Vec<_> = [Kind::Grid, Kind::Kd, Kind::Bvh]
            .iter()
            .map(|&k| {
                let acc = accel::build(k, &mesh, &BuildParams::default());
                cpu::render(acc.as_ref(), &mesh.tris, &cam, &pool).frame
            })
            .collect();
        let png = golden_dir().join(format!("cpu-{name}.png"));
        let ids = golden_dir().join(format!("cpu-{name}-prim.npy"));
        if bless {
            std::fs::create_dir_all(golden_dir()).unwrap();
            wattcast::base::output::write_png(&png, &frames[2]).unwrap();
            wattcast::base::output::write_prim_npy(&ids, &frames[2]).unwrap();
            eprintln!("blessed {}", png.display());
            continue;
        }
        let want = image::open(&png)
            .unwrap_or_else(|e| panic!("{}: {e} (bless with WATTCAST_BLESS=1)", png.display()))
            .to_rgba8();
        let (want_ids, _) = wattcast::base::output::read_npy::<u32>(&ids).unwrap();
        for (k, f) in frames.iter().enumerate() {
            let n = f.pixels();
            let id_diff = f.prim.iter().zip(&want_ids).filter(|(a, b)| a != b).count();
            let grey_diff = f
                .rgba
                .chunks(4)
                .zip(want.as_raw().chunks(4))
                .filter(|(a, b)| (a[0] as i32 - b[0] as i32).abs() > 2)
                .count();
            assert!(
                id_diff * 1000 <= n,
                "{name} structure {k}: {id_diff} of {n} ids differ from golden"
            );
            assert!(
                grey_diff * 1000 <= n,
                "{name} structure {k}: {grey_diff} of {n} pixels differ from golden"
            );
        }
    }
}
