//! Heat maps of a value over a grid of two counts (SVG): a policy's return over agent and object
//! counts (the paper's Fig. 12), one cell per pair, its value written in it, one cell outlined
//! (where the policy was trained).

use super::plot::PlotError;
use plotters::prelude::*;
use std::path::Path;

/// A grid of values: `values[i][j]` at row `rows[i]`, column `columns[j]` (`None`: no value).
pub struct HeatMap {
    /// The row labels (drawn bottom to top), e.g. agent counts.
    pub rows: Vec<usize>,
    /// The column labels (left to right), e.g. object counts.
    pub columns: Vec<usize>,
    /// One row of values per row label.
    pub values: Vec<Vec<Option<f64>>>,
    /// The cell to outline, `(row, column)` by label.
    pub marked: Option<(usize, usize)>,
    /// Whether the colour scale is symmetric about 0 (differences: blue below, red above)
    /// instead of running from the smallest to the largest value.
    pub diverging: bool,
}

fn draw_err(e: &dyn std::fmt::Display) -> PlotError {
    PlotError::Draw(e.to_string())
}

/// Draws `map` into an SVG at `out`.
pub fn plot_heatmap(
    map: &HeatMap,
    x_desc: &str,
    y_desc: &str,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    let (nr, nc) = (map.rows.len(), map.columns.len());
    if nr == 0 || nc == 0 || map.values.len() != nr || map.values.iter().any(|r| r.len() != nc) {
        return Err(PlotError::Draw(format!("a heat map needs {nr} rows of {nc} values")));
    }
    let present = || map.values.iter().flatten().flatten().copied().filter(|v| v.is_finite());
    let (lo, hi) = present().fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return Err(PlotError::Draw("a heat map with no finite value".into()));
    }
    let (lo, hi) = match map.diverging {
        true => {
            let m = lo.abs().max(hi.abs()).max(f64::MIN_POSITIVE);
            (-m, m)
        }
        false if hi - lo < 1e-12 => (lo - 0.5, hi + 0.5),
        false => (lo, hi),
    };
    let colour = |v: f64| -> RGBColor {
        let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
        if map.diverging {
            // white at 0, blue at the low end, red at the high end
            let (a, b) = if t < 0.5 {
                ((59.0, 76.0, 192.0), 1.0 - 2.0 * t)
            } else {
                ((180.0, 4.0, 38.0), 2.0 * t - 1.0)
            };
            let mix = |c: f64| (255.0 + (c - 255.0) * b).round() as u8;
            RGBColor(mix(a.0), mix(a.1), mix(a.2))
        } else {
            ViridisRGB.get_color(t as f32)
        }
    };
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (120 + 84 * nc as u32, 110 + 56 * nr as u32))
        .into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 15))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5..nc as f64 - 0.5, -0.5..nr as f64 - 0.5)
        .map_err(|e| draw_err(&e))?;
    let label = |labels: &[usize], v: f64| {
        let i = v.round();
        match (i - v).abs() < 1e-6 && i >= 0.0 {
            true => labels.get(i as usize).map_or(String::new(), |n| n.to_string()),
            false => String::new(),
        }
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(nc)
        .y_labels(nr)
        .x_label_formatter(&|v| label(&map.columns, *v))
        .y_label_formatter(&|v| label(&map.rows, *v))
        .draw()
        .map_err(|e| draw_err(&e))?;
    for (i, row) in map.values.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let (x, y) = (j as f64, i as f64);
            let cell = [(x - 0.5, y - 0.5), (x + 0.5, y + 0.5)];
            let (fill, text) = match v {
                Some(v) if v.is_finite() => (colour(*v), format!("{v:.3}")),
                _ => (RGBColor(220, 220, 220), "-".to_string()),
            };
            chart
                .draw_series(std::iter::once(Rectangle::new(cell, fill.filled())))
                .map_err(|e| draw_err(&e))?;
            let dark =
                0.299 * f64::from(fill.0) + 0.587 * f64::from(fill.1) + 0.114 * f64::from(fill.2)
                    < 128.0;
            let style = TextStyle::from(("sans-serif", 13).into_font())
                .color(if dark { &WHITE } else { &BLACK })
                .pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
            chart
                .draw_series(std::iter::once(Text::new(text, (x, y), style)))
                .map_err(|e| draw_err(&e))?;
        }
    }
    if let Some((r, c)) = map.marked {
        if let (Some(i), Some(j)) =
            (map.rows.iter().position(|&v| v == r), map.columns.iter().position(|&v| v == c))
        {
            let (x, y) = (j as f64, i as f64);
            let edge = [(x - 0.46, y - 0.46), (x + 0.46, y + 0.46)];
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    edge,
                    RGBColor(255, 127, 14).stroke_width(4),
                )))
                .map_err(|e| draw_err(&e))?;
        }
    }
    root.present().map_err(|e| draw_err(&e))?;
    drop(chart);
    drop(root);
    super::plot::write_svg(out, &svg)
}
