//! The viewer's state and its input handling as a pure state machine: [`ViewState::handle`]
//! turns one [`Input`] into the [`Action`]s the window must take. Nothing here touches a
//! window, GL or a thread, so unit tests drive every key binding with synthetic events.
//!
//! "Frame" follows the thesis (section 5.3): the camera turns 1 degree about the scene after
//! each finished frame while auto-rotation is on, so with the default view the image of frame
//! N (counting from 0) is `wattcast render --frame N`.

use crate::accel::Kind;
use crate::base::camera::Camera;
pub use crate::study::config::Config;
use glam::DVec3;

/// Keys 1 to 9, in order.
pub const CONFIGS: [Config; 9] = [
    Config::Cpu(Kind::Grid),
    Config::Cpu(Kind::Kd),
    Config::Cpu(Kind::Bvh),
    Config::Cpu(Kind::Naive),
    Config::Gpu(Kind::Grid),
    Config::Gpu(Kind::Kd),
    Config::Gpu(Kind::Bvh),
    Config::Gpu(Kind::Naive),
    Config::Raster,
];

/// The thesis' image sizes (square), stepped through by `s` and `shift+s`.
pub const SIZES: [u32; 5] = [128, 256, 512, 768, 1024];

/// The number key (1 to 9) of a configuration (thesis section 5.3: three structures on
/// two units plus the raster baseline, and the naive caster on both units).
pub fn key(c: Config) -> u8 {
    CONFIGS
        .iter()
        .position(|&k| k == c)
        .map_or(0, |k| k as u8 + 1)
}

/// "cpu bvh", "gpu naive", "raster": a configuration as the status line names it.
pub fn label(c: Config) -> String {
    match c.kind() {
        Some(k) => format!("{} {}", c.unit().name(), k.name()),
        None => "raster".to_string(),
    }
}

/// A key, independent of the windowing library. Letters are lower case; shift is separate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Space,
    Escape,
    F1,
    Left,
    Right,
    Up,
    Down,
}

/// Everything the window feeds the state machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Input {
    /// A key pressed (repeats included), with the shift key's state.
    Key { key: Key, shift: bool },
    /// The left button went down at (x, y) window pixels.
    DragStart { x: f64, y: f64 },
    /// The pointer moved to (x, y) (ignored unless a drag is on).
    Move { x: f64, y: f64 },
    /// The left button went up.
    DragEnd,
    /// Wheel turned by this many lines, positive away from the user (zoom in).
    Scroll(f64),
    /// The worker finished the frame that was asked for.
    FrameDone,
    /// The window's close button.
    Close,
}

/// What the window must do after an input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    /// The image asked of the worker changed: ask for a new frame (and interrupt the one in
    /// flight where that is possible).
    Render,
    /// Only how the last frame is presented changed (heat map, key list, tilt, status).
    Redraw,
    /// Save the last finished frame as a PNG.
    Screenshot,
    /// Print the key bindings to stdout (the key list was just opened).
    PrintHelp,
    /// Close the window and return.
    Quit,
}

/// The key bindings: what the key-list screen draws, `view --help` and stdout print.
pub const BINDINGS: &[(&str, &str)] = &[
    ("1 2 3 4", "CPU grid, Kd-tree, BVH, naive"),
    ("5 6 7 8", "GPU grid, Kd-tree, BVH, naive"),
    ("9", "OpenGL raster baseline"),
    ("drag, arrows", "orbit the camera"),
    ("wheel, + -", "zoom"),
    ("space", "auto-rotation on/off (1 degree a frame)"),
    ("r", "reset the view (frame 0, default camera)"),
    ("n  b", "next, previous scene"),
    ("s  shift+s", "internal size up, down (128 to 1024)"),
    ("c", "per-pixel cost heat map on/off"),
    ("t", "tilt the quad (thesis Figure 2-2)"),
    ("p", "save a screenshot PNG (ray-cast image)"),
    ("h  F1", "this key list on/off"),
    ("q  esc", "quit (esc first closes this list)"),
];

/// The key list as text, one binding a line.
pub fn bindings_text() -> String {
    let mut s = String::new();
    for (k, what) in BINDINGS {
        s.push_str(&format!("  {k:<13} {what}\n"));
    }
    s
}

/// Degrees of orbit per pixel dragged, and per arrow-key press.
pub const DRAG_DEGREES_PER_PIXEL: f64 = 0.4;
pub const ARROW_DEGREES: f64 = 5.0;
/// Distance factor per wheel line (and per `+`/`-` press).
pub const ZOOM_STEP: f64 = 0.9;
pub const ZOOM_MIN: f64 = 0.05;
pub const ZOOM_MAX: f64 = 20.0;
/// Pitch stays inside this many degrees so that the up vector never lines up with the view.
pub const PITCH_LIMIT: f64 = 85.0;

/// The camera relative to the scene's default view (the thesis' frame 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    /// Degrees about the up axis: the auto-rotation's frames plus what the user dragged.
    pub yaw: f64,
    /// Degrees above (positive) or below the default view's horizontal.
    pub pitch: f64,
    /// Eye distance as a multiple of the default (smaller is closer).
    pub zoom: f64,
}

impl Default for Orbit {
    fn default() -> Self {
        Orbit {
            yaw: 0.0,
            pitch: 0.0,
            zoom: 1.0,
        }
    }
}

impl Orbit {
    /// Whether the view is the thesis' turn of `yaw` degrees about the default camera, so
    /// that `wattcast render --frame yaw` draws the same image.
    pub fn is_turn_only(&self) -> bool {
        self.pitch == 0.0 && self.zoom == 1.0 && self.yaw.fract() == 0.0 && self.yaw >= 0.0
    }

    /// The camera over `base` (the scene's default camera): zoomed, pitched about the
    /// camera's right axis, then turned about the up axis with [`Camera::rotated`] exactly as
    /// `wattcast render --frame` turns it.
    pub fn camera(&self, base: &Camera) -> Camera {
        let mut c = *base;
        let mut off = c.eye - c.target;
        if self.zoom != 1.0 {
            off *= self.zoom;
        }
        if self.pitch != 0.0 {
            let up = c.up.normalize_or_zero();
            let right = off.cross(up).normalize_or_zero();
            if right != DVec3::ZERO {
                // Positive pitch lifts the eye above the horizontal.
                let q = glam::DQuat::from_axis_angle(right, self.pitch.to_radians());
                off = q * off;
            }
        }
        c.eye = c.target + off;
        c.rotated(self.yaw)
    }
}

/// The viewer's state: what to render, how to show it, and the camera.
#[derive(Clone, Debug)]
pub struct ViewState {
    pub config: Config,
    /// Index into the scene list the window was given.
    pub scene: usize,
    pub scene_count: usize,
    /// Internal (ray-cast) image size.
    pub width: u32,
    pub height: u32,
    pub orbit: Orbit,
    pub auto_rotate: bool,
    pub heat: bool,
    pub help: bool,
    pub tilt: bool,
    /// Frames finished since the start (every configuration counts).
    pub frames: u64,
    drag: Option<(f64, f64)>,
}

impl ViewState {
    pub fn new(config: Config, scene_count: usize, width: u32, height: u32) -> ViewState {
        ViewState {
            config,
            scene: 0,
            scene_count: scene_count.max(1),
            width,
            height,
            orbit: Orbit::default(),
            auto_rotate: true,
            heat: false,
            help: false,
            tilt: false,
            frames: 0,
            drag: None,
        }
    }

    /// Whether a drag is in progress.
    pub fn dragging(&self) -> bool {
        self.drag.is_some()
    }

    /// The next thesis size above (`up`) or below the current one, wrapping around.
    fn step_size(&mut self, up: bool) {
        let cur = self.width.max(self.height);
        let next = if up {
            SIZES.iter().copied().find(|&s| s > cur).unwrap_or(SIZES[0])
        } else {
            SIZES
                .iter()
                .rev()
                .copied()
                .find(|&s| s < cur)
                .unwrap_or(SIZES[SIZES.len() - 1])
        };
        self.width = next;
        self.height = next;
    }

    fn zoom(&mut self, lines: f64) {
        self.orbit.zoom = (self.orbit.zoom * ZOOM_STEP.powf(lines)).clamp(ZOOM_MIN, ZOOM_MAX);
    }

    fn turn(&mut self, dyaw: f64, dpitch: f64) {
        self.orbit.yaw += dyaw;
        self.orbit.pitch = (self.orbit.pitch + dpitch).clamp(-PITCH_LIMIT, PITCH_LIMIT);
    }

    /// Apply one input; the returned actions are in the order to carry out.
    pub fn handle(&mut self, input: Input) -> Vec<Action> {
        use Action::*;
        match input {
            Input::FrameDone => {
                self.frames += 1;
                if self.auto_rotate {
                    self.orbit.yaw += 1.0;
                }
                vec![Render]
            }
            Input::Close => vec![Quit],
            Input::DragStart { x, y } => {
                self.drag = Some((x, y));
                vec![]
            }
            Input::DragEnd => {
                self.drag = None;
                vec![]
            }
            Input::Move { x, y } => match self.drag {
                Some((x0, y0)) if (x, y) != (x0, y0) => {
                    self.drag = Some((x, y));
                    // Dragging right turns the scene right: the eye goes left.
                    self.turn(
                        -(x - x0) * DRAG_DEGREES_PER_PIXEL,
                        (y - y0) * DRAG_DEGREES_PER_PIXEL,
                    );
                    vec![Render]
                }
                _ => vec![],
            },
            Input::Scroll(lines) => {
                if lines == 0.0 || !lines.is_finite() {
                    return vec![];
                }
                self.zoom(lines);
                vec![Render]
            }
            Input::Key { key, shift } => self.key(key, shift),
        }
    }

    fn key(&mut self, key: Key, shift: bool) -> Vec<Action> {
        use Action::*;
        match key {
            Key::Char(c @ '1'..='9') => {
                let cfg = CONFIGS[(c as u8 - b'1') as usize];
                if cfg == self.config {
                    return vec![];
                }
                self.config = cfg;
                vec![Render]
            }
            Key::Space => {
                self.auto_rotate = !self.auto_rotate;
                vec![Redraw]
            }
            Key::Char('r') => {
                self.orbit = Orbit::default();
                vec![Render]
            }
            Key::Char('n') | Key::Char('b') => {
                if self.scene_count < 2 {
                    return vec![];
                }
                let back = key == Key::Char('b') || shift;
                self.scene = if back {
                    (self.scene + self.scene_count - 1) % self.scene_count
                } else {
                    (self.scene + 1) % self.scene_count
                };
                vec![Render]
            }
            Key::Char('s') => {
                self.step_size(!shift);
                vec![Render]
            }
            Key::Char('c') => {
                self.heat = !self.heat;
                vec![Redraw]
            }
            Key::Char('t') => {
                self.tilt = !self.tilt;
                vec![Redraw]
            }
            Key::Char('p') => vec![Screenshot],
            Key::Char('h') | Key::F1 => {
                self.help = !self.help;
                if self.help {
                    vec![Redraw, PrintHelp]
                } else {
                    vec![Redraw]
                }
            }
            Key::Escape if self.help => {
                self.help = false;
                vec![Redraw]
            }
            Key::Escape | Key::Char('q') => vec![Quit],
            Key::Left => {
                self.turn(ARROW_DEGREES, 0.0);
                vec![Render]
            }
            Key::Right => {
                self.turn(-ARROW_DEGREES, 0.0);
                vec![Render]
            }
            Key::Up => {
                self.turn(0.0, ARROW_DEGREES);
                vec![Render]
            }
            Key::Down => {
                self.turn(0.0, -ARROW_DEGREES);
                vec![Render]
            }
            Key::Char('+') | Key::Char('=') => {
                self.zoom(1.0);
                vec![Render]
            }
            Key::Char('-') | Key::Char('_') => {
                self.zoom(-1.0);
                vec![Render]
            }
            Key::Char(_) => vec![],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::base::geom::{Aabb, Vec3};

    fn key(c: char) -> Input {
        Input::Key {
            key: Key::Char(c),
            shift: false,
        }
    }

    fn st() -> ViewState {
        ViewState::new(Config::Cpu(Kind::Bvh), 5, 512, 512)
    }

    #[test]
    fn number_keys_pick_the_nine_configurations() {
        let mut s = st();
        assert_eq!(
            s.handle(key('3')),
            vec![],
            "the configuration shown already"
        );
        for (k, want) in CONFIGS.iter().enumerate() {
            let c = char::from(b'1' + k as u8);
            let acts = s.handle(key(c));
            assert_eq!(s.config, *want, "key {c}");
            assert_eq!(super::key(*want) as usize, k + 1);
            assert_eq!(acts, vec![Action::Render], "key {c}");
        }
        assert_eq!(label(CONFIGS[8]), "raster");
        assert_eq!(label(CONFIGS[6]), "gpu bvh");
        assert_eq!(s.handle(key('0')), vec![]);
    }

    #[test]
    fn frames_turn_one_degree_while_auto_rotating() {
        let mut s = st();
        assert!(s.auto_rotate, "the thesis' rotation is on at the start");
        for _ in 0..4 {
            assert_eq!(s.handle(Input::FrameDone), vec![Action::Render]);
        }
        assert_eq!(s.orbit.yaw, 4.0);
        assert_eq!(s.frames, 4);
        assert!(s.orbit.is_turn_only());
        assert_eq!(
            s.handle(Input::Key {
                key: Key::Space,
                shift: false
            }),
            vec![Action::Redraw]
        );
        assert!(!s.auto_rotate);
        s.handle(Input::FrameDone);
        assert_eq!(s.orbit.yaw, 4.0, "still while auto-rotation is off");
        assert_eq!(s.frames, 5, "frames still count");
        s.handle(Input::Key {
            key: Key::Space,
            shift: false,
        });
        s.handle(Input::FrameDone);
        assert_eq!(s.orbit.yaw, 5.0);
    }

    #[test]
    fn reset_returns_to_the_default_view() {
        let mut s = st();
        s.handle(Input::FrameDone);
        s.handle(Input::Scroll(2.0));
        s.handle(Input::Key {
            key: Key::Up,
            shift: false,
        });
        assert_ne!(s.orbit, Orbit::default());
        assert_eq!(s.handle(key('r')), vec![Action::Render]);
        assert_eq!(s.orbit, Orbit::default());
    }

    #[test]
    fn drag_orbits_and_wheel_zooms() {
        let mut s = st();
        assert_eq!(s.handle(Input::Move { x: 50.0, y: 0.0 }), vec![], "no drag");
        assert_eq!(s.handle(Input::DragStart { x: 10.0, y: 10.0 }), vec![]);
        assert!(s.dragging());
        assert_eq!(
            s.handle(Input::Move { x: 20.0, y: 15.0 }),
            vec![Action::Render]
        );
        assert!((s.orbit.yaw - -4.0).abs() < 1e-12);
        assert!((s.orbit.pitch - 2.0).abs() < 1e-12);
        // A huge drag down is clamped short of the pole.
        s.handle(Input::Move {
            x: 20.0,
            y: 10_000.0,
        });
        assert_eq!(s.orbit.pitch, PITCH_LIMIT);
        s.handle(Input::DragEnd);
        assert!(!s.dragging());
        assert_eq!(s.handle(Input::Move { x: 0.0, y: 0.0 }), vec![]);
        assert_eq!(s.handle(Input::Scroll(1.0)), vec![Action::Render]);
        assert!((s.orbit.zoom - ZOOM_STEP).abs() < 1e-12);
        assert_eq!(s.handle(Input::Scroll(0.0)), vec![]);
        for _ in 0..200 {
            s.handle(Input::Scroll(1.0));
        }
        assert_eq!(s.orbit.zoom, ZOOM_MIN);
        s.handle(key('-'));
        assert!(s.orbit.zoom > ZOOM_MIN);
        let z = s.orbit.zoom;
        s.handle(key('+'));
        assert!(s.orbit.zoom < z);
        for (k, dy, dp) in [
            (Key::Left, ARROW_DEGREES, 0.0),
            (Key::Right, -ARROW_DEGREES, 0.0),
            (Key::Down, 0.0, -ARROW_DEGREES),
        ] {
            let o = s.orbit;
            assert_eq!(
                s.handle(Input::Key {
                    key: k,
                    shift: false
                }),
                vec![Action::Render]
            );
            assert!((s.orbit.yaw - o.yaw - dy).abs() < 1e-9, "{k:?}");
            assert!((s.orbit.pitch - o.pitch - dp).abs() < 1e-9, "{k:?}");
        }
    }

    #[test]
    fn scenes_cycle_both_ways() {
        let mut s = st();
        assert_eq!(s.handle(key('n')), vec![Action::Render]);
        assert_eq!(s.scene, 1);
        s.handle(key('b'));
        s.handle(key('b'));
        assert_eq!(s.scene, 4);
        s.handle(Input::Key {
            key: Key::Char('n'),
            shift: true,
        });
        assert_eq!(s.scene, 3, "shift+n goes back too");
        let mut one = ViewState::new(Config::Raster, 1, 64, 64);
        assert_eq!(one.handle(key('n')), vec![]);
    }

    #[test]
    fn sizes_step_through_the_thesis_sizes() {
        let mut s = ViewState::new(Config::Raster, 1, 640, 480);
        let mut seen = vec![];
        for _ in 0..6 {
            assert_eq!(s.handle(key('s')), vec![Action::Render]);
            assert_eq!(s.width, s.height);
            seen.push(s.width);
        }
        assert_eq!(seen, vec![768, 1024, 128, 256, 512, 768]);
        let down = Input::Key {
            key: Key::Char('s'),
            shift: true,
        };
        s.handle(down);
        assert_eq!(s.width, 512);
        (s.width, s.height) = (128, 128);
        s.handle(down);
        assert_eq!((s.width, s.height), (1024, 1024), "wraps");
    }

    #[test]
    fn toggles_and_screenshot_and_quit() {
        let mut s = st();
        assert_eq!(s.handle(key('c')), vec![Action::Redraw]);
        assert!(s.heat);
        s.handle(key('c'));
        assert!(!s.heat);
        assert_eq!(s.handle(key('t')), vec![Action::Redraw]);
        assert!(s.tilt);
        assert_eq!(s.handle(key('p')), vec![Action::Screenshot]);
        assert_eq!(s.handle(key('h')), vec![Action::Redraw, Action::PrintHelp]);
        assert!(s.help);
        assert_eq!(s.handle(key('h')), vec![Action::Redraw]);
        let f1 = Input::Key {
            key: Key::F1,
            shift: false,
        };
        let esc = Input::Key {
            key: Key::Escape,
            shift: false,
        };
        s.handle(f1);
        assert!(s.help);
        assert_eq!(s.handle(esc), vec![Action::Redraw], "esc closes the list");
        assert!(!s.help);
        assert_eq!(s.handle(esc), vec![Action::Quit]);
        assert_eq!(s.handle(key('q')), vec![Action::Quit]);
        assert_eq!(s.handle(Input::Close), vec![Action::Quit]);
        assert_eq!(s.handle(key('x')), vec![], "unbound keys do nothing");
    }

    #[test]
    fn every_binding_is_listed() {
        let text = bindings_text();
        for k in [
            "1 2 3 4", "9", "space", "r", "n  b", "shift+s", "c", "t", "p", "F1", "esc",
        ] {
            assert!(text.contains(k), "{k} missing from\n{text}");
        }
        assert_eq!(text.lines().count(), BINDINGS.len());
    }

    #[test]
    fn turn_only_orbit_is_the_render_frame_camera() {
        let b = Aabb::new(Vec3::new(-1.0, 0.0, -2.0), Vec3::new(3.0, 1.0, 0.5));
        let base = Camera::default_for(&b);
        let o = Orbit {
            yaw: 37.0,
            ..Orbit::default()
        };
        assert!(o.is_turn_only());
        assert_eq!(o.camera(&base), base.rotated(37.0), "bit for bit");
        // Pitch lifts the eye, zoom scales the distance, and the camera stays valid.
        let o = Orbit {
            yaw: 10.0,
            pitch: 30.0,
            zoom: 0.5,
        };
        assert!(!o.is_turn_only());
        let c = o.camera(&base);
        let d0 = (base.eye - base.target).length();
        assert!(((c.eye - c.target).length() - 0.5 * d0).abs() < 1e-9);
        assert!(c.eye.y > base.target.y);
        assert!(c.raygen(8, 8).is_ok());
        let o = Orbit {
            pitch: -PITCH_LIMIT,
            ..Orbit::default()
        };
        assert!(o.camera(&base).raygen(8, 8).is_ok());
    }

    #[test]
    fn the_raster_configuration_runs_on_the_gl_context() {
        assert!(Config::Raster.on_gpu() && !Config::Cpu(Kind::Kd).on_gpu());
    }
}
