//! `[transfer]` of an experiment file: which policies go over which grid of agent and object
//! counts, on which episodes and with which reward, checked against the experiment's runs.

use crate::experiment::ExperimentError;
use crate::sim::scenario::{PairReward, MAX_AGENTS, MAX_OBJECTS};
use crate::sim::task::Task;
use crate::train::{with_counts, TrainConfig};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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

pub(super) fn bad(key: &str, reason: String) -> ExperimentError {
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
    /// Checks the grid against the experiment's policies, each given with the config of one of
    /// its runs: every cell must be a scenario that config accepts; the error names the key.
    pub fn validate(&self, policies: &[(&str, &TrainConfig)]) -> Result<(), ExperimentError> {
        if self.policies.is_empty() {
            return Err(bad("policies", "at least one policy".into()));
        }
        for p in &self.policies {
            if !policies.iter().any(|(name, _)| name == p) {
                return Err(bad(
                    "policies",
                    format!("{p:?} is not one of the experiment's policies"),
                ));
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
            return Err(bad(
                "agents",
                format!(
                    "{} x {} cells: at most {MAX_CELLS}",
                    self.agents.len(),
                    self.objects.len()
                ),
            ));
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
            let config = policies.iter().find(|(name, _)| name == p).expect("checked above").1;
            let s = config
                .scenario()
                .ok_or_else(|| bad("policies", format!("{p:?} is not a swarm policy")))?;
            if config.network().architecture == crate::train::Architecture::Mlp {
                return Err(bad(
                    "policies",
                    format!(
                        "{p:?} is an MLP: its padded input takes no more agents or objects \
                        than it was trained on"
                    ),
                ));
            }
            if self.pair_reward != PairReward::Sum
                && !matches!(s.task, Task::Assemble | Task::Segregate)
            {
                return Err(bad(
                    "pair_reward",
                    format!(
                        "{:?} weighs object pairs: only the assemble and segregate tasks have them",
                        self.pair_reward
                    ),
                ));
            }
            // the largest agent count with each object count: the object limits (the area the
            // placement square holds) do not depend on the agents
            let most = *self.agents.iter().max().expect("checked non-empty");
            for &m in &self.objects {
                cell_config(config, most, m, self.pair_reward)
                    .map_err(|e| bad("objects", format!("{m} objects: {e}")))?;
            }
        }
        Ok(())
    }
}
