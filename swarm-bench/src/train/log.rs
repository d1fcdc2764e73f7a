//! The CSV log of a run: one [`IterationLog`] row per iteration, appended as the run goes and
//! cut back to the checkpoint when a run resumes.

use super::{io_err, TrainError};
use dme::{Pooling, SetNetwork};
use serde::Serialize;
use std::path::Path;

/// Everything logged about one iteration (one CSV row).
#[derive(Clone, Debug, PartialEq)]
pub struct IterationLog {
    /// 1-based iteration.
    pub iteration: usize,
    /// Env steps so far.
    pub env_steps: u64,
    /// Returns of the episodes that ended in this iteration: mean, std, min, max (`None` when
    /// none ended).
    pub return_mean: Option<f64>,
    /// Std of those returns.
    pub return_std: Option<f64>,
    /// Smallest.
    pub return_min: Option<f64>,
    /// Largest.
    pub return_max: Option<f64>,
    /// Episodes ended.
    pub episodes: usize,
    /// Their mean length.
    pub episode_length: Option<f64>,
    /// Mean pairwise object distance at their ends.
    pub final_pair_distance: Option<f64>,
    /// Surrogate gain of the accepted step.
    pub surrogate_gain: f64,
    /// Mean KL of the step.
    pub kl: f64,
    /// Mean policy entropy.
    pub entropy: f64,
    /// Of the value function before its fit, on the λ-returns.
    pub explained_variance: f64,
    /// Line-search steps tried.
    pub line_search_steps: usize,
    /// Why the step was rejected (empty when accepted).
    pub rejected: String,
    /// Mean minibatch loss of the value fit that finished in this iteration (the previous
    /// batch's: it runs beside this iteration's sampling); NaN when none did.
    pub value_loss: f64,
    /// Per softmax embedding: `(column prefix, min, median, max)` of its temperatures.
    pub betas: Vec<(String, f64, f64, f64)>,
    /// Seconds: sampling, values + GAE, gradient, FVP + CG, line search, and the value fit that
    /// finished in this iteration (it runs on its own thread beside the previous policy step and
    /// this sampling, so the parts overlap).
    pub times: [f64; 6],
    /// Seconds of training so far (across resumes).
    pub wall_time: f64,
    /// Env steps per second in this iteration.
    pub steps_per_second: f64,
    /// Recorded samples trained on.
    pub samples: usize,
}

/// One CSV row's fixed columns, named by their fields: serde and the csv crate write both the
/// header and the values from this one struct, so they cannot drift apart. The temperature
/// columns of softmax embeddings (which depend on the network) follow it.
#[derive(Serialize)]
struct FixedColumns<'a> {
    iteration: usize,
    env_steps: u64,
    return_mean: Option<f64>,
    return_std: Option<f64>,
    return_min: Option<f64>,
    return_max: Option<f64>,
    episodes: usize,
    episode_length: Option<f64>,
    final_pair_distance: Option<f64>,
    surrogate_gain: f64,
    kl: f64,
    entropy: f64,
    explained_variance: f64,
    line_search_steps: usize,
    rejected: &'a str,
    value_loss: f64,
    t_sampling: f64,
    t_values_gae: f64,
    t_gradient: f64,
    t_fvp_cg: f64,
    t_line_search: f64,
    t_value_fit: f64,
    wall_time: f64,
    steps_per_s: f64,
    samples: usize,
}

impl IterationLog {
    fn fixed(&self) -> FixedColumns<'_> {
        let [t_sampling, t_values_gae, t_gradient, t_fvp_cg, t_line_search, t_value_fit] = self.times;
        FixedColumns {
            iteration: self.iteration,
            env_steps: self.env_steps,
            return_mean: self.return_mean,
            return_std: self.return_std,
            return_min: self.return_min,
            return_max: self.return_max,
            episodes: self.episodes,
            episode_length: self.episode_length,
            final_pair_distance: self.final_pair_distance,
            surrogate_gain: self.surrogate_gain,
            kl: self.kl,
            entropy: self.entropy,
            explained_variance: self.explained_variance,
            line_search_steps: self.line_search_steps,
            rejected: &self.rejected,
            value_loss: self.value_loss,
            t_sampling,
            t_values_gae,
            t_gradient,
            t_fvp_cg,
            t_line_search,
            t_value_fit,
            wall_time: self.wall_time,
            steps_per_s: self.steps_per_second,
            samples: self.samples,
        }
    }

    /// The header and the row of this iteration, as the CSV log holds them.
    pub fn csv_records(&self) -> (csv::StringRecord, csv::StringRecord) {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(self.fixed()).expect("plain columns serialise");
        let bytes = w.into_inner().expect("in memory");
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        let mut header = r.headers().expect("just written").clone();
        let mut row = r.records().next().expect("one row").expect("just written");
        for (prefix, lo, med, hi) in &self.betas {
            for (name, v) in [("min", lo), ("median", med), ("max", hi)] {
                header.push_field(&format!("{prefix}_{name}"));
                row.push_field(&v.to_string());
            }
        }
        (header, row)
    }
}

pub(super) fn beta_summary(prefix: &str, net: &SetNetwork<f32>) -> Vec<(String, f64, f64, f64)> {
    net.spec()
        .sets
        .iter()
        .filter(|s| s.pooling.contains(&Pooling::Softmax))
        .filter_map(|s| {
            let name = format!("{}.beta", s.name);
            let v = net.param(&name).ok()?;
            let mut b: Vec<f64> = v.iter().map(|x| *x as f64).collect();
            b.sort_by(f64::total_cmp);
            Some((format!("{prefix}.{name}"), b[0], b[b.len() / 2], b[b.len() - 1]))
        })
        .collect()
}

pub(super) fn mean_std_min_max(x: &[f64]) -> (Option<f64>, Option<f64>, Option<f64>, Option<f64>) {
    if x.is_empty() {
        return (None, None, None, None);
    }
    let (m, var) = crate::rl::gae::mean_var(x);
    (Some(m), Some(var.sqrt()), x.iter().copied().reduce(f64::min), x.iter().copied().reduce(f64::max))
}

/// Appends `row`; with `rewrite`, first replaces the file by the header and those rows.
pub(super) fn write_log(
    path: &Path,
    rewrite: Option<Vec<csv::StringRecord>>,
    header: &csv::StringRecord,
    row: &csv::StringRecord,
) -> Result<(), TrainError> {
    let file = match rewrite {
        Some(_) => std::fs::File::create(path),
        None => std::fs::OpenOptions::new().append(true).open(path),
    }
    .map_err(|e| io_err(path, e))?;
    let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(file);
    if let Some(rows) = rewrite {
        w.write_record(header).map_err(|e| io_err(path, e))?;
        for r in &rows {
            w.write_record(r).map_err(|e| io_err(path, e))?;
        }
    }
    w.write_record(row).map_err(|e| io_err(path, e))?;
    w.flush().map_err(|e| io_err(path, e))
}

/// Rows of an existing log up to `iteration` (a resumed run rewrites what followed its
/// checkpoint).
pub(super) fn log_rows_until(path: &Path, iteration: usize) -> Result<Vec<csv::StringRecord>, TrainError> {
    if !path.exists() {
        return Ok(vec![]);
    }
    let mut r = csv::Reader::from_path(path).map_err(|e| io_err(path, e))?;
    let mut rows = Vec::new();
    for rec in r.records() {
        let rec = rec.map_err(|e| io_err(path, e))?;
        if rec.get(0).and_then(|s| s.parse::<usize>().ok()).is_some_and(|i| i <= iteration) {
            rows.push(rec);
        }
    }
    Ok(rows)
}
