//! The error of a scenario that cannot be run: its own module, since the scenario and the
//! sensing settings inside it both check their values.

use thiserror::Error;

/// A bad scenario file.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// TOML that does not parse or has unknown keys; the message names the field.
    #[error("scenario file: {0}")]
    Parse(String),
    /// A value out of range.
    #[error("scenario field {field} = {value}: {allowed}")]
    Invalid {
        /// The field.
        field: String,
        /// The value given.
        value: String,
        /// What is allowed.
        allowed: &'static str,
    },
}
