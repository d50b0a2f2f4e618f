//! The figures of chapters 5 and 6, as PNG and SVG, in the thesis' conventions (section
//! 5.2): OpenGL a blue dot on a blue line, CPU structures a green square, GPU structures a
//! purple triangle; the line of the uniform grid orange, the Kd-tree green, the BVH blue,
//! the naive caster ("BasicAS") pink.
//!
//! | file                        | thesis                 | what                                    |
//! |-----------------------------|------------------------|-----------------------------------------|
//! | `fig5-7_total.png`          | Figure 5-7             | total energy of each configuration      |
//! | `fig5-8_frames.png`         | Figure 5-8             | frames rendered, logarithmic axis       |
//! | `SCENE_watts.png`           | 6-3, 6-5, 6-8, 6-12, 6-15 | power against viewport size          |
//! | `SCENE_energy.png`          | 6-1, 6-6, 6-9, 6-13, 6-16 | joules per frame against size        |
//! | `SCENE_time.png`            | 6-2, 6-10              | seconds per frame against size          |
//! | `SCENE_relative.png`        | 6-4, 6-7, 6-11, 6-14, 6-17 | per frame relative to the CPU grid  |
//! | `size_WxH.png`              | 6-18 to 6-21           | per frame against triangle count        |
//!
//! Where energy was not measured the same figures are drawn from time and titled so: the
//! energy figures become seconds per frame, the power figures frames per second, and the
//! thesis' number stays on the figure it stands in for. Cells that did not finish every ray
//! (GPU with `--no-resume`) are left out, as the thesis left out its unrenderable ones.
//! Every joule and watt axis says what its figures cover ("J/frame (GPU board, NVML)": see
//! [`crate::energy::domain`]); cells whose joules cover different domains are drawn from
//! time, never compared.

use super::results::{atomic_write, Row, Run};
use super::table::{self, Line, Measure};
use super::{report, size_name, Config};
use crate::accel::Kind;
use crate::base::error::{Error, Result};
use crate::gpu::GpuPipeline;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod passes;

/// `wattcast figures DIR`: (re)write the figures, Table 7-1 and the report of a run.
#[derive(clap::Args, Debug, Clone)]
pub struct FiguresArgs {
    /// The run directory (as written by `wattcast bench` or `wattcast reproduce`).
    pub dir: PathBuf,
}

/// The entry point of `wattcast figures`.
pub fn figures(args: &FiguresArgs) -> Result<()> {
    let w = write_all(&args.dir)?;
    println!(
        "{} figures in {}, Table 7-1 in {}, report in {}",
        w.figures.len(),
        args.dir.join("figures").display(),
        args.dir.join("table7-1.csv").display(),
        args.dir.join("report.md").display()
    );
    Ok(())
}

/// What [`write_all`] wrote.
pub struct Written {
    pub figures: Vec<FigureInfo>,
    pub report: PathBuf,
}

/// One figure written.
#[derive(Clone, Debug)]
pub struct FigureInfo {
    /// The file's path relative to the run directory, less `.png` and `.svg` (both are
    /// written): `figures/bunny_energy`.
    pub file: String,
    /// The title drawn above the plot (and the report's heading for it).
    pub title: String,
    /// "Figure 6-13", when the thesis has one.
    pub thesis: Option<String>,
    /// Drawn from time because energy was not measured.
    pub from_time: bool,
    /// The lines drawn under the title: triangle counts, cells left out.
    pub notes: Vec<String>,
}

impl FigureInfo {
    /// `figures/bunny_energy.png`.
    pub fn png(&self) -> String {
        format!("{}.png", self.file)
    }
    /// `figures/bunny_energy.svg`.
    pub fn svg(&self) -> String {
        format!("{}.svg", self.file)
    }
}

/// Write every figure, Table 7-1 (`table7-1.csv`) and `report.md` of the run in `dir`.
pub fn write_all(dir: &Path) -> Result<Written> {
    let run = Run::load(dir)?;
    let figs = draw_all(&run, &dir.join("figures"))?;
    let t = table::table_7_1(&run);
    atomic_write(&dir.join("table7-1.csv"), &super::results::to_csv(&t)?)?;
    let report = report::write(&run, &figs, &t)?;
    Ok(Written {
        figures: figs,
        report,
    })
}

/// The thesis' number of the figure for `scene` and `what` (energy, time, watts, relative).
fn thesis_number(scene: &str, what: &str) -> Option<&'static str> {
    Some(match (scene, what) {
        ("triangle", "energy") => "Figure 6-1",
        ("triangle", "time") => "Figure 6-2",
        ("triangle", "watts") => "Figure 6-3",
        ("triangle", "relative") => "Figure 6-4",
        ("toys", "watts") => "Figure 6-5",
        ("toys", "energy") => "Figure 6-6",
        ("toys", "relative") => "Figure 6-7",
        ("dragon", "watts") => "Figure 6-8",
        ("dragon", "energy") => "Figure 6-9",
        ("dragon", "time") => "Figure 6-10",
        ("dragon", "relative") => "Figure 6-11",
        ("bunny", "watts") => "Figure 6-12",
        ("bunny", "energy") => "Figure 6-13",
        ("bunny", "relative") => "Figure 6-14",
        ("complex", "watts") => "Figure 6-15",
        ("complex", "energy") => "Figure 6-16",
        ("complex", "relative") => "Figure 6-17",
        _ => return None,
    })
}

fn size_figure_number(size: (u32, u32)) -> Option<&'static str> {
    Some(match size {
        (128, 128) => "Figure 6-18",
        (256, 256) => "Figure 6-19",
        (512, 512) => "Figure 6-20",
        (1024, 1024) => "Figure 6-21",
        _ => return None,
    })
}

/// The thesis' scene names.
pub fn scene_title(scene: &str) -> String {
    match scene {
        "triangle" => "the Single Triangle".into(),
        "toys" => "the Toy Scene".into(),
        "dragon" => "the Small Dragon".into(),
        "bunny" => "the Stanford Bunny".into(),
        "complex" => "the Complex Scene".into(),
        s => s.to_string(),
    }
}

/// What to draw.
struct Chart {
    title: String,
    notes: Vec<String>,
    x: XAxis,
    x_desc: String,
    y_desc: String,
    y_log: bool,
    series: Vec<Series>,
    bars: bool,
    reference: Option<(f64, String)>,
    /// The run's GPU cells ran in several pipelines: the legend names each line's.
    several: bool,
    /// Stacked bars of a frame's GPU time by pass kind, one per category, in place of the
    /// series' bars ([`passes`]); empty for every other figure.
    stacked: Vec<crate::gpu::PassTimes>,
}

enum XAxis {
    /// Evenly spaced categories; a point's x is the category's index.
    Categories(Vec<String>),
    /// A linear axis from 0 (triangle counts).
    Linear { max: f64 },
}

struct Series {
    line: Line,
    points: Vec<(f64, f64)>,
}

/// A line's colour: its structure's, lighter for the compute pipeline.
fn line_color(l: Line) -> RGBColor {
    let RGBColor(r, g, b) = structure_color(l.config);
    match l.pipeline {
        Some(GpuPipeline::Compute) => {
            let light = |c: u8| c + (255 - c) / 2;
            RGBColor(light(r), light(g), light(b))
        }
        _ => RGBColor(r, g, b),
    }
}

fn structure_color(c: Config) -> RGBColor {
    match c.kind() {
        None => RGBColor(0, 150, 255),
        Some(Kind::Grid) => RGBColor(255, 140, 0),
        Some(Kind::Kd) => RGBColor(34, 139, 34),
        Some(Kind::Bvh) => RGBColor(20, 60, 200),
        Some(Kind::Naive) => RGBColor(255, 105, 180),
    }
}

fn marker_color(c: Config) -> RGBColor {
    match c {
        Config::Cpu(_) => RGBColor(0, 170, 0),
        Config::Gpu(_) => RGBColor(128, 0, 170),
        Config::Raster => RGBColor(0, 90, 255),
    }
}

/// Register the embedded fonts as plotters' "sans-serif" (once): every plot of the study
/// is drawn with them, whatever fonts the machine has.
pub(crate) fn register_fonts() {
    static ONCE: OnceLock<()> = OnceLock::new();
    ONCE.get_or_init(|| {
        // DejaVu Sans (Bitstream Vera licence), embedded by the `dejavu` crate.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
        let _ = plotters::style::register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

const W: u32 = 1100;
const H: u32 = 680;
const LEGEND_W: u32 = 250;

fn e<T: std::fmt::Display>(x: T) -> String {
    x.to_string()
}

/// Ticks for a log axis: 1, 2, 5 times powers of ten in [lo, hi] (powers alone if many).
fn log_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let (a, b) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mut v = Vec::new();
    for d in a..=b {
        for m in [1.0, 2.0, 5.0] {
            let x = m * 10f64.powi(d);
            if x >= lo * 0.999 && x <= hi * 1.001 {
                v.push(x);
            }
        }
    }
    if v.len() > 12 {
        v.retain(|x| (x.log10() - x.log10().round()).abs() < 1e-9);
    }
    if v.len() < 2 {
        v = vec![lo, hi];
    }
    v
}

/// Ticks for a linear axis from `lo` to `hi`, about six.
fn lin_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-12);
    let raw = span / 6.0;
    let p = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| span / s <= 7.0)
        .unwrap_or(10.0 * p);
    let mut v = Vec::new();
    let mut x = (lo / step).ceil() * step;
    while x <= hi + step * 1e-9 {
        v.push(if x.abs() < step * 1e-9 { 0.0 } else { x });
        x += step;
    }
    v
}

/// A tick label: as few digits as the value needs.
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if a >= 1e5 {
        return format!("{:.0}k", v / 1e3);
    }
    if a >= 1e4 {
        let s = format!("{:.1}k", v / 1e3);
        return s.replace(".0k", "k");
    }
    let decimals = (-(a.log10().floor()) as i32 + 1).clamp(0, 8) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn wrap(s: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut cur = String::new();
    for word in s.split_whitespace() {
        if !cur.is_empty() && cur.len() + 1 + word.len() > width {
            lines.push(std::mem::take(&mut cur));
        }
        if !cur.is_empty() {
            cur.push(' ');
        }
        cur.push_str(word);
    }
    if !cur.is_empty() {
        lines.push(cur);
    }
    lines
}

/// The drawing's error: plotters' message.
type Drawn = std::result::Result<(), String>;

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, c: &Chart) -> Drawn {
    root.fill(&WHITE).map_err(e)?;
    let rest = draw_head(root, c)?;
    let (plot, legend) = rest.split_horizontally(W - LEGEND_W);
    let (ylo, yhi) = y_range(c);
    let ty = |y: f64| if c.y_log { y.log10() } else { y };
    let (xlo, xhi) = match &c.x {
        XAxis::Categories(v) => (-0.5, v.len() as f64 - 0.5),
        XAxis::Linear { max } => (-max * 0.03, max * 1.05),
    };
    let mut chart = ChartBuilder::on(&plot)
        .margin_left(12)
        .margin_right(16)
        .margin_top(8)
        .margin_bottom(8)
        .x_label_area_size(if c.bars { 110 } else { 56 })
        .y_label_area_size(90)
        .build_cartesian_2d(xlo..xhi, ty(ylo)..ty(yhi))
        .map_err(e)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(0)
        .x_desc(c.x_desc.clone())
        .y_desc(c.y_desc.clone())
        .axis_desc_style(("sans-serif", 16))
        .draw()
        .map_err(e)?;
    draw_y_ticks(root, &mut chart, c, (xlo, xhi), (ylo, yhi))?;
    draw_x_labels(root, &chart, c, ty(ylo))?;
    if let Some((y, _)) = &c.reference {
        chart
            .draw_series(DashedLineSeries::new(
                [(xlo, ty(*y)), (xhi, ty(*y))],
                8,
                5,
                RGBColor(110, 110, 110).stroke_width(2),
            ))
            .map_err(e)?;
    }
    if !c.stacked.is_empty() {
        passes::draw_stacked(&mut chart, c)?;
        passes::draw_kind_legend(&legend)?;
    } else if c.bars {
        draw_bars(&mut chart, c, ty(ylo))?;
        draw_legend(&legend, c)?;
    } else {
        draw_lines(&mut chart, c)?;
        draw_legend(&legend, c)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// The title and the notes above the plot; the area left below them.
fn draw_head<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart,
) -> std::result::Result<DrawingArea<DB, Shift>, String> {
    let note_lines: Vec<String> = c.notes.iter().flat_map(|n| wrap(n, 130)).collect();
    let title_lines = wrap(&c.title, 80);
    let head = 16 + 28 * title_lines.len() as u32 + 18 * note_lines.len() as u32 + 6;
    let (top, rest) = root.split_vertically(head);
    for (k, l) in title_lines.iter().enumerate() {
        top.draw(&Text::new(
            l.clone(),
            (20, 12 + 28 * k as i32),
            ("sans-serif", 22)
                .into_font()
                .style(FontStyle::Bold)
                .color(&BLACK),
        ))
        .map_err(e)?;
    }
    let y0 = 14 + 28 * title_lines.len() as i32;
    for (k, l) in note_lines.iter().enumerate() {
        top.draw(&Text::new(
            l.clone(),
            (20, y0 + 18 * k as i32),
            ("sans-serif", 14).into_font().color(&RGBColor(90, 90, 90)),
        ))
        .map_err(e)?;
    }
    Ok(rest)
}

/// Whether `y` can be drawn on the chart's axis (a log axis has no place for 0).
fn drawable(c: &Chart, y: f64) -> bool {
    y.is_finite() && (!c.y_log || y > 0.0)
}

/// The y range: the values and the reference line with some room, bars on a log axis
/// standing on the decade below the smallest.
fn y_range(c: &Chart) -> (f64, f64) {
    let ys: Vec<f64> = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(c.reference.iter().map(|r| r.0))
        .filter(|&y| drawable(c, y))
        .collect();
    if ys.is_empty() {
        return if c.y_log { (0.1, 10.0) } else { (0.0, 1.0) };
    }
    let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if c.y_log && c.bars {
        (10f64.powf(lo.log10().floor()), hi * 1.25)
    } else if c.y_log {
        let (lo, hi) = if hi / lo < 1.5 {
            (lo / 1.5, hi * 1.5)
        } else {
            (lo, hi)
        };
        (lo / 1.25, hi * 1.25)
    } else {
        (0.0f64.min(lo), if hi > 0.0 { hi * 1.12 } else { 1.0 })
    }
}

fn label_font() -> TextStyle<'static> {
    ("sans-serif", 14).into_font().color(&BLACK)
}

/// Grid lines across the plot at the y ticks, their labels left of the axis.
fn draw_y_ticks<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &mut Ctx2d<'_, DB>,
    c: &Chart,
    (xlo, xhi): (f64, f64),
    (ylo, yhi): (f64, f64),
) -> Drawn {
    let ty = |y: f64| if c.y_log { y.log10() } else { y };
    let grid = RGBColor(225, 225, 225);
    let ticks = if c.y_log {
        log_ticks(ylo, yhi)
    } else {
        lin_ticks(ylo, yhi)
    };
    for t in ticks {
        chart
            .draw_series(LineSeries::new(
                [(xlo, ty(t)), (xhi, ty(t))],
                grid.stroke_width(1),
            ))
            .map_err(e)?;
        let (px, py) = chart.backend_coord(&(xlo, ty(t)));
        root.draw(&Text::new(
            fmt_num(t),
            (px - 8, py),
            label_font().pos(Pos::new(HPos::Right, VPos::Center)),
        ))
        .map_err(e)?;
    }
    Ok(())
}

/// The x axis' labels under the plot: categories (a bar chart's stacked a word a line),
/// or linear ticks.
fn draw_x_labels<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Ctx2d<'_, DB>,
    c: &Chart,
    y_axis: f64,
) -> Drawn {
    let below = |text: &str, x: f64, line: i32| {
        let (px, py) = chart.backend_coord(&(x, y_axis));
        root.draw(&Text::new(
            text.to_string(),
            (px, py + 8 + 16 * line),
            label_font().pos(Pos::new(HPos::Center, VPos::Top)),
        ))
        .map_err(e)
    };
    match &c.x {
        XAxis::Categories(v) => {
            for (i, l) in v.iter().enumerate() {
                if c.bars {
                    // Long configuration names: stacked words.
                    for (k, part) in l.split(' ').enumerate() {
                        below(part, i as f64, k as i32)?;
                    }
                } else {
                    below(l, i as f64, 0)?;
                }
            }
        }
        XAxis::Linear { max } => {
            for t in lin_ticks(0.0, *max) {
                below(&fmt_num(t), t, 0)?;
            }
        }
    }
    Ok(())
}

const MARKER: i32 = 7;

/// A bar per point, its unit's marker on top.
fn draw_bars<DB: DrawingBackend>(chart: &mut Ctx2d<'_, DB>, c: &Chart, base: f64) -> Drawn {
    let ty = |y: f64| if c.y_log { y.log10() } else { y };
    let base = if c.y_log { base } else { 0.0 };
    for s in &c.series {
        for &(x, y) in s.points.iter().filter(|p| drawable(c, p.1)) {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.32, base), (x + 0.32, ty(y))],
                    line_color(s.line).filled(),
                )))
                .map_err(e)?;
            draw_marker(chart, s.line.config, (x, ty(y)), MARKER)?;
        }
    }
    Ok(())
}

/// A line per series (OpenGL's dashed), its unit's marker at each point.
fn draw_lines<DB: DrawingBackend>(chart: &mut Ctx2d<'_, DB>, c: &Chart) -> Drawn {
    let ty = |y: f64| if c.y_log { y.log10() } else { y };
    for s in &c.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| drawable(c, p.1))
            .map(|p| (p.0, ty(p.1)))
            .collect();
        let style = line_color(s.line).stroke_width(3);
        if s.line.config == Config::Raster {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 10, 4, style))
                .map_err(e)?;
        } else {
            chart
                .draw_series(LineSeries::new(pts.clone(), style))
                .map_err(e)?;
        }
        for p in pts {
            draw_marker(chart, s.line.config, p, MARKER)?;
        }
    }
    Ok(())
}

/// Three short dashes from x = 14 at height `y`: a dashed line's legend.
fn legend_dashes<DB: DrawingBackend>(
    legend: &DrawingArea<DB, Shift>,
    y: i32,
    dash: i32,
    style: ShapeStyle,
) -> Drawn {
    for k in 0..3 {
        let x0 = 14 + 13 * k;
        legend
            .draw(&PathElement::new(vec![(x0, y), (x0 + dash, y)], style))
            .map_err(e)?;
    }
    Ok(())
}

/// A legend entry's text right of its symbol.
fn legend_text<DB: DrawingBackend>(legend: &DrawingArea<DB, Shift>, text: String, y: i32) -> Drawn {
    legend
        .draw(&Text::new(
            text,
            (60, y),
            label_font().pos(Pos::new(HPos::Left, VPos::Center)),
        ))
        .map_err(e)
}

/// The legend: line colour for the structure, marker for the unit.
fn draw_legend<DB: DrawingBackend>(legend: &DrawingArea<DB, Shift>, c: &Chart) -> Drawn {
    legend.fill(&WHITE).map_err(e)?;
    let mut y = 24;
    legend
        .draw(&Text::new(
            "configuration",
            (14, y - 14),
            ("sans-serif", 15)
                .into_font()
                .style(FontStyle::Bold)
                .color(&BLACK),
        ))
        .map_err(e)?;
    for s in &c.series {
        y += 26;
        let col = line_color(s.line);
        if c.bars {
            legend
                .draw(&Rectangle::new([(14, y - 7), (50, y + 7)], col.filled()))
                .map_err(e)?;
        } else if s.line.config == Config::Raster {
            legend_dashes(legend, y, 9, col.stroke_width(3))?;
        } else {
            legend
                .draw(&PathElement::new(
                    vec![(14, y), (50, y)],
                    col.stroke_width(3),
                ))
                .map_err(e)?;
        }
        legend_marker(legend, s.line.config, (32, y), MARKER)?;
        let mut label = s.line.label(c.several);
        if s.points.is_empty() {
            label.push_str(" (no data)");
        }
        legend_text(legend, label, y)?;
    }
    if let Some((_, l)) = &c.reference {
        y += 30;
        legend_dashes(legend, y, 8, RGBColor(110, 110, 110).stroke_width(2))?;
        legend_text(legend, l.clone(), y)?;
    }
    Ok(())
}

type Ctx2d<'a, DB> = ChartContext<
    'a,
    DB,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_marker<DB: DrawingBackend>(
    chart: &mut Ctx2d<'_, DB>,
    c: Config,
    p: (f64, f64),
    s: i32,
) -> std::result::Result<(), String> {
    let col = marker_color(c);
    let fill = col.filled();
    let edge = WHITE.stroke_width(1);
    match c {
        Config::Cpu(_) => chart
            .draw_series(std::iter::once(
                EmptyElement::at(p)
                    + Rectangle::new([(-s + 1, -s + 1), (s - 1, s - 1)], fill)
                    + Rectangle::new([(-s + 1, -s + 1), (s - 1, s - 1)], edge),
            ))
            .map(|_| ())
            .map_err(e),
        Config::Gpu(_) => chart
            .draw_series(std::iter::once(
                EmptyElement::at(p) + TriangleMarker::new((0, 0), s + 2, fill),
            ))
            .map(|_| ())
            .map_err(e),
        Config::Raster => chart
            .draw_series(std::iter::once(
                EmptyElement::at(p) + Circle::new((0, 0), s, fill) + Circle::new((0, 0), s, edge),
            ))
            .map(|_| ())
            .map_err(e),
    }
}

fn legend_marker<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    c: Config,
    (x, y): (i32, i32),
    s: i32,
) -> std::result::Result<(), String> {
    let fill = marker_color(c).filled();
    match c {
        Config::Cpu(_) => area
            .draw(&Rectangle::new(
                [(x - s + 1, y - s + 1), (x + s - 1, y + s - 1)],
                fill,
            ))
            .map_err(e),
        Config::Gpu(_) => area
            .draw(&TriangleMarker::new((x, y), s + 2, fill))
            .map_err(e),
        Config::Raster => area.draw(&Circle::new((x, y), s, fill)).map_err(e),
    }
}

/// Render `c` to `dir/stem.png` and `dir/stem.svg`.
fn save(c: &Chart, dir: &Path, stem: &str) -> Result<()> {
    register_fonts();
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        draw(&root, c).map_err(|m| Error::other(format!("{stem}.png: {m}")))?;
    }
    let mut png = Vec::new();
    {
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&buf, W, H, image::ExtendedColorType::Rgb8)
            .map_err(|m| Error::other(format!("{stem}.png: {m}")))?;
    }
    atomic_write(&dir.join(format!("{stem}.png")), &png)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (W, H)).into_drawing_area();
        draw(&root, c).map_err(|m| Error::other(format!("{stem}.svg: {m}")))?;
    }
    atomic_write(&dir.join(format!("{stem}.svg")), svg.as_bytes())
}

/// Draw every figure of the run into `dir`.
pub fn draw_all(run: &Run, dir: &Path) -> Result<Vec<FigureInfo>> {
    std::fs::create_dir_all(dir)
        .map_err(|m| Error::input(format!("{}: cannot create: {m}", dir.display())))?;
    let d = Data::of(run);
    let mut out = Out {
        dir,
        figs: Vec::new(),
    };
    totals(&mut out, &d)?;
    for (scene, tris) in &d.scenes {
        let v = SceneView::new(&d, scene, *tris);
        power(&mut out, &v)?;
        energy_and_time(&mut out, &v)?;
        relative(&mut out, &v)?;
        iterations(&mut out, &v)?;
        passes::pass_times(&mut out, &d, scene)?;
    }
    for &sz in &d.sizes {
        against_triangles(&mut out, &d, sz)?;
    }
    Ok(out.figs)
}

/// The figures written so far, and where.
struct Out<'a> {
    dir: &'a Path,
    figs: Vec<FigureInfo>,
}

impl Out<'_> {
    /// Save `c` as `figures/stem.png` and `.svg`, and list it.
    fn emit(&mut self, c: Chart, stem: &str, thesis: Option<&str>, from_time: bool) -> Result<()> {
        save(&c, self.dir, stem)?;
        self.figs.push(FigureInfo {
            file: format!("figures/{stem}"),
            title: c.title,
            thesis: thesis.map(str::to_string),
            from_time,
            notes: c.notes,
        });
        Ok(())
    }
}

/// The run's rows and what the figures are drawn over.
struct Data<'a> {
    rows: &'a [Row],
    net: bool,
    /// The lines drawn: each configuration, a GPU one once per pipeline it ran.
    configs: Vec<Line>,
    /// The GPU cells ran in several pipelines.
    several: bool,
    sizes: Vec<(u32, u32)>,
    scenes: Vec<(String, u64)>,
}

impl<'a> Data<'a> {
    fn of(run: &'a Run) -> Data<'a> {
        let rows = &run.rows;
        Data {
            rows,
            net: run.settings.subtract_idle,
            configs: table::lines(rows),
            several: table::several_pipelines(rows),
            sizes: table::sizes(rows),
            scenes: table::scenes(rows),
        }
    }
    /// The measure of `rows` and, where it is time, why energy is not used (short).
    fn measure(&self, rows: &[&Row]) -> (Measure, String) {
        let m = table::measure_for(rows.iter().copied(), self.net);
        let why = table::short_reason(&table::energy_reason(rows.iter().copied()));
        (m, why)
    }
    /// The complete cell of `scene`, `c` and `size`.
    fn complete(&self, scene: &str, l: Line, size: (u32, u32)) -> Option<&'a Row> {
        table::find_line(self.rows, scene, l, size).filter(|r| r.complete())
    }
}

/// The note on cells left out for unfinished rays, where there are any.
fn skipped_note(rs: &[&Row]) -> Option<String> {
    let n = rs.iter().filter(|r| r.ok() && !r.complete()).count();
    (n > 0).then(|| {
        format!("{n} GPU cell(s) with unfinished rays (one pass, --no-resume) left out, as the thesis left out what it could not render")
    })
}

/// " (GPU board, NVML)": what the energy figures of `m` cover, or nothing where it is time
/// or unrecorded.
fn covered(m: Measure) -> String {
    match m {
        Measure::Energy {
            covers: Some(c), ..
        } => format!(" ({})", c.label()),
        _ => String::new(),
    }
}

/// "Figure 6-3: ", or "Figure 6-3 (from time): ", or nothing where the thesis has no
/// such figure.
fn numbered(t: Option<&str>, from_time: bool) -> String {
    match (t, from_time) {
        (Some(t), false) => format!("{t}: "),
        (Some(t), true) => format!("{t} (from time): "),
        (None, _) => String::new(),
    }
}

/// Figures 5-7 and 5-8: totals per configuration.
fn totals(out: &mut Out, d: &Data) -> Result<()> {
    let all: Vec<&Row> = d.rows.iter().collect();
    let (m, why) = d.measure(&all);
    let cats: Vec<String> = d.configs.iter().map(|c| c.label(d.several)).collect();
    let complete = |c: Line| d.rows.iter().filter(move |r| c.has(r) && r.complete());
    let per_cfg = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<Series> {
        let total = |c: Line| {
            let v: Vec<f64> = complete(c).filter_map(f).collect();
            (!v.is_empty()).then(|| v.iter().sum())
        };
        d.configs
            .iter()
            .enumerate()
            .map(|(i, &c)| Series {
                line: c,
                points: total(c).map(|v| vec![(i as f64, v)]).unwrap_or_default(),
            })
            .collect()
    };
    let counts: Vec<String> = d
        .configs
        .iter()
        .map(|&c| format!("{} {}", c.name(d.several), complete(c).count()))
        .collect();
    let counts = counts.join(", ");
    let (series, title, y_desc) = if m.is_energy() {
        (
            per_cfg(&|r| r.joules),
            "Figure 5-7: total energy of each configuration over its cells".to_string(),
            format!("joules (sum over the cells){}", covered(m)),
        )
    } else {
        (
            per_cfg(&|r| r.seconds),
            format!("Figure 5-7 (from time): total seconds of measured frames per configuration (energy unavailable: {why})"),
            "seconds (sum over the cells)".to_string(),
        )
    };
    let mut notes = vec![format!("cells per configuration: {counts}")];
    notes.extend(skipped_note(&all));
    let bars = |title: String, notes: Vec<String>, y_desc: &str, y_log: bool, series| Chart {
        title,
        notes,
        x: XAxis::Categories(cats.clone()),
        x_desc: String::new(),
        y_desc: y_desc.into(),
        y_log,
        series,
        bars: true,
        reference: None,
        several: d.several,
        stacked: Vec::new(),
    };
    out.emit(
        bars(title, notes, &y_desc, false, series),
        "fig5-7_total",
        Some("Figure 5-7"),
        !m.is_energy(),
    )?;
    let notes = vec![format!(
        "measured frames summed over the cells; cells per configuration: {counts}"
    )];
    out.emit(
        bars(
            "Figure 5-8: frames rendered by each configuration (logarithmic scale)".into(),
            notes,
            "frames rendered",
            true,
            per_cfg(&|r| Some(r.frames as f64)),
        ),
        "fig5-8_frames",
        Some("Figure 5-8"),
        false,
    )
}

/// One scene's figures against viewport size: what they share.
struct SceneView<'a> {
    d: &'a Data<'a>,
    scene: &'a str,
    /// The thesis' name of the scene.
    name: String,
    m: Measure,
    why: String,
    notes: Vec<String>,
}

impl<'a> SceneView<'a> {
    fn new(d: &'a Data<'a>, scene: &'a str, tris: u64) -> SceneView<'a> {
        let srows: Vec<&Row> = d.rows.iter().filter(|r| r.scene == scene).collect();
        let (m, why) = d.measure(&srows);
        let mut notes = vec![format!(
            "{tris} triangle{}",
            if tris == 1 { "" } else { "s" }
        )];
        notes.extend(skipped_note(&srows));
        SceneView {
            d,
            scene,
            name: scene_title(scene),
            m,
            why,
            notes,
        }
    }
    /// A line per configuration: `f` of each complete cell, by size.
    fn series(&self, f: &dyn Fn(&Row) -> Option<f64>) -> Vec<Series> {
        self.d
            .configs
            .iter()
            .map(|&c| Series {
                line: c,
                points: self
                    .d
                    .sizes
                    .iter()
                    .enumerate()
                    .filter_map(|(i, &sz)| {
                        f(self.d.complete(self.scene, c, sz)?).map(|v| (i as f64, v))
                    })
                    .collect(),
            })
            .filter(|s| !s.points.is_empty())
            .collect()
    }
    /// A chart against the run's sizes.
    fn chart(&self, title: String, y_desc: &str, y_log: bool, series: Vec<Series>) -> Chart {
        Chart {
            title,
            notes: self.notes.clone(),
            x: XAxis::Categories(self.d.sizes.iter().map(|s| size_name(s.0, s.1)).collect()),
            x_desc: "viewport size (pixels)".into(),
            y_desc: y_desc.into(),
            y_log,
            series,
            bars: false,
            reference: None,
            several: self.d.several,
            stacked: Vec::new(),
        }
    }
    fn stem(&self, what: &str) -> String {
        format!("{}_{what}", self.scene)
    }
}

/// Power (or, without energy, frame rate) against size.
fn power(out: &mut Out, v: &SceneView) -> Result<()> {
    let t = thesis_number(v.scene, "watts");
    let from_time = !v.m.is_energy();
    let tn = numbered(t, from_time);
    let mut c = if from_time {
        let title = format!(
            "{tn}frames per second for {} (energy unavailable: {})",
            v.name, v.why
        );
        v.chart(title, "frames per second", true, v.series(&|r| r.fps))
    } else {
        let title = format!("{tn}power while ray casting {}", v.name);
        let y = format!("watts{}", covered(v.m));
        v.chart(title, &y, false, v.series(&|r| r.watts))
    };
    c.notes.push(if from_time {
        "power cannot be drawn from time: the thesis' power figure is stood in for by the frame rate; why each meter is unavailable: report.md, 'Energy meters'"
    } else {
        "energy per second: not a measure of efficiency (the thesis, section 6.1.1), shown to relate energy to time"
    }.into());
    out.emit(c, &v.stem("watts"), t, from_time)
}

/// Energy and time per frame against size; from time, one figure for both.
fn energy_and_time(out: &mut Out, v: &SceneView) -> Result<()> {
    let te = thesis_number(v.scene, "energy");
    let tt = thesis_number(v.scene, "time");
    let spf = v.series(&|r| r.s_per_frame);
    if !v.m.is_energy() {
        let numbers: Vec<&str> = [te, tt].into_iter().flatten().collect();
        let tn = numbered(
            (!numbers.is_empty())
                .then(|| numbers.join(" and "))
                .as_deref(),
            true,
        );
        let title = format!(
            "{tn}seconds per frame of ray casting {} (energy unavailable: {})",
            v.name, v.why
        );
        let c = v.chart(title, "seconds per frame", true, spf);
        return out.emit(c, &v.stem("time"), te.or(tt), true);
    }
    let m = v.m;
    let title = format!(
        "{}energy per frame of ray casting {}",
        numbered(te, false),
        v.name
    );
    let c = v.chart(title, &m.unit(), true, v.series(&|r| m.value(r)));
    out.emit(c, &v.stem("energy"), te, false)?;
    let title = format!(
        "{}time per frame of ray casting {}",
        numbered(tt, false),
        v.name
    );
    let c = v.chart(title, "seconds per frame", true, spf);
    out.emit(c, &v.stem("time"), tt, false)
}

/// Energy (or time) per frame relative to the CPU uniform grid, against size.
fn relative(out: &mut Out, v: &SceneView) -> Result<()> {
    let t = thesis_number(v.scene, "relative");
    let m = v.m;
    let from_time = !m.is_energy();
    let rel = |r: &Row| {
        let g =
            v.d.complete(&r.scene, Line::thesis(Config::Cpu(Kind::Grid)), r.size())?;
        Some(m.value(r)? / m.value(g)?)
    };
    let title = if from_time {
        format!(
            "{}time per frame of {} relative to the CPU uniform grid (energy unavailable: {})",
            numbered(t, true),
            v.name,
            v.why
        )
    } else {
        format!(
            "{}energy per frame of {} relative to the CPU uniform grid",
            numbered(t, false),
            v.name
        )
    };
    let what = if from_time { "time" } else { "energy" };
    let mut c = v.chart(
        title,
        &format!("{what} per frame / CPU uniform grid's{}", covered(m)),
        true,
        v.series(&rel),
    );
    c.reference = Some((1.0, "CPU uniform grid = 1".into()));
    out.emit(c, &v.stem("relative"), t, from_time)
}

/// The GPU structures' loop iterations per ray against size, the largest ray's of a frame
/// (the median and 99th percentile are in `results.csv` and the report), against the
/// thesis' loop limit of 2560 per pass. Drawn where the run has GPU structure cells.
fn iterations(out: &mut Out, v: &SceneView) -> Result<()> {
    let gpu = |s: &Series| matches!(s.line.config, Config::Gpu(_));
    let max: Vec<Series> = v
        .series(&|r| r.iterations_max.map(f64::from))
        .into_iter()
        .filter(gpu)
        .collect();
    if max.is_empty() {
        return Ok(());
    }
    let title = format!(
        "loop iterations per ray for {}: the largest over every ray of a frame",
        v.name
    );
    let mut c = v.chart(
        title,
        "loop iterations per ray (summed over passes)",
        true,
        max,
    );
    c.reference = Some((2560.0, "thesis' loop limit: 2560 per pass".into()));
    c.notes = vec![
        "a ray above the line could not finish in the thesis' single pass; the median and 99th percentile per cell: report.md, 'Loop iterations'".into(),
    ];
    out.emit(c, &v.stem("iterations"), None, false)
}

/// Energy (or time) per frame against triangle count at one size.
fn against_triangles(out: &mut Out, d: &Data, sz: (u32, u32)) -> Result<()> {
    let zrows: Vec<&Row> = d.rows.iter().filter(|r| r.size() == sz).collect();
    let (m, why) = d.measure(&zrows);
    let from_time = !m.is_energy();
    let t = size_figure_number(sz);
    let series: Vec<Series> = d
        .configs
        .iter()
        .map(|&c| Series {
            line: c,
            points: d
                .scenes
                .iter()
                .filter_map(|(s, n)| m.value(d.complete(s, c, sz)?).map(|v| (*n as f64, v)))
                .collect(),
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    let size = size_name(sz.0, sz.1);
    let tn = numbered(t, from_time);
    let title = if from_time {
        format!(
            "{tn}seconds per frame against triangle count at {size} (energy unavailable: {why})"
        )
    } else {
        format!("{tn}energy per frame against triangle count at {size}")
    };
    let scenes: Vec<String> = d.scenes.iter().map(|(s, n)| format!("{s} ({n})")).collect();
    let mut notes = vec![format!("scenes: {}", scenes.join(", "))];
    notes.extend(skipped_note(&zrows));
    let max_tris = d.scenes.iter().map(|s| s.1).max().unwrap_or(1) as f64;
    let c = Chart {
        title,
        notes,
        x: XAxis::Linear { max: max_tris },
        x_desc: "triangles in the scene".into(),
        y_desc: if from_time {
            "seconds per frame".into()
        } else {
            m.unit()
        },
        y_log: true,
        series,
        bars: false,
        reference: None,
        several: d.several,
        stacked: Vec::new(),
    };
    out.emit(c, &format!("size_{size}"), t, from_time)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_read_well() {
        assert_eq!(fmt_num(0.002), "0.002");
        assert_eq!(fmt_num(0.05), "0.05");
        assert_eq!(fmt_num(1.0), "1");
        assert_eq!(fmt_num(20.0), "20");
        assert_eq!(fmt_num(2.5), "2.5");
        assert_eq!(fmt_num(20000.0), "20k");
        assert_eq!(fmt_num(100000.0), "100k");
        assert_eq!(
            log_ticks(0.01, 1.0),
            vec![0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0]
        );
        assert_eq!(
            lin_ticks(0.0, 100.0),
            vec![0.0, 20.0, 40.0, 60.0, 80.0, 100.0]
        );
    }
}
