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

use super::results::{atomic_write, Row, Run};
use super::table;
use super::{report, size_name, Config};
use crate::accel::Kind;
use crate::base::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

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
    /// `figures/bunny_energy.png` (the SVG beside it).
    pub png: String,
    pub svg: String,
    pub title: String,
    /// "Figure 6-13", when the thesis has one.
    pub thesis: Option<String>,
    /// Drawn from time because energy was not measured.
    pub from_time: bool,
    pub notes: Vec<String>,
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
}

enum XAxis {
    /// Evenly spaced categories; a point's x is the category's index.
    Categories(Vec<String>),
    /// A linear axis from 0 (triangle counts).
    Linear { max: f64 },
}

struct Series {
    config: Config,
    points: Vec<(f64, f64)>,
}

fn line_color(c: Config) -> RGBColor {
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

fn fonts() {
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

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart,
) -> std::result::Result<(), String> {
    root.fill(&WHITE).map_err(e)?;
    let mut note_lines: Vec<String> = Vec::new();
    for n in &c.notes {
        note_lines.extend(wrap(n, 130));
    }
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
    let (plot, legend) = rest.split_horizontally(W - LEGEND_W);

    // Ranges.
    let ys: Vec<f64> = c
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(c.reference.iter().map(|r| r.0))
        .filter(|y| y.is_finite() && (!c.y_log || *y > 0.0))
        .collect();
    let (ylo, yhi) = if ys.is_empty() {
        if c.y_log {
            (0.1, 10.0)
        } else {
            (0.0, 1.0)
        }
    } else {
        let lo = ys.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if c.y_log && c.bars {
            // Bars stand on the decade below the smallest.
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
    };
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
    let grid = RGBColor(225, 225, 225);
    let label_font = ("sans-serif", 14).into_font().color(&BLACK);
    let yt = if c.y_log {
        log_ticks(ylo, yhi)
    } else {
        lin_ticks(ylo, yhi)
    };
    for t in yt {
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
            label_font.clone().pos(Pos::new(HPos::Right, VPos::Center)),
        ))
        .map_err(e)?;
    }
    match &c.x {
        XAxis::Categories(v) => {
            for (i, l) in v.iter().enumerate() {
                let (px, py) = chart.backend_coord(&(i as f64, ty(ylo)));
                if c.bars {
                    // Long configuration names: stacked words.
                    for (k, part) in l.split(' ').enumerate() {
                        root.draw(&Text::new(
                            part.to_string(),
                            (px, py + 8 + 16 * k as i32),
                            label_font.clone().pos(Pos::new(HPos::Center, VPos::Top)),
                        ))
                        .map_err(e)?;
                    }
                } else {
                    root.draw(&Text::new(
                        l.clone(),
                        (px, py + 8),
                        label_font.clone().pos(Pos::new(HPos::Center, VPos::Top)),
                    ))
                    .map_err(e)?;
                }
            }
        }
        XAxis::Linear { max } => {
            for t in lin_ticks(0.0, *max) {
                let (px, py) = chart.backend_coord(&(t, ty(ylo)));
                root.draw(&Text::new(
                    fmt_num(t),
                    (px, py + 8),
                    label_font.clone().pos(Pos::new(HPos::Center, VPos::Top)),
                ))
                .map_err(e)?;
            }
        }
    }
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
    let ms = 7;
    if c.bars {
        for s in &c.series {
            for &(x, y) in &s.points {
                if !(y.is_finite() && (!c.y_log || y > 0.0)) {
                    continue;
                }
                let base = if c.y_log { ty(ylo) } else { 0.0 };
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.32, base), (x + 0.32, ty(y))],
                        line_color(s.config).filled(),
                    )))
                    .map_err(e)?;
                draw_marker(&mut chart, s.config, (x, ty(y)), ms)?;
            }
        }
    } else {
        for s in &c.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.1.is_finite() && (!c.y_log || p.1 > 0.0))
                .map(|p| (p.0, ty(p.1)))
                .collect();
            let style = line_color(s.config).stroke_width(3);
            if s.config == Config::Raster {
                chart
                    .draw_series(DashedLineSeries::new(pts.clone(), 10, 4, style))
                    .map_err(e)?;
            } else {
                chart
                    .draw_series(LineSeries::new(pts.clone(), style))
                    .map_err(e)?;
            }
            for p in pts {
                draw_marker(&mut chart, s.config, p, ms)?;
            }
        }
    }

    // The legend: line colour for the structure, marker for the unit.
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
        let col = line_color(s.config);
        if c.bars {
            legend
                .draw(&Rectangle::new([(14, y - 7), (50, y + 7)], col.filled()))
                .map_err(e)?;
        } else if s.config == Config::Raster {
            for k in 0..3 {
                let x0 = 14 + 13 * k;
                legend
                    .draw(&PathElement::new(
                        vec![(x0, y), (x0 + 9, y)],
                        col.stroke_width(3),
                    ))
                    .map_err(e)?;
            }
        } else {
            legend
                .draw(&PathElement::new(
                    vec![(14, y), (50, y)],
                    col.stroke_width(3),
                ))
                .map_err(e)?;
        }
        legend_marker(&legend, s.config, (32, y), ms)?;
        let mut label = s.config.label();
        if s.points.is_empty() {
            label.push_str(" (no data)");
        }
        legend
            .draw(&Text::new(
                label,
                (60, y),
                ("sans-serif", 14)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(e)?;
    }
    if let Some((_, l)) = &c.reference {
        y += 30;
        for k in 0..3 {
            let x0 = 14 + 13 * k;
            legend
                .draw(&PathElement::new(
                    vec![(x0, y), (x0 + 8, y)],
                    RGBColor(110, 110, 110).stroke_width(2),
                ))
                .map_err(e)?;
        }
        legend
            .draw(&Text::new(
                l.clone(),
                (60, y),
                ("sans-serif", 14)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Left, VPos::Center)),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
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
    fonts();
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
        .map_err(|m| Error::other(format!("{}: cannot create: {m}", dir.display())))?;
    let rows = &run.rows;
    let net = run.settings.subtract_idle;
    let configs = table::configs(rows);
    let sizes = table::sizes(rows);
    let scenes = table::scenes(rows);
    let size_labels: Vec<String> = sizes.iter().map(|s| size_name(s.0, s.1)).collect();
    let mut out = Vec::new();
    let incomplete = |rs: &[&Row]| rs.iter().filter(|r| r.ok() && !r.complete()).count();
    let skipped_note = |rs: &[&Row]| {
        let n = incomplete(rs);
        (n > 0).then(|| {
            format!("{n} GPU cell(s) with unfinished rays (one pass, --no-resume) left out, as the thesis left out what it could not render")
        })
    };
    let mut emit = |c: Chart, stem: &str, thesis: Option<&str>, from_time: bool| -> Result<()> {
        save(&c, dir, stem)?;
        out.push(FigureInfo {
            png: format!("figures/{stem}.png"),
            svg: format!("figures/{stem}.svg"),
            title: c.title.clone(),
            thesis: thesis.map(str::to_string),
            from_time,
            notes: c.notes.clone(),
        });
        Ok(())
    };

    // Figures 5-7 and 5-8: totals per configuration.
    let all: Vec<&Row> = rows.iter().collect();
    let m = table::measure_for(all.iter().copied(), net);
    let why = table::short_reason(&table::energy_reason(all.iter().copied()));
    let cats: Vec<String> = configs.iter().map(|c| c.label()).collect();
    let total = |c: Config, f: &dyn Fn(&Row) -> Option<f64>| -> Option<f64> {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| r.config == c.name() && r.complete())
            .filter_map(f)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum())
    };
    let cells_of = |c: Config| {
        rows.iter()
            .filter(|r| r.config == c.name() && r.complete())
            .count()
    };
    let per_cfg = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<Series> {
        configs
            .iter()
            .enumerate()
            .map(|(i, &c)| Series {
                config: c,
                points: total(c, f).map(|v| vec![(i as f64, v)]).unwrap_or_default(),
            })
            .collect()
    };
    let counts = configs
        .iter()
        .map(|&c| format!("{} {}", c.name(), cells_of(c)))
        .collect::<Vec<_>>()
        .join(", ");
    let (series, title, y_desc, from_time) = if m.is_energy() {
        (
            per_cfg(&|r| r.joules),
            "Figure 5-7: total energy of each configuration over its cells".to_string(),
            "joules (sum over the cells)".to_string(),
            false,
        )
    } else {
        (
            per_cfg(&|r| r.seconds),
            format!("Figure 5-7 (from time): total seconds of measured frames per configuration (energy unavailable: {why})"),
            "seconds (sum over the cells)".to_string(),
            true,
        )
    };
    let mut notes = vec![format!("cells per configuration: {counts}")];
    notes.extend(skipped_note(&all));
    emit(
        Chart {
            title,
            notes,
            x: XAxis::Categories(cats.clone()),
            x_desc: String::new(),
            y_desc,
            y_log: false,
            series,
            bars: true,
            reference: None,
        },
        "fig5-7_total",
        Some("Figure 5-7"),
        from_time,
    )?;
    emit(
        Chart {
            title: "Figure 5-8: frames rendered by each configuration (logarithmic scale)".into(),
            notes: vec![format!(
                "measured frames summed over the cells; cells per configuration: {counts}"
            )],
            x: XAxis::Categories(cats),
            x_desc: String::new(),
            y_desc: "frames rendered".into(),
            y_log: true,
            series: per_cfg(&|r| Some(r.frames as f64)),
            bars: true,
            reference: None,
        },
        "fig5-8_frames",
        Some("Figure 5-8"),
        false,
    )?;

    // Per scene, against viewport size.
    for (scene, tris) in &scenes {
        let srows: Vec<&Row> = rows.iter().filter(|r| &r.scene == scene).collect();
        let m = table::measure_for(srows.iter().copied(), net);
        let why = table::short_reason(&table::energy_reason(srows.iter().copied()));
        let name = scene_title(scene);
        let series_of = |f: &dyn Fn(&Row) -> Option<f64>| -> Vec<Series> {
            configs
                .iter()
                .map(|&c| Series {
                    config: c,
                    points: sizes
                        .iter()
                        .enumerate()
                        .filter_map(|(i, &sz)| {
                            let r = table::find(rows, scene, &c.name(), sz)?;
                            r.complete().then_some(())?;
                            f(r).map(|v| (i as f64, v))
                        })
                        .collect(),
                })
                .filter(|s| !s.points.is_empty())
                .collect()
        };
        let tri_note = format!("{tris} triangle{}", if *tris == 1 { "" } else { "s" });
        let mut notes = vec![tri_note.clone()];
        notes.extend(skipped_note(&srows));
        let chart = |title: String,
                     y_desc: &str,
                     y_log: bool,
                     series: Vec<Series>,
                     notes: Vec<String>,
                     reference: Option<(f64, String)>| Chart {
            title,
            notes,
            x: XAxis::Categories(size_labels.clone()),
            x_desc: "viewport size (pixels)".into(),
            y_desc: y_desc.into(),
            y_log,
            series,
            bars: false,
            reference,
        };
        // Power (or, without energy, frame rate).
        let t = thesis_number(scene, "watts");
        let tn = t.map(|t| format!("{t}: ")).unwrap_or_default();
        if m.is_energy() {
            let mut n = notes.clone();
            n.push("energy per second: not a measure of efficiency (the thesis, section 6.1.1), shown to relate energy to time".into());
            emit(
                chart(
                    format!("{tn}power while ray casting {name}"),
                    "watts",
                    false,
                    series_of(&|r| r.watts),
                    n,
                    None,
                ),
                &format!("{scene}_watts"),
                t,
                false,
            )?;
        } else {
            let mut n = notes.clone();
            n.push("power cannot be drawn from time: the thesis' power figure is stood in for by the frame rate; why each meter is unavailable: report.md, 'Energy meters'".into());
            let tn = t.map(|t| format!("{t} (from time): ")).unwrap_or_default();
            emit(
                chart(
                    format!("{tn}frames per second for {name} (energy unavailable: {why})"),
                    "frames per second",
                    true,
                    series_of(&|r| r.fps),
                    n,
                    None,
                ),
                &format!("{scene}_watts"),
                t,
                true,
            )?;
        }
        // Energy per frame (from time: folded into the time figure below).
        let te = thesis_number(scene, "energy");
        let tt = thesis_number(scene, "time");
        if m.is_energy() {
            let tn = te.map(|t| format!("{t}: ")).unwrap_or_default();
            emit(
                chart(
                    format!("{tn}energy per frame of ray casting {name}"),
                    m.unit(),
                    true,
                    series_of(&|r| m.value(r)),
                    notes.clone(),
                    None,
                ),
                &format!("{scene}_energy"),
                te,
                false,
            )?;
            let tn = tt.map(|t| format!("{t}: ")).unwrap_or_default();
            emit(
                chart(
                    format!("{tn}time per frame of ray casting {name}"),
                    "seconds per frame",
                    true,
                    series_of(&|r| r.s_per_frame),
                    notes.clone(),
                    None,
                ),
                &format!("{scene}_time"),
                tt,
                false,
            )?;
        } else {
            let numbers: Vec<&str> = [te, tt].into_iter().flatten().collect();
            let tn = if numbers.is_empty() {
                String::new()
            } else {
                format!("{} (from time): ", numbers.join(" and "))
            };
            emit(
                chart(
                    format!(
                        "{tn}seconds per frame of ray casting {name} (energy unavailable: {why})"
                    ),
                    "seconds per frame",
                    true,
                    series_of(&|r| r.s_per_frame),
                    notes.clone(),
                    None,
                ),
                &format!("{scene}_time"),
                te.or(tt),
                true,
            )?;
        }
        // Relative to the CPU uniform grid.
        let t = thesis_number(scene, "relative");
        let tn = t.map(|t| format!("{t}: ")).unwrap_or_default();
        let grid = Config::Cpu(Kind::Grid).name();
        let rel = |r: &Row| {
            let g =
                table::find(rows, &r.scene, &grid, (r.width, r.height)).filter(|g| g.complete())?;
            Some(m.value(r)? / m.value(g)?)
        };
        let what = if m.is_energy() { "energy" } else { "time" };
        let title = if m.is_energy() {
            format!("{tn}energy per frame of {name} relative to the CPU uniform grid")
        } else {
            let tn = t.map(|t| format!("{t} (from time): ")).unwrap_or_default();
            format!("{tn}time per frame of {name} relative to the CPU uniform grid (energy unavailable: {why})")
        };
        emit(
            chart(
                title,
                &format!("{what} per frame / CPU uniform grid's"),
                true,
                series_of(&rel),
                notes.clone(),
                Some((1.0, "CPU uniform grid = 1".into())),
            ),
            &format!("{scene}_relative"),
            t,
            !m.is_energy(),
        )?;
    }

    // Per size, against triangle count.
    let max_tris = scenes.iter().map(|s| s.1).max().unwrap_or(1) as f64;
    for &sz in &sizes {
        let zrows: Vec<&Row> = rows.iter().filter(|r| (r.width, r.height) == sz).collect();
        let m = table::measure_for(zrows.iter().copied(), net);
        let why = table::short_reason(&table::energy_reason(zrows.iter().copied()));
        let t = size_figure_number(sz);
        let tn = t.map(|t| format!("{t}: ")).unwrap_or_default();
        let series: Vec<Series> = configs
            .iter()
            .map(|&c| Series {
                config: c,
                points: scenes
                    .iter()
                    .filter_map(|(s, n)| {
                        let r = table::find(rows, s, &c.name(), sz).filter(|r| r.complete())?;
                        m.value(r).map(|v| (*n as f64, v))
                    })
                    .collect(),
            })
            .filter(|s| !s.points.is_empty())
            .collect();
        let title = if m.is_energy() {
            format!(
                "{tn}energy per frame against triangle count at {}",
                size_name(sz.0, sz.1)
            )
        } else {
            let tn = t.map(|t| format!("{t} (from time): ")).unwrap_or_default();
            format!(
                "{tn}seconds per frame against triangle count at {} (energy unavailable: {why})",
                size_name(sz.0, sz.1)
            )
        };
        let mut notes = vec![format!(
            "scenes: {}",
            scenes
                .iter()
                .map(|(s, n)| format!("{s} ({n})"))
                .collect::<Vec<_>>()
                .join(", ")
        )];
        notes.extend(skipped_note(&zrows));
        emit(
            Chart {
                title,
                notes,
                x: XAxis::Linear { max: max_tris },
                x_desc: "triangles in the scene".into(),
                y_desc: if m.is_energy() {
                    "joules per frame".into()
                } else {
                    "seconds per frame".into()
                },
                y_log: true,
                series,
                bars: false,
                reference: None,
            },
            &format!("size_{}", size_name(sz.0, sz.1)),
            t,
            !m.is_energy(),
        )?;
    }
    Ok(out)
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
