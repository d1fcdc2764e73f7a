//! The learning curves of a report: one band of mean ± 2 std over seeds per policy, against
//! iterations and against env steps, and two experiments' curves beside each other.

use super::{criterion_of, gather, LogRow, ResultRow, RunCurve};
use crate::experiment::file::Experiment;
use crate::experiment::ExperimentError;
use crate::rl::stats::mean_std;
use std::path::PathBuf;

/// One log column over seeds, per iteration ([`crate::viz::plot::BandPoint::of`]: mean ± 2 std
/// from 5 seeds, the range over seeds below that, cut at `floor`), at every iteration that some
/// run logged a value for.
#[cfg(feature = "viz")]
pub fn band(
    curves: &[&RunCurve],
    column: fn(&LogRow) -> Option<f64>,
    floor: f64,
) -> Vec<crate::viz::plot::BandPoint> {
    let last = curves.iter().filter_map(|c| c.rows.last().map(|r| r.iteration)).max().unwrap_or(0);
    (1..=last)
        .filter_map(|it| {
            let at: Vec<&LogRow> =
                curves.iter().filter_map(|c| c.rows.iter().find(|r| r.iteration == it)).collect();
            let values: Vec<f64> = at.iter().filter_map(|r| column(r)).collect();
            crate::viz::plot::BandPoint::of(it, at.first()?.env_steps, &values, floor)
        })
        .collect()
}

/// The learning curves of `policies` in two experiments in one figure against env steps (the
/// paper-scale runs beside the quick ones, say): one band per policy and experiment, labelled
/// with `labels`, the random policy's eval distance as the baseline of the distance figure.
/// Writes `<experiment out>/<name>-return-vs-env-steps.svg` and `...-pair-distance-...`;
/// partial runs are drawn as far as they are.
#[cfg(feature = "viz")]
pub fn curves_beside(
    experiments: [&Experiment; 2],
    labels: [&str; 2],
    policies: &[&str],
    name: &str,
) -> Result<Vec<PathBuf>, ExperimentError> {
    use crate::viz::plot::{plot_bands, Band};
    let gathered = [gather(experiments[0]), gather(experiments[1])];
    let random = mean_std(
        &gathered.iter().flatten().filter_map(|(r, _)| r.random_pair_distance).collect::<Vec<_>>(),
    )
    .map(|(m, _)| m);
    type Column = fn(&LogRow) -> Option<f64>;
    let columns: [(&str, &str, Column, Option<f64>, f64); 2] = [
        ("return", "mean episode return", |r| r.return_mean, None, f64::NEG_INFINITY),
        ("pair-distance", "final mean pair distance (m)", |r| r.final_pair_distance, random, 0.0),
    ];
    let mut written = Vec::new();
    for (file, y_desc, column, baseline, floor) in columns {
        let mut bands = Vec::new();
        for policy in policies {
            for (g, label) in gathered.iter().zip(labels) {
                let mine: Vec<&RunCurve> = g
                    .iter()
                    .filter(|(r, c)| r.policy == *policy && !c.rows.is_empty())
                    .map(|(_, c)| c)
                    .collect();
                let points = band(&mine, column, floor);
                if !points.is_empty() {
                    bands.push(Band {
                        label: format!("{policy} {label} ({} seeds)", mine.len()),
                        points,
                    });
                }
            }
        }
        if bands.is_empty() {
            continue;
        }
        let out = experiments[0].out.join(format!("{name}-{file}-vs-env-steps.svg"));
        let title = format!(
            "{} beside {}: {y_desc}, mean and ± 2 std over seeds",
            experiments[0].params.name, experiments[1].params.name
        );
        plot_bands(
            &bands,
            true,
            "env steps",
            y_desc,
            baseline.map(|b| (b, "random policy (eval)")),
            &title,
            &out,
        )
        .map_err(|e| ExperimentError::content(&out, e))?;
        written.push(out);
    }
    Ok(written)
}

#[cfg(feature = "viz")]
pub(super) fn curves(
    experiment: &Experiment,
    gathered: &[(ResultRow, RunCurve)],
) -> Result<Vec<PathBuf>, ExperimentError> {
    use crate::viz::plot::{plot_bands, Band};
    // pushing and segregation are judged by their return against the random policy's
    let push = criterion_of(experiment).by_return();
    let random = |f: fn(&ResultRow) -> Option<f64>| {
        mean_std(&gathered.iter().filter_map(|(r, _)| f(r)).collect::<Vec<_>>()).map(|(m, _)| m)
    };
    let mut written = Vec::new();
    type Column = fn(&LogRow) -> Option<f64>;
    // (file, axis, column, baseline, the quantity's lower bound); pushing is judged by its
    // return against the random policy's, the distance tasks by the pair distance
    let mut columns: Vec<(&str, &str, Column, Option<f64>, f64)> = vec![(
        "return",
        "mean episode return",
        |r| r.return_mean,
        if push { random(|r| r.random_return) } else { None },
        f64::NEG_INFINITY,
    )];
    if !push {
        columns.push((
            "pair-distance",
            "final mean pair distance (m)",
            |r| r.final_pair_distance,
            random(|r| r.random_pair_distance),
            0.0,
        ));
    }
    let all: Vec<String> = experiment.params.policies.iter().map(|p| p.name.clone()).collect();
    let groups: Vec<(String, &[String])> = match experiment.params.figures.is_empty() {
        true => vec![(String::new(), &all[..])],
        false => experiment
            .params
            .figures
            .iter()
            .map(|f| (format!("{}-", f.name), &f.policies[..]))
            .collect(),
    };
    for (prefix, policies) in &groups {
        for &(file, y_desc, column, baseline, floor) in &columns {
            let bands: Vec<Band> = policies
                .iter()
                .map(|name| {
                    let mine: Vec<&RunCurve> = gathered
                        .iter()
                        .filter(|(r, _)| &r.policy == name)
                        .map(|(_, c)| c)
                        .collect();
                    let seeds = mine.iter().filter(|c| !c.rows.is_empty()).count();
                    Band {
                        label: format!("{name} ({seeds} seeds)"),
                        points: band(&mine, column, floor),
                    }
                })
                .filter(|b| !b.points.is_empty())
                .collect();
            if bands.is_empty() {
                continue;
            }
            for (x, x_desc) in [("iterations", "iteration"), ("env-steps", "env steps")] {
                let out = experiment.out.join(format!("{prefix}{file}-vs-{x}.svg"));
                let title = format!(
                    "{}: {y_desc}, mean and ± 2 std over seeds (range under 5 seeds)",
                    experiment.params.name
                );
                let by_steps = x == "env-steps";
                let baseline = baseline.map(|b| (b, "random policy (eval)"));
                plot_bands(&bands, by_steps, x_desc, y_desc, baseline, &title, &out)
                    .map_err(|e| ExperimentError::content(&out, e))?;
                written.push(out);
            }
        }
    }
    Ok(written)
}
