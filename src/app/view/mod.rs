//! `wattcast view`: a desktop window that shows every configuration casting rays, live, with
//! its cost on screen.
//!
//! - [`state`]: the pure state machine (configurations, camera, sizes, toggles) that every
//!   key and mouse input goes through; unit-tested with synthetic events.
//! - [`worker`]: the render thread that owns the scenes, their structures (built once per
//!   scene and kept), the CPU pool and the GPU session, so the window never waits for a frame.
//! - [`window`]: the winit event loop: input to the state machine, frames asked of the
//!   worker, the status lines and the key list drawn with [`text`]'s bitmap font, and the
//!   same status in the window title.
//! - [`gfx`]: the GL resources apart from the event loop: the glutin context (through
//!   glutin-winit), the glow program and textures that draw the last finished frame on a
//!   quad scaled to the window (thesis Figure 2-2).
//!
//! Frames follow the thesis' run: the camera turns 1 degree about the scene after each
//! finished frame while auto-rotation is on, so with the default view frame N is
//! `wattcast render --frame N`; a screenshot prints the `render` command of its frame.

pub mod gfx;
pub mod meter;
pub mod state;
pub mod text;
pub mod window;
pub mod worker;

use crate::accel::Kind;
use crate::base::error::{Error, Result};
use crate::scene::{self, builtin};
use crate::study::config::{at_least_one, Size, Unit};
use state::{Config, ViewState};
use std::path::PathBuf;
use worker::SceneSlot;

fn after_help() -> String {
    format!(
        "Keys (also on screen with h or F1):\n{}\nThe status line (and the window title) shows the configuration, size, frame, \
         frames per second, milliseconds per frame, Mrays/s, the GPU's passes and unfinished rays, \
         and watts and joules per frame where a meter is available.",
        state::bindings_text()
    )
}

/// `wattcast view`: open a window on one configuration (keys 1-9 switch).
#[derive(clap::Args, Debug)]
#[command(after_help = after_help())]
pub struct ViewArgs {
    /// GPU: which EGL device and OpenGL API (--gpu-device, --require-hardware, --gl).
    #[command(flatten)]
    pub device: crate::study::config::DeviceArgs,
    /// GPU: the pipeline of the GPU configurations (--gpu-pipeline, --gpu-tiles).
    #[command(flatten)]
    pub pipeline: crate::study::config::PipelineArgs,
    /// A built-in scene (triangle, toys, dragon, bunny, complex) or a path to an .obj/.ply
    /// file (n and b step through it and the built-in scenes).
    #[arg(long, default_value = "bunny")]
    pub scene: String,
    /// The unit of the first configuration shown (raster: the OpenGL baseline).
    #[arg(long, value_enum, default_value_t = Unit::Cpu)]
    pub unit: Unit,
    /// The structure of the first configuration shown (ignored by --unit raster).
    #[arg(long, value_enum, default_value_t = Kind::Bvh)]
    pub structure: Kind,
    /// Internal (ray-cast) image size WxH, drawn scaled to the window.
    #[arg(long, default_value = "512x512")]
    pub size: Size,
    /// Render this many frames, then exit (for scripted checks).
    #[arg(long, value_parser = at_least_one::<u64>)]
    pub frames: Option<u64>,
    /// With --frames: save the last frame's ray-cast image here (PNG) before exiting, and
    /// print its frame number and the `wattcast render` command that draws the same image.
    #[arg(long, requires = "frames")]
    pub screenshot: Option<PathBuf>,
    /// Start with the auto-rotation (1 degree a frame) off.
    #[arg(long)]
    pub no_rotate: bool,
    /// CPU threads (default: one per core).
    #[arg(long, value_parser = crate::study::config::thread_count)]
    pub threads: Option<usize>,
    /// Energy meters for the status line: auto, rapl, perf, nvml, battery or none (as for
    /// the bench).
    #[arg(long, default_value = "auto")]
    pub meter: String,
}

/// The scene list `n`/`b` step through, and the index of `spec` in it: the built-in scenes,
/// with a file scene first.
pub fn scene_list(spec: &str) -> (Vec<String>, usize) {
    let mut names: Vec<String> = builtin::NAMES.iter().map(|s| s.to_string()).collect();
    match names.iter().position(|n| n == spec) {
        Some(k) => (names, k),
        None => {
            names.insert(0, spec.to_string());
            (names, 0)
        }
    }
}

/// Run `wattcast view`.
pub fn view(args: &ViewArgs) -> Result<()> {
    args.device.apply();
    let pipeline = args.pipeline.one(false)?;
    let config = Config::new(args.unit, args.structure);
    let (w, h) = args.size.pair();
    if let Some(p) = &args.screenshot {
        crate::base::system::writable("--screenshot", p)?;
    }
    if args.screenshot.is_some() && args.frames.is_none() {
        return Err(Error::input("--screenshot: needs --frames N"));
    }
    let meter = crate::energy::MeterChoice::parse(&args.meter)?;
    let (names, first) = scene_list(&args.scene);
    let mesh = scene::resolve(&args.scene)?;
    let mut slots: Vec<SceneSlot> = names
        .iter()
        .map(|spec| SceneSlot {
            spec: spec.clone(),
            mesh: None,
        })
        .collect();
    slots[first].mesh = Some(mesh);
    let mut st = ViewState::new(config, names.len(), w, h);
    st.scene = first;
    st.auto_rotate = !args.no_rotate;
    window::run(
        window::RunOptions {
            scenes: names,
            state: st,
            frames: args.frames,
            screenshot: args.screenshot.clone(),
            threads: args.threads,
            meter,
            pipeline,
        },
        slots,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_list_puts_a_file_first() {
        let (l, k) = scene_list("dragon");
        assert_eq!(l.len(), builtin::NAMES.len());
        assert_eq!(l[k], "dragon");
        let (l, k) = scene_list("my.obj");
        assert_eq!((k, l[0].as_str()), (0, "my.obj"));
        assert_eq!(l.len(), builtin::NAMES.len() + 1);
    }

    #[test]
    fn bad_arguments_are_input_errors_before_any_window() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct T {
            #[command(flatten)]
            a: ViewArgs,
        }
        let parse = |v: &[&str]| T::try_parse_from(std::iter::once("t").chain(v.iter().copied()));
        // clap refuses these (the command line turns its errors into exit 2)...
        for bad in [
            &["--unit", "tpu"][..],
            &["--structure", "octree"],
            &["--size", "0x4"],
            &["--frames", "0"],
            &["--threads", "0"],
            &["--gpu-tiles", "0"],
            &["--gpu-pipeline", "mesh"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
        // ...and the viewer these, before any window opens.
        for bad in [
            &["--scene", "no-such-scene"][..],
            &["--meter", "joulemeter"],
            &["--gpu-pipeline", "compute", "--gpu-tiles", "2"],
            &["--gpu-pipeline", "fragment,compute"],
        ] {
            let t = parse(bad).unwrap();
            let e = view(&t.a).unwrap_err();
            assert_eq!(e.exit_code(), 2, "{bad:?}: {e}");
        }
        assert!(parse(&["--screenshot", "x.png"]).is_err(), "needs --frames");
        let t = parse(&["--frames", "2", "--screenshot", "x.png", "--scene", "toys"]).unwrap();
        assert_eq!(t.a.frames, Some(2));
    }
}
