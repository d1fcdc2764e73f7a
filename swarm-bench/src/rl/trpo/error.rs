//! The errors of a TRPO update.

use super::config::TrpoParamsError;
use crate::rl::policy::PolicyError;
use thiserror::Error;

/// Errors of the algorithm.
#[derive(Debug, Error)]
pub enum TrpoError {
    /// From the policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// From a network or the optimiser.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// A hyperparameter out of range.
    #[error(transparent)]
    Params(#[from] TrpoParamsError),
    /// Inconsistent batch arrays.
    #[error("batch: {0}")]
    Batch(String),
}
