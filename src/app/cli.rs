//! The command line: `wattcast scenes | render | info | view | bench | figures | reproduce |
//! accuracy | stress | tradeoff | coverage`, parsed by clap into each command's typed
//! arguments and dispatched. clap's errors become one line and exit 2.

use super::commands::{self, RenderArgs};
use crate::base::error::{Error, Result};
use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "wattcast",
    version,
    about = "Ray casting with a uniform grid, Kd-tree and BVH on the CPU and as GPGPU fragment shaders"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// List the built-in scenes with their triangle counts, bounds and sources.
    Scenes,
    /// Render one frame of a scene with one unit and structure.
    Render(Box<RenderArgs>),
    /// Print the GL context the GPU unit would use (EGL device, version, renderer, limits).
    Info(commands::InfoArgs),
    /// Open a window that shows a configuration casting rays live (keys 1-9 switch).
    View(Box<super::view::ViewArgs>),
    /// Run the energy and time study: scenes x configurations x sizes (thesis chapter 5).
    Bench(Box<crate::study::bench::BenchArgs>),
    /// Draw the figures, Table 7-1 and the report of a bench run directory.
    Figures(Box<crate::study::figures::FiguresArgs>),
    /// The whole study on the built-in scenes with the thesis' settings (--quick: ~10 min).
    Reproduce(Box<crate::study::reproduce::ReproduceArgs>),
    /// Error of every configuration against a float64 reference caster.
    Accuracy(Box<crate::study::accuracy::AccuracyArgs>),
    /// The catalogue of adversarial numerical cases on every configuration.
    Stress(Box<crate::study::stress::StressArgs>),
    /// Run time against error: every configuration and knob, CSV and Pareto plots.
    Tradeoff(Box<crate::study::tradeoff::TradeoffArgs>),
    /// Frame cost against screen coverage, skipping on and off (the field of view widened).
    Coverage(Box<crate::study::coverage::CoverageArgs>),
}

/// Parse the command line and run it.
pub fn run() -> Result<()> {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                let _ = e.print();
                std::process::exit(
                    if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                        2
                    } else {
                        0
                    },
                );
            }
            // clap's message runs over several lines; keep the first, which names the
            // option and the value at fault.
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            return Err(Error::input(format!("{first} (see wattcast --help)")));
        }
    };
    match cli.cmd {
        Cmd::Scenes => commands::scenes(),
        Cmd::Render(a) => commands::render(&a),
        Cmd::Info(a) => commands::info(&a),
        Cmd::View(a) => super::view::view(&a),
        Cmd::Bench(a) => crate::study::bench::bench(&a),
        Cmd::Figures(a) => crate::study::figures::figures(&a),
        Cmd::Reproduce(a) => crate::study::reproduce::reproduce(&a),
        Cmd::Accuracy(a) => crate::study::accuracy::accuracy(&a),
        Cmd::Stress(a) => crate::study::stress::stress(&a),
        Cmd::Tradeoff(a) => crate::study::tradeoff::tradeoff(&a),
        Cmd::Coverage(a) => crate::study::coverage::coverage_cmd(&a),
    }
}
