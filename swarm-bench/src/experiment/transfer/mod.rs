//! Transfer to other swarm sizes (the paper's Fig. 12): every finished run of some policies,
//! evaluated with its mean action over a grid of agent and object counts, beside the random
//! policy on the same episodes; heat maps of the mean over seeds, and optionally the difference
//! from another experiment's grid, cell by cell.
//!
//! ```toml
//! [transfer]
//! policies = ["mean/max"]
//! agents = [5, 10, 15, 20, 25]          # the heat maps' rows
//! objects = [2, 4, 6, 8, 10]            # their columns (split evenly over [[objects]] groups)
//! episodes = 10                         # deterministic roll-outs per cell and run (default 10)
//! seed = 2000                           # the episodes, the same in every cell (default 2000)
//! pair_reward = "mean-over-pairs"       # the evaluation's reward (default: the paper's Fig. 12)
//! against = { results = "results/assembly", policy = "mean/max" }   # optional
//! ```
//!
//! The assembly reward sums over the `m (m - 1) / 2` object pairs, so its return grows with the
//! object count; the paper's figure divides by the pairs, and so does the default here. The
//! final pair distance is reported against the random policy's in the same cell, which needs
//! no such care. Segregation grids (two `[[objects]]` groups, one per type, sharing each
//! column's count) report the within-group spread and the distance between the group means
//! against the random policy's instead.

mod grid;
pub mod params;

use super::file::Experiment;
use super::ExperimentError;
use crate::sim::scenario::Count;
use crate::store::write_atomic;
use crate::train::EvalReport;
use crate::train::{evaluate, EvalPolicy, TrainConfig};
use grid::write_grids;
use params::{bad, cell_config, TransferParams};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One cell of one run (a row of `transfer.csv`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TransferRow {
    /// The policy's name.
    pub policy: String,
    /// The run's training seed.
    pub seed: u64,
    /// Agents of the cell.
    pub agents: usize,
    /// Objects of the cell.
    pub objects: usize,
    /// Roll-outs.
    pub episodes: usize,
    /// Mean return of the policy's mean action.
    pub return_mean: f64,
    /// Its final mean pair distance.
    pub pair_distance: f64,
    /// The random policy's mean return on the same episodes.
    pub random_return: f64,
    /// Its final mean pair distance.
    pub random_pair_distance: f64,
    /// Segregation: the policy's final within-group spread (empty for other tasks).
    #[serde(default)]
    pub spread: Option<f64>,
    /// Segregation: the random policy's.
    #[serde(default)]
    pub random_spread: Option<f64>,
    /// Segregation: the policy's final distance between the group means.
    #[serde(default)]
    pub between: Option<f64>,
    /// Segregation: the random policy's.
    #[serde(default)]
    pub random_between: Option<f64>,
}

/// The cell a run was trained in, when its counts are fixed (the objects of all groups).
fn training_cell(config: &TrainConfig) -> Option<(usize, usize)> {
    let s = config.scenario()?;
    let Count::Fixed(a) = s.agents.count else { return None };
    let mut m = 0;
    for o in &s.objects {
        let Count::Fixed(n) = o.count else { return None };
        m += n;
    }
    Some((a, m))
}

/// What a cell keeps of an evaluation: return, final pair distance, and for segregation the
/// within-group spread and the distance between the groups.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CellResult {
    ret: f64,
    pair_distance: f64,
    spread: Option<f64>,
    between: Option<f64>,
}

impl CellResult {
    /// Whether a kept row's random policy is this one: the same episodes and reward. Not bit
    /// for bit, so that a row written on a machine of another instruction set still counts.
    fn agrees_with(&self, row: &TransferRow) -> bool {
        let close = |a: f64, b: f64| (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-9;
        let close_opt = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(a), Some(b)) => close(a, b),
            (a, b) => a.is_none() && b.is_none(),
        };
        close(self.ret, row.random_return)
            && close(self.pair_distance, row.random_pair_distance)
            && close_opt(self.spread, row.random_spread)
            && close_opt(self.between, row.random_between)
    }

    fn of(e: &EvalReport) -> Self {
        CellResult {
            ret: e.mean_return,
            pair_distance: e.mean_final_pair_distance.unwrap_or(f64::NAN),
            spread: e.mean_final_within_group_spread,
            between: e.mean_final_between_group_distance,
        }
    }
}

/// Evaluates every finished run of the transfer's policies in every cell (and the random
/// policy once per cell scenario: its episodes do not depend on the run), and writes
/// `transfer.csv`,
/// `transfer.md` and (with `viz`) the heat maps into the experiment's folder. Returns the files
/// written and the summary. A finished run whose folder keeps no policy file (a clone holds
/// none) keeps its rows of the `transfer.csv` already there when they cover this grid and their
/// random policy's results are this grid's, cell by cell (the same episodes and reward); runs
/// not finished, and those without either, are left out and named in the summary.
pub fn run_transfer(
    experiment: &Experiment,
    progress: &mut dyn FnMut(&str),
) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    let t = transfer_params(experiment)?;
    let csv_path = experiment.out.join("transfer.csv");
    let before = if csv_path.exists() { read_transfer_csv(&csv_path)? } else { Vec::new() };
    let mut rows = Vec::new();
    let mut left_out = Vec::new();
    // the random policy's results per cell scenario (a policy's overrides may change it)
    let mut random: Vec<(crate::sim::scenario::Scenario, CellResult)> = Vec::new();
    let mut random_in = |cfg: &TrainConfig, name: &str| -> Result<CellResult, ExperimentError> {
        let scenario = cfg
            .scenario()
            .cloned()
            .ok_or_else(|| bad("policies", format!("{name:?} is not a swarm policy")))?;
        if let Some((_, r)) = random.iter().find(|(s, _)| *s == scenario) {
            return Ok(*r);
        }
        let r = CellResult::of(&evaluate(cfg, EvalPolicy::Random, t.episodes, t.seed)?);
        random.push((scenario, r));
        Ok(r)
    };
    for name in &t.policies {
        for spec in experiment.runs.iter().filter(|r| &r.policy == name) {
            if !matches!(super::inspect(experiment, spec)?, super::RunState::Done(_)) {
                left_out.push(format!("{name} seed {}", spec.seed));
                continue;
            }
            let policies = spec.dir.policies()?;
            if policies.final_file.is_none() && policies.checkpoint.is_none() {
                let config = spec.dir.read_config()?;
                let mut kept = Vec::new();
                for &a in &t.agents {
                    for &m in &t.objects {
                        let cfg = cell_config(&config, a, m, t.pair_reward)?;
                        let r = random_in(&cfg, name)?;
                        let row = before.iter().find(|q| {
                            &q.policy == name
                                && q.seed == spec.seed
                                && q.agents == a
                                && q.objects == m
                                && q.episodes == t.episodes
                        });
                        match row {
                            Some(q) if r.agrees_with(q) => kept.push(q.clone()),
                            _ => break,
                        }
                    }
                }
                if kept.len() == t.agents.len() * t.objects.len() {
                    progress(&format!(
                        "{name} seed {}: {} cells kept from {} (no policy file)",
                        spec.seed,
                        kept.len(),
                        csv_path.display()
                    ));
                    rows.extend(kept);
                } else {
                    left_out.push(format!(
                        "{name} seed {} (no policy file in {})",
                        spec.seed,
                        spec.dir.path().display()
                    ));
                }
                continue;
            }
            let run = spec.dir.load()?;
            for &a in &t.agents {
                for &m in &t.objects {
                    let cfg = cell_config(&run.config, a, m, t.pair_reward)?;
                    let r = random_in(&cfg, name)?;
                    let e = CellResult::of(&evaluate(
                        &cfg,
                        EvalPolicy::Deterministic(&run.policy),
                        t.episodes,
                        t.seed,
                    )?);
                    rows.push(TransferRow {
                        policy: name.clone(),
                        seed: spec.seed,
                        agents: a,
                        objects: m,
                        episodes: t.episodes,
                        return_mean: e.ret,
                        pair_distance: e.pair_distance,
                        random_return: r.ret,
                        random_pair_distance: r.pair_distance,
                        spread: e.spread,
                        random_spread: r.spread,
                        between: e.between,
                        random_between: r.between,
                    });
                }
            }
            progress(&format!(
                "{name} seed {}: {} cells",
                spec.seed,
                t.agents.len() * t.objects.len()
            ));
        }
    }
    let out = &experiment.out;
    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out, e))?;
    write_csv(&csv_path, &rows)?;
    let (mut written, md) = write_grids(experiment, &rows, &left_out)?;
    written.insert(0, csv_path);
    Ok((written, md))
}

/// The tables and heat maps of the experiment's `transfer.csv` as it is, evaluating nothing:
/// the report of committed results, whose policy files are not kept. `None` when there is no
/// `transfer.csv` yet.
pub fn write_transfer_report(
    experiment: &Experiment,
) -> Result<Option<(Vec<PathBuf>, String)>, ExperimentError> {
    let path = experiment.out.join("transfer.csv");
    if !path.exists() {
        return Ok(None);
    }
    let rows = read_transfer_csv(&path)?;
    let t = transfer_params(experiment)?;
    let mut left_out = Vec::new();
    for name in &t.policies {
        for spec in experiment.runs.iter().filter(|r| &r.policy == name) {
            if !rows.iter().any(|r| &r.policy == name && r.seed == spec.seed) {
                left_out.push(format!("{name} seed {}", spec.seed));
            }
        }
    }
    write_grids(experiment, &rows, &left_out).map(Some)
}

/// The experiment's `[transfer]` table.
fn transfer_params(experiment: &Experiment) -> Result<&TransferParams, ExperimentError> {
    experiment
        .params
        .transfer
        .as_ref()
        .ok_or_else(|| bad("", "the experiment file has no [transfer] table".into()))
}

fn write_csv(path: &Path, rows: &[TransferRow]) -> Result<(), ExperimentError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| ExperimentError::content(path, e))?;
    }
    let bytes = w.into_inner().map_err(|e| ExperimentError::content(path, e))?;
    write_atomic(path, &bytes).map_err(|e| ExperimentError::io(path, e))
}

/// Reads a `transfer.csv`.
pub fn read_transfer_csv(path: &Path) -> Result<Vec<TransferRow>, ExperimentError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| ExperimentError::content(path, e))?;
    r.deserialize()
        .collect::<Result<Vec<TransferRow>, _>>()
        .map_err(|e| ExperimentError::content(path, e))
}
