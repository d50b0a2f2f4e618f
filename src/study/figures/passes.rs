//! The per-scene figure of a GPU frame's time by pass kind (`figures/SCENE_passes`): a
//! stacked bar per GPU configuration, pipeline and size, its parts the mean milliseconds
//! of ray generation, the traversal passes (the compute pipeline's one dispatch), the
//! finished-ray marks with their occlusion queries, and shading, from the GPU timer
//! queries around each pass (`results.csv`'s `pass_*_ms`). Drawn only where some cell of
//! the scene has them: the thesis' future work asks for the cost of texture loads against
//! computation, and this is where a frame's time goes.

use super::*;
use crate::gpu::PassKind;

/// A pass kind's colour in the stacked bars.
fn kind_color(k: PassKind) -> RGBColor {
    match k {
        PassKind::RayGen => RGBColor(255, 170, 0),
        PassKind::Trace => RGBColor(20, 60, 200),
        PassKind::Mark => RGBColor(200, 40, 40),
        PassKind::Shade => RGBColor(120, 120, 120),
    }
}

/// "ray generation", "traversal", ...: a kind's words in the legend.
fn kind_words(k: PassKind) -> &'static str {
    match k {
        PassKind::RayGen => "ray generation",
        PassKind::Trace => "traversal",
        PassKind::Mark => "finished-ray marks",
        PassKind::Shade => "shading",
    }
}

/// The figure of `scene`, where any of its complete GPU cells has pass times.
pub(super) fn pass_times(out: &mut Out, d: &Data, scene: &str) -> Result<()> {
    let mut labels = Vec::new();
    let mut stacks = Vec::new();
    for &sz in &d.sizes {
        for &l in d.configs.iter().filter(|l| l.pipeline.is_some()) {
            let Some(t) = d.complete(scene, l, sz).and_then(Row::pass_times) else {
                continue;
            };
            labels.push(format!("{} {}", l.name(true), size_name(sz.0, sz.1)));
            stacks.push((l, t));
        }
    }
    let Some(&(first, _)) = stacks.first() else {
        return Ok(());
    };
    let totals = stacks
        .iter()
        .enumerate()
        .map(|(i, (_, t))| (i as f64, t.total_ms()))
        .collect();
    let c = Chart {
        title: format!(
            "GPU time per frame by pass kind for {}",
            scene_title(scene)
        ),
        notes: vec![
            "the mean over each cell's measured frames, from GPU timer queries around each pass; the compute pipeline casts in one dispatch (traversal) and has no marks".into(),
        ],
        x: XAxis::Categories(labels),
        x_desc: String::new(),
        y_desc: "milliseconds per frame (GPU timer)".into(),
        y_log: false,
        series: vec![Series {
            line: first,
            points: totals,
        }],
        bars: true,
        reference: None,
        several: d.several,
        stacked: stacks.into_iter().map(|s| s.1).collect(),
    };
    out.emit(c, &format!("{scene}_passes"), None, false)
}

/// The stacked bars of `c` (one per [`Chart::stacked`] entry, raygen at the bottom).
pub(super) fn draw_stacked<DB: DrawingBackend>(chart: &mut Ctx2d<'_, DB>, c: &Chart) -> Drawn {
    for (i, t) in c.stacked.iter().enumerate() {
        let x = i as f64;
        let mut base = 0.0;
        for k in PassKind::ALL {
            let top = base + t.get(k);
            if t.get(k) > 0.0 {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - 0.32, base), (x + 0.32, top)],
                        kind_color(k).filled(),
                    )))
                    .map_err(e)?;
            }
            base = top;
        }
    }
    Ok(())
}

/// The legend of the stacked bars: a swatch per pass kind.
pub(super) fn draw_kind_legend<DB: DrawingBackend>(legend: &DrawingArea<DB, Shift>) -> Drawn {
    legend.fill(&WHITE).map_err(e)?;
    let mut y = 24;
    legend
        .draw(&Text::new(
            "pass kind",
            (14, y - 14),
            ("sans-serif", 15)
                .into_font()
                .style(FontStyle::Bold)
                .color(&BLACK),
        ))
        .map_err(e)?;
    // Top of the stack first, as the bars read.
    for k in PassKind::ALL.into_iter().rev() {
        y += 26;
        legend
            .draw(&Rectangle::new(
                [(14, y - 7), (50, y + 7)],
                kind_color(k).filled(),
            ))
            .map_err(e)?;
        legend_text(legend, kind_words(k).into(), y)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gpu::PassTimes;

    fn data(rows: &[Row]) -> Data<'_> {
        Data {
            rows,
            net: false,
            configs: table::lines(rows),
            several: table::several_pipelines(rows),
            sizes: table::sizes(rows),
            scenes: table::scenes(rows),
        }
    }

    #[test]
    fn the_figure_is_drawn_only_where_a_cell_has_pass_times() {
        let t = tempfile::tempdir().unwrap();
        let row = |c, p, times: Option<PassTimes>| {
            let mut r = Row {
                scene: "toys".into(),
                triangles: 10,
                width: 8,
                height: 8,
                gpu_pipeline: p,
                ..Row::new(c)
            };
            r.set_pass_times(times);
            r
        };
        let t1 = PassTimes {
            raygen_ms: 1.0,
            trace_ms: 5.0,
            mark_ms: 2.0,
            shade_ms: 0.5,
        };
        let rows = vec![
            row(Config::Cpu(Kind::Bvh), None, None),
            row(Config::Gpu(Kind::Bvh), Some(GpuPipeline::Fragment), None),
        ];
        let mut out = Out {
            dir: t.path(),
            figs: Vec::new(),
        };
        pass_times(&mut out, &data(&rows), "toys").unwrap();
        assert!(out.figs.is_empty(), "no pass times, no figure");
        let mut rows = rows;
        rows[1].set_pass_times(Some(t1));
        rows.push(row(
            Config::Gpu(Kind::Bvh),
            Some(GpuPipeline::Compute),
            Some(PassTimes {
                trace_ms: 3.0,
                ..PassTimes::default()
            }),
        ));
        pass_times(&mut out, &data(&rows), "toys").unwrap();
        assert_eq!(out.figs.len(), 1);
        assert_eq!(out.figs[0].file, "figures/toys_passes");
        for ext in ["png", "svg"] {
            assert!(
                t.path().join(format!("toys_passes.{ext}")).is_file(),
                "{ext}"
            );
        }
        let svg = std::fs::read_to_string(t.path().join("toys_passes.svg")).unwrap();
        for label in ["gpu-bvh", "(fragment)", "(compute)", "traversal", "shading"] {
            assert!(svg.contains(label), "{label}");
        }
    }
}
