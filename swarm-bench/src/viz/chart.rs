//! Charts of experiment results (SVG): lines with error bars against a logarithmic x axis
//! (accuracy against point count, error against set size), and histograms (learned
//! temperatures).

use super::plot::PlotError;
use plotters::prelude::*;
use std::path::Path;

/// One line of a chart: `(x, mean, spread)` per point; the spread is drawn as an error bar.
pub struct Line {
    /// Legend.
    pub label: String,
    /// The points, by increasing x (x > 0).
    pub points: Vec<(f64, f64, f64)>,
}

fn draw_err(e: &dyn std::fmt::Display) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Draws `lines` against a logarithmic x axis into an SVG at `out`.
pub fn plot_lines_log_x(lines: &[Line], x_desc: &str, y_desc: &str, title: &str, out: &Path) -> Result<(), PlotError> {
    let pts = || lines.iter().flat_map(|l| l.points.iter());
    let (x0, x1) = pts().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) = pts().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1 - p.2), b.max(p.1 + p.2)));
    if !(x0 > 0.0 && x0 <= x1 && y0 <= y1) {
        return Err(PlotError::Draw("no points with x > 0".into()));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (760, 440)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d((x0 / 1.2..x1 * 1.2).log_scale(), (y0 - pad)..(y1 + pad))
        .map_err(|e| draw_err(&e))?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).draw().map_err(|e| draw_err(&e))?;
    for (k, l) in lines.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(l.points.iter().map(|p| (p.0, p.1)), color.stroke_width(2)))
            .map_err(|e| draw_err(&e))?
            .label(l.label.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        chart
            .draw_series(l.points.iter().map(|p| ErrorBar::new_vertical(p.0, p.1 - p.2, p.1, p.1 + p.2, color.stroke_width(1), 6)))
            .map_err(|e| draw_err(&e))?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| draw_err(&e))?;
    drop(chart);
    root.present().map_err(|e| draw_err(&e))?;
    drop(root);
    super::plot::write_svg(out, &svg)
}

/// Draws a histogram of `values` in `bins` equal bins into an SVG at `out`.
pub fn plot_histogram(values: &[f64], bins: usize, x_desc: &str, title: &str, out: &Path) -> Result<(), PlotError> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() || bins == 0 {
        return Err(PlotError::Draw("no finite values to draw".into()));
    }
    let (lo, hi) = finite.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let width = ((hi - lo) / bins as f64).max(1e-9);
    let mut counts = vec![0usize; bins];
    for v in &finite {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
    }
    let top = *counts.iter().max().expect("bins > 0") as f64;
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (760, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(lo..lo + width * bins as f64, 0.0..top * 1.05)
        .map_err(|e| draw_err(&e))?;
    chart.configure_mesh().x_desc(x_desc).y_desc("features").draw().map_err(|e| draw_err(&e))?;
    let bar = Palette99::pick(0).to_rgba().filled();
    chart
        .draw_series(counts.iter().enumerate().map(|(i, &c)| {
            let x = lo + width * i as f64;
            Rectangle::new([(x, 0.0), (x + width * 0.95, c as f64)], bar)
        }))
        .map_err(|e| draw_err(&e))?;
    drop(chart);
    root.present().map_err(|e| draw_err(&e))?;
    drop(root);
    super::plot::write_svg(out, &svg)
}
