//! The GPU unit's fallbacks for drivers without a feature, forced on any driver: without
//! float blending (`WATTCAST_GL_NO_FLOAT_BLEND=1`, as OpenGL ES without
//! `GL_EXT_float_blend`) the raster cost map counts through the stencil buffer into RGBA8
//! and gives the float path's counts, past 255 fragments a pixel too; without timestamps
//! (`WATTCAST_GL_NO_TIMESTAMP=1`, as ES drivers whose `GL_TIMESTAMP` has 0 bits) frames are
//! timed with `GL_TIME_ELAPSED` and a time is reported only where it can be right.
//!
//! One test in this file: it sets the process's environment between contexts, which no
//! other thread may read meanwhile.

mod common;

use common::with_gpu_as;
use glam::Vec3;
use wattcast::base::camera::{Camera, RayGen};
use wattcast::base::geom::Triangle;
use wattcast::gpu::context::{GlApi, Selection, TimerKind};
use wattcast::gpu::{GpuOptions, GpuTarget};
use wattcast::scene::Mesh;

/// Layers of one large triangle stacked along the view (z from 0 down by 1e-5 each):
/// every pixel it covers is covered `n` times.
fn stack(n: usize) -> Mesh {
    let tris = (0..n)
        .map(|k| {
            let z = -(k as f32) * 1e-5;
            Triangle::new(
                Vec3::new(-1.0, -1.0, z),
                Vec3::new(1.0, -1.0, z),
                Vec3::new(-1.0, 1.0, z),
            )
        })
        .collect();
    Mesh::new("stack", "test", tris).unwrap()
}

fn view(mesh: &Mesh, size: u32) -> RayGen {
    Camera::default_for(&mesh.bounds)
        .raygen(size, size)
        .unwrap()
}

/// What a session of `sel` gives: the raster cost maps of `meshes`, whether it blends
/// floats, its timer, and `(gpu_ms, wall_ms)` of a ray-cast frame.
type Seen = (Vec<Vec<u32>>, bool, TimerKind, (Option<f64>, f64));

fn session(sel: &Selection, meshes: &[Mesh]) -> Option<Seen> {
    let mut seen = None;
    with_gpu_as(sel, |gpu| {
        let costs = meshes
            .iter()
            .map(|m| {
                let f = gpu.render(m, GpuTarget::Raster, &view(m, 48), &GpuOptions::default());
                f.unwrap().frame.cost
            })
            .collect();
        let m = &meshes[0];
        let f = gpu
            .render(m, GpuTarget::Naive, &view(m, 8), &GpuOptions::default())
            .unwrap();
        let i = gpu.info();
        seen = Some((costs, i.float_blend, i.timer, (f.gpu_ms, f.wall_ms)));
    });
    seen
}

#[test]
fn forced_fallbacks_count_and_time_frames_as_the_default_paths() {
    // Timer selection: timestamps where they have bits, else elapsed time, else none.
    assert_eq!(TimerKind::choose(true, 64, 64), TimerKind::Timestamp);
    assert_eq!(TimerKind::choose(true, 0, 64), TimerKind::Elapsed);
    assert_eq!(TimerKind::choose(true, 0, 0), TimerKind::None);
    assert_eq!(TimerKind::choose(false, 64, 64), TimerKind::None);

    let layers = 520;
    let meshes = [stack(layers), wattcast::scene::resolve("bunny").unwrap()];
    for api in [GlApi::Core, GlApi::Es] {
        let sel = Selection {
            api: Some(api),
            ..Default::default()
        };
        let Some((want, _, timer, _)) = session(&sel, &meshes) else {
            return; // skipped by with_gpu_as's rule (a failure under CI)
        };
        let stacked = want[0].iter().filter(|&&c| c == layers as u32).count();
        assert!(
            stacked > 48 * 48 / 8,
            "{api:?}: {stacked} pixels see every layer"
        );
        assert_eq!(want[0].iter().max(), Some(&(layers as u32)), "{api:?}");

        std::env::set_var("WATTCAST_GL_NO_FLOAT_BLEND", "1");
        std::env::set_var("WATTCAST_GL_NO_TIMESTAMP", "1");
        let (got, blends, forced_timer, (gpu_ms, wall_ms)) = session(&sel, &meshes).unwrap();
        std::env::remove_var("WATTCAST_GL_NO_FLOAT_BLEND");
        std::env::remove_var("WATTCAST_GL_NO_TIMESTAMP");
        assert!(!blends, "{api:?}: float blending forced off");
        for (k, (a, b)) in want.iter().zip(&got).enumerate() {
            assert!(
                a == b,
                "{api:?}: the cost map of mesh {k} differs without float blending"
            );
        }
        assert_ne!(forced_timer, TimerKind::Timestamp, "{api:?}");
        if timer == TimerKind::Timestamp {
            assert_eq!(forced_timer, TimerKind::Elapsed, "{api:?}");
        }
        // GL_TIME_ELAPSED (Mesa 22's llvmpipe gives the end timestamp): reported only where
        // it fits the wall time.
        if let Some(ms) = gpu_ms {
            assert!(
                ms > 0.0 && ms <= wall_ms * 1.05 + 0.5,
                "{api:?}: {ms} of {wall_ms} ms"
            );
        }
    }
}
