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

use super::file::Experiment;
use super::ExperimentError;
use crate::sim::scenario::{Count, PairReward, MAX_AGENTS, MAX_OBJECTS};
use crate::sim::task::Task;
use crate::store::write_atomic;
use crate::train::EvalReport;
use crate::train::{evaluate, load_run, with_counts, EvalPolicy, TrainConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Most cells of a transfer grid.
pub const MAX_CELLS: usize = 1024;

/// `[transfer]` of an experiment file, as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferParams {
    /// The policies to transfer, by name: DME policies (an MLP's padded input takes at most the
    /// counts it was trained on).
    pub policies: Vec<String>,
    /// Agent counts, the rows of the heat maps.
    pub agents: Vec<usize>,
    /// Object counts, the columns (split evenly over the scenario's `[[objects]]` groups).
    pub objects: Vec<usize>,
    /// Deterministic roll-outs per cell and run. Default 10 (the paper's).
    #[serde(default = "default_episodes")]
    pub episodes: usize,
    /// Seed of the episodes; the same in every cell and for every run and experiment, so that
    /// grids compare on the same episodes. Default 2000.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// The reward of the evaluation. Default `"mean-over-pairs"` (the paper's Fig. 12).
    #[serde(default = "default_reward")]
    pub pair_reward: PairReward,
    /// Another experiment's transfer results to subtract, cell by cell.
    #[serde(default)]
    pub against: Option<AgainstParams>,
}

/// `against`: the grid of another experiment to compare with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgainstParams {
    /// That experiment's results folder (where its `transfer.csv` is).
    pub results: PathBuf,
    /// Its policy to compare with.
    pub policy: String,
}

fn default_episodes() -> usize {
    10
}
fn default_seed() -> u64 {
    2000
}
fn default_reward() -> PairReward {
    PairReward::MeanOverPairs
}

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

fn bad(key: &str, reason: String) -> ExperimentError {
    ExperimentError::Invalid { key: format!("transfer.{key}"), reason }
}

/// The config of one cell: a run's config with other counts and the evaluation's reward.
pub fn cell_config(
    config: &TrainConfig,
    agents: usize,
    objects: usize,
    reward: PairReward,
) -> Result<TrainConfig, crate::train::TrainError> {
    let c = with_counts(config, Some(agents), Some(objects))?;
    let mut p = c.params().clone();
    if let Some(s) = p.env.scenario.as_mut() {
        s.pair_reward = reward;
    }
    p.check()
}

impl TransferParams {
    /// Checks the grid against the experiment's runs: every cell must be a scenario the runs'
    /// configs accept; the error names the key.
    pub fn check(&self, experiment_policies: &[String], runs: &[super::RunSpec]) -> Result<(), ExperimentError> {
        if self.policies.is_empty() {
            return Err(bad("policies", "at least one policy".into()));
        }
        for p in &self.policies {
            if !experiment_policies.contains(p) {
                return Err(bad("policies", format!("{p:?} is not one of the experiment's policies")));
            }
        }
        let list = |key: &str, v: &[usize], min: usize, max: usize| {
            if v.is_empty() {
                return Err(bad(key, "at least one count".into()));
            }
            if let Some(n) = v.iter().find(|&&n| n < min || n > max) {
                return Err(bad(key, format!("{n} is outside the scenario limits {min}..={max}")));
            }
            if let Some(k) = (1..v.len()).find(|&k| v[..k].contains(&v[k])) {
                return Err(bad(key, format!("{} appears twice", v[k])));
            }
            Ok(())
        };
        list("agents", &self.agents, 1, MAX_AGENTS)?;
        list("objects", &self.objects, 0, MAX_OBJECTS)?;
        if self.agents.len() * self.objects.len() > MAX_CELLS {
            return Err(bad("agents", format!("{} x {} cells: at most {MAX_CELLS}", self.agents.len(), self.objects.len())));
        }
        if self.episodes == 0 {
            return Err(bad("episodes", "must be at least 1".into()));
        }
        if let Some(a) = &self.against {
            if a.policy.is_empty() {
                return Err(bad("against.policy", "a policy name".into()));
            }
        }
        for p in &self.policies {
            let run = runs.iter().find(|r| &r.policy == p).expect("every policy has runs");
            let s = run.config.env.scenario.as_ref().ok_or_else(|| bad("policies", format!("{p:?} is not a swarm policy")))?;
            if run.config.network.architecture == crate::train::Architecture::Mlp {
                return Err(bad(
                    "policies",
                    format!("{p:?} is an MLP: its padded input takes no more agents or objects than it was trained on"),
                ));
            }
            if self.pair_reward != PairReward::Sum && !matches!(s.task, Task::Assemble | Task::Segregate) {
                return Err(bad(
                    "pair_reward",
                    format!("{:?} weighs object pairs: only the assemble and segregate tasks have them", self.pair_reward),
                ));
            }
            // the largest agent count with each object count: the object limits (the area the
            // placement square holds) do not depend on the agents
            let most = *self.agents.iter().max().expect("checked non-empty");
            for &m in &self.objects {
                cell_config(&run.config, most, m, self.pair_reward).map_err(|e| bad("objects", format!("{m} objects: {e}")))?;
            }
        }
        Ok(())
    }
}

/// The cell a run was trained in, when its counts are fixed (the objects of all groups).
fn training_cell(config: &TrainConfig) -> Option<(usize, usize)> {
    let s = config.env.scenario.as_ref()?;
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
/// policy once per cell scenario: its episodes do not depend on the run), and writes `transfer.csv`,
/// `transfer.md` and (with `viz`) the heat maps into the experiment's folder. Returns the files
/// written and the summary. Runs not finished are left out and named in the summary.
pub fn transfer(experiment: &Experiment, progress: &mut dyn FnMut(&str)) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    let t = transfer_params(experiment)?;
    let mut rows = Vec::new();
    let mut left_out = Vec::new();
    // the random policy's results per cell scenario (a policy's overrides may change it)
    let mut random: Vec<(crate::sim::scenario::Scenario, CellResult)> = Vec::new();
    for name in &t.policies {
        for spec in experiment.runs.iter().filter(|r| &r.policy == name) {
            if !matches!(super::inspect(experiment, spec)?, super::RunState::Done(_)) {
                left_out.push(format!("{name} seed {}", spec.seed));
                continue;
            }
            let run = load_run(&spec.dir)?;
            for &a in &t.agents {
                for &m in &t.objects {
                    let cfg = cell_config(&run.config, a, m, t.pair_reward)?;
                    let scenario = cfg.env.scenario.clone().ok_or_else(|| bad("policies", format!("{name:?} is not a swarm policy")))?;
                    let r = match random.iter().find(|(s, _)| *s == scenario) {
                        Some((_, r)) => *r,
                        None => {
                            let r = CellResult::of(&evaluate(&cfg, EvalPolicy::Random, t.episodes, t.seed)?);
                            random.push((scenario, r));
                            r
                        }
                    };
                    let e = CellResult::of(&evaluate(&cfg, EvalPolicy::Deterministic(&run.policy), t.episodes, t.seed)?);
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
            progress(&format!("{name} seed {}: {} cells", spec.seed, t.agents.len() * t.objects.len()));
        }
    }
    let out = &experiment.out;
    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out, e))?;
    let csv_path = out.join("transfer.csv");
    write_csv(&csv_path, &rows)?;
    let (mut written, md) = write_grids(experiment, &rows, &left_out)?;
    written.insert(0, csv_path);
    Ok((written, md))
}

/// The tables and heat maps of the experiment's `transfer.csv` as it is, evaluating nothing:
/// the report of committed results, whose policy files are not kept. `None` when there is no
/// `transfer.csv` yet.
pub fn transfer_report(experiment: &Experiment) -> Result<Option<(Vec<PathBuf>, String)>, ExperimentError> {
    let path = experiment.out.join("transfer.csv");
    if !path.exists() {
        return Ok(None);
    }
    let rows = read_csv(&path)?;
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
    experiment.params.transfer.as_ref().ok_or_else(|| bad("", "the experiment file has no [transfer] table".into()))
}

/// `transfer.md` and the heat maps of `rows`; `left_out` names the runs not in them.
fn write_grids(experiment: &Experiment, rows: &[TransferRow], left_out: &[String]) -> Result<(Vec<PathBuf>, String), ExperimentError> {
    let t = transfer_params(experiment)?;
    let out = &experiment.out;
    let mut written = Vec::new();
    let against = match &t.against {
        Some(a) => {
            let path = a.results.join("transfer.csv");
            if !path.exists() {
                return Err(bad("against", format!("{} does not exist: run that experiment's transfer first", path.display())));
            }
            Some((a, read_csv(&path)?))
        }
        None => None,
    };
    let mut md = format!(
        "# {}: transfer\n\nThe mean action of every finished run in every cell, {} roll-outs per cell (seed {}), the reward {}; the random policy on the same episodes.\n",
        experiment.params.name,
        t.episodes,
        t.seed,
        match (t.pair_reward, rows.iter().any(|r| r.spread.is_some())) {
            (PairReward::Sum, false) => "summed over object pairs",
            (PairReward::Sum, true) => "the paper's (each group's pair sum over the group's size)",
            (PairReward::MeanOverPairs, false) => "averaged over object pairs (the paper's Fig. 12)",
            (PairReward::MeanOverPairs, true) => "the original code's (each group's pair sum averaged over its pairs)",
        }
    );
    for name in &t.policies {
        let spec = experiment.runs.iter().find(|r| &r.policy == name).expect("checked");
        let mine: Vec<&TransferRow> = rows.iter().filter(|r| &r.policy == name).collect();
        let marked = training_cell(&spec.config);
        let grid = Grid::of(&mine, &t.agents, &t.objects);
        md += &format!("\n## {name} ({} seeds)\n\n", grid.seeds);
        md += &match marked {
            Some((a, m)) => format!("Trained with {a} agents and {m} objects (the marked cell).\n"),
            None => "Trained on counts drawn per episode (no single training cell).\n".to_string(),
        };
        md += &grid.section("Mean return (mean ± standard deviation over seeds)", |c| c.ret, marked);
        md += &grid.section(
            &format!(
                "Final {} over the random policy's (mean ± standard deviation over seeds; below 1 is better)",
                ratio_name(grid.segregate)
            ),
            |c| c.ratio,
            marked,
        );
        if grid.segregate {
            md += &grid.section(
                "Final distance between the group means over the random policy's (mean ± standard deviation over seeds; above 1 is better)",
                |c| c.between,
                marked,
            );
        }
        let random_rows: Vec<TransferRow> = mine
            .iter()
            .filter(|r| r.seed == mine[0].seed)
            .map(|r| TransferRow {
                return_mean: r.random_return,
                pair_distance: r.random_pair_distance,
                spread: r.random_spread,
                between: r.random_between,
                ..(*r).clone()
            })
            .collect();
        let random_grid = Grid::of(&random_rows.iter().collect::<Vec<_>>(), &t.agents, &t.objects);
        md += &random_grid.section("The random policy's mean return (the same episodes; ± 0: one policy)", |c| c.ret, marked);
        #[cfg(feature = "viz")]
        if grid.seeds > 0 {
            let slug = name.replace('/', "-");
            // (file, what it shows, the value of a cell)
            type Map = (&'static str, &'static str, fn(&Cell) -> f64);
            let maps: &[Map] = if grid.segregate {
                &[
                    ("return", "mean return", |c| c.ret.0),
                    ("spread-ratio", "final within-group spread / random", |c| c.ratio.0),
                    ("between-ratio", "final distance between groups / random", |c| c.between.0),
                ]
            } else {
                &[("return", "mean return", |c| c.ret.0), ("distance-ratio", "final pair distance / random", |c| c.ratio.0)]
            };
            for &(file, what, f) in maps {
                let path = out.join(format!("transfer-{slug}-{file}.svg"));
                let title = format!("{} {name}: {what}, mean of {} seeds", experiment.params.name, grid.seeds);
                grid.plot(f, marked, false, &title, &path)?;
                written.push(path);
            }
        }
        if let Some((a, theirs)) = &against {
            let other: Vec<&TransferRow> = theirs.iter().filter(|r| r.policy == a.policy).collect();
            if other.iter().any(|r| r.episodes != t.episodes) {
                return Err(bad(
                    "against",
                    format!(
                        "{} holds {:?} rows of other episodes than {}: not the same episodes",
                        a.results.display(),
                        a.policy,
                        t.episodes
                    ),
                ));
            }
            if other.is_empty() || grid.seeds == 0 {
                md += &format!("\nAgainst {} {}: no finished runs on one side yet.\n", a.results.display(), a.policy);
                continue;
            }
            let base = Grid::of(&other, &t.agents, &t.objects);
            let diff = grid.minus(&base);
            md += &format!(
                "\n### Against {} {} ({} seeds), cell by cell on the same episodes\n\n",
                a.results.display(),
                a.policy,
                base.seeds
            );
            md += &diff.section("Mean return, this minus that (± the standard error of the difference over seeds)", |c| c.ret, None);
            md += &diff.section(
                &format!(
                    "The {} ratio, this minus that (± its standard error; below 0: this policy gathers more)",
                    ratio_name(grid.segregate)
                ),
                |c| c.ratio,
                None,
            );
            md += &diff.verdict();
            #[cfg(feature = "viz")]
            {
                let slug = name.replace('/', "-");
                let path = out.join(format!("transfer-{slug}-return-difference.svg"));
                let theirs = a.results.file_name().map_or_else(|| a.results.display().to_string(), |f| f.to_string_lossy().into_owned());
                let title = format!("{} {name} minus {theirs} {}: mean return", experiment.params.name, a.policy);
                diff.plot(|c| c.ret.0, None, true, &title, &path)?;
                written.push(path);
            }
        }
    }
    if !left_out.is_empty() {
        md += &format!("\nNot finished, left out: {}.\n", left_out.join(", "));
    }
    let md_path = out.join("transfer.md");
    write_atomic(&md_path, md.as_bytes()).map_err(|e| ExperimentError::io(&md_path, e))?;
    written.push(md_path);
    Ok((written, md))
}

fn write_csv(path: &Path, rows: &[TransferRow]) -> Result<(), ExperimentError> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r).map_err(|e| ExperimentError::io(path, e))?;
    }
    let bytes = w.into_inner().map_err(|e| ExperimentError::io(path, e))?;
    write_atomic(path, &bytes).map_err(|e| ExperimentError::io(path, e))
}

/// Reads a `transfer.csv`.
pub fn read_csv(path: &Path) -> Result<Vec<TransferRow>, ExperimentError> {
    let mut r = csv::Reader::from_path(path).map_err(|e| ExperimentError::io(path, e))?;
    r.deserialize().collect::<Result<Vec<TransferRow>, _>>().map_err(|e| ExperimentError::io(path, e))
}

/// One cell over seeds: (mean, spread) of the return, of the ratio to the random policy of
/// what the task gathers (the final pair distance; for segregation, the within-group spread),
/// and (segregation) of the ratio of the distances between the group means. The spread is the
/// sample standard deviation over seeds in a grid, the standard error of the difference in a
/// difference grid.
#[derive(Clone, Copy, Debug)]
struct Cell {
    ret: (f64, f64),
    ratio: (f64, f64),
    between: (f64, f64),
    seeds: usize,
}

struct Grid<'a> {
    agents: &'a [usize],
    objects: &'a [usize],
    cells: Vec<Vec<Option<Cell>>>,
    seeds: usize,
    /// Rows of a segregation task (they carry group metrics).
    segregate: bool,
}

/// What a grid's ratio is of, in a segregation grid or another.
fn ratio_name(segregate: bool) -> &'static str {
    if segregate {
        "within-group spread"
    } else {
        "pair distance"
    }
}

/// Mean and sample standard deviation over a cell's seeds (the cell has at least one).
fn mean_sd(v: &[f64]) -> (f64, f64) {
    super::report::mean_std(v).unwrap_or((f64::NAN, f64::NAN))
}

impl<'a> Grid<'a> {
    fn of(rows: &[&TransferRow], agents: &'a [usize], objects: &'a [usize]) -> Grid<'a> {
        let cells = agents
            .iter()
            .map(|&a| {
                objects
                    .iter()
                    .map(|&m| {
                        let here: Vec<&&TransferRow> = rows.iter().filter(|r| r.agents == a && r.objects == m).collect();
                        if here.is_empty() {
                            return None;
                        }
                        let ret: Vec<f64> = here.iter().map(|r| r.return_mean).collect();
                        let of = |t: Option<f64>, r: Option<f64>| t.zip(r).map_or(f64::NAN, |(t, r)| t / r);
                        let ratio: Vec<f64> = here
                            .iter()
                            .map(|r| match r.spread {
                                Some(_) => of(r.spread, r.random_spread),
                                None => r.pair_distance / r.random_pair_distance,
                            })
                            .collect();
                        let between: Vec<f64> = here.iter().map(|r| of(r.between, r.random_between)).collect();
                        Some(Cell { ret: mean_sd(&ret), ratio: mean_sd(&ratio), between: mean_sd(&between), seeds: here.len() })
                    })
                    .collect()
            })
            .collect();
        let mut seeds: Vec<u64> = rows.iter().map(|r| r.seed).collect();
        seeds.sort_unstable();
        seeds.dedup();
        let segregate = rows.iter().any(|r| r.spread.is_some());
        Grid { agents, objects, cells, seeds: seeds.len(), segregate }
    }

    /// This grid minus `base`, cell by cell; the spread is the standard error of the difference
    /// of the two means over seeds, `sqrt(sd_a² / n_a + sd_b² / n_b)`.
    fn minus(&self, base: &Grid<'_>) -> Grid<'a> {
        let se = |a: (f64, f64), na: usize, b: (f64, f64), nb: usize| (a.1 * a.1 / na as f64 + b.1 * b.1 / nb as f64).sqrt();
        let cells = self
            .cells
            .iter()
            .zip(&base.cells)
            .map(|(r, q)| {
                r.iter()
                    .zip(q)
                    .map(|(a, b)| match (a, b) {
                        (Some(a), Some(b)) => Some(Cell {
                            ret: (a.ret.0 - b.ret.0, se(a.ret, a.seeds, b.ret, b.seeds)),
                            ratio: (a.ratio.0 - b.ratio.0, se(a.ratio, a.seeds, b.ratio, b.seeds)),
                            between: (a.between.0 - b.between.0, se(a.between, a.seeds, b.between, b.seeds)),
                            seeds: a.seeds.min(b.seeds),
                        }),
                        _ => None,
                    })
                    .collect()
            })
            .collect();
        Grid { agents: self.agents, objects: self.objects, cells, seeds: self.seeds.min(base.seeds), segregate: self.segregate }
    }

    fn at(&self, a: usize, m: usize) -> Option<Cell> {
        let i = self.agents.iter().position(|&v| v == a)?;
        let j = self.objects.iter().position(|&v| v == m)?;
        self.cells[i][j]
    }

    /// A markdown table (rows: agents, columns: objects) of `value ± spread`, then the min, the
    /// max and the training cell in numbers, as the paper's Fig. 12 gives them.
    fn section(&self, title: &str, value: fn(&Cell) -> (f64, f64), marked: Option<(usize, usize)>) -> String {
        let mut s = format!("\n{title}:\n\n| agents \\ objects |");
        for m in self.objects {
            s += &format!(" {m} |");
        }
        s += &format!("\n|---|{}\n", "---|".repeat(self.objects.len()));
        for (i, a) in self.agents.iter().enumerate() {
            s += &format!("| {a} |");
            for (j, m) in self.objects.iter().enumerate() {
                let mark = if marked == Some((*a, *m)) { "**" } else { "" };
                s += &match self.cells[i][j] {
                    Some(c) => format!(" {mark}{:.3} ± {:.3}{mark} |", value(&c).0, value(&c).1),
                    None => " - |".into(),
                };
            }
            s += "\n";
        }
        let all: Vec<(usize, usize, f64)> = self
            .agents
            .iter()
            .flat_map(|&a| self.objects.iter().map(move |&m| (a, m)))
            .filter_map(|(a, m)| self.at(a, m).map(|c| (a, m, value(&c).0)))
            .filter(|x| x.2.is_finite())
            .collect();
        let lo = all.iter().copied().min_by(|x, y| x.2.total_cmp(&y.2));
        let hi = all.iter().copied().max_by(|x, y| x.2.total_cmp(&y.2));
        if let (Some(lo), Some(hi)) = (lo, hi) {
            s += &format!("\nMin {:.3} ({} agents, {} objects), max {:.3} ({} agents, {} objects)", lo.2, lo.0, lo.1, hi.2, hi.0, hi.1);
            if let Some(c) = marked.and_then(|(a, m)| self.at(a, m)) {
                s += &format!(", training cell {:.3}", value(&c).0);
            }
            s += ".\n";
        }
        s
    }

    /// How many cells of a difference grid are more than 2 standard errors either way.
    fn verdict(&self) -> String {
        if self.cells.iter().flatten().flatten().any(|c| c.seeds < 2) {
            return "\nA side has one seed, so no spread over seeds: no cell is judged.\n".into();
        }
        let count = |value: fn(&Cell) -> (f64, f64), up: bool| {
            self.cells
                .iter()
                .flatten()
                .flatten()
                .filter(|c| {
                    let (d, se) = value(c);
                    if up {
                        d > 2.0 * se
                    } else {
                        d < -2.0 * se
                    }
                })
                .count()
        };
        let n = self.cells.iter().flatten().flatten().count();
        format!(
            "\nOf {n} cells, the return is higher by more than 2 standard errors in {} and lower in {}; the {} ratio is lower (better) in {} and higher in {}.\n",
            count(|c| c.ret, true),
            count(|c| c.ret, false),
            ratio_name(self.segregate),
            count(|c| c.ratio, false),
            count(|c| c.ratio, true),
        )
    }

    #[cfg(feature = "viz")]
    fn plot(
        &self,
        value: fn(&Cell) -> f64,
        marked: Option<(usize, usize)>,
        diverging: bool,
        title: &str,
        path: &Path,
    ) -> Result<(), ExperimentError> {
        let map = crate::viz::heatmap::HeatMap {
            rows: self.agents.to_vec(),
            columns: self.objects.to_vec(),
            values: self.cells.iter().map(|r| r.iter().map(|c| c.as_ref().map(value)).collect()).collect(),
            marked,
            diverging,
        };
        crate::viz::heatmap::plot_heatmap(&map, "objects", "agents", title, path).map_err(|e| ExperimentError::io(path, e))
    }
}
