//! Evaluation of a run's policy: whole episodes with the mean action (or random actions, the
//! baseline), at the trained or other agent and object counts; and acting in a world for
//! rendering.

use super::criterion::{return_standard_error, Criterion, Verdict};
use super::log::mean_std_min_max;
use super::{file_err, io_err, Architecture, TrainConfig, TrainError};
use crate::rl::policy::GaussianPolicy;
use crate::sim::env::derive_seed;
use crate::sim::scenario::Count;
use crate::sim::task::{Task, TaskMetrics};
use dme::{NetworkInput, Workspace};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What [`evaluate`] measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Mean episode return.
    pub mean_return: f64,
    /// Its standard deviation over episodes.
    pub std_return: f64,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Mean pairwise object distance at the episodes' ends (swarm tasks with objects).
    pub mean_final_pair_distance: Option<f64>,
    /// Agents and objects of the evaluated scenario (swarm).
    pub agents: Option<usize>,
    /// Objects.
    pub objects: Option<usize>,
    /// `"deterministic"` (the policy's mean) or `"random"`.
    pub policy: String,
    /// Segregation: the mean distance of an object to its type's mean position at the
    /// episodes' ends (absent for other tasks).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_final_within_group_spread: Option<f64>,
    /// Segregation: the distance between the two types' mean positions at the episodes' ends.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_final_between_group_distance: Option<f64>,
    /// Segregation: every episode's final within-group spread of type 0 and of type 1 (which
    /// type a policy sorts first).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub final_type_spreads: Vec<[f64; 2]>,
}

/// How to act in [`evaluate`].
pub enum EvalPolicy<'a> {
    /// The policy's mean action (what counts as the policy's result).
    Deterministic(&'a GaussianPolicy<f32>),
    /// Actions sampled from the policy as in training: the mean plus its standard deviation
    /// times standard normal noise, drawn from the episode's own stream in sample order.
    Stochastic(&'a GaussianPolicy<f32>),
    /// Uniform actions in `[-1, 1]` (the baseline a trained swarm policy must beat).
    Random,
    /// A policy's mean action computed in integers ([`crate::export`]): an int8 network of the
    /// mean outputs alone.
    Integer(&'a dme::quant::QuantizedNetwork),
}

/// The seed of the evaluation episodes: `train`'s final evaluation, `eval`'s and the experiment
/// files' default.
pub const EVAL_SEED: u64 = 1000;

/// A config with other agent / object counts (swarm). With several `[[objects]]` groups (the
/// two types of segregation), `objects` is split evenly between them and must divide.
pub fn with_counts(
    config: &TrainConfig,
    agents: Option<usize>,
    objects: Option<usize>,
) -> Result<TrainConfig, TrainError> {
    if agents.is_none() && objects.is_none() {
        return Ok(config.clone());
    }
    let mut c = config.params().clone();
    let s = c.env.scenario.as_mut().ok_or_else(|| {
        TrainError::Config("other agent or object counts need a swarm env".into())
    })?;
    if let Some(a) = agents {
        s.agents.count = Count::Fixed(a);
        s.agents.poses.clear();
    }
    if let Some(m) = objects {
        let groups = s.objects.len();
        if groups == 0 || !m.is_multiple_of(groups) {
            return Err(TrainError::Config(format!(
                "{m} objects: the scenario has {groups} [[objects]] groups, which must share the \
                    objects evenly"
            )));
        }
        for o in &mut s.objects {
            o.count = Count::Fixed(m / groups);
            o.poses.clear();
        }
    }
    if config.network().architecture == Architecture::Mlp {
        let (a0, o0) = config.scenario().map_or((0, 0), |s| s.max_counts());
        let (a1, o1) = s.max_counts();
        if a1 > a0 || o1 > o0 {
            return Err(TrainError::Config(format!(
                "an MLP policy takes at most {a0} agents and {o0} objects (its padded input); DME \
                    policies take any count"
            )));
        }
    }
    c.check()
}

/// Plays `episodes` whole episodes (in parallel, episode `k` seeded by `derive_seed(seed, k)`)
/// and reports their returns.
pub fn evaluate(
    config: &TrainConfig,
    policy: EvalPolicy<'_>,
    episodes: usize,
    seed: u64,
) -> Result<EvalReport, TrainError> {
    if episodes == 0 {
        return Err(TrainError::Config("episodes must be >= 1".into()));
    }
    let length = match config.scenario() {
        Some(s) => s.episode_length,
        None => crate::rl::pendulum::EPISODE_LENGTH,
    };
    let act_dim = config.act_dim();
    let results = (0..episodes)
        .into_par_iter()
        .map(|k| -> Result<(f64, Option<TaskMetrics>), TrainError> {
            let eseed = derive_seed(seed, k as u64);
            let mut env = config.make_env(eseed)?;
            let mut rng = ChaCha8Rng::seed_from_u64(eseed ^ 0x5EED);
            let (mut ret, mut metrics) = (0.0, None);
            let mut actions = Vec::new();
            let mut ws = Workspace::new();
            for _ in 0..length {
                actions.clear();
                match &policy {
                    EvalPolicy::Deterministic(p) | EvalPolicy::Stochastic(p) => {
                        let obs: NetworkInput<f32> = env.observe()?;
                        let obs = p.normalize(&obs)?;
                        let d = p.dist_from_output(p.net().forward_with(&obs, &mut ws)?);
                        if matches!(policy, EvalPolicy::Stochastic(_)) {
                            actions.extend(d.mean.iter().zip(&d.log_std).map(|(&m, &s)| {
                                (m + s.exp() * rng.sample::<f64, _>(StandardNormal)) as f32
                            }));
                        } else {
                            actions.extend(d.mean.iter().map(|&m| m as f32));
                        }
                    }
                    EvalPolicy::Random => actions.extend(
                        (0..env.n_agents() * act_dim).map(|_| rng.random_range(-1.0f32..=1.0)),
                    ),
                    EvalPolicy::Integer(q) => {
                        let obs: NetworkInput<f32> = env.observe()?;
                        actions.extend(q.forward_f32(&obs)?.iter().copied());
                    }
                }
                let fb = env.advance(&actions)?;
                ret += fb.reward;
                metrics = fb.metrics;
                if fb.truncated {
                    break;
                }
            }
            Ok((ret, metrics))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let returns: Vec<f64> = results.iter().map(|r| r.0).collect();
    let (m, sd, ..) = mean_std_min_max(&returns);
    let finals: Vec<TaskMetrics> = results.iter().filter_map(|r| r.1).collect();
    let mean_of = |f: fn(&TaskMetrics) -> f32| {
        (!finals.is_empty())
            .then(|| finals.iter().map(|m| f(m) as f64).sum::<f64>() / finals.len() as f64)
    };
    let s = config.scenario();
    let segregate = s.is_some_and(|s| s.task == Task::Segregate);
    Ok(EvalReport {
        mean_return: m.expect("episodes >= 1"),
        std_return: sd.expect("episodes >= 1"),
        returns,
        mean_final_pair_distance: mean_of(|m| m.mean_pairwise_distance),
        mean_final_within_group_spread: mean_of(|m| m.within_group_spread).filter(|_| segregate),
        mean_final_between_group_distance: mean_of(|m| m.between_group_distance)
            .filter(|_| segregate),
        final_type_spreads: match segregate {
            true => finals.iter().map(|m| m.type_spread.map(|x| x as f64)).collect(),
            false => vec![],
        },
        agents: s.map(|s| s.max_counts().0),
        objects: s.map(|s| s.max_counts().1),
        policy: match policy {
            EvalPolicy::Deterministic(_) => "deterministic".into(),
            EvalPolicy::Stochastic(_) => "stochastic".into(),
            EvalPolicy::Integer(_) => "integer".into(),
            EvalPolicy::Random => "random".into(),
        },
    })
}

/// The trained policy against the random one on the same episodes (a run's `eval.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The policy's mean action.
    pub trained: EvalReport,
    /// Uniform random actions, on the same episodes.
    pub random: EvalReport,
    /// Trained minus random mean return.
    pub return_difference: f64,
    /// Trained over random final mean pair distance (tasks with objects).
    pub distance_ratio: Option<f64>,
    /// Whether the run learned, by its task's [`Criterion`].
    pub learned: Option<bool>,
    /// Whether it assembled ([`Criterion::PairDistance`] only).
    pub assembled: Option<bool>,
    /// The task evaluated: it says which [`Criterion`] `learned` is (absent in files of
    /// swarm-bench 0.2: the pair distance).
    #[serde(default)]
    pub task: Option<Task>,
    /// Episodes of each.
    pub episodes: usize,
    /// Seed of the episodes.
    pub seed: u64,
    /// The training iteration of the policy evaluated (absent in files of swarm-bench 0.2, and
    /// for a policy file that does not say).
    #[serde(default)]
    pub iteration: Option<usize>,
}

impl Comparison {
    /// The standard error of the difference of the two mean returns.
    pub fn return_standard_error(&self) -> f64 {
        return_standard_error(&self.trained, &self.random)
    }

    /// One line for people: both returns and their difference, both distances and their ratio.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "mean return {:.3} (random policy {:.3}, difference {:+.3})",
            self.trained.mean_return, self.random.mean_return, self.return_difference
        );
        // push and segregation runs are judged by their return (segregation by its spread too)
        if Criterion::of(self.task).by_return() {
            let verdict = if self.learned == Some(true) { "learned" } else { "not learned" };
            s += &format!(
                " = {:.1} standard errors",
                self.return_difference / self.return_standard_error().max(f64::MIN_POSITIVE)
            );
            if let (Some(t), Some(r)) = (
                self.trained.mean_final_within_group_spread,
                self.random.mean_final_within_group_spread,
            ) {
                s += &format!("; final within-group spread {t:.3} (random {r:.3})");
            }
            if let (Some(t), Some(r)) = (
                self.trained.mean_final_between_group_distance,
                self.random.mean_final_between_group_distance,
            ) {
                s += &format!(", between the groups {t:.3} (random {r:.3})");
            }
            return s + &format!(": {verdict}");
        }
        if let (Some(t), Some(r), Some(q)) = (
            self.trained.mean_final_pair_distance,
            self.random.mean_final_pair_distance,
            self.distance_ratio,
        ) {
            s += &format!(
                "; final pair distance {t:.3} (random {r:.3}, ratio {q:.2}: {})",
                if self.assembled == Some(true) {
                    "assembled"
                } else if self.learned == Some(true) {
                    "learned"
                } else {
                    "not learned"
                }
            );
        }
        s
    }

    /// Writes the comparison as `DIR/eval.json` (atomically) and returns that path.
    pub fn write(&self, dir: &Path) -> Result<std::path::PathBuf, TrainError> {
        let path = dir.join(super::RunDir::EVAL);
        let json = serde_json::to_string_pretty(self).map_err(|e| file_err(&path, e))?;
        crate::store::write_atomic(&path, json.as_bytes()).map_err(|e| io_err(&path, e))?;
        Ok(path)
    }
}

/// Evaluates `policy` and the random policy on the same `episodes` episodes.
pub fn compare(
    config: &TrainConfig,
    policy: &GaussianPolicy<f32>,
    episodes: usize,
    seed: u64,
) -> Result<Comparison, TrainError> {
    let trained = evaluate(config, EvalPolicy::Deterministic(policy), episodes, seed)?;
    let random = evaluate(config, EvalPolicy::Random, episodes, seed)?;
    let task = config.scenario().map(|s| s.task);
    let Verdict { distance_ratio, learned, assembled } =
        Criterion::of(task).judge(&trained, &random);
    let c = Comparison {
        return_difference: trained.mean_return - random.mean_return,
        learned,
        assembled,
        distance_ratio,
        trained,
        random,
        episodes,
        seed,
        iteration: None,
        task,
    };
    Ok(c)
}
