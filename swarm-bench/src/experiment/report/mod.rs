//! Gathering an experiment's run folders: `results.csv` (one row per run, missing ones marked),
//! `summary.md` (final metrics per policy over seeds) and, with the `viz` feature, learning
//! curves with the mean and two standard deviations over seeds per policy, against iterations
//! and against env steps. Segregation has its own table ([`segregation`]), and runs that kept
//! their softmax temperatures their own section and histograms ([`temperatures`]).

mod assembly;
#[cfg(feature = "viz")]
mod curves;
mod push;
mod segregation;
mod temperatures;

use super::file::Experiment;
use super::runner::{inspect, Metadata, RunState};
use super::ExperimentError;
use crate::rl::stats::mean_std;
use crate::store::write_atomic;
use crate::train::{take_off, Criterion, RunDir};
use serde::Serialize;
use std::collections::BTreeSet;
use std::path::PathBuf;

#[cfg(feature = "viz")]
use curves::curves;
#[cfg(feature = "viz")]
pub use curves::{band, curves_beside};

/// One row of `results.csv`. Every column but `wall_time_s` is the same however the runs were
/// sharded or how many ran at once.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ResultRow {
    /// The policy's name.
    pub policy: String,
    /// The training seed.
    pub seed: u64,
    /// Where the run stands.
    pub status: RunStatus,
    /// Why the run's folder could not be read (status `unreadable`: a checkpoint of another
    /// state format, a damaged log, another run's files); the report goes on without it.
    #[serde(skip)]
    pub unreadable: Option<String>,
    /// Iterations logged.
    pub iterations: usize,
    /// Env steps at the last logged iteration.
    pub env_steps: u64,
    /// Mean return of the trained policy's mean action (`eval.json`).
    pub eval_return: Option<f64>,
    /// Its final mean pair distance.
    pub eval_pair_distance: Option<f64>,
    /// The random policy's mean return on the same episodes.
    pub random_return: Option<f64>,
    /// The random policy's final mean pair distance.
    pub random_pair_distance: Option<f64>,
    /// Trained minus random return.
    pub return_difference: Option<f64>,
    /// Trained over random pair distance.
    pub distance_ratio: Option<f64>,
    /// The distance ratio is at most [`crate::train::LEARNED_RATIO`].
    pub learned: Option<bool>,
    /// The final pair distance is at most [`crate::train::ASSEMBLED_DISTANCE`].
    pub assembled: Option<bool>,
    /// Env steps until the training episodes first ended at most `LEARNED_RATIO` times the
    /// random policy's distance (empty: never).
    pub take_off_env_steps: Option<u64>,
    /// Segregation: the final within-group spread of the trained policy.
    pub eval_spread: Option<f64>,
    /// Segregation: the random policy's.
    pub random_spread: Option<f64>,
    /// Segregation: the final distance between the two types' means.
    pub eval_between: Option<f64>,
    /// Segregation: the random policy's.
    pub random_between: Option<f64>,
    /// Segregation: the looser type's mean final spread over the tighter type's
    /// (see `segregation.rs`).
    pub preference: Option<f64>,
    /// Segregation: the random policy's, on the same episodes.
    pub random_preference: Option<f64>,
    /// Segregation: the share of eval episodes in which type 0 ends the tighter.
    pub type0_tighter: Option<f64>,
    /// Instruction sets of the sessions that ran it (`+`-joined when they differ).
    pub instruction_set: String,
    /// Commits of those sessions (`+`-joined when they differ).
    pub commit: String,
    /// Seconds of training (across resumes).
    pub wall_time_s: Option<f64>,
}

/// Where a run stands in `results.csv` (its `status` column, [`RunStatus::name`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunStatus {
    /// Finished and evaluated as the experiment asks.
    Done,
    /// Trained, not evaluated.
    Trained,
    /// Part way.
    Partial,
    /// Evaluated under other settings, or by an evaluation that does not hold together.
    Stale,
    /// No folder yet.
    Missing,
    /// A folder that could not be read ([`ResultRow::unreadable`] says why).
    Unreadable,
}

impl RunStatus {
    /// As in `results.csv`.
    pub fn name(self) -> &'static str {
        match self {
            RunStatus::Done => "done",
            RunStatus::Trained => "trained",
            RunStatus::Partial => "partial",
            RunStatus::Stale => "stale",
            RunStatus::Missing => "missing",
            RunStatus::Unreadable => "unreadable",
        }
    }
}

impl Serialize for RunStatus {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// The log columns of one iteration that the report uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogRow {
    /// 1-based iteration.
    pub iteration: usize,
    /// Env steps so far.
    pub env_steps: u64,
    /// Mean return of the episodes that ended in it.
    pub return_mean: Option<f64>,
    /// Their final mean pair distance.
    pub final_pair_distance: Option<f64>,
}

/// One run's log rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunCurve {
    /// Per logged iteration.
    pub rows: Vec<LogRow>,
    /// The last row's wall time.
    pub wall_time: Option<f64>,
}

fn read_curve(dir: &RunDir) -> Result<RunCurve, ExperimentError> {
    let path = dir.file(RunDir::LOG);
    if !path.exists() {
        return Ok(RunCurve::default());
    }
    let log = crate::train::RunLog::read(&path)?;
    let steps = log.parsed::<u64>("env_steps")?;
    let [ret, dist, wall] =
        ["return_mean", "final_pair_distance", "wall_time"].map(|c| log.column(c));
    let (ret, dist, wall) = (ret?, dist?, wall?);
    let rows = steps
        .iter()
        .zip(&ret)
        .zip(&dist)
        .map(|((&(iteration, env_steps), &(_, return_mean)), &(_, final_pair_distance))| {
            let env_steps = env_steps.ok_or_else(|| {
                ExperimentError::content(
                    &path,
                    format!("iteration {iteration}: no env_steps: the log is damaged"),
                )
            })?;
            Ok(LogRow { iteration, env_steps, return_mean, final_pair_distance })
        })
        .collect::<Result<_, ExperimentError>>()?;
    Ok(RunCurve { rows, wall_time: wall.last().and_then(|&(_, w)| w) })
}

fn joined(values: impl Iterator<Item = String>) -> String {
    let set: BTreeSet<String> = values.collect();
    if set.is_empty() {
        String::new()
    } else {
        set.into_iter().collect::<Vec<_>>().join("+")
    }
}

/// Every run's row and curve, in the experiment's run order. A run folder that cannot be read
/// is a row of status `unreadable` that says why ([`ResultRow::unreadable`]).
pub fn gather(experiment: &Experiment) -> Vec<(ResultRow, RunCurve)> {
    experiment
        .runs
        .iter()
        .map(|spec| {
            // one unreadable run folder is named in the report, not instead of it
            let (state, curve) = (inspect(experiment, spec), read_curve(&spec.dir));
            let unreadable = state.as_ref().err().or(curve.as_ref().err()).map(ToString::to_string);
            let state = state.ok().filter(|_| unreadable.is_none());
            let curve = curve.unwrap_or_default();
            let meta: Option<Metadata> = std::fs::read(spec.dir.file(RunDir::METADATA))
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok());
            let sessions = meta.map(|m| m.sessions).unwrap_or_default();
            let eval = match &state {
                Some(RunState::Done(c)) => Some(c.as_ref()),
                _ => None,
            };
            let random_distance = eval.and_then(|c| c.random.mean_final_pair_distance);
            let preference =
                eval.and_then(|c| segregation::preference(&c.trained.final_type_spreads));
            let take_off = take_off(
                random_distance,
                curve.rows.iter().map(|r| (r.env_steps, r.final_pair_distance)),
            );
            let last = curve.rows.last();
            let row = ResultRow {
                policy: spec.policy.clone(),
                seed: spec.seed,
                status: match state {
                    None => RunStatus::Unreadable,
                    Some(RunState::NotStarted) => RunStatus::Missing,
                    Some(RunState::Partial(_)) => RunStatus::Partial,
                    Some(RunState::Trained) => RunStatus::Trained,
                    Some(RunState::Done(_)) => RunStatus::Done,
                    Some(RunState::Stale { .. }) => RunStatus::Stale,
                },
                unreadable,
                iterations: last.map_or(0, |r| r.iteration),
                env_steps: last.map_or(0, |r| r.env_steps),
                eval_return: eval.map(|c| c.trained.mean_return),
                eval_pair_distance: eval.and_then(|c| c.trained.mean_final_pair_distance),
                random_return: eval.map(|c| c.random.mean_return),
                random_pair_distance: random_distance,
                return_difference: eval.map(|c| c.return_difference),
                distance_ratio: eval.and_then(|c| c.distance_ratio),
                learned: eval.and_then(|c| c.learned),
                assembled: eval.and_then(|c| c.assembled),
                take_off_env_steps: take_off,
                eval_spread: eval.and_then(|c| c.trained.mean_final_within_group_spread),
                random_spread: eval.and_then(|c| c.random.mean_final_within_group_spread),
                eval_between: eval.and_then(|c| c.trained.mean_final_between_group_distance),
                random_between: eval.and_then(|c| c.random.mean_final_between_group_distance),
                preference: preference.map(|p| p.0),
                random_preference: eval
                    .and_then(|c| segregation::preference(&c.random.final_type_spreads))
                    .map(|p| p.0),
                type0_tighter: preference.map(|p| p.1),
                instruction_set: joined(sessions.iter().map(|s| s.instruction_set.clone())),
                commit: joined(sessions.iter().map(|s| s.commit.clone())),
                wall_time_s: curve.wall_time,
            };
            (row, curve)
        })
        .collect()
}

/// `summary.md`: per policy, runs done, learned, assembled, final pair distance and return
/// (mean ± standard deviation over seeds, and the range), the random policy's distance and the
/// median take-off; a warning when runs used different instruction sets.
pub fn summary_markdown(experiment: &Experiment, rows: &[ResultRow]) -> String {
    let criterion = criterion_of(experiment);
    let mut s = format!(
        "# {}\n\nTrained policy (mean action) against the random policy on the same {} episodes \
            (seed {}). {}.\n\n",
        experiment.params.name,
        experiment.params.eval.episodes,
        experiment.params.eval.seed,
        criterion.words(),
    );
    s += &match criterion {
        Criterion::ReturnAndSpread => segregation::table(experiment, rows),
        Criterion::Return => push::table(experiment, rows),
        Criterion::PairDistance => assembly::table(experiment, rows),
    };
    s += &per_seed_table(experiment, rows, criterion.by_return());
    if criterion == Criterion::ReturnAndSpread {
        s += &segregation::preference_table(experiment, rows);
    }
    let missing = not_finished(rows);
    if !missing.is_empty() {
        s += &format!("\nNot finished: {}.\n", missing.join(", "));
    }
    let isas: BTreeSet<&str> =
        rows.iter().flat_map(|r| r.instruction_set.split('+')).filter(|s| !s.is_empty()).collect();
    if isas.len() > 1 {
        s += &format!(
            "\n**Mixed instruction sets** ({}): f32 results can differ in the last bits between \
                them.\n",
            isas.into_iter().collect::<Vec<_>>().join(", ")
        );
    }
    s
}

/// The runs not finished, a policy's neighbouring seeds of one state named as a range
/// ("mlp seeds 104-110 (missing)"), so that a large experiment's list stays readable.
fn not_finished(rows: &[ResultRow]) -> Vec<String> {
    // (policy, state, first seed, last seed)
    let mut groups: Vec<(&str, String, u64, u64)> = Vec::new();
    for r in rows.iter().filter(|r| r.status != RunStatus::Done) {
        let state = match &r.unreadable {
            Some(why) => format!("unreadable: {why}"),
            None => r.status.name().to_string(),
        };
        match groups.last_mut() {
            Some((p, st, _, last))
                if *p == r.policy
                    && *st == state
                    && last.checked_add(1) == Some(r.seed)
                    && r.unreadable.is_none() =>
            {
                *last = r.seed
            }
            _ => groups.push((&r.policy, state, r.seed, r.seed)),
        }
    }
    groups
        .into_iter()
        .map(|(p, state, first, last)| match first == last {
            true => format!("{p} seed {first} ({state})"),
            false => format!("{p} seeds {first}-{last} ({state})"),
        })
        .collect()
}

/// How the experiment's runs are judged: by their tasks' shared criterion.
fn criterion_of(experiment: &Experiment) -> Criterion {
    Criterion::of_all(experiment.runs.iter().map(|r| r.config.scenario().map(|s| s.task)))
}

pub(super) fn fmt_mean_std(v: &[f64]) -> String {
    mean_std(v).map_or("-".into(), |(m, sd)| format!("{m:.3} ± {sd:.3}"))
}

pub(super) fn fmt_mean(v: &[f64]) -> String {
    mean_std(v).map_or("-".into(), |(m, _)| format!("{m:.3}"))
}

pub(super) fn fmt_range(v: &[f64]) -> String {
    match v.is_empty() {
        true => "-".to_string(),
        false => format!(
            "{:.3}-{:.3}",
            v.iter().cloned().fold(f64::MAX, f64::min),
            v.iter().cloned().fold(f64::MIN, f64::max)
        ),
    }
}

/// Every run's result, policy by seed: the eval return (push) or final pair distance, `*` when
/// it learned, `-` when not done, empty where the policy has no such seed.
fn per_seed_table(experiment: &Experiment, rows: &[ResultRow], push: bool) -> String {
    let mut seeds: Vec<u64> = Vec::new();
    for r in &experiment.runs {
        if !seeds.contains(&r.seed) {
            seeds.push(r.seed);
        }
    }
    let what = if push { "eval return" } else { "final pair distance" };
    let mut s = format!("\nPer seed, {what} (`*` learned):\n\n| policy |");
    for seed in &seeds {
        s += &format!(" {seed} |");
    }
    s += &format!("\n|---|{}\n", "---|".repeat(seeds.len()));
    for p in &experiment.params.policies {
        s += &format!("| {} |", p.name);
        for seed in &seeds {
            let cell = match rows.iter().find(|r| r.policy == p.name && r.seed == *seed) {
                None => String::new(),
                Some(r) => {
                    match (r.status, if push { r.eval_return } else { r.eval_pair_distance }) {
                        (RunStatus::Done, Some(v)) => {
                            format!("{v:.3}{}", if r.learned == Some(true) { "\\*" } else { "" })
                        }
                        _ => "-".into(),
                    }
                }
            };
            s += &format!(" {cell} |");
        }
        s += "\n";
    }
    s
}

/// The name of the baseline policy whose final return the summary measures the others against.
pub const MLP_POLICY: &str = "mlp";

/// Each policy's mean training return over its finished seeds, per iteration (iterations that
/// every finished seed logged), with the env steps there.
pub fn mean_return_curve(
    gathered: &[(ResultRow, RunCurve)],
    policy: &str,
) -> Vec<(usize, u64, f64)> {
    let done: Vec<&RunCurve> = gathered
        .iter()
        .filter(|(r, _)| r.policy == policy && r.status == RunStatus::Done)
        .map(|(_, c)| c)
        .collect();
    let Some(first) = done.first() else { return Vec::new() };
    first
        .rows
        .iter()
        .filter_map(|row| {
            let values: Option<Vec<f64>> = done
                .iter()
                .map(|c| {
                    c.rows.iter().find(|r| r.iteration == row.iteration).and_then(|r| r.return_mean)
                })
                .collect();
            let v = values?;
            Some((row.iteration, row.env_steps, v.iter().sum::<f64>() / v.len() as f64))
        })
        .collect()
}

/// With an `mlp` policy: the env steps at which every other policy's mean training return
/// (over seeds) first reaches the MLP's final mean return, or "never" (the paper's Figs. 7 and
/// 8 compare the curves so).
fn reach_mlp(experiment: &Experiment, gathered: &[(ResultRow, RunCurve)]) -> String {
    let mlp = mean_return_curve(gathered, MLP_POLICY);
    let Some(&(_, mlp_steps, target)) = mlp.last() else { return String::new() };
    let mut s = format!(
        "
Env steps until a policy's mean training return over its finished seeds first reaches the MLP's \
final mean return ({target:.3} at {mlp_steps} env steps):\n\n| policy | env steps | share of the \
MLP's |\n|---|---|---|\n"
    );
    for p in experiment.params.policies.iter().filter(|p| p.name != MLP_POLICY) {
        let curve = mean_return_curve(gathered, &p.name);
        if curve.is_empty() {
            continue;
        }
        s += &match curve.iter().find(|c| c.2 >= target) {
            Some(&(_, steps, _)) => {
                format!("| {} | {steps} | {:.2} |\n", p.name, steps as f64 / mlp_steps as f64)
            }
            None => format!(
                "| {} | never (final mean {:.3}) | - |\n",
                p.name,
                curve.last().map_or(f64::NAN, |c| c.2)
            ),
        };
    }
    s
}

/// Writes `results.csv`, `summary.md` and (with `viz`) the curves into the experiment's folder;
/// returns the files written.
pub fn write_report(experiment: &Experiment) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    let gathered = gather(experiment);
    std::fs::create_dir_all(&experiment.out)
        .map_err(|e| ExperimentError::io(&experiment.out, e))?;
    let mut written = Vec::new();
    let csv_path = experiment.out.join("results.csv");
    let mut w = csv::Writer::from_writer(Vec::new());
    for (row, _) in &gathered {
        w.serialize(row).map_err(|e| ExperimentError::content(&csv_path, e))?;
    }
    let bytes = w.into_inner().map_err(|e| ExperimentError::content(&csv_path, e))?;
    write_atomic(&csv_path, &bytes).map_err(|e| ExperimentError::io(&csv_path, e))?;
    written.push(csv_path);
    let rows: Vec<ResultRow> = gathered.iter().map(|(r, _)| r.clone()).collect();
    let mut summary = summary_markdown(experiment, &rows);
    summary += &reach_mlp(experiment, &gathered);
    let (section, figures) = temperatures::section(experiment, &gathered)?;
    summary += &section;
    written.extend(figures);
    let md = experiment.out.join("summary.md");
    write_atomic(&md, summary.as_bytes()).map_err(|e| ExperimentError::io(&md, e))?;
    written.push(md);
    #[cfg(feature = "viz")]
    written.extend(curves(experiment, &gathered)?);
    Ok((written, summary))
}
