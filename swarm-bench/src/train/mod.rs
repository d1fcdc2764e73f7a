//! The training run: a TOML config ([`TrainConfig`], every key documented with its default),
//! the policy and value networks it describes, the loop `sample → GAE → TRPO step → value fit`,
//! a CSV log per iteration, checkpoints that resume bit for bit (weights as safetensors, the
//! trainer's and every env's state, episodes in progress included), and deterministic
//! evaluation.
//!
//! ```no_run
//! use swarm_bench::train::{TrainConfig, Trainer};
//! let config = TrainConfig::from_toml(&std::fs::read_to_string("configs/pendulum.toml")?, &[])?;
//! let mut trainer = Trainer::new(config)?;
//! let log = trainer.iterate()?;
//! println!("mean return {:?}", log.return_mean);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod actor;
mod betas;
mod checkpoint;
mod config;
mod criterion;
pub mod defect;
mod eval;
mod log;
mod models;
mod run;
mod run_dir;
mod trainer;

pub use actor::{Perception, SwarmActor};
pub use betas::{beta_changes, read_betas, BetaRow};
pub use config::{
    Architecture, Critic, EnvConfig, EnvKind, NetworkConfig, TrainConfig, TrainConfigError,
    TrainParams, MAX_ENVS, MAX_SAMPLES,
};
pub use criterion::{
    return_standard_error, take_off, Criterion, Verdict, ASSEMBLED_DISTANCE, LEARNED_RATIO,
    LEARNED_STANDARD_ERRORS,
};
pub use eval::{compare, evaluate, with_counts, Comparison, EvalPolicy, EvalReport, EVAL_SEED};
pub use log::{IterationLog, RunLog};
pub use run::{RunOptions, RunSummary};
pub use run_dir::{final_iteration, LoadedRun, RunDir, RunLock, RunPolicies, FINAL_ITERATION_KEY};
pub use trainer::Trainer;

use crate::rl::env::SampleError;
use crate::rl::gae::GaeError;
use crate::rl::policy::PolicyError;
use crate::rl::trpo::TrpoError;
use crate::rl::value::ValueFitError;
use crate::sim::error::ScenarioError;
use std::path::Path;
use thiserror::Error;

/// Errors of a training run.
#[derive(Debug, Error)]
pub enum TrainError {
    /// A config that does not parse: unknown key, bad value, a bad `--set`.
    #[error("config: {0}")]
    Config(String),
    /// A config value or combination that cannot run.
    #[error("config: {0}")]
    Params(#[from] TrainConfigError),
    /// From the scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// From the policy update.
    #[error(transparent)]
    Trpo(#[from] TrpoError),
    /// From the advantage estimation.
    #[error(transparent)]
    Gae(#[from] GaeError),
    /// From the value fit.
    #[error(transparent)]
    ValueFit(#[from] ValueFitError),
    /// From the policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// From sampling.
    #[error(transparent)]
    Sample(#[from] SampleError),
    /// From a network.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// Reading or writing a run file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A run file that was read but holds something else than it should (damaged, of another
    /// format, or not matching the run).
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// A thread of the run panicked (a bug: please report it).
    #[error("{0} panicked")]
    Panicked(&'static str),
    /// Another process is training in this run folder.
    #[error("{path} is in use by another process (it holds run.lock)")]
    Locked {
        /// The run folder.
        path: String,
    },
    /// Too many updates in a row produced non-finite values.
    #[error(
        "{count} iterations in a row had non-finite values ({last}); stopped. The last good \
        checkpoint is intact"
    )]
    Diverged {
        /// Consecutive faulty iterations.
        count: usize,
        /// The last fault.
        last: String,
    },
}

fn io_err(path: &Path, source: std::io::Error) -> TrainError {
    TrainError::Io { path: path.display().to_string(), source }
}

fn file_err(path: &Path, message: impl std::fmt::Display) -> TrainError {
    TrainError::File { path: path.display().to_string(), message: message.to_string() }
}
