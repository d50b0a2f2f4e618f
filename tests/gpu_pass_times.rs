//! Where the time goes (`GpuFrame::pass_times`): the GPU time of a frame of either pipeline
//! by pass kind, from timestamp counters between the passes. Its bookkeeping is checked,
//! not the speed: the kinds sum to the frame's GPU time within 5 %, and each kind that ran
//! took some time. GPU tests: skipped (failed under CI) without a GPU.

mod common;

use common::with_gpu;
use wattcast::accel::bvh::Bvh;
use wattcast::accel::grid::Grid;
use wattcast::accel::BuildParams;
use wattcast::base::camera::Camera;
use wattcast::gpu::context::TimerKind;
use wattcast::gpu::{GpuOptions, GpuTarget, PassKind};
use wattcast::scene;

#[test]
fn pass_kinds_sum_to_the_frame_s_gpu_time() {
    with_gpu(|s| {
        let stamps = s.info().timer_query && s.info().timer == TimerKind::Timestamp;
        for name in ["bunny", "toys"] {
            let mesh = scene::resolve(name).unwrap();
            let p = BuildParams::default();
            let (bvh, grid) = (Bvh::build_with(&mesh, &p), Grid::build(&mesh, &p));
            let c = Camera::default_for(&mesh.bounds).raygen(256, 256).unwrap();
            for (target, sname) in [
                (GpuTarget::Bvh(&bvh), "bvh"),
                (GpuTarget::Grid(&grid), "grid"),
            ] {
                let few = GpuOptions {
                    iters_per_pass: 32,
                    tiles: 2,
                    ..Default::default()
                };
                for (o, oname) in [
                    (GpuOptions::improved(), "improved"),
                    (few, "32 iters, 2 tiles"),
                ] {
                    let what = format!("{name} {sname} {oname}");
                    let f = s.render(&mesh, target, &c, &o).unwrap();
                    let (Some(gpu), true) = (f.gpu_ms, stamps) else {
                        assert!(
                            f.pass_times.is_none(),
                            "{what}: pass times without timestamps"
                        );
                        continue;
                    };
                    let t = f
                        .pass_times
                        .unwrap_or_else(|| panic!("{what}: no pass times"));
                    let sum = t.total_ms();
                    println!("{what}: frame {gpu:.3} ms, kinds {t:?}");
                    assert!(
                        (sum - gpu).abs() <= 0.05 * gpu,
                        "{what}: kinds sum to {sum:.3} ms, the frame {gpu:.3} ms ({t:?})"
                    );
                    for k in PassKind::ALL {
                        assert!(t.get(k) > 0.0, "{what}: {k:?} ran but took {} ms", t.get(k));
                    }
                    assert!(
                        f.passes > 1 || oname == "improved",
                        "{what}: {} passes",
                        f.passes
                    );
                }
            }
        }
    });
}

/// A frame without shading has no shading time; the raster baseline has no pass times.
#[test]
fn kinds_that_did_not_run_take_no_time() {
    with_gpu(|s| {
        let mesh = scene::resolve("toys").unwrap();
        let bvh = Bvh::build_with(&mesh, &BuildParams::default());
        let c = Camera::default_for(&mesh.bounds).raygen(64, 64).unwrap();
        let o = GpuOptions {
            shade: false,
            ..Default::default()
        };
        let f = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &o).unwrap();
        if let Some(t) = f.pass_times {
            assert_eq!(t.shade_ms, 0.0, "{t:?}");
            assert!(t.trace_ms > 0.0 && t.raygen_ms > 0.0, "{t:?}");
        }
        let r = s.render(&mesh, GpuTarget::Raster, &c, &o).unwrap();
        assert!(r.pass_times.is_none());
    });
}

/// The compute pipeline's frame by kind: its one dispatch (ray generation included) under
/// `Trace`, its shading dispatch under `Shade`, no ray generation pass and no mark passes;
/// the two sum to the frame's GPU time within 5 %. Where the context has no compute
/// shaders the frame is refused, as `tests/gpu_compute.rs` checks.
#[test]
fn compute_pass_kinds_sum_to_the_frame_s_gpu_time() {
    with_gpu(|s| {
        if wattcast::gpu::program::compute_available(s.info()).is_err() {
            return common::skip(
                common::Need::Gpu,
                &common::this_test(),
                "this context has no compute shaders",
            );
        }
        let stamps = s.info().timer_query && s.info().timer == TimerKind::Timestamp;
        for name in ["bunny", "toys"] {
            let mesh = scene::resolve(name).unwrap();
            let bvh = Bvh::build_with(&mesh, &BuildParams::default());
            let c = Camera::default_for(&mesh.bounds).raygen(256, 256).unwrap();
            let o = GpuOptions {
                pipeline: wattcast::gpu::GpuPipeline::Compute,
                ..GpuOptions::improved()
            };
            let f = s.render(&mesh, GpuTarget::Bvh(&bvh), &c, &o).unwrap();
            let (Some(gpu), true) = (f.gpu_ms, stamps) else {
                assert!(
                    f.pass_times.is_none(),
                    "{name}: pass times without timestamps"
                );
                continue;
            };
            let t = f
                .pass_times
                .unwrap_or_else(|| panic!("{name}: no pass times"));
            println!("{name} compute: frame {gpu:.3} ms, kinds {t:?}");
            let sum = t.total_ms();
            assert!(
                (sum - gpu).abs() <= 0.05 * gpu,
                "{name}: kinds sum to {sum:.3} ms, the frame {gpu:.3} ms ({t:?})"
            );
            assert!(t.trace_ms > 0.0 && t.shade_ms > 0.0, "{name}: {t:?}");
            assert_eq!((t.raygen_ms, t.mark_ms), (0.0, 0.0), "{name}: {t:?}");
        }
    });
}
