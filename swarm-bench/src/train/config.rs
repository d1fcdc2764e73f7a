//! The TOML config of a run ([`TrainConfig`]): every key with its default, `--set key=value`
//! overrides, and the checks of every range and combination.

use super::defect::{Defect, DefectScales};
use super::TrainError;
use crate::rl::env::{PendulumTrainEnv, SwarmObservation, SwarmTrainEnv, TrainEnv};
use crate::rl::pendulum::Pendulum;
use crate::rl::policy::LogStd;
use crate::rl::trpo::{TrpoConfig, TrpoError, TrpoParams};
use crate::sim::scenario::Scenario;
use dme::{Activation, BetaInit, Pooling, Poolings, SetNetworkSpec};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Which environment to train on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EnvKind {
    /// Kilobot swarms (needs `[env.scenario]`).
    Swarm,
    /// gymnasium's Pendulum-v1 (one agent; MLP policies only).
    Pendulum,
}

/// `[env]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvConfig {
    /// `"swarm"` or `"pendulum"`.
    pub kind: EnvKind,
    /// The swarm scenario (the scenario file's keys), swarm only.
    #[serde(default)]
    pub scenario: Option<Scenario>,
}

/// The network family of policy and value function.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Architecture {
    /// M-embeddings of the agent and object sets plus proprioception (any counts).
    Dme,
    /// The flat padded observation through an MLP (the baseline).
    Mlp,
}

/// What the value function sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Critic {
    /// The agent's own observation, through the policy's architecture (the original code).
    Local,
    /// The global state: all agents and all objects as two sets in the world frame through
    /// their own M-embeddings, one value per env step (the paper's text). Every agent gets the
    /// global reward, so a value of the whole state can explain it.
    Central,
}

/// `[network]`: policy and value networks (the same architecture, separate weights).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkConfig {
    /// `"dme"` or `"mlp"`. Default `"dme"`.
    pub architecture: Architecture,
    /// Pooling of the other-agents set (dme): `"mean"`, `"max"`, `"softmax"`, … or a list.
    /// Default `"mean"`.
    pub agents_pooling: Poolings,
    /// Pooling of the objects set (dme). Default `"max"`.
    pub objects_pooling: Poolings,
    /// Widths of each set's feature network phi (dme). Default `[64]`.
    pub phi: Vec<usize>,
    /// Widths of the proprioception layers (dme). Default `[64]`.
    pub proprio: Vec<usize>,
    /// Widths after the concatenation (dme; `[64, 64]` for segregation). Default `[64]`.
    pub head: Vec<usize>,
    /// Hidden widths of the MLP. Default `[100, 50, 25]`.
    pub mlp_hidden: Vec<usize>,
    /// Activation of the MLP. Default `"tanh"`.
    pub mlp_activation: Activation,
    /// `"state"` (log-std from the network, the original) or `"free"` (a parameter vector).
    /// Default `"state"`.
    pub log_std: LogStd,
    /// Initial free log-std. Default 0.0.
    pub init_log_std: f64,
    /// Initial softmax temperatures. Default `"uniform(0, 10)"`.
    pub beta_init: BetaInit,
    /// The value function's input: `"local"` (the agent's observation, the original code) or
    /// `"central"` (the global state). Default `"local"`.
    pub critic: Critic,
    /// A defect of the original code to reproduce: `"batch-divisor-mean"` or
    /// `"raw-object-rows"` (see [`super::defect`]); the correct networks by default. Default
    /// `"none"`.
    #[serde(skip_serializing_if = "Defect::is_none")]
    pub defect: Defect,
    /// Normalise the policy's observations by running statistics
    /// ([`crate::rl::normalize`]), saved with the policy; off in the paper's configs. Default
    /// `false`.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub obs_norm: bool,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        NetworkConfig {
            architecture: Architecture::Dme,
            agents_pooling: Pooling::Mean.into(),
            objects_pooling: Pooling::Max.into(),
            phi: vec![64],
            proprio: vec![64],
            head: vec![64],
            mlp_hidden: vec![100, 50, 25],
            mlp_activation: Activation::Tanh,
            log_std: LogStd::State,
            init_log_std: 0.0,
            beta_init: BetaInit::default(),
            critic: Critic::Local,
            defect: Defect::None,
            obs_norm: false,
        }
    }
}

fn d_seed() -> u64 {
    1
}
fn d_iterations() -> usize {
    100
}
fn d_envs() -> usize {
    8
}
fn d_steps() -> usize {
    512
}
fn d_record() -> usize {
    8
}
fn d_ckpt() -> usize {
    10
}
fn d_failures() -> usize {
    3
}

/// A whole training run as written in TOML (unknown keys are rejected), not yet checked.
/// [`TrainParams::check`] turns it into the [`TrainConfig`] that [`Trainer`](super::Trainer)
/// takes; [`TrainConfig::from_toml`] parses and checks in one go.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainParams {
    /// Seed of everything: networks, env seeds, action noise, minibatches. Default 1.
    #[serde(default = "d_seed")]
    pub seed: u64,
    /// TRPO iterations. Default 100.
    #[serde(default = "d_iterations")]
    pub iterations: usize,
    /// Parallel envs. Default 8.
    #[serde(default = "d_envs")]
    pub envs: usize,
    /// Env steps per env per iteration (8 x 512 = the original's 4096 per worker). Default 512.
    #[serde(default = "d_steps")]
    pub steps_per_env: usize,
    /// Agents recorded for training per env and episode (all act). Default 8.
    #[serde(default = "d_record")]
    pub record_agents: usize,
    /// Write a checkpoint every this many iterations (and at the end). Default 10.
    #[serde(default = "d_ckpt")]
    pub checkpoint_every: usize,
    /// Stop after this many iterations in a row with non-finite values. Default 3.
    #[serde(default = "d_failures")]
    pub max_failures: usize,
    /// After these iterations (and before the first) every softmax temperature goes into the
    /// run's `betas.csv` (the paper's Fig. 11: 50, 150 and 250). Default `[]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub beta_snapshots: Vec<usize>,
    /// The environment.
    pub env: EnvConfig,
    /// Policy and value networks.
    #[serde(default)]
    pub network: NetworkConfig,
    /// TRPO, GAE and value-fit hyperparameters.
    #[serde(default)]
    pub trpo: TrpoParams,
}

/// Sets `key=value` (dotted key, TOML value; a bare word is a string) in a TOML table.
fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), TrainError> {
    let (key, raw) = assignment.split_once('=').ok_or_else(|| {
        TrainError::Config(format!("override {assignment:?}: expected key=value"))
    })?;
    let value = match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("parsed"),
        Err(_) => toml::Value::String(raw.trim().to_string()),
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut t = table;
    for p in &parts[..parts.len() - 1] {
        t = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| TrainError::Config(format!("override {key}: {p} is not a table")))?;
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// A value or combination of [`TrainParams`] that cannot run: one variant per check (the
/// scenario, the `[trpo]` table and the network specs have their own errors).
#[derive(Clone, Debug, PartialEq, Error)]
pub enum TrainConfigError {
    /// `iterations` must be at least 1.
    #[error("iterations = 0: must be >= 1")]
    Iterations,
    /// `envs` must be at least 1.
    #[error("envs = 0: must be >= 1")]
    Envs,
    /// `steps_per_env` must be at least 1.
    #[error("steps_per_env = 0: must be >= 1")]
    StepsPerEnv,
    /// `record_agents` must be at least 1.
    #[error("record_agents = 0: must be >= 1")]
    RecordAgents,
    /// `checkpoint_every` must be at least 1.
    #[error("checkpoint_every = 0: must be >= 1")]
    CheckpointEvery,
    /// `max_failures` must be at least 1.
    #[error("max_failures = 0: must be >= 1")]
    MaxFailures,
    /// `network.init_log_std` must be finite and at most [`crate::rl::policy::MAX_LOG_STD`] in
    /// magnitude.
    #[error("network.init_log_std = {:?}: must be within ±80 (a std of e^80 already overflows f32 \
        actions once sampled)", *.0)]
    InitLogStd(f64),
    /// A number of the network config that is finite in the file but not in f32, the networks'
    /// float type (`network.mlp_activation = "elu(1e308)"`).
    #[error("{key} = \"{text}\": {value:e} is beyond the range of f32, the networks' float type")]
    BeyondF32 {
        /// The key.
        key: &'static str,
        /// Its value as written.
        text: String,
        /// The number that does not fit.
        value: f64,
    },
    /// A swarm env needs its scenario.
    #[error("env.kind = \"swarm\" needs an [env.scenario] table")]
    SwarmWithoutScenario,
    /// Pendulum has no scenario.
    #[error("env.kind = \"pendulum\" takes no [env.scenario]")]
    PendulumWithScenario,
    /// Pendulum's observation has no sets for a DME network.
    #[error("env.kind = \"pendulum\" has no sets: use network.architecture = \"mlp\"")]
    PendulumWithSets,
    /// `envs` beyond [`MAX_ENVS`].
    #[error("envs = {0}: at most 4096")]
    TooManyEnvs(usize),
    /// A `network.defect` this config cannot reproduce (the reason names the keys).
    #[error("{0}")]
    Defect(String),
    /// A `beta_snapshots` iteration outside `1..=iterations`.
    #[error(
        "beta_snapshots: iteration {iteration} is outside 1..={iterations} (the run's iterations)"
    )]
    BetaSnapshot {
        /// The iteration given.
        iteration: usize,
        /// The run's iterations.
        iterations: usize,
    },
    /// A batch (`envs x steps_per_env x record_agents` samples) beyond [`MAX_SAMPLES`].
    #[error(
        "envs x steps_per_env x record_agents = {0} samples per iteration: at most 16,777,216"
    )]
    BatchTooLarge(u128),
}

/// Most envs of a run.
pub const MAX_ENVS: usize = 4096;
/// Most recorded samples per iteration (`envs x steps_per_env x record_agents`; the
/// paper-scale config has 655,360).
pub const MAX_SAMPLES: usize = 1 << 24;

/// A checked run config: every range and combination of its [`TrainParams`] holds, and what
/// follows from them is computed once here: the checked `[trpo]` table the algorithm takes, the
/// policy and value networks' specs, the observation layout and the scales of the original's
/// defect. Made only by [`TrainParams::check`] and [`TrainConfig::from_toml`], and read-only
/// after that: to change a value, change the [`TrainParams`] and check them again, so the run
/// trains with what its `config.toml` says.
///
/// ```compile_fail
/// let mut config = swarm_bench::train::TrainConfig::from_toml(
///     &std::fs::read_to_string("configs/assembly-quick.toml").unwrap(),
///     &[],
/// )
/// .unwrap();
/// config.trpo().max_kl = 0.5; // the trust region is fixed once checked
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    params: TrainParams,
    trpo: TrpoConfig,
    policy_spec: SetNetworkSpec,
    value_spec: SetNetworkSpec,
    observation: SwarmObservation,
    defect_scales: DefectScales,
}

impl TrainConfig {
    /// Parses a config with `key=value` overrides applied (as `--set` does) and checks it.
    pub fn from_toml(text: &str, overrides: &[String]) -> Result<Self, TrainError> {
        TrainParams::from_toml(text, overrides)?.check()
    }

    /// The parameters, unchecked again (to change some and check anew).
    pub fn params(&self) -> &TrainParams {
        &self.params
    }

    /// The config as TOML (what a run folder keeps).
    pub fn to_toml(&self) -> String {
        self.params.to_toml()
    }

    /// Seed of everything.
    pub fn seed(&self) -> u64 {
        self.params.seed
    }
    /// TRPO iterations.
    pub fn iterations(&self) -> usize {
        self.params.iterations
    }
    /// Parallel envs.
    pub fn envs(&self) -> usize {
        self.params.envs
    }
    /// Env steps per env per iteration.
    pub fn steps_per_env(&self) -> usize {
        self.params.steps_per_env
    }
    /// Agents recorded per env and episode.
    pub fn record_agents(&self) -> usize {
        self.params.record_agents
    }
    /// Iterations between checkpoints.
    pub fn checkpoint_every(&self) -> usize {
        self.params.checkpoint_every
    }
    /// Faulty iterations in a row before the run stops.
    pub fn max_failures(&self) -> usize {
        self.params.max_failures
    }
    /// Iterations after which the softmax temperatures are kept.
    pub fn beta_snapshots(&self) -> &[usize] {
        &self.params.beta_snapshots
    }
    /// `[env]`.
    pub fn env(&self) -> &EnvConfig {
        &self.params.env
    }
    /// The swarm scenario (`None` for Pendulum).
    pub fn scenario(&self) -> Option<&Scenario> {
        self.params.env.scenario.as_ref()
    }
    /// `[network]`.
    pub fn network(&self) -> &NetworkConfig {
        &self.params.network
    }
    /// The checked `[trpo]` table.
    pub fn trpo(&self) -> &TrpoConfig {
        &self.trpo
    }
    /// The policy network's spec: output `[mean | log_std]` or `mean`, head scaled 0.01.
    pub fn policy_spec(&self) -> &SetNetworkSpec {
        &self.policy_spec
    }
    /// The value network's spec: the policy's architecture with one output, last layer scaled
    /// 0.1; with `critic = "central"` on a swarm, M-embeddings of the global state's two sets.
    pub fn value_spec(&self) -> &SetNetworkSpec {
        &self.value_spec
    }
    /// How a swarm agent's observation is laid out for these networks.
    pub fn observation(&self) -> SwarmObservation {
        self.observation
    }
    /// How the networks scale the object mean in each call ([`super::defect`]).
    pub fn defect_scales(&self) -> DefectScales {
        self.defect_scales
    }
    /// Width of one agent's action.
    pub fn act_dim(&self) -> usize {
        super::models::act_dim(&self.params)
    }

    /// The env of index `i` (seeded by `derive_seed(seed, i)`).
    pub fn make_env(&self, seed: u64) -> Result<Box<dyn TrainEnv>, TrainError> {
        Ok(match (self.params.env.kind, &self.params.env.scenario) {
            (EnvKind::Swarm, Some(s)) => Box::new(SwarmTrainEnv::new(s, seed, self.observation)?),
            _ => Box::new(PendulumTrainEnv(Pendulum::new(seed))),
        })
    }
}

/// How a swarm agent's observation is laid out for the networks `params` describe.
pub(super) fn observation(params: &TrainParams) -> SwarmObservation {
    match params.network.architecture {
        Architecture::Dme if params.network.defect == Defect::RawObjectRows => {
            SwarmObservation::RawObjectRows
        }
        Architecture::Dme => SwarmObservation::Sets,
        Architecture::Mlp => SwarmObservation::FlatPadded,
    }
}

impl TrainParams {
    /// Parses a config with `key=value` overrides applied (as `--set` does), unchecked.
    pub fn from_toml(text: &str, overrides: &[String]) -> Result<Self, TrainError> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| TrainError::Config(e.to_string()))?;
        for o in overrides {
            apply_override(&mut table, o)?;
        }
        table.try_into().map_err(|e: toml::de::Error| TrainError::Config(e.to_string()))
    }

    /// The config as TOML (what a run folder keeps).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs serialise")
    }

    /// Checks every range and combination into a [`TrainConfig`].
    pub fn check(self) -> Result<TrainConfig, TrainError> {
        use TrainConfigError as E;
        let counts = [
            (self.iterations, E::Iterations),
            (self.envs, E::Envs),
            (self.steps_per_env, E::StepsPerEnv),
            (self.record_agents, E::RecordAgents),
            (self.checkpoint_every, E::CheckpointEvery),
            (self.max_failures, E::MaxFailures),
        ];
        if let Some((_, e)) = counts.into_iter().find(|(v, _)| *v == 0) {
            return Err(e.into());
        }
        if let Some(&iteration) =
            self.beta_snapshots.iter().find(|&&k| k == 0 || k > self.iterations)
        {
            return Err(E::BetaSnapshot { iteration, iterations: self.iterations }.into());
        }
        if self.envs > MAX_ENVS {
            return Err(E::TooManyEnvs(self.envs).into());
        }
        let samples = self.envs as u128 * self.steps_per_env as u128 * self.record_agents as u128;
        if samples > MAX_SAMPLES as u128 {
            return Err(E::BatchTooLarge(samples).into());
        }
        let trpo = self.trpo.clone().check().map_err(TrpoError::from)?;
        let n = &self.network;
        if crate::rl::policy::check_log_std(String::new, n.init_log_std).is_err() {
            return Err(E::InitLogStd(n.init_log_std).into());
        }
        let numbers = [
            (
                "network.mlp_activation",
                n.mlp_activation.to_string(),
                n.mlp_activation.parameter().into_iter().collect::<Vec<_>>(),
            ),
            ("network.beta_init", n.beta_init.to_string(), n.beta_init.parameters()),
        ];
        for (key, text, values) in numbers {
            if let Some(value) = values.into_iter().find(|&v| !(v as f32).is_finite()) {
                return Err(E::BeyondF32 { key, text, value }.into());
            }
        }
        match (self.env.kind, &self.env.scenario) {
            (EnvKind::Swarm, None) => return Err(E::SwarmWithoutScenario.into()),
            (EnvKind::Swarm, Some(s)) => s.validate()?,
            (EnvKind::Pendulum, Some(_)) => return Err(E::PendulumWithScenario.into()),
            (EnvKind::Pendulum, None) if n.architecture != Architecture::Mlp => {
                return Err(E::PendulumWithSets.into())
            }
            (EnvKind::Pendulum, None) => {}
        }
        super::defect::check(&self).map_err(E::Defect)?;
        // the specs check widths and poolings
        let policy_spec = super::models::policy_spec(&self)?;
        policy_spec.validate_for::<f32>()?;
        let value_spec = super::models::value_spec(&self)?;
        let (observation, defect_scales) = (observation(&self), DefectScales::of(&self));
        Ok(TrainConfig { params: self, trpo, policy_spec, value_spec, observation, defect_scales })
    }
}
