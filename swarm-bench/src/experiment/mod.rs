//! Experiments: many training runs (policies x seeds) from one TOML file, run on a laptop or
//! as a SLURM job array, resumed after any interruption, and gathered into a results table and
//! learning curves.
//!
//! - `file.rs`: the experiment file, checked into an [`Experiment`] of [`RunSpec`]s, and shards;
//! - `runner.rs`: each run in its folder under a lock, with metadata; finished ones skipped,
//!   interrupted ones resumed; several at once ([`run_experiment`], [`status`]);
//! - `report/`: `results.csv`, `summary.md` and the curves ([`write_report`]);
//! - `transfer/`: finished policies over a grid of agent and object counts, as heat maps
//!   ([`run_transfer`]);
//! - `scale.rs`: the paper's findings at smoke, quick and paper scale ([`Scale`]);
//! - `slurm.rs`: the job-array script ([`slurm_script`]).
//!
//! ```no_run
//! use swarm_bench::experiment::{
//!     run_experiment, write_report, Experiment, ExperimentOptions, Shard,
//! };
//! let experiment = Experiment::load("experiments/assembly.toml".as_ref())?;
//! run_experiment(
//!     &experiment,
//!     ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false },
//! )?;
//! let (_files, summary) = write_report(&experiment)?;
//! println!("{summary}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// Each item is defined in one of these modules and public here, its one path.
mod file;
mod report;
mod runner;
mod scale;
mod slurm;
mod transfer;

pub use file::{
    EvalParams, Experiment, ExperimentParams, FigureParams, PolicyParams, RunSpec, Shard,
    KNOWN_POLICIES, VARIANTS,
};
#[cfg(feature = "viz")]
pub use report::{band, curves_beside};
pub use report::{
    gather, mean_return_curve, summary_markdown, write_report, LogRow, ResultRow, RunCurve,
    RunStatus, MLP_POLICY,
};
pub use runner::{
    inspect, run_experiment, status, ExperimentOptions, ExperimentSummary, Metadata, RunState,
    Session,
};
pub use scale::{Scale, SMOKE_SET};
pub use slurm::{slurm_script, SlurmOptions, RELEASE_BINARY};
pub use transfer::params::{cell_config, AgainstParams, TransferParams, MAX_CELLS};
pub use transfer::{read_transfer_csv, run_transfer, write_transfer_report, TransferRow};

use crate::train::TrainError;
use std::path::Path;
use thiserror::Error;

/// Errors of an experiment.
#[derive(Debug, Error)]
pub enum ExperimentError {
    /// The file does not parse (unknown keys are named by the message).
    #[error("experiment file: {0}")]
    File(String),
    /// A value that cannot run.
    #[error("experiment file: {key}: {reason}")]
    Invalid {
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
    /// A policy name that is neither known nor given overrides.
    #[error(
        "experiment file: unknown policy {name:?}: give it `set = [...]` overrides, or use one \
        of {known}"
    )]
    UnknownPolicy {
        /// The name.
        name: String,
        /// The known ones.
        known: &'static str,
    },
    /// A bad shard (`I/N`).
    #[error("shard {value}: {reason}")]
    Shard {
        /// As given.
        value: String,
        /// Why.
        reason: String,
    },
    /// A run folder that is not this experiment's run; it is left untouched.
    #[error("{path}: refused, {reason}")]
    ForeignRun {
        /// The folder.
        path: String,
        /// Whose it is.
        reason: String,
    },
    /// Another process holds the run's lock.
    #[error("{path}: another process is running this run (its run.lock is held)")]
    Locked {
        /// The folder.
        path: String,
    },
    /// A thread pool could not be built.
    #[error("thread pool: {0}")]
    Threads(String),
    /// From a run.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// Reading or writing an experiment file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A file whose content is wrong (damaged, or of another format) or could not be made (a
    /// table or a figure that failed to encode).
    #[error("{path}: {message}")]
    Content {
        /// The file.
        path: String,
        /// What is wrong with it.
        message: String,
    },
}

impl ExperimentError {
    fn io(path: &Path, source: std::io::Error) -> ExperimentError {
        ExperimentError::Io { path: path.display().to_string(), source }
    }

    fn content(path: &Path, message: impl std::fmt::Display) -> ExperimentError {
        ExperimentError::Content { path: path.display().to_string(), message: message.to_string() }
    }

    fn in_file(self, path: &Path) -> ExperimentError {
        match self {
            ExperimentError::File(m) => ExperimentError::File(format!("{}: {m}", path.display())),
            other => other,
        }
    }
}
