//! The GPU frame time leaves the read-back out: a GPU frame is timed from ray generation to
//! the shading pass (ended by the GPU timer or `glFinish`), and reading its targets back to
//! the CPU for the study's checks is timed apart (`readback_ms`). With the read-back slowed
//! on purpose (the test-only `WATTCAST_TEST_READBACK_DELAY_MS`), a bench cell's
//! `s_per_frame` stays where it was while its `readback_ms` grows by the delay; frames that
//! are not checked (`--check-every`) are not read back at all.
//!
//! Every test needs an EGL device (Mesa's llvmpipe will do). Without one it skips by the
//! rule of `common::skip`: it fails under CI or `WATTCAST_REQUIRE_GPU=1`.

mod common;

use common::{wattcast, with_gpu};
use std::path::Path;
use std::process::{Command, Output};
use wattcast::accel::bvh::Bvh;
use wattcast::base::camera::Camera;
use wattcast::gpu::{FrameClockKind, GpuOptions, GpuTarget};
use wattcast::study::results::{FrameRecord, Row, RunDir, Status};

/// The delay added to every read-back, in milliseconds. Not 30: a frame that follows a
/// sleep is slower by itself on a loaded machine (the renderer's threads wake to cores that
/// others took meanwhile, caches cold). On llvmpipe, with other builds running, the bunny's
/// 64x64 frames were up to 21 ms slower after 30 ms sleeps (4-16 ms frames). 100 ms keeps
/// that well inside the bound of half the delay, while a frame time that counted the
/// read-back would grow by the whole delay.
const DELAY_MS: f64 = 100.0;

/// Measured frames per cell.
const FRAMES: u64 = 8;

/// A bench of the bunny at 64x64 on `configs`, `FRAMES` frames a cell, into `out`, with
/// `WATTCAST_TEST_READBACK_DELAY_MS` set to `delay_ms` where given.
fn bench(out: &Path, configs: &str, check_every: u64, delay_ms: Option<f64>) -> Vec<Row> {
    let frames = FRAMES.to_string();
    let every = check_every.to_string();
    let args = [
        "bench",
        "--scenes",
        "bunny",
        "--configs",
        configs,
        "--sizes",
        "64",
        "--frames",
        &frames,
        "--warmup",
        "2",
        "--check-every",
        &every,
        "--idle",
        "0",
        "--meter",
        "none",
        "--no-figures",
        "--out",
        out.to_str().unwrap(),
    ];
    let mut cmd = Command::new(common::bin());
    cmd.args(args).env("RUST_LOG", "error");
    match delay_ms {
        Some(d) => cmd.env("WATTCAST_TEST_READBACK_DELAY_MS", d.to_string()),
        None => cmd.env_remove("WATTCAST_TEST_READBACK_DELAY_MS"),
    };
    let o: Output = cmd.output().expect("the binary runs");
    assert!(
        o.status.success(),
        "{args:?}: {:?}\n{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let rows = RunDir::open(out).unwrap().results().unwrap();
    for r in &rows {
        assert_eq!(r.status, Status::Ok, "{}: {}", r.id(), r.reason);
    }
    rows
}

fn frames(out: &Path, r: &Row) -> Vec<FrameRecord> {
    RunDir::open(out).unwrap().frames(&r.id()).unwrap()
}

/// The cell's time figures come from its frames' own times, on the clock it names.
fn assert_times_from_frames(out: &Path, r: &Row) {
    let f = frames(out, r);
    assert_eq!(f.len() as u64, FRAMES, "{}", r.id());
    let clock = r
        .frame_clock
        .unwrap_or_else(|| panic!("{}: no clock", r.id()));
    let mut sum = 0.0;
    for x in &f {
        assert_eq!(x.frame_clock, Some(clock), "{} frame {}", r.id(), x.frame);
        let want = match clock {
            FrameClockKind::GpuTimer => x.gpu_ms.unwrap(),
            FrameClockKind::Finish => x.trace_ms,
        };
        assert_eq!(x.frame_ms, Some(want), "{} frame {}", r.id(), x.frame);
        sum += want;
    }
    let spf = r.s_per_frame.unwrap();
    assert!(
        (spf - sum * 1e-3 / FRAMES as f64).abs() <= 1e-12 * spf,
        "{}",
        r.id()
    );
    assert!((r.fps.unwrap() * spf - 1.0).abs() < 1e-9, "{}", r.id());
    let mrays = r.pixels as f64 / spf / 1e6;
    assert!(
        (r.mrays_per_s.unwrap() - mrays).abs() <= 1e-9 * mrays,
        "{}",
        r.id()
    );
}

#[test]
fn a_slow_read_back_leaves_the_frame_time_alone() {
    with_gpu(|_| {
        let t = tempfile::tempdir().unwrap();
        let (plain_dir, slow_dir) = (t.path().join("plain"), t.path().join("slow"));
        let plain = bench(&plain_dir, "gpu-bvh,opengl", 1, None);
        let slow = bench(&slow_dir, "gpu-bvh,opengl", 1, Some(DELAY_MS));
        assert_eq!(plain.len(), 2);
        for (p, s) in plain.iter().zip(&slow) {
            let id = p.id();
            assert_eq!(id, s.id());
            assert_times_from_frames(&plain_dir, p);
            assert_times_from_frames(&slow_dir, s);
            assert_eq!(
                (p.checked_frames, s.checked_frames),
                (Some(FRAMES), Some(FRAMES))
            );
            let (rp, rs) = (p.readback_ms.unwrap(), s.readback_ms.unwrap());
            let (tp, ts) = (p.s_per_frame.unwrap() * 1e3, s.s_per_frame.unwrap() * 1e3);
            eprintln!(
                "{id}: frame {tp:.2} ms -> {ts:.2} ms, read-back {rp:.2} ms -> {rs:.2} ms ({:?})",
                s.frame_clock
            );
            // Every frame of the slow run carries the delay in its read-back ...
            for f in frames(&slow_dir, s) {
                let rb = f.readback_ms.unwrap();
                assert!(rb >= DELAY_MS, "{id} frame {}: read-back {rb} ms", f.frame);
            }
            assert!(rs - rp >= 0.8 * DELAY_MS, "{id}: read-back {rp} -> {rs} ms");
            // ... and the cell's wall time holds it (the delay did run inside the cell) ...
            let grew = (s.seconds.unwrap() - p.seconds.unwrap()) * 1e3;
            assert!(
                grew >= 0.8 * DELAY_MS * FRAMES as f64,
                "{id}: the cell's wall time grew by {grew} ms only"
            );
            // ... but not its frame time: the two runs' frames are within noise of each
            // other, much less than the delay apart.
            assert!(
                (ts - tp).abs() < 0.5 * DELAY_MS,
                "{id}: frame time {tp} ms without the delay, {ts} ms with it"
            );
            // The hits and work of the same frames are the same.
            assert_eq!(p.hits_per_frame, s.hits_per_frame, "{id}");
            assert_eq!(p.iterations_per_ray, s.iterations_per_ray, "{id}");
        }
    });
}

#[test]
fn only_every_nth_frame_is_read_back() {
    with_gpu(|_| {
        let t = tempfile::tempdir().unwrap();
        let (every1, every4) = (t.path().join("every1"), t.path().join("every4"));
        let all = bench(&every1, "gpu-bvh", 1, None);
        let some = bench(&every4, "gpu-bvh", 4, None);
        let s = RunDir::open(&every4).unwrap().settings().unwrap();
        assert_eq!(s.check_every, 4, "saved in settings.json");
        let (a, r) = (&all[0], &some[0]);
        assert_eq!(r.checked_frames, Some(2), "frames 0 and 4 of 8");
        let f = frames(&every4, r);
        for x in &f {
            let checked = x.frame % 4 == 0;
            assert_eq!(x.checked, checked, "frame {}", x.frame);
            assert_eq!(x.readback_ms.is_some(), checked, "frame {}", x.frame);
            assert_eq!(x.hits.is_some(), checked, "frame {}", x.frame);
            assert_eq!(x.work.is_some(), checked, "frame {}", x.frame);
            assert_eq!(x.unfinished.is_some(), checked, "frame {}", x.frame);
            assert_eq!(x.work_p50.is_some(), checked, "frame {}", x.frame);
            assert!(
                x.frame_ms.is_some() && x.passes.is_some(),
                "frame {}",
                x.frame
            );
        }
        // frames.csv leaves the read-back empty where there was none.
        let text =
            std::fs::read_to_string(every4.join("frames").join(format!("{}.csv", r.id()))).unwrap();
        let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
        let k = header.iter().position(|&c| c == "readback_ms").unwrap();
        let second: Vec<&str> = text.lines().nth(2).unwrap().split(',').collect();
        assert_eq!(second[k], "", "frame 1 was not read back");
        // The checked frames' figures are those of the same frames read back every time.
        let fa = frames(&every1, a);
        let hits = |v: &[FrameRecord]| -> Vec<Option<u64>> {
            v.iter()
                .filter(|x| x.frame % 4 == 0)
                .map(|x| x.hits)
                .collect()
        };
        assert_eq!(hits(&f), hits(&fa));
        let mean = (fa[0].hits.unwrap() + fa[4].hits.unwrap()) as f64 / 2.0;
        assert_eq!(r.hits_per_frame, Some(mean));
        // A resume must keep the setting.
        let o = wattcast(&[
            "bench",
            "--resume",
            every4.to_str().unwrap(),
            "--check-every",
            "2",
        ]);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains("--check-every 2 (saved: 4)"), "{e}");
    });
}

#[test]
fn a_frame_not_read_back_has_no_pixels_and_no_read_back_time() {
    with_gpu(|gpu| {
        let mesh = wattcast::scene::resolve("bunny").unwrap();
        let bvh = Bvh::build(&mesh);
        let cam = Camera::default_for(&mesh.bounds).raygen(48, 40).unwrap();
        let read = GpuOptions::default();
        let unread = GpuOptions {
            read_back: false,
            ..GpuOptions::default()
        };
        for target in [GpuTarget::Bvh(&bvh), GpuTarget::Raster] {
            let a = gpu.render(&mesh, target, &cam, &read).unwrap();
            let b = gpu.render(&mesh, target, &cam, &unread).unwrap();
            let c = gpu.render(&mesh, target, &cam, &read).unwrap();
            assert!(a.read_back && !b.read_back);
            assert!(a.readback_ms > 0.0, "{}", a.readback_ms);
            assert_eq!(b.readback_ms, 0.0);
            assert_eq!((b.frame.width, b.frame.height), (48, 40));
            assert!(b.frame.prim.is_empty() && b.frame.depth.is_empty());
            assert!(b.frame.cost.is_empty() && b.frame.rgba.is_empty());
            assert!(b.unfinished_px.is_empty());
            assert_eq!((b.passes, b.unfinished), (a.passes, a.unfinished));
            // A frame read back after one that was not is the same, bit for bit.
            assert!(a.frame.prim == c.frame.prim && a.frame.rgba == c.frame.rgba);
            assert!(a.frame.depth.iter().map(|d| d.to_bits()).eq(c
                .frame
                .depth
                .iter()
                .map(|d| d.to_bits())));
            assert_eq!(a.frame.prim.len(), 48 * 40);
        }
    });
}

#[test]
fn render_repeat_times_every_gpu_frame() {
    with_gpu(|_| {
        for unit in ["gpu", "raster"] {
            let args = [
                "render", "--unit", unit, "--scene", "bunny", "--size", "48x40", "--repeat", "3",
                "--json",
            ];
            let r = common::wattcast_json(&args);
            assert_eq!(r["repeat"], 3, "{unit}");
            let frame = r["frame_ms"].as_f64().unwrap();
            let want = match r["frame_clock"].as_str().unwrap() {
                "gpu-timer" => r["gpu_ms"].as_f64().unwrap(),
                "finish" => r["wall_ms"].as_f64().unwrap(),
                c => panic!("{unit}: clock {c}"),
            };
            assert_eq!(frame, want, "{unit}");
            assert!(r["readback_ms"].as_f64().unwrap() > 0.0, "{unit}");
            let mrays = 48.0 * 40.0 / frame / 1e3;
            assert!((r["mrays_per_s"].as_f64().unwrap() - mrays).abs() <= 1e-9 * mrays);
            let hits = r["hits"].as_u64().unwrap();
            assert!(hits > 0, "{unit}: the last frame read back, {hits} hits");
        }
    });
}
