//! `wattcast view` end to end: without a display it fails with one line; under Xvfb (Debian's
//! `xvfb`, with Mesa) a scripted run's screenshot matches `wattcast render` of the same frame,
//! and real key and mouse events sent with `xdotool` (Debian's `xdotool`) drive every binding,
//! checked through the window title, which carries the viewer's status.
//!
//! Screenshot tolerance: a pixel differs when any RGBA channel differs by more than 2 (of
//! 255); at most 0.1% of the pixels may differ. The viewer and `render` run the same code on
//! the same device, so the frames are expected to be identical (and are, with Mesa's
//! llvmpipe); the margin only absorbs a driver that is not bit-reproducible across contexts.
//! The CPU variant must match exactly.
//!
//! Tests that need Xvfb, xdotool or (for the GPU screenshot) a GL context skip by the rule
//! of `common::skip`: a loud SKIPPED line, or a failure under CI (and, for the GL context,
//! under `WATTCAST_REQUIRE_GPU=1`).

mod common;

use common::{skip, Need};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_wattcast");

fn have(tool: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// An Xvfb server of our own, on the display number it picked (`-displayfd`), killed on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Option<Xvfb> {
        if !have("Xvfb") {
            return None;
        }
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1280x1024x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .ok()?;
        let mut line = String::new();
        BufReader::new(child.stdout.take()?)
            .read_line(&mut line)
            .ok()?;
        let n: u32 = line.trim().parse().ok()?;
        Some(Xvfb {
            child,
            display: format!(":{n}"),
        })
    }

    fn cmd(&self, prog: &str) -> Command {
        let mut c = Command::new(prog);
        c.env("DISPLAY", &self.display)
            .env_remove("WAYLAND_DISPLAY")
            .env("RUST_LOG", "error");
        c
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn xvfb_or_skip(test: &str) -> Option<Xvfb> {
    let x = Xvfb::start();
    if x.is_none() {
        skip(
            Need::Tool,
            test,
            "Xvfb is not installed or did not start (Debian: apt-get install xvfb; tools/setup)",
        );
    }
    x
}

fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn without_a_display_it_fails_with_one_line_naming_render() {
    let out = Command::new(BIN)
        .args(["view", "--scene", "triangle", "--frames", "1"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let (_, err) = text(&out);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("wattcast render"), "{err}");
    assert!(lines[0].contains("display"), "{err}");
}

#[test]
fn bad_arguments_exit_2() {
    for args in [
        &["view", "--unit", "tpu"][..],
        &["view", "--structure", "octree"],
        &["view", "--size", "12x"],
        &["view", "--frames", "0"],
        &["view", "--scene", "no-such-scene"],
        &["view", "--screenshot", "x.png"],
    ] {
        let out = Command::new(BIN).args(args).output().unwrap();
        let (_, err) = text(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

/// Run `view ... --frames N --screenshot`, then the `render` command it printed for that
/// frame, and return (screenshot, render) as RGBA images with the printed line.
fn shot_and_render(
    x: &Xvfb,
    dir: &Path,
    view_args: &[&str],
) -> (image::RgbaImage, image::RgbaImage, String) {
    let shot = dir.join("shot.png");
    let out = x
        .cmd(BIN)
        .arg("view")
        .args(view_args)
        .arg("--screenshot")
        .arg(&shot)
        .output()
        .unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "view failed: {o}\n{e}");
    let line = o
        .lines()
        .find(|l| l.starts_with("screenshot "))
        .unwrap_or_else(|| panic!("no screenshot line in {o}"))
        .to_string();
    let cmd = line
        .split("the same image: wattcast ")
        .nth(1)
        .expect("the render command");
    let want = dir.join("render.png");
    let mut args: Vec<String> = cmd.split_whitespace().map(str::to_string).collect();
    assert_eq!(args.pop().as_deref(), Some("F.png"), "{cmd}");
    let out = Command::new(BIN)
        .args(&args)
        .arg(&want)
        .env("RUST_LOG", "error")
        .output()
        .unwrap();
    let (o, e) = text(&out);
    assert!(out.status.success(), "render failed: {o}\n{e}");
    let a = image::open(&shot).unwrap().to_rgba8();
    let b = image::open(&want).unwrap().to_rgba8();
    (a, b, line)
}

/// Pixels whose channels differ by more than 2.
fn differing(a: &image::RgbaImage, b: &image::RgbaImage) -> usize {
    assert_eq!(a.dimensions(), b.dimensions());
    a.pixels()
        .zip(b.pixels())
        .filter(|(p, q)| p.0.iter().zip(q.0.iter()).any(|(x, y)| x.abs_diff(*y) > 2))
        .count()
}

#[test]
fn gpu_screenshot_matches_render_of_the_same_frame() {
    let test = "gpu_screenshot_matches_render_of_the_same_frame";
    let Some(x) = xvfb_or_skip(test) else { return };
    let info = Command::new(BIN).arg("info").output().unwrap();
    if !info.status.success() {
        let why = format!(
            "the GPU unit is unavailable here (`wattcast info` fails: {})",
            String::from_utf8_lossy(&info.stderr).trim()
        );
        return skip(Need::Gpu, test, &why);
    }
    let d = tempfile::tempdir().unwrap();
    let (a, b, line) = shot_and_render(
        &x,
        d.path(),
        &[
            "--scene",
            "bunny",
            "--structure",
            "bvh",
            "--unit",
            "gpu",
            "--frames",
            "5",
        ],
    );
    // Frames 0..4 were rendered, turning 1 degree each: the screenshot is frame 4.
    assert!(line.contains(": frame 4 "), "{line}");
    assert!(line.contains("--frame 4 "), "{line}");
    assert_eq!(a.dimensions(), (512, 512));
    let n = differing(&a, &b);
    let total = (a.width() * a.height()) as usize;
    let _ = writeln!(
        std::io::stderr(),
        "view --frames 5 vs render --frame 4 (gpu bvh, bunny): {n} of {total} pixels differ"
    );
    assert!(
        n * 1000 <= total,
        "{n} of {total} pixels differ (limit 0.1%)"
    );
    // Not a black frame.
    assert!(a.pixels().filter(|p| p.0[0] > 0).count() > total / 10);
}

#[test]
fn cpu_screenshot_is_render_of_the_same_frame_exactly() {
    let Some(x) = xvfb_or_skip("cpu_screenshot_is_render_of_the_same_frame_exactly") else {
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let (a, b, line) = shot_and_render(
        &x,
        d.path(),
        &[
            "--scene",
            "toys",
            "--unit",
            "cpu",
            "--structure",
            "kd",
            "--size",
            "160x120",
            "--frames",
            "3",
        ],
    );
    assert!(line.contains("--frame 2 "), "{line}");
    assert_eq!(a.dimensions(), (160, 120));
    assert!(a == b, "{} pixels differ", differing(&a, &b));
}

/// The viewer, interactive, driven with xdotool.
struct Viewer<'a> {
    x: &'a Xvfb,
    child: Child,
    wid: String,
}

impl Viewer<'_> {
    fn xdo(&self, args: &[&str]) -> String {
        let out = self.x.cmd("xdotool").args(args).output().unwrap();
        String::from_utf8_lossy(&out.stdout).trim().to_string()
    }

    fn title(&self) -> String {
        self.xdo(&["getwindowname", &self.wid])
    }

    /// Wait until the title satisfies `ok` (20 s at most).
    fn until(&self, what: &str, ok: impl Fn(&str) -> bool) -> String {
        let t0 = Instant::now();
        loop {
            let t = self.title();
            if ok(&t) {
                return t;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(20),
                "waited 20 s for {what}; title: {t}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn key(&self, k: &str, what: &str, ok: impl Fn(&str) -> bool) -> String {
        self.xdo(&["key", "--clearmodifiers", k]);
        self.until(&format!("{what} after key {k}"), ok)
    }
}

impl Drop for Viewer<'_> {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The number after `word ` in the title.
fn num(t: &str, word: &str) -> f64 {
    let i = t
        .find(&format!("{word} "))
        .unwrap_or_else(|| panic!("no {word} in {t}"));
    t[i + word.len() + 1..]
        .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
        .next()
        .unwrap()
        .parse()
        .unwrap_or_else(|_| panic!("{word} in {t}"))
}

#[test]
fn real_key_and_mouse_events_drive_every_binding() {
    let test = "real_key_and_mouse_events_drive_every_binding";
    let Some(x) = xvfb_or_skip(test) else { return };
    if !have("xdotool") {
        return skip(
            Need::Tool,
            test,
            "xdotool is not installed (Debian: apt-get install xdotool; tools/setup)",
        );
    }
    let d = tempfile::tempdir().unwrap();
    let child = x
        .cmd(BIN)
        .args([
            "view",
            "--scene",
            "triangle",
            "--unit",
            "cpu",
            "--structure",
            "bvh",
            "--size",
            "128x128",
        ])
        .current_dir(d.path())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut v = Viewer {
        x: &x,
        child,
        wid: String::new(),
    };
    let t0 = Instant::now();
    while v.wid.is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(20), "no viewer window");
        std::thread::sleep(Duration::from_millis(100));
        v.wid = v
            .xdo(&["search", "--name", "^wattcast"])
            .lines()
            .next()
            .unwrap_or("")
            .to_string();
    }
    v.xdo(&["windowfocus", "--sync", &v.wid]);
    v.until("a first frame", |t| {
        t.contains(" fps") && !t.contains("- fps")
    });
    assert!(v.title().contains("3 cpu bvh | triangle | 128x128"));

    // The key list, opened and closed three ways.
    let keys_on = |t: &str| t.contains("| keys | h: keys");
    v.key("h", "the key list", keys_on);
    v.key("h", "the key list closed", |t| !keys_on(t));
    v.key("F1", "the key list", keys_on);
    v.key("Escape", "the key list closed (not quit)", |t| !keys_on(t));

    // Keys 1-9: every configuration (each must also render: frames keep coming, or, where
    // the GPU unit is missing, an error line says so).
    let labels = [
        "1 cpu grid",
        "2 cpu kd",
        "3 cpu bvh",
        "4 cpu naive",
        "5 gpu grid",
        "6 gpu kd",
        "7 gpu bvh",
        "8 gpu naive",
        "9 raster",
    ];
    for (k, label) in labels.iter().enumerate().rev() {
        let key = (k + 1).to_string();
        v.key(&key, label, |t| {
            t.starts_with(&format!("wattcast | {label} |"))
        });
        v.until(&format!("{label} on screen"), |t| {
            !t.contains("| showing ") || t.contains("error:")
        });
    }

    // Auto-rotation off and on; the arrows orbit.
    let t = v.key("space", "still", |t| t.contains(" still"));
    let rot = num(&t, "rot");
    v.key("Left", "turned 5 degrees", |t| num(t, "rot") == rot + 5.0);
    v.key("Up", "pitched 5 degrees", |t| t.contains("pitch 5 "));
    v.key("space", "auto", |t| t.contains(" auto"));
    v.until("rotating", |t| num(t, "rot") > rot + 6.0);

    // Wheel and + - zoom; a left drag orbits.
    v.xdo(&["mousemove", "--window", &v.wid, "100", "100"]);
    v.xdo(&["click", "4"]);
    // (One click may come as one or two wheel steps, depending on the X input path.)
    let t = v.until("zoomed in by the wheel", |t| num(t, "zoom") < 0.95);
    let z = num(&t, "zoom");
    v.key("minus", "zoomed out", |t| num(t, "zoom") > z + 0.05);
    v.key("plus", "zoomed in", |t| (num(t, "zoom") - z).abs() < 0.005);
    v.xdo(&["mousedown", "1"]);
    v.xdo(&["mousemove", "--window", &v.wid, "100", "150"]);
    v.xdo(&["mouseup", "1"]);
    v.until("pitched by the drag", |t| num(t, "pitch") > 5.0);
    v.key("space", "still", |t| t.contains(" still"));
    v.key("r", "the default view", |t| {
        !t.contains("pitch") && num(t, "rot") == 0.0
    });
    v.key("space", "auto", |t| t.contains(" auto"));

    // Sizes, scenes, heat map, tilt.
    v.key("s", "256x256", |t| t.contains("| 256x256 |"));
    v.key("shift+s", "128x128", |t| t.contains("| 128x128 |"));
    v.key("n", "the next scene", |t| t.contains("| toys |"));
    v.key("b", "the scene before", |t| t.contains("| triangle |"));
    v.key("c", "the heat map", |t| t.contains("| heat 0-"));
    v.key("c", "the heat map off", |t| !t.contains("| heat 0-"));
    v.key("t", "the tilted quad", |t| t.contains("| tilt |"));
    v.key("t", "the quad straight", |t| !t.contains("| tilt |"));

    // Resizing keeps it drawing.
    v.xdo(&["windowsize", &v.wid, "300", "200"]);
    let f = num(&v.title(), "frame");
    v.until("frames after a resize", |t| num(t, "frame") > f + 3.0);

    // A screenshot, then quit.
    v.key("p", "the screenshot", |t| t.contains("saved wattcast-"));
    let shots: Vec<_> = std::fs::read_dir(d.path())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".png"))
        .collect();
    assert_eq!(shots.len(), 1, "one PNG in {}", d.path().display());
    assert_eq!(
        image::open(shots[0].path())
            .unwrap()
            .to_rgba8()
            .dimensions(),
        (128, 128),
        "the ray-cast image at its internal size"
    );
    v.xdo(&["key", "q"]);
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = v.child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(10), "q did not quit");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    let mut out = String::new();
    if let Some(s) = v.child.stdout.as_mut() {
        let _ = std::io::Read::read_to_string(s, &mut out);
    }
    assert!(
        out.contains("wattcast view: keys"),
        "the key list is printed: {out}"
    );
    assert!(out.contains("screenshot wattcast-"), "{out}");
}
