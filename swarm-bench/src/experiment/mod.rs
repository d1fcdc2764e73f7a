//! Experiments: many training runs (policies x seeds) from one TOML file, run on a laptop or
//! as a SLURM job array, resumed after any interruption, and gathered into a results table and
//! learning curves.
//!
//! - [`mod@file`]: the experiment file, checked into an [`Experiment`] of [`RunSpec`]s, and shards;
//! - [`mod@runner`]: each run in its folder under a lock, with metadata; finished ones skipped,
//!   interrupted ones resumed; several at once;
//! - [`mod@report`]: `results.csv`, `summary.md` and the curves;
//! - [`mod@transfer`]: finished policies over a grid of agent and object counts (heat maps);
//! - [`mod@scale`]: the paper's findings at smoke, quick and paper scale;
//! - [`mod@slurm`]: the job-array script.
//!
//! ```no_run
//! use swarm_bench::experiment::{report, run_experiment, Experiment, ExperimentOptions, Shard};
//! let experiment = Experiment::load("experiments/assembly-quick.toml".as_ref())?;
//! run_experiment(&experiment, ExperimentOptions { shard: Shard::ALL, jobs: 1, stop: None, verbose: false })?;
//! let (_files, summary) = report(&experiment)?;
//! println!("{summary}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod file;
pub mod report;
pub mod runner;
pub mod scale;
pub mod slurm;
pub mod transfer;

pub use file::{Experiment, ExperimentParams, PolicyParams, RunSpec, Shard};
pub use report::{report, ResultRow};
pub use runner::{inspect, run_experiment, status, ExperimentOptions, ExperimentSummary, Metadata, RunState};
pub use scale::Scale;
pub use slurm::{slurm_script, SlurmOptions};
pub use transfer::params::TransferParams;
pub use transfer::{transfer, transfer_report, TransferRow};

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
    #[error("experiment file: unknown policy {name:?}: give it `set = [...]` overrides, or use one of {known}")]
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
