//! The `EGL_DEFAULT_DISPLAY` path (EGLs without device enumeration: Android, some vendor
//! drivers), tested on Mesa with the enumeration forced off (`WATTCAST_EGL_NO_DEVICES=1`;
//! Mesa's default display needs `EGL_PLATFORM=surfaceless` without a window system), made
//! current surfaceless and on a 1x1 pbuffer (`WATTCAST_EGL_PBUFFER=1`): the bunny at 64x64
//! on the GPU unit gives the device path's primitive ids and distances, and `info` names the
//! path.
//!
//! One test in this file: it sets the process's environment between contexts, which no
//! other thread may read meanwhile.

mod common;

use common::{wattcast, with_gpu};
use wattcast::accel::{BuildParams, Built, Kind};
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::output::Frame;
use wattcast::gpu::context::EglPath;
use wattcast::gpu::{GpuOptions, GpuSession, GpuTarget};
use wattcast::scene::Mesh;

/// The bunny's BVH frame at 64x64 on `gpu`.
fn bunny_frame(gpu: &mut GpuSession, mesh: &Mesh, built: &Built, cam: &RayGen) -> Frame {
    gpu.render(mesh, GpuTarget::from(built), cam, &GpuOptions::default())
        .unwrap()
        .frame
}

/// Open a session with the environment `vars` set, render, and say how it was opened:
/// `(frame, path, pbuffer)`. The previous session is gone (each makes its context current).
fn default_display_frame(
    vars: &[(&str, &str)],
    mesh: &Mesh,
    built: &Built,
    cam: &RayGen,
) -> (Frame, EglPath, bool) {
    for (k, v) in vars {
        std::env::set_var(k, v);
    }
    let mut gpu = GpuSession::open().unwrap_or_else(|e| {
        panic!("the device path opened a context, the default display ({vars:?}) did not: {e}")
    });
    let f = bunny_frame(&mut gpu, mesh, built, cam);
    let (path, pbuffer) = (gpu.info().egl_path.clone(), gpu.info().pbuffer);
    (f, path, pbuffer)
}

#[test]
fn the_default_display_renders_the_device_paths_ids() {
    let mesh = wattcast::scene::resolve("bunny").unwrap();
    let built = Built::new(Kind::Bvh, &mesh, &BuildParams::default());
    let cam = Camera::default_for(&mesh.bounds).raygen(64, 64).unwrap();
    let mut want = None;
    with_gpu(|gpu| {
        assert_eq!(gpu.info().egl_path, EglPath::Devices);
        want = Some(bunny_frame(gpu, &mesh, &built, &cam));
    });
    let Some(want) = want else {
        return; // skipped by with_gpu's rule (a failure under CI)
    };
    assert!(want.hits() > 0, "the bunny is in view");
    if std::env::var_os("EGL_PLATFORM").is_none() {
        std::env::set_var("EGL_PLATFORM", "surfaceless");
    }
    let cases = [
        (vec![("WATTCAST_EGL_NO_DEVICES", "1")], false),
        (
            vec![
                ("WATTCAST_EGL_NO_DEVICES", "1"),
                ("WATTCAST_EGL_PBUFFER", "1"),
            ],
            true,
        ),
    ];
    for (vars, pbuffer) in cases {
        let (got, path, on_pbuffer) = default_display_frame(&vars, &mesh, &built, &cam);
        let why = "WATTCAST_EGL_NO_DEVICES=1".to_string();
        assert_eq!(path, EglPath::DefaultDisplay(why), "{vars:?}");
        assert_eq!(on_pbuffer, pbuffer, "{vars:?}");
        assert!(got.prim == want.prim, "{vars:?}: primitive ids differ");
        assert!(got.depth == want.depth, "{vars:?}: distances differ");
    }
    // `info` and `info --devices` (the binary inherits the environment) name the path.
    let info = wattcast(&["info"]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    assert!(
        text.contains("EGL display:       EGL_DEFAULT_DISPLAY (WATTCAST_EGL_NO_DEVICES=1), current on a 1x1 pbuffer"),
        "{text}"
    );
    let devices = wattcast(&["info", "--devices"]);
    let list = String::from_utf8_lossy(&devices.stdout);
    assert!(devices.status.success());
    assert!(
        list.lines().count() >= 1
            && list.lines().all(|l| l.starts_with(
                "#0 EGL_DEFAULT_DISPLAY (no device enumeration: WATTCAST_EGL_NO_DEVICES=1)"
            )),
        "{list}"
    );
}
