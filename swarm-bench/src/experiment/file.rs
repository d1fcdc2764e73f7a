//! The experiment file: a base training config, the policies to compare, the seeds, scale
//! overrides and the evaluation; checked into an [`Experiment`] whose runs are policy x seed.
//!
//! ```toml
//! name = "assembly-quick"
//! base = "configs/assembly-quick.toml"   # a training config (relative to the working folder)
//! out = "runs/assembly-quick"            # default: runs/<name>
//! seeds = [1, 2, 3, 4, 5]
//! iterations = 100                       # default: the base config's
//! set = ["envs=8"]                       # overrides of every run
//!
//! [eval]
//! episodes = 20                          # default 20
//! seed = 1000                            # default 1000
//!
//! [[policies]]
//! name = "mean/max"                      # a known policy: its overrides follow from the name
//!
//! [[policies]]
//! name = "mean/mean/batch-divisor-mean"  # poolings, then a defect of the original to reproduce
//!
//! [[policies]]
//! name = "free-std"                      # any name, with its own overrides
//! set = ["network.log_std=free"]
//!
//! [[figures]]                            # default: one figure of every policy
//! name = "std"                           # files std-return-vs-iterations.svg, ...
//! policies = ["mean/max", "free-std"]
//!
//! [transfer]                             # optional: see experiment::transfer
//! policies = ["mean/max"]
//! agents = [5, 10, 15, 20, 25]
//! objects = [2, 4, 6, 8, 10]
//! ```

use super::ExperimentError;
use crate::train::{RunDir, TrainConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The experiment file as written (unchecked).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentParams {
    /// Name (in every run's metadata: a run folder of another experiment is refused).
    pub name: String,
    /// The training config every run starts from.
    pub base: PathBuf,
    /// Folder of the run folders. Default `runs/<name>`.
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Training seeds; each policy runs once per seed.
    pub seeds: Vec<u64>,
    /// Iterations of every run. Default: the base config's.
    #[serde(default)]
    pub iterations: Option<usize>,
    /// `key=value` overrides of every run (as `train --set`), before the policy's own.
    #[serde(default)]
    pub set: Vec<String>,
    /// The evaluation at the end of each run.
    #[serde(default)]
    pub eval: EvalParams,
    /// The policies to compare.
    pub policies: Vec<PolicyParams>,
    /// Figures of some policies each (default: one of all).
    #[serde(default)]
    pub figures: Vec<FigureParams>,
    /// The finished policies over a grid of agent and object counts
    /// ([`run_transfer`](super::run_transfer)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transfer: Option<super::transfer::params::TransferParams>,
}

/// `[[figures]]`: learning curves of some of the policies, in files named `NAME-...svg`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FigureParams {
    /// The figure's name: the start of its file names.
    pub name: String,
    /// The policies it shows, by name.
    pub policies: Vec<String>,
}

/// `[eval]`: the trained policy and the random one on the same episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalParams {
    /// Deterministic episodes. Default 20.
    pub episodes: usize,
    /// Seed of the episodes (the same for every run). Default 1000.
    pub seed: u64,
}

impl Default for EvalParams {
    fn default() -> Self {
        EvalParams { episodes: 20, seed: crate::train::EVAL_SEED }
    }
}

/// `[[policies]]`: one policy to compare.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyParams {
    /// Name: a known policy ([`KNOWN_POLICIES`]) or any name with `set`.
    pub name: String,
    /// Overrides of this policy's runs. When omitted the name must be a known policy.
    #[serde(default)]
    pub set: Option<Vec<String>>,
    /// This policy's training seeds, instead of the experiment's (more seeds for a decisive
    /// comparison, say). Default: the experiment's `seeds`.
    #[serde(default)]
    pub seeds: Option<Vec<u64>>,
}

/// Policies an experiment names without overrides: `agents/objects` poolings of a DME policy
/// (`mean`, `max`, `softmax`, `sum` each), optionally `/variant`, a defect of the original
/// ([`VARIANTS`], see [`crate::train::defect`]), and `mlp` (the flat baseline).
pub const KNOWN_POLICIES: &str =
    "mean/max, max/max, softmax/max, softmax/softmax, ... (any two of mean, max, softmax, sum), \
        mean/mean/batch-divisor-mean, mean/softmax/raw-object-rows, mlp";

/// The known poolings of a policy name.
const POOLINGS: [&str; 4] = ["mean", "max", "softmax", "sum"];

/// The variants a policy name may end in: `network.defect` values.
pub const VARIANTS: [&str; 2] = ["batch-divisor-mean", "raw-object-rows"];

/// The overrides a known policy name stands for: `None` when the name is not of the known
/// forms, `Some(Err(reason))` when it is but names an unknown pooling or variant.
fn known_policy(name: &str) -> Option<Result<Vec<String>, String>> {
    if name == "mlp" {
        return Some(Ok(vec!["network.architecture=mlp".into()]));
    }
    let parts: Vec<&str> = name.split('/').collect();
    if !(2..=3).contains(&parts.len()) {
        return None;
    }
    for p in &parts[..2] {
        if !POOLINGS.contains(p) {
            return Some(Err(format!("unknown pooling {p:?} (known: {})", POOLINGS.join(", "))));
        }
    }
    let mut set = vec![
        "network.architecture=dme".into(),
        format!("network.agents_pooling={}", parts[0]),
        format!("network.objects_pooling={}", parts[1]),
    ];
    if let Some(v) = parts.get(2) {
        if !VARIANTS.contains(v) {
            return Some(Err(format!("unknown variant {v:?} (known: {})", VARIANTS.join(", "))));
        }
        set.push(format!("network.defect={v}"));
    }
    Some(Ok(set))
}

/// One run of an experiment: a policy with a seed.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSpec {
    /// Position in the experiment's run list (policies in file order, then seeds).
    pub index: usize,
    /// The policy's name.
    pub policy: String,
    /// The training seed.
    pub seed: u64,
    /// The run folder.
    pub dir: RunDir,
    /// The checked config.
    pub config: TrainConfig,
}

/// A shard `I/N` of an experiment's runs: those whose index is `I` modulo `N` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: usize,
    /// Shards in all.
    pub count: usize,
}

impl Shard {
    /// Every run.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `I/N`.
    pub fn parse(s: &str) -> Result<Shard, ExperimentError> {
        let bad = |reason: &str| ExperimentError::Shard {
            value: s.to_string(),
            reason: reason.to_string(),
        };
        let (i, n) = s.split_once('/').ok_or_else(|| bad("expected I/N, like 0/4"))?;
        let (index, count): (usize, usize) = (
            i.trim().parse().map_err(|_| bad("I is not a number"))?,
            n.trim().parse().map_err(|_| bad("N is not a number"))?,
        );
        if count == 0 {
            return Err(bad("N must be at least 1"));
        }
        if index >= count {
            return Err(bad("shards are 0-based: I must be less than N"));
        }
        Ok(Shard { index, count })
    }

    /// Whether run `index` belongs to this shard.
    pub fn contains(self, index: usize) -> bool {
        index % self.count == self.index
    }
}

/// A checked experiment: every run's config parses and checks.
#[derive(Clone, Debug, PartialEq)]
pub struct Experiment {
    /// The file as written.
    pub params: ExperimentParams,
    /// The folder of the run folders.
    pub out: PathBuf,
    /// Every run, policies in file order, then seeds.
    pub runs: Vec<RunSpec>,
}

impl Experiment {
    /// Reads and checks an experiment file.
    pub fn load(path: &Path) -> Result<Experiment, ExperimentError> {
        let text = std::fs::read_to_string(path).map_err(|e| ExperimentError::io(path, e))?;
        ExperimentParams::from_toml(&text).map_err(|e| e.in_file(path))?.check()
    }
}

impl ExperimentParams {
    /// Parses an experiment file (unknown keys are errors naming the key).
    pub fn from_toml(text: &str) -> Result<ExperimentParams, ExperimentError> {
        toml::from_str(text).map_err(|e| ExperimentError::File(e.to_string()))
    }

    /// Checks names, seeds and policies, and every run's config (reading the base config).
    pub fn check(self) -> Result<Experiment, ExperimentError> {
        let bad =
            |key: &str, reason: String| ExperimentError::Invalid { key: key.to_string(), reason };
        let name_ok = |s: &str| {
            !s.is_empty()
                && s.chars().all(|c| c.is_ascii_alphanumeric() || "-_./".contains(c))
                && !s.contains("..")
        };
        if !name_ok(&self.name) || self.name.contains('/') {
            return Err(bad(
                "name",
                format!("{:?}: use letters, digits, '-', '_' and '.'", self.name),
            ));
        }
        let check_seeds = |key: &str, seeds: &[u64]| {
            if seeds.is_empty() {
                return Err(bad(key, "at least one seed".into()));
            }
            match seeds.iter().enumerate().find_map(|(k, s)| seeds[..k].contains(s).then_some(s)) {
                Some(s) => Err(bad(key, format!("seed {s} appears twice"))),
                None => Ok(()),
            }
        };
        check_seeds("seeds", &self.seeds)?;
        for (k, p) in self.policies.iter().enumerate() {
            if let Some(seeds) = &p.seeds {
                check_seeds(&format!("policies[{k}].seeds"), seeds)?;
            }
        }
        if self.policies.is_empty() {
            return Err(bad("policies", "at least one [[policies]] entry".into()));
        }
        if self.iterations == Some(0) {
            return Err(bad("iterations", "must be at least 1".into()));
        }
        for (k, f) in self.figures.iter().enumerate() {
            if !name_ok(&f.name)
                || f.name.contains('/')
                || self.figures[..k].iter().any(|g| g.name == f.name)
            {
                return Err(bad(
                    &format!("figures[{k}].name"),
                    format!("{:?}: use letters, digits, '-', '_' and '.', once", f.name),
                ));
            }
            if f.policies.is_empty() {
                return Err(bad(&format!("figures[{k}].policies"), "at least one policy".into()));
            }
            if let Some(p) =
                f.policies.iter().find(|p| !self.policies.iter().any(|q| &q.name == *p))
            {
                return Err(bad(
                    &format!("figures[{k}].policies"),
                    format!("{p:?} is not one of the experiment's policies"),
                ));
            }
        }
        if self.eval.episodes == 0 {
            return Err(bad("eval.episodes", "must be at least 1".into()));
        }
        let base =
            std::fs::read_to_string(&self.base).map_err(|e| ExperimentError::io(&self.base, e))?;
        let out = self.out.clone().unwrap_or_else(|| PathBuf::from("runs").join(&self.name));
        let mut runs = Vec::new();
        for (k, p) in self.policies.iter().enumerate() {
            if !name_ok(&p.name) {
                return Err(bad(
                    &format!("policies[{k}].name"),
                    format!("{:?}: use letters, digits, '-', '_', '.' and '/'", p.name),
                ));
            }
            if self.policies[..k]
                .iter()
                .any(|q| q.name.replace('/', "-") == p.name.replace('/', "-"))
            {
                return Err(bad(
                    &format!("policies[{k}].name"),
                    format!(
                        "{:?} appears twice (its folder name is {:?})",
                        p.name,
                        p.name.replace('/', "-")
                    ),
                ));
            }
            let policy_set = match (&p.set, known_policy(&p.name)) {
                (Some(set), _) => set.clone(),
                (None, Some(Ok(set))) => set,
                (None, Some(Err(reason))) => {
                    return Err(bad(
                        &format!("policies[{k}].name"),
                        format!("{:?}: {reason}", p.name),
                    ))
                }
                (None, None) => {
                    return Err(ExperimentError::UnknownPolicy {
                        name: p.name.clone(),
                        known: KNOWN_POLICIES,
                    });
                }
            };
            for &seed in p.seeds.as_deref().unwrap_or(&self.seeds) {
                let mut overrides = self.set.clone();
                overrides.extend(policy_set.iter().cloned());
                overrides.push(format!("seed={seed}"));
                if let Some(n) = self.iterations {
                    overrides.push(format!("iterations={n}"));
                }
                let config = TrainConfig::from_toml(&base, &overrides).map_err(|e| {
                    bad(&format!("policies[{k}] ({}), seed {seed}", p.name), e.to_string())
                })?;
                let dir =
                    RunDir::new(out.join(p.name.replace('/', "-")).join(format!("seed-{seed}")));
                runs.push(RunSpec { index: runs.len(), policy: p.name.clone(), seed, dir, config });
            }
        }
        if let Some(t) = &self.transfer {
            // each policy with the config of its first run
            let configs: Vec<(&str, &TrainConfig)> = self
                .policies
                .iter()
                .filter_map(|p| {
                    runs.iter().find(|r| r.policy == p.name).map(|r| (p.name.as_str(), &r.config))
                })
                .collect();
            t.validate(&configs)?;
        }
        Ok(Experiment { params: self, out, runs })
    }
}
