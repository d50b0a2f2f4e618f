//! The window's event loop: winit's events turned into [`Input`]s for
//! [`ViewState::handle`], the [`Action`]s it returns carried out, frames asked of the
//! [`Worker`] thread (so nothing here waits for a frame) and drawn through the GL
//! resources of [`super::gfx`]: the last finished ray-cast frame as a texture on a quad
//! scaled to the window (thesis section 2.3, Figure 2-2), with the status lines and the key
//! list drawn over it in an 8x8 bitmap font.

use super::gfx::{no_display, Gfx};
use super::meter::PowerWindow;
use super::state::{bindings_text, key, label, Action, Config, Input, Key, ViewState, BINDINGS};
use super::text::{self, TextImage};
use super::worker::{Finished, Reply, Request, SceneSlot, Worker};
use crate::base::error::{Error, Result};
use crate::base::output;
use crate::energy::{self, MeterChoice, Meters};
use glutin_winit::GlWindow;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, StartCause, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key as WKey, NamedKey};
use winit::window::WindowId;

/// What [`run`] is asked to do.
pub struct RunOptions {
    /// Scene labels, in the order `n` steps through them (the worker holds the same list).
    pub scenes: Vec<String>,
    pub state: ViewState,
    /// `--frames N`: render N frames, save `screenshot` if given, and return.
    pub frames: Option<u64>,
    pub screenshot: Option<PathBuf>,
    pub threads: Option<usize>,
    /// `--meter`: the energy meters to look for (on a thread of their own: probing takes a
    /// moment) and read while frames finish.
    pub meter: MeterChoice,
    /// The GPU's pipeline and the fragment pipeline's tiles per side (`--gpu-pipeline`,
    /// `--gpu-tiles`).
    pub pipeline: (crate::gpu::GpuPipeline, u32),
}

/// The worker's wake-up call.
#[derive(Debug, Clone, Copy)]
pub struct Wake;

/// A camera-only change interrupts a CPU frame only once it has run this long (so that a
/// drag over a fast configuration still shows frames, and one over a slow one does not wait).
const CANCEL_AFTER: Duration = Duration::from_millis(250);
/// How often the status is redrawn while a frame is in flight.
const BUSY_TICK: Duration = Duration::from_millis(200);
/// How long each energy meter is probed (its counter must move) before it is read.
const METER_PROBE: Duration = Duration::from_millis(300);
/// The status (title and on-screen block) is refreshed at most this often between inputs.
const STATUS_EVERY: Duration = Duration::from_millis(100);

/// Open the window and run until it is closed (or `--frames` are done).
pub fn run(opts: RunOptions, slots: Vec<SceneSlot>) -> Result<()> {
    if std::env::var_os("DISPLAY").is_none() && std::env::var_os("WAYLAND_DISPLAY").is_none() {
        return Err(no_display("DISPLAY and WAYLAND_DISPLAY are unset"));
    }
    let mut builder = EventLoop::<Wake>::with_user_event();
    #[cfg(all(unix, not(target_os = "macos")))]
    {
        use winit::platform::wayland::EventLoopBuilderExtWayland;
        use winit::platform::x11::EventLoopBuilderExtX11;
        EventLoopBuilderExtX11::with_any_thread(&mut builder, true);
        EventLoopBuilderExtWayland::with_any_thread(&mut builder, true);
    }
    let event_loop = builder.build().map_err(no_display)?;
    let proxy = event_loop.create_proxy();
    let wake: std::sync::Arc<dyn Fn() + Send + Sync> = {
        let proxy = std::sync::Mutex::new(proxy);
        std::sync::Arc::new(move || {
            if let Ok(p) = proxy.lock() {
                let _ = p.send_event(Wake);
            }
        })
    };
    let worker = Worker::spawn(slots, opts.threads, opts.pipeline, wake.clone())?;
    let meters = (opts.meter != MeterChoice::None).then(|| {
        let (tx, rx) = std::sync::mpsc::channel::<Meters>();
        let choice = opts.meter;
        let _ = std::thread::Builder::new()
            .name("wattcast-view-meters".into())
            .spawn(move || {
                let m = energy::select(choice, &energy::Roots::default(), METER_PROBE);
                let _ = tx.send(m);
                wake();
            });
        rx
    });
    let mut app = App::new(opts, meters, worker);
    let ran = event_loop.run_app(&mut app);
    let result = std::mem::replace(&mut app.result, Ok(()));
    // GL objects go with their context, on this thread, before the worker is stopped.
    app.gfx = None;
    if let Some(w) = app.worker.take() {
        w.stop(Duration::from_millis(500));
    }
    ran.map_err(|e| Error::other(format!("window event loop: {e}")))?;
    result
}

/// Frames per second over the last frames of one run (same scene, configuration, size).
#[derive(Default)]
struct Fps {
    times: VecDeque<Instant>,
    run: Option<Request>,
}

impl Fps {
    fn push(&mut self, r: &Request, t: Instant) {
        if !self.run.is_some_and(|p| p.same_run(r)) {
            self.times.clear();
        }
        self.run = Some(*r);
        self.times.push_back(t);
        while self.times.len() > 16 {
            self.times.pop_front();
        }
    }

    fn fps(&self) -> Option<f64> {
        let (a, b) = (self.times.front()?, self.times.back()?);
        let s = b.duration_since(*a).as_secs_f64();
        (self.times.len() >= 2 && s > 0.0).then(|| (self.times.len() - 1) as f64 / s)
    }
}

struct App {
    state: ViewState,
    scenes: Vec<String>,
    worker: Option<Worker>,
    gfx: Option<Gfx>,
    initial_size: PhysicalSize<u32>,
    next_id: u64,
    inflight: Option<(Request, Instant)>,
    want: bool,
    last: Option<Box<Finished>>,
    busy: Option<String>,
    error: Option<String>,
    note: Option<(String, Instant)>,
    fps: Fps,
    frames: Option<u64>,
    screenshot: Option<PathBuf>,
    /// The GPU's pipeline and tiles per side, for the screenshot's `render` command.
    pipeline: (crate::gpu::GpuPipeline, u32),
    done: u64,
    meter_rx: Option<std::sync::mpsc::Receiver<Meters>>,
    power: Option<PowerWindow>,
    /// The energy line while there is no power figure: looking, or no meter.
    energy_note: String,
    /// Why no meter is read (for the key list).
    no_meter_why: Option<String>,
    shift: bool,
    cursor: (f64, f64),
    image_dirty: bool,
    status_now: bool,
    status_at: Instant,
    result: Result<()>,
}

impl App {
    fn new(
        o: RunOptions,
        meter_rx: Option<std::sync::mpsc::Receiver<Meters>>,
        worker: Worker,
    ) -> App {
        // The image's aspect, its longer side between 720 and 1024 pixels.
        let (w, h) = (o.state.width as f64, o.state.height as f64);
        let k = (720.0 / w.max(h)).max(1.0).min(1024.0 / w.max(h));
        App {
            initial_size: PhysicalSize::new((w * k).round() as u32, (h * k).round() as u32),
            state: o.state,
            scenes: o.scenes,
            worker: Some(worker),
            gfx: None,
            next_id: 1,
            inflight: None,
            want: true,
            last: None,
            busy: None,
            error: None,
            note: None,
            fps: Fps::default(),
            frames: o.frames,
            screenshot: o.screenshot,
            pipeline: o.pipeline,
            done: 0,
            energy_note: if meter_rx.is_some() {
                "energy: looking for a meter".into()
            } else {
                "energy: no meter".into()
            },
            no_meter_why: (o.meter == MeterChoice::None).then(|| "--meter none".to_string()),
            meter_rx,
            power: None,
            shift: false,
            cursor: (0.0, 0.0),
            image_dirty: false,
            status_now: true,
            status_at: Instant::now(),
            result: Ok(()),
        }
    }

    fn request(&self) -> Request {
        Request {
            id: self.next_id,
            frame_no: self.state.frames,
            scene: self.state.scene,
            config: self.state.config,
            width: self.state.width,
            height: self.state.height,
            orbit: self.state.orbit,
        }
    }

    /// Send the wanted frame if the worker is free.
    fn pump(&mut self) {
        if !self.want || self.inflight.is_some() {
            return;
        }
        let r = self.request();
        self.next_id += 1;
        if let Some(w) = &self.worker {
            w.send(r);
        }
        self.inflight = Some((r, Instant::now()));
        self.want = false;
    }

    fn redraw(&self) {
        if let Some(g) = &self.gfx {
            g.window.request_redraw();
        }
    }

    /// Carry out the actions of one input; `user` marks input from the user (which may
    /// interrupt the frame in flight), as against a finished frame's.
    fn act(&mut self, el: &ActiveEventLoop, actions: Vec<Action>, user: bool) {
        if user && !actions.is_empty() {
            self.status_now = true;
        }
        for a in actions {
            match a {
                Action::Render => {
                    self.want = true;
                    self.error = None;
                    if let (true, Some((r, since))) = (user, self.inflight) {
                        let wanted = self.request();
                        let major = !r.same_run(&wanted);
                        if major || since.elapsed() >= CANCEL_AFTER {
                            if let Some(w) = &self.worker {
                                w.cancel(r.id);
                            }
                            // A GPU frame runs on; the other unit's thread need not wait for
                            // it (its frame is still shown if it is the newest when done).
                            if r.config.on_gpu() != wanted.config.on_gpu() {
                                self.inflight = None;
                                self.busy = None;
                            }
                        }
                    }
                    self.redraw();
                }
                Action::Redraw => {
                    self.image_dirty = true;
                    self.redraw();
                }
                Action::Screenshot => {
                    match self.save_screenshot(None) {
                        Ok(p) => {
                            self.note = Some((format!("saved {}", p.display()), Instant::now()))
                        }
                        Err(e) => self.error = Some(e.to_string()),
                    }
                    self.redraw();
                }
                Action::PrintHelp => {
                    println!("wattcast view: keys\n{}", bindings_text().trim_end());
                    println!("{}", self.energy_line());
                    if let Some(why) = &self.no_meter_why {
                        println!("no energy meter: {why}");
                    }
                }
                Action::Quit => el.exit(),
            }
        }
        self.pump();
    }

    /// The image shown for the last frame: the shaded frame, or its cost heat map scaled to
    /// the frame's largest cost. Returns (width, height, RGBA, cost maximum if a heat map).
    fn shown(&self) -> Option<(u32, u32, Vec<u8>, Option<u32>)> {
        let f = &self.last.as_ref()?.frame;
        if !self.state.heat {
            return Some((f.width, f.height, f.rgba.clone(), None));
        }
        let max = f.cost.iter().copied().max().unwrap_or(0).max(1);
        let mut rgba = Vec::with_capacity(f.pixels() * 4);
        for &c in &f.cost {
            let [r, g, b] = output::heat(c as f32 / max as f32);
            rgba.extend_from_slice(&[r, g, b, 255]);
        }
        Some((f.width, f.height, rgba, Some(max)))
    }

    /// Save the last finished frame's ray-cast image (as shown: shaded or heat map) at its
    /// internal size, and print what it is and how `wattcast render` draws the same frame.
    fn save_screenshot(&self, path: Option<&Path>) -> Result<PathBuf> {
        let (Some(f), Some((w, h, rgba, heat))) = (self.last.as_ref(), self.shown()) else {
            return Err(Error::other("screenshot: no frame has finished yet"));
        };
        let r = &f.request;
        let path = match path {
            Some(p) => p.to_path_buf(),
            None => PathBuf::from(format!(
                "wattcast-{}-{}-{}x{}-frame{}{}.png",
                f.scene,
                label(r.config).replace(' ', "-"),
                w,
                h,
                r.frame_no,
                if heat.is_some() { "-cost" } else { "" }
            )),
        };
        image::save_buffer(&path, &rgba, w, h, image::ExtendedColorType::Rgba8)
            .map_err(|e| Error::other(format!("{}: cannot write: {e}", path.display())))?;
        let mut cmd = format!(
            "wattcast render --scene {} --unit {}",
            self.scenes[r.scene],
            r.config.unit().name()
        );
        if let Some(k) = r.config.kind() {
            cmd.push_str(&format!(" --structure {}", k.name()));
        }
        cmd.push_str(&format!(" --size {w}x{h}"));
        if r.config.unit() == crate::study::config::Unit::Gpu {
            match self.pipeline {
                (crate::gpu::GpuPipeline::Fragment, 1) => {}
                (p, 1) => cmd.push_str(&format!(" --gpu-pipeline {}", p.name())),
                (p, t) => cmd.push_str(&format!(" --gpu-pipeline {} --gpu-tiles {t}", p.name())),
            }
        }
        if r.orbit.is_turn_only() {
            cmd.push_str(&format!(" --frame {}", r.orbit.yaw as u64));
        } else {
            let e = f.camera.eye;
            cmd.push_str(&format!(" --eye {},{},{}", e.x, e.y, e.z));
        }
        cmd.push_str(if heat.is_some() { " --cost-out" } else { " -o" });
        cmd.push_str(" F.png");
        println!(
            "screenshot {}: frame {} ({}, {} {}x{}, rotation {} degrees{}); {}: {cmd}",
            path.display(),
            r.frame_no,
            label(r.config),
            f.scene,
            w,
            h,
            r.orbit.yaw,
            match heat {
                Some(m) => format!(", cost heat map 0 to {m}"),
                None => String::new(),
            },
            if heat.is_some() {
                "the same map, with a scale bar under it"
            } else {
                "the same image"
            }
        );
        Ok(path)
    }

    fn on_reply(&mut self, el: &ActiveEventLoop, r: Reply) {
        let current = self.inflight.map(|(r, _)| r.id);
        if !matches!(r, Reply::Done(_) | Reply::Started { .. }) {
            self.status_now = true;
        }
        match r {
            Reply::Busy { id, what } => {
                if Some(id) == current {
                    self.busy = Some(what);
                }
            }
            Reply::Started { id } => {
                if let Some((r, since)) = &mut self.inflight {
                    if r.id == id {
                        self.busy = None;
                        *since = Instant::now();
                    }
                }
            }
            Reply::Built { scene, kind, ms } => {
                log::info!("built {} for {scene} in {ms:.1} ms", kind.name());
                self.note = Some((
                    format!("built {} for {scene} in {ms:.0} ms (kept)", kind.name()),
                    Instant::now(),
                ));
            }
            Reply::Cancelled { id } => {
                if Some(id) == current {
                    self.inflight = None;
                    self.busy = None;
                    self.want = true;
                }
            }
            Reply::Failed { id, error } => {
                if Some(id) == current {
                    self.inflight = None;
                    self.busy = None;
                    if self.frames.is_some() {
                        self.result = Err(error);
                        el.exit();
                        return;
                    }
                    // Wait for the user to pick something else.
                    self.error = Some(error.to_string());
                    self.want = false;
                }
            }
            Reply::Done(f) => {
                if Some(f.request.id) != current {
                    // A frame left behind (see `act`): show it if nothing newer is shown.
                    if self
                        .last
                        .as_ref()
                        .is_none_or(|l| l.request.id < f.request.id)
                    {
                        self.last = Some(f);
                        self.image_dirty = true;
                        self.redraw();
                    }
                    return;
                }
                self.inflight = None;
                self.busy = None;
                let now = Instant::now();
                self.fps.push(&f.request, now);
                if let Some(p) = &mut self.power {
                    p.frame_done(now);
                }
                self.last = Some(f);
                self.image_dirty = true;
                self.done += 1;
                if self.frames.is_some_and(|n| self.done >= n) {
                    if let Some(p) = self.screenshot.clone() {
                        if let Err(e) = self.save_screenshot(Some(&p)) {
                            self.result = Err(e);
                        }
                    }
                    // Show the last frame once before leaving.
                    self.upload_image();
                    self.status_now = true;
                    self.sync_title();
                    let (tilt, help) = (self.state.tilt, self.state.help);
                    if let Some(g) = &mut self.gfx {
                        g.draw(tilt, help);
                    }
                    el.exit();
                    return;
                }
                let acts = self.state.handle(Input::FrameDone);
                self.act(el, acts, false);
            }
        }
        self.pump();
        self.redraw();
    }

    fn upload_image(&mut self) {
        if !self.image_dirty {
            return;
        }
        let shown = self.shown();
        if let (Some(g), Some((w, h, rgba, _))) = (&mut self.gfx, shown) {
            // SAFETY: the context is current on this thread.
            unsafe { g.image.upload(&g.gl, w, h, &rgba) };
        }
        self.image_dirty = false;
    }

    /// The status, one line per item group; the title joins them.
    fn status_lines(&self) -> Vec<(String, [u8; 4])> {
        const WHITE: [u8; 4] = [235, 235, 235, 255];
        const DIM: [u8; 4] = [170, 190, 210, 255];
        const RED: [u8; 4] = [255, 110, 90, 255];
        const YELLOW: [u8; 4] = [255, 220, 90, 255];
        let s = &self.state;
        let mut lines = vec![];
        let mut l1 = format!(
            "{} {} | {} | {}x{} | frame {} rot {} {}",
            key(s.config),
            label(s.config),
            self.scenes.get(s.scene).map_or("?", |x| x.as_str()),
            s.width,
            s.height,
            s.frames,
            degrees(s.orbit.yaw),
            if s.auto_rotate { "auto" } else { "still" }
        );
        if s.orbit.pitch != 0.0 || s.orbit.zoom != 1.0 {
            l1.push_str(&format!(
                " | pitch {:.0} zoom {:.2}",
                s.orbit.pitch, s.orbit.zoom
            ));
        }
        lines.push((l1, WHITE));
        match &self.last {
            Some(f) => {
                let r = &f.request;
                let px = f.frame.pixels() as f64;
                let mut l2 = String::new();
                if !(r.config == s.config && r.scene == s.scene) {
                    l2.push_str(&format!("showing {} {} | ", f.scene, label(r.config)));
                }
                match self.fps.fps() {
                    Some(fps) => l2.push_str(&format!("{fps:.1} fps | ")),
                    None => l2.push_str("- fps | "),
                }
                l2.push_str(&format!(
                    "{:.1} ms/frame | {:.2} Mrays/s",
                    f.render_ms,
                    px / f.render_ms.max(1e-9) / 1e3
                ));
                if let (Config::Gpu(_), Some(p), Some(u)) = (r.config, f.passes, f.unfinished) {
                    l2.push_str(&format!(" | {p} passes, {u} unfinished"));
                }
                if let Some(t) = f.threads {
                    l2.push_str(&format!(" | {t} threads"));
                }
                lines.push((l2, WHITE));
                lines.push((self.energy_line(), WHITE));
            }
            None => lines.push((format!("no frame yet | {}", self.energy_line()), WHITE)),
        }
        let mut flags = vec![];
        if s.heat {
            let max = self
                .last
                .as_ref()
                .map_or(0, |f| f.frame.cost.iter().copied().max().unwrap_or(0));
            flags.push(format!("heat 0-{max}"));
        }
        if s.tilt {
            flags.push("tilt".into());
        }
        if s.help {
            flags.push("keys".into());
        }
        if let Some((r, since)) = &self.inflight {
            let secs = since.elapsed().as_secs_f64();
            if let Some(b) = &self.busy {
                flags.push(format!("{b}... {secs:.1} s"));
            } else if secs > 0.5 {
                let rows = self.worker.as_ref().and_then(|w| w.cpu_rows_done());
                match rows {
                    Some(n) => flags.push(format!(
                        "rendering {}% {secs:.1} s",
                        n * 100 / r.height.max(1) as u64
                    )),
                    None => {
                        flags.push(format!("rendering {secs:.1} s (GPU frames run to the end)"))
                    }
                }
            }
        }
        if let Some((n, t)) = &self.note {
            if t.elapsed() < Duration::from_secs(4) {
                flags.push(n.clone());
            }
        }
        flags.push("h: keys".into());
        lines.push((flags.join(" | "), YELLOW));
        if let Some(e) = &self.error {
            lines.push((format!("error: {e}"), RED));
        }
        let _ = DIM;
        lines
    }

    /// Watts and joules per frame, or why there are none.
    fn energy_line(&self) -> String {
        match &self.power {
            Some(p) => match p.power() {
                Ok(w) => format!(
                    "{:.1} W{} ({}, mean over {} s)",
                    w.watts,
                    w.joules_per_frame
                        .map_or(String::new(), |j| format!(" | {j:.4} J/frame")),
                    p.label,
                    super::meter::WINDOW.as_secs()
                ),
                Err(e) => format!("energy ({}): {e}", p.label),
            },
            None => self.energy_note.clone(),
        }
    }

    /// The meters, once their thread has found them.
    fn poll_meters(&mut self) {
        let Some(m) = self.meter_rx.as_ref().and_then(|rx| rx.try_recv().ok()) else {
            return;
        };
        self.meter_rx = None;
        let why = m.why_none();
        self.power = PowerWindow::new(m.active);
        if self.power.is_none() {
            self.energy_note = "energy: no meter".into();
            self.no_meter_why = Some(why);
        }
        self.status_now = true;
        if let Some(g) = &mut self.gfx {
            let h = help_image(&self.scenes, self.no_meter_why.as_deref());
            // SAFETY: the context is current on this thread.
            unsafe { g.help.upload(&g.gl, h.width, h.height, &h.rgba) };
        }
        self.redraw();
    }

    /// Refresh the title and the status block: at once after user input, else at most
    /// every [`STATUS_EVERY`] (frames can finish far faster than anyone reads).
    fn sync_title(&mut self) {
        if !self.status_now && self.status_at.elapsed() < STATUS_EVERY {
            return;
        }
        self.status_now = false;
        self.status_at = Instant::now();
        let lines = self.status_lines();
        let title = format!(
            "wattcast | {}",
            lines
                .iter()
                .map(|(l, _)| l.as_str())
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let cols = self.gfx.as_ref().map_or(80, |g| {
            (g.size().0.saturating_sub(2 * text::PAD) / text::GLYPH) as usize
        });
        let img = text::render(&text::wrap(&lines, cols, " | "), [0, 0, 0, 170]);
        if let Some(g) = &mut self.gfx {
            g.set_title(&title);
            // SAFETY: the context is current on this thread.
            unsafe { g.status.upload(&g.gl, img.width, img.height, &img.rgba) };
        }
    }
}

/// An angle for the status: whole degrees as they are, others to a tenth.
fn degrees(a: f64) -> String {
    if a.fract() == 0.0 {
        format!("{a}")
    } else {
        format!("{a:.1}")
    }
}

/// The key-list screen (with why no energy meter is read, if none is).
fn help_image(scenes: &[String], no_meter: Option<&str>) -> TextImage {
    const TITLE: [u8; 4] = [255, 220, 90, 255];
    const WHITE: [u8; 4] = [235, 235, 235, 255];
    const DIM: [u8; 4] = [170, 190, 210, 255];
    let mut lines = vec![
        ("wattcast view: keys".to_string(), TITLE),
        (String::new(), WHITE),
    ];
    for (k, what) in BINDINGS {
        lines.push((format!("{k:<13} {what}"), WHITE));
    }
    lines.push((String::new(), WHITE));
    lines.push((format!("scenes: {}", scenes.join(" ")), DIM));
    lines.push(("the image is cast at the internal size and".into(), DIM));
    lines.push(("scaled to the window; h or esc closes this".into(), DIM));
    if let Some(why) = no_meter {
        lines.push((String::new(), DIM));
        let w = text::wrap(&[(format!("no energy meter: {why}"), DIM)], 52, " ");
        lines.extend(w);
    }
    text::render(&lines, [10, 12, 20, 225])
}

fn map_key(k: &WKey) -> Option<Key> {
    Some(match k {
        WKey::Named(NamedKey::Space) => Key::Space,
        WKey::Named(NamedKey::Escape) => Key::Escape,
        WKey::Named(NamedKey::F1) => Key::F1,
        WKey::Named(NamedKey::ArrowLeft) => Key::Left,
        WKey::Named(NamedKey::ArrowRight) => Key::Right,
        WKey::Named(NamedKey::ArrowUp) => Key::Up,
        WKey::Named(NamedKey::ArrowDown) => Key::Down,
        WKey::Character(s) => {
            let c = s.chars().next()?;
            Key::Char(c.to_ascii_lowercase())
        }
        _ => return None,
    })
}

impl ApplicationHandler<Wake> for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match Gfx::open(el, self.initial_size) {
            Ok(mut g) => {
                let h = help_image(&self.scenes, self.no_meter_why.as_deref());
                // SAFETY: the context was just made current on this thread.
                unsafe { g.help.upload(&g.gl, h.width, h.height, &h.rgba) };
                self.gfx = Some(g);
                self.sync_title();
                self.pump();
                self.redraw();
            }
            Err(e) => {
                self.result = Err(e);
                el.exit();
            }
        }
    }

    fn new_events(&mut self, _el: &ActiveEventLoop, cause: StartCause) {
        if matches!(cause, StartCause::ResumeTimeReached { .. }) {
            self.redraw();
        }
    }

    fn user_event(&mut self, el: &ActiveEventLoop, _w: Wake) {
        self.poll_meters();
        while let Some(r) = self.worker.as_ref().and_then(|w| w.try_recv()) {
            self.on_reply(el, r);
            if el.exiting() {
                return;
            }
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let input = match event {
            WindowEvent::CloseRequested => Some(Input::Close),
            WindowEvent::Resized(size) => {
                if let Some(g) = &self.gfx {
                    g.window.resize_surface(&g.surface, &g.context);
                    if size.width > 0 && size.height > 0 {
                        g.window.request_redraw();
                    }
                }
                None
            }
            WindowEvent::RedrawRequested => {
                self.upload_image();
                self.sync_title();
                let (tilt, help) = (self.state.tilt, self.state.help);
                if let Some(g) = &mut self.gfx {
                    g.draw(tilt, help);
                }
                None
            }
            WindowEvent::ModifiersChanged(m) => {
                self.shift = m.state().shift_key();
                None
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                map_key(&event.logical_key).map(|key| Input::Key {
                    key,
                    shift: self.shift
                        || matches!(&event.logical_key, WKey::Character(s) if s.chars().any(|c| c.is_ascii_uppercase())),
                })
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => Some(match state {
                ElementState::Pressed => Input::DragStart {
                    x: self.cursor.0,
                    y: self.cursor.1,
                },
                ElementState::Released => Input::DragEnd,
            }),
            WindowEvent::CursorMoved { position, .. } => {
                self.cursor = (position.x, position.y);
                Some(Input::Move {
                    x: position.x,
                    y: position.y,
                })
            }
            WindowEvent::MouseWheel { delta, .. } => Some(Input::Scroll(match delta {
                MouseScrollDelta::LineDelta(_, y) => y as f64,
                MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
            })),
            _ => None,
        };
        if let Some(i) = input {
            let acts = self.state.handle(i);
            self.act(el, acts, true);
        }
    }

    fn about_to_wait(&mut self, el: &ActiveEventLoop) {
        if self.inflight.is_some() || self.note.is_some() {
            el.set_control_flow(ControlFlow::WaitUntil(Instant::now() + BUSY_TICK));
        } else {
            el.set_control_flow(ControlFlow::Wait);
        }
        if self
            .note
            .as_ref()
            .is_some_and(|(_, t)| t.elapsed() > Duration::from_secs(5))
        {
            self.note = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fps_counts_frames_of_one_run() {
        let mut f = Fps::default();
        let r = Request {
            id: 1,
            frame_no: 0,
            scene: 0,
            config: Config::Raster,
            width: 8,
            height: 8,
            orbit: Default::default(),
        };
        let t = Instant::now();
        assert_eq!(f.fps(), None);
        f.push(&r, t);
        f.push(&r, t + Duration::from_millis(100));
        f.push(&r, t + Duration::from_millis(200));
        assert!((f.fps().unwrap() - 10.0).abs() < 1e-6);
        let mut r2 = r;
        r2.width = 16;
        f.push(&r2, t + Duration::from_millis(300));
        assert_eq!(f.fps(), None, "a new size starts a new run");
    }

    #[test]
    fn help_screen_lists_every_binding() {
        let img = help_image(&["bunny".into()], Some("rapl: no /sys/class/powercap"));
        assert!(img.height >= BINDINGS.len() as u32 * text::LINE);
    }
}
