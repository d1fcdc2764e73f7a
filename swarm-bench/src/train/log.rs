//! The CSV log of a run: one [`IterationLog`] row per iteration, appended as the run goes and
//! cut back to the checkpoint when a run resumes.

use super::{file_err, io_err, TrainError};
use crate::rl::trpo::StepTimes;
use dme::{Pooling, SetNetwork};
use serde::Serialize;
use std::io::Write;
use std::path::{Path, PathBuf};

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
    /// Seconds spent in the iteration's parts.
    pub times: IterationTimes,
    /// Seconds of training so far (across resumes).
    pub wall_time: f64,
    /// Env steps per second in this iteration.
    pub steps_per_second: f64,
    /// Recorded samples trained on.
    pub samples: usize,
}

/// Seconds spent in the parts of an iteration (the `t_*` columns of the log). The value fit runs
/// on its own thread beside the previous policy step and this sampling, so the parts overlap.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IterationTimes {
    /// Collecting the batch.
    pub sampling: f64,
    /// The value network over the batch and GAE(λ).
    pub values_gae: f64,
    /// The policy step's parts.
    pub step: StepTimes,
    /// The value fit that finished in this iteration.
    pub value_fit: f64,
}

/// The columns that hold only finite numbers (or nothing).
const FINITE_COLUMNS: [&str; 11] = [
    "env_steps",
    "return_mean",
    "return_std",
    "return_min",
    "return_max",
    "episodes",
    "episode_length",
    "final_pair_distance",
    "line_search_steps",
    "wall_time",
    "samples",
];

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
        let t = &self.times;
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
            t_sampling: t.sampling,
            t_values_gae: t.values_gae,
            t_gradient: t.step.gradient,
            t_fvp_cg: t.step.fvp_cg,
            t_line_search: t.step.line_search,
            t_value_fit: t.value_fit,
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
    let (m, var) = crate::rl::stats::mean_var(x);
    (
        Some(m),
        Some(var.sqrt()),
        x.iter().copied().reduce(f64::min),
        x.iter().copied().reduce(f64::max),
    )
}

/// Appends `row` (and flushes it to disk); with `rewrite`, first replaces the file, atomically,
/// by the header, those rows and `row`.
pub(super) fn write_log(
    path: &Path,
    rewrite: Option<RunLog>,
    header: &csv::StringRecord,
    row: &csv::StringRecord,
) -> Result<(), TrainError> {
    let records = |rows: &[&csv::StringRecord]| -> Result<Vec<u8>, TrainError> {
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        for r in rows {
            w.write_record(*r).map_err(|e| file_err(path, e))?;
        }
        w.into_inner().map_err(|e| file_err(path, e))
    };
    match rewrite {
        Some(log) => {
            // rows carried over are only this run's if their columns are: a renamed column would
            // move its values under the new name unchecked
            if !log.rows.is_empty() && &log.header != header {
                let (old, new) =
                    (log.header.iter().collect::<Vec<_>>(), header.iter().collect::<Vec<_>>());
                let why = match old.iter().zip(&new).position(|(a, b)| a != b) {
                    Some(c) => format!(
                        "column {} is {:?} where this run writes {:?}",
                        c + 1,
                        old[c],
                        new[c]
                    ),
                    None => format!("{} columns where this run writes {}", old.len(), new.len()),
                };
                return Err(file_err(path, format!("line 1: {why}: the log is damaged")));
            }
            let all: Vec<&csv::StringRecord> =
                std::iter::once(header).chain(&log.rows).chain(std::iter::once(row)).collect();
            let bytes = records(&all)?;
            crate::store::write_atomic(path, &bytes).map_err(|e| io_err(path, e))
        }
        None => {
            let bytes = records(&[row])?;
            let mut f =
                std::fs::OpenOptions::new().append(true).open(path).map_err(|e| io_err(path, e))?;
            let half = bytes.len() / 2;
            f.write_all(&bytes[..half]).map_err(|e| io_err(path, e))?;
            crate::crash::crash_point("mid-append:log.csv");
            f.write_all(&bytes[half..]).and_then(|()| f.sync_data()).map_err(|e| io_err(path, e))
        }
    }
}

/// A run's `log.csv` read back and checked: the header and one row per iteration from 1, each
/// with the header's columns. A damaged log is an error naming the line, never repaired
/// silently; the one exception is a last line without its newline, which is a row being
/// appended (or cut by a crash mid-append) and is left out.
///
/// ```no_run
/// let log = swarm_bench::train::RunLog::read("runs/assembly/log.csv".as_ref())?;
/// for (iteration, distance) in log.column("final_pair_distance")? {
///     println!("{iteration}: {distance:?}");
/// }
/// # Ok::<(), swarm_bench::train::TrainError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct RunLog {
    path: PathBuf,
    header: csv::StringRecord,
    rows: Vec<csv::StringRecord>,
}

impl RunLog {
    /// Reads and checks every row of `path`.
    pub fn read(path: &Path) -> Result<RunLog, TrainError> {
        Self::read_rows(path, usize::MAX)
    }

    /// A log of no rows (what a run that starts carries over).
    pub(super) fn empty(path: &Path) -> RunLog {
        RunLog { path: path.to_path_buf(), header: csv::StringRecord::new(), rows: Vec::new() }
    }

    /// Reads and checks the rows up to `iteration`, which must all be there; later rows are left
    /// out unread (a resumed run rewrites what followed its checkpoint).
    pub fn read_until(path: &Path, iteration: usize) -> Result<RunLog, TrainError> {
        let log = Self::read_rows(path, iteration)?;
        if log.rows.len() < iteration {
            return Err(file_err(
                path,
                format!(
                    "the log ends at iteration {} but the checkpoint is at {iteration}: the \
                    log is damaged",
                    log.rows.len()
                ),
            ));
        }
        Ok(log)
    }

    fn read_rows(path: &Path, until: usize) -> Result<RunLog, TrainError> {
        let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
        let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let mut r = csv::ReaderBuilder::new().flexible(true).from_reader(&bytes[..complete]);
        let header = r.headers().map_err(|e| file_err(path, e))?.clone();
        if header.get(0) != Some("iteration") {
            return Err(file_err(
                path,
                "line 1: not a training log (the first column is not \"iteration\")",
            ));
        }
        let mut rows = Vec::new();
        for rec in r.records() {
            let rec = rec.map_err(|e| file_err(path, e))?;
            let line = rec.position().map_or(0, |p| p.line());
            let expected = rows.len() + 1;
            if expected > until {
                break;
            }
            let damaged =
                |m: String| file_err(path, format!("line {line}: {m}: the log is damaged"));
            if rec.len() != header.len() {
                return Err(damaged(format!(
                    "{} columns where the header has {}",
                    rec.len(),
                    header.len()
                )));
            }
            // every column but the rejection reason holds a number or nothing
            if let Some(c) = (1..rec.len()).find(|&c| {
                &header[c] != "rejected" && !rec[c].is_empty() && rec[c].parse::<f64>().is_err()
            }) {
                return Err(damaged(format!(
                    "column {} is {:?}, not a number",
                    &header[c], &rec[c]
                )));
            }
            // statistics of finished episodes and counts are finite whenever they are written
            // (a step's kl or a value loss may not be: rejected steps and the first row log NaN)
            let finite =
                |c: usize| rec[c].is_empty() || rec[c].parse::<f64>().is_ok_and(f64::is_finite);
            if let Some(c) =
                (1..rec.len()).find(|&c| FINITE_COLUMNS.contains(&&header[c]) && !finite(c))
            {
                return Err(damaged(format!(
                    "column {} is {:?}, not a finite number",
                    &header[c], &rec[c]
                )));
            }
            match rec[0].parse::<usize>() {
                Ok(i) if i == expected => rows.push(rec),
                Ok(i) => return Err(damaged(format!("iteration {i} where {expected} was due"))),
                Err(_) => return Err(damaged(format!("iteration {:?} is not a number", &rec[0]))),
            }
        }
        Ok(RunLog { path: path.to_path_buf(), header, rows })
    }

    /// The column names.
    pub fn header(&self) -> &csv::StringRecord {
        &self.header
    }

    /// The rows, iteration 1 first.
    pub fn rows(&self) -> &[csv::StringRecord] {
        &self.rows
    }

    /// `(iteration, value)` of a column in every row; `None` where the row leaves it empty
    /// (no episode ended, say). A value that is not a number is an error naming its line.
    pub fn column(&self, name: &str) -> Result<Vec<(usize, Option<f64>)>, TrainError> {
        self.parsed(name)
    }

    /// [`RunLog::column`] parsed as any type (counts as `u64`, say).
    pub fn parsed<T: std::str::FromStr>(
        &self,
        name: &str,
    ) -> Result<Vec<(usize, Option<T>)>, TrainError> {
        let c = self.header.iter().position(|h| h == name).ok_or_else(|| {
            file_err(
                &self.path,
                format!(
                    "no column {name:?}; the columns are {}",
                    self.header.iter().collect::<Vec<_>>().join(", ")
                ),
            )
        })?;
        self.rows
            .iter()
            .enumerate()
            .map(|(i, rec)| match &rec[c] {
                "" => Ok((i + 1, None)),
                v => v.parse::<T>().map(|x| (i + 1, Some(x))).map_err(|_| {
                    let line = rec.position().map_or(0, |p| p.line());
                    file_err(
                        &self.path,
                        format!(
                            "line {line}: column {name} is {v:?}, not a {}: the log is damaged",
                            std::any::type_name::<T>()
                        ),
                    )
                }),
            })
            .collect()
    }
}
