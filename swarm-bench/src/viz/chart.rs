//! Charts of experiment results (SVG): lines with error bars against a logarithmic x axis
//! (accuracy against point count, error against set size), and histograms (learned
//! temperatures).

use super::plot::PlotError;
use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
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

/// The y axis of [`plot_lines_log_x`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum YAxis {
    /// Linear.
    Linear,
    /// Logarithmic (for errors spanning orders of magnitude); bars are cut at the smallest
    /// positive value.
    Log,
}

/// Draws `lines` against a logarithmic x axis into an SVG at `out`.
pub fn plot_lines_log_x(
    lines: &[Line],
    x_desc: &str,
    y_desc: &str,
    y_axis: YAxis,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    let pts = || lines.iter().flat_map(|l| l.points.iter());
    let (x0, x1) = pts().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let (y0, y1) =
        pts().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1 - p.2), b.max(p.1 + p.2)));
    if !(x0 > 0.0 && x0 <= x1 && y0 <= y1) {
        return Err(PlotError::Draw("no points with x > 0".into()));
    }
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (760, 440)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let x = (x0 / 1.2..x1 * 1.2).log_scale();
    match y_axis {
        YAxis::Linear => {
            let pad = ((y1 - y0) * 0.05).max(1e-9);
            draw_lines(
                &root,
                lines,
                x,
                (y0 - pad)..(y1 + pad),
                f64::NEG_INFINITY,
                (x_desc, y_desc, title),
            )?
        }
        YAxis::Log => {
            let floor = pts().map(|p| p.1).filter(|&v| v > 0.0).fold(f64::MAX, f64::min);
            if floor == f64::MAX {
                return Err(PlotError::Draw("no positive values for a log axis".into()));
            }
            draw_lines(
                &root,
                lines,
                x,
                (floor / 2.0..y1 * 2.0).log_scale(),
                floor / 2.0,
                (x_desc, y_desc, title),
            )?
        }
    }
    root.present().map_err(|e| draw_err(&e))?;
    drop(root);
    super::plot::write_svg(out, &svg)
}

/// The lines, their error bars (cut below at `floor`) and the legend on axes `x` and `y`.
fn draw_lines<X, Y>(
    root: &DrawingArea<SVGBackend<'_>, Shift>,
    lines: &[Line],
    x: X,
    y: Y,
    floor: f64,
    text: (&str, &str, &str),
) -> Result<(), PlotError>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: ValueFormatter<f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let (x_desc, y_desc, title) = text;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(x, y)
        .map_err(|e| draw_err(&e))?;
    let tick = |v: &f64| if *v >= 1.0 { format!("{v:.0}") } else { format!("{v}") };
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_labels(12)
        .x_label_formatter(&tick)
        .draw()
        .map_err(|e| draw_err(&e))?;
    for (k, l) in lines.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(
                l.points.iter().map(|p| (p.0, p.1.max(floor))),
                color.stroke_width(2),
            ))
            .map_err(|e| draw_err(&e))?
            .label(l.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        let bar = |p: &(f64, f64, f64)| {
            ErrorBar::new_vertical(
                p.0,
                (p.1 - p.2).max(floor),
                p.1.max(floor),
                (p.1 + p.2).max(floor),
                color.stroke_width(1),
                6,
            )
        };
        chart.draw_series(l.points.iter().map(bar)).map_err(|e| draw_err(&e))?;
    }
    let corner =
        legend_corner(lines, chart.plotting_area().get_pixel_range(), |p| chart.backend_coord(&p));
    chart
        .configure_series_labels()
        .position(corner)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw_err(&e))?;
    Ok(())
}

/// Where the legend covers the fewest points: of six boxes the legend's size (35 % of the plot's
/// width, 7 % of its height per line) at its corners and the middles of its sides, the first
/// with the fewest points (right before left).
fn legend_corner(
    lines: &[Line],
    (xs, ys): (std::ops::Range<i32>, std::ops::Range<i32>),
    to_px: impl Fn((f64, f64)) -> (i32, i32),
) -> SeriesLabelPosition {
    let frac =
        |r: &std::ops::Range<i32>, v: i32| (v - r.start) as f64 / (r.end - r.start).max(1) as f64;
    let h = (0.07 * lines.len() as f64 + 0.06).min(1.0);
    let (upper, middle, lower) = (0.0..=h, 0.5 - h / 2.0..=0.5 + h / 2.0, 1.0 - h..=1.0);
    let boxes = [
        (SeriesLabelPosition::UpperRight, 0.65..=1.0, upper.clone()),
        (SeriesLabelPosition::MiddleRight, 0.65..=1.0, middle.clone()),
        (SeriesLabelPosition::LowerRight, 0.65..=1.0, lower.clone()),
        (SeriesLabelPosition::UpperLeft, 0.0..=0.35, upper),
        (SeriesLabelPosition::MiddleLeft, 0.0..=0.35, middle),
        (SeriesLabelPosition::LowerLeft, 0.0..=0.35, lower),
    ];
    let covered = |bx: &std::ops::RangeInclusive<f64>, by: &std::ops::RangeInclusive<f64>| {
        lines
            .iter()
            .flat_map(|l| &l.points)
            .filter(|p| {
                let (x, y) = to_px((p.0, p.1));
                bx.contains(&frac(&xs, x)) && by.contains(&frac(&ys, y))
            })
            .count()
    };
    let counts: Vec<usize> = boxes.iter().map(|(_, bx, by)| covered(bx, by)).collect();
    let best = (0..boxes.len()).min_by_key(|&i| (counts[i], i)).expect("six boxes");
    boxes.into_iter().nth(best).expect("in range").0
}

/// How many finite `values` fall in each of `bins` bins of `width` from `lo` (the last bin
/// takes the top edge).
fn bin_counts(values: &[f64], lo: f64, width: f64, bins: usize) -> Vec<usize> {
    let mut counts = vec![0usize; bins];
    for v in values.iter().filter(|v| v.is_finite()) {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
    }
    counts
}

/// Draws a histogram of `values` in `bins` equal bins into an SVG at `out`.
pub fn plot_histogram(
    values: &[f64],
    bins: usize,
    x_desc: &str,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    let finite: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if finite.is_empty() || bins == 0 {
        return Err(PlotError::Draw("no finite values to draw".into()));
    }
    let (lo, hi) = finite.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let width = ((hi - lo) / bins as f64).max(1e-9);
    let counts = bin_counts(&finite, lo, width, bins);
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

/// One panel of [`plot_histogram_panels`]: a title and labelled series of values.
pub type HistogramPanel = (String, Vec<(String, Vec<f64>)>);

/// Draws panels side by side (two per row) into one SVG at `out`; in each, every series is a
/// histogram outline over `bins` equal bins of the panel's range (0 included), so that series
/// taken at different times compare.
pub fn plot_histogram_panels(
    panels: &[HistogramPanel],
    bins: usize,
    x_desc: &str,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    if panels.is_empty() || bins == 0 {
        return Err(PlotError::Draw("no panels to draw".into()));
    }
    let rows = panels.len().div_ceil(2);
    let mut svg = String::new();
    let frame =
        SVGBackend::with_string(&mut svg, (1000, 60 + 330 * rows as u32)).into_drawing_area();
    frame.fill(&WHITE).map_err(|e| draw_err(&e))?;
    let root = frame.titled(title, ("sans-serif", 18)).map_err(|e| draw_err(&e))?;
    let areas = root.split_evenly((rows, 2));
    for ((name, series), area) in panels.iter().zip(&areas) {
        let finite =
            || series.iter().flat_map(|(_, v)| v.iter().copied().filter(|x| x.is_finite()));
        let (lo, hi) = finite().fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let width = ((hi - lo) / bins as f64).max(1e-9);
        let counts: Vec<Vec<usize>> =
            series.iter().map(|(_, v)| bin_counts(v, lo, width, bins)).collect();
        let top = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64;
        let mut chart = ChartBuilder::on(area)
            .caption(name, ("sans-serif", 15))
            .margin(10)
            .x_label_area_size(34)
            .y_label_area_size(48)
            .build_cartesian_2d(lo..lo + width * bins as f64, 0.0..top * 1.1)
            .map_err(|e| draw_err(&e))?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc("features")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(|e| draw_err(&e))?;
        for (k, ((label, _), c)) in series.iter().zip(&counts).enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            // the outline of the bars: up and down at every bin edge
            let mut outline = vec![(lo, 0.0)];
            for (i, &n) in c.iter().enumerate() {
                let x = lo + width * i as f64;
                outline.extend([(x, n as f64), (x + width, n as f64)]);
            }
            outline.push((lo + width * bins as f64, 0.0));
            chart
                .draw_series(LineSeries::new(outline, colour.stroke_width(2)))
                .map_err(|e| draw_err(&e))?
                .label(label.clone())
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw_err(&e))?;
    }
    drop(areas);
    drop(root);
    frame.present().map_err(|e| draw_err(&e))?;
    drop(frame);
    super::plot::write_svg(out, &svg)
}
