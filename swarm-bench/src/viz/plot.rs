//! Learning curves: one column of several runs' `log.csv` against the iteration, as an SVG
//! (plotters), optionally with a horizontal baseline (a random policy's value). The README's
//! figures are made by `swarm-bench plot`.

use plotters::prelude::*;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of a plot.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A log could not be read.
    #[error("{path}: {message}")]
    Log {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// Drawing failed.
    #[error("drawing {0}")]
    Draw(String),
}

/// `(iteration, value)` of `column` in a run's log (rows with an empty value are skipped).
pub fn read_column(run: &Path, column: &str) -> Result<Vec<(f64, f64)>, PlotError> {
    let path = run.join(crate::train::RunDir::LOG);
    let values = crate::train::RunLog::read(&path).and_then(|log| log.column(column));
    let values = values
        .map_err(|e| PlotError::Log { path: path.display().to_string(), message: e.to_string() })?;
    Ok(values.into_iter().filter_map(|(i, v)| Some((i as f64, v?))).collect())
}

/// Draws `column` of every run (labelled by its folder name) into an SVG at `out`.
pub fn plot_runs(
    runs: &[PathBuf],
    column: &str,
    baseline: Option<(f64, &str)>,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    let series: Vec<(String, Vec<(f64, f64)>)> = runs
        .iter()
        .map(|r| {
            Ok((
                r.file_name()
                    .map_or_else(|| r.display().to_string(), |n| n.to_string_lossy().into_owned()),
                read_column(r, column)?,
            ))
        })
        .collect::<Result<_, PlotError>>()?;
    let points = series.iter().flat_map(|(_, s)| s.iter());
    let (mut x1, mut y0, mut y1) = (1.0f64, f64::MAX, f64::MIN);
    for &(x, y) in points {
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if let Some((b, _)) = baseline {
        y0 = y0.min(b);
        y1 = y1.max(b);
    }
    if y0 > y1 {
        return Err(PlotError::Draw(format!("no values in column {column:?}")));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    // room above the curves for the legend, one line per series and the baseline
    let rows = series.len() + usize::from(baseline.is_some());
    let headroom = ((y1 - y0) * (0.12 + 0.08 * rows as f64)).max(pad);
    let draw = |e: &dyn std::fmt::Display| PlotError::Draw(e.to_string());
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (720, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + headroom))
        .map_err(|e| draw(&e))?;
    chart
        .configure_mesh()
        .x_desc("iteration")
        .y_desc(column)
        .x_labels((x1 as usize + 1).min(11))
        .x_label_formatter(&iteration_tick)
        .draw()
        .map_err(|e| draw(&e))?;
    for (k, (name, s)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        chart
            .draw_series(LineSeries::new(s.iter().copied(), color.stroke_width(2)))
            .map_err(|e| draw(&e))?
            .label(name.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    // above the curves, in the headroom left for it
    finish(chart, baseline, x1, SeriesLabelPosition::UpperRight)?;
    root.present().map_err(|e| draw(&e))?;
    drop(root);
    write_svg(out, &svg)
}

/// One iteration of a [`Band`]: the mean over seeds and the spread drawn around it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BandPoint {
    /// The iteration.
    pub iteration: usize,
    /// Env steps at its end.
    pub env_steps: u64,
    /// Mean over seeds.
    pub mean: f64,
    /// Lower edge of the shaded area.
    pub low: f64,
    /// Upper edge.
    pub high: f64,
    /// Seeds with a value here.
    pub seeds: usize,
}

impl BandPoint {
    /// The point of `values` (one per seed): mean ± 2 standard deviations with at least
    /// [`MIN_SEEDS_FOR_STD`] seeds, else the range over seeds (a standard deviation of two or
    /// three values says little); both cut to `[floor, inf)`, the quantity's range (a distance is
    /// never below 0). `None` without values.
    pub fn of(iteration: usize, env_steps: u64, values: &[f64], floor: f64) -> Option<BandPoint> {
        let n = values.len();
        if n == 0 {
            return None;
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let (low, high) = if n >= MIN_SEEDS_FOR_STD {
            let sd = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64)
                .sqrt();
            (mean - 2.0 * sd, mean + 2.0 * sd)
        } else {
            values.iter().fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)))
        };
        Some(BandPoint {
            iteration,
            env_steps,
            mean,
            low: low.max(floor),
            high: high.max(floor),
            seeds: n,
        })
    }
}

/// With fewer seeds than this a band shows the range over seeds, not mean ± 2 std.
pub const MIN_SEEDS_FOR_STD: usize = 5;

/// One policy's curve over seeds.
pub struct Band {
    /// Legend (with the seed count).
    pub label: String,
    /// The points, by iteration.
    pub points: Vec<BandPoint>,
}

/// An iteration axis tick: whole iterations as integers (`5`, not `5.0`); ticks between two
/// iterations are left unlabelled.
pub fn iteration_tick(v: &f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round() as i64)
    } else {
        String::new()
    }
}

/// An axis tick as people read counts: `100k`, `1.6M`, `950`.
pub fn count_tick(v: f64) -> String {
    let short = |x: f64, unit: &str| {
        let t = format!("{x:.1}");
        format!("{}{unit}", t.strip_suffix(".0").unwrap_or(&t))
    };
    match v.abs() {
        a if a >= 1e9 => short(v / 1e9, "G"),
        a if a >= 1e6 => short(v / 1e6, "M"),
        a if a >= 1e3 => short(v / 1e3, "k"),
        _ => format!("{v:.0}"),
    }
}

/// Draws each band's mean as a line and its spread as a shaded area, against iterations or
/// (`by_env_steps`) env steps, into an SVG at `out`.
pub fn plot_bands(
    bands: &[Band],
    by_env_steps: bool,
    x_desc: &str,
    y_desc: &str,
    baseline: Option<(f64, &str)>,
    title: &str,
    out: &Path,
) -> Result<(), PlotError> {
    let x_of = |p: &BandPoint| if by_env_steps { p.env_steps as f64 } else { p.iteration as f64 };
    let (mut x1, mut y0, mut y1) = (1.0f64, f64::MAX, f64::MIN);
    for p in bands.iter().flat_map(|b| &b.points) {
        x1 = x1.max(x_of(p));
        y0 = y0.min(p.low);
        y1 = y1.max(p.high);
    }
    if let Some((b, _)) = baseline {
        y0 = y0.min(b);
        y1 = y1.max(b);
    }
    if y0 > y1 {
        return Err(PlotError::Draw("no points".into()));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let draw = |e: &dyn std::fmt::Display| PlotError::Draw(e.to_string());
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (760, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| draw(&e))?;
    let tick = |v: &f64| count_tick(*v);
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&tick)
        .draw()
        .map_err(|e| draw(&e))?;
    for (k, b) in bands.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let upper = b.points.iter().map(|p| (x_of(p), p.high));
        let lower = b.points.iter().rev().map(|p| (x_of(p), p.low));
        chart
            .draw_series(std::iter::once(Polygon::new(
                upper.chain(lower).collect::<Vec<_>>(),
                color.mix(0.15),
            )))
            .map_err(|e| draw(&e))?;
        chart
            .draw_series(LineSeries::new(
                b.points.iter().map(|p| (x_of(p), p.mean)),
                color.stroke_width(2),
            ))
            .map_err(|e| draw(&e))?
            .label(b.label.as_str())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    finish(chart, baseline, x1, SeriesLabelPosition::MiddleRight)?;
    root.present().map_err(|e| draw(&e))?;
    drop(root);
    write_svg(out, &svg)
}

pub(super) fn write_svg(out: &Path, svg: &str) -> Result<(), PlotError> {
    crate::store::write_atomic(out, svg.as_bytes())
        .map_err(|e| PlotError::Draw(format!("{}: {e}", out.display())))
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The horizontal baseline over `[0, x1]` and the legend at `legend`.
fn finish<'a>(
    mut chart: Chart<'a, 'a>,
    baseline: Option<(f64, &'a str)>,
    x1: f64,
    legend: SeriesLabelPosition,
) -> Result<(), PlotError> {
    let draw = |e: &dyn std::fmt::Display| PlotError::Draw(e.to_string());
    if let Some((b, label)) = baseline {
        chart
            .draw_series(LineSeries::new([(0.0, b), (x1, b)], BLACK.stroke_width(1)))
            .map_err(|e| draw(&e))?
            .label(label)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .position(legend)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| draw(&e))?;
    Ok(())
}
