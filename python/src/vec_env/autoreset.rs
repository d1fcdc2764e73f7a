//! Gymnasium's autoreset modes, by the names the native env takes.

use crate::error::value_error;
use pyo3::prelude::*;

/// Gymnasium's autoreset modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Autoreset {
    NextStep,
    SameStep,
    Disabled,
}

impl Autoreset {
    pub(super) fn parse(name: &str) -> PyResult<Autoreset> {
        match name.to_ascii_lowercase().as_str() {
            "next_step" => Ok(Autoreset::NextStep),
            "same_step" => Ok(Autoreset::SameStep),
            "disabled" => Ok(Autoreset::Disabled),
            _ => Err(value_error(
                "autoreset_mode",
                format!("{name:?}: expected \"next_step\", \"same_step\" or \"disabled\""),
            )),
        }
    }
    pub(super) fn name(self) -> &'static str {
        match self {
            Autoreset::NextStep => "next_step",
            Autoreset::SameStep => "same_step",
            Autoreset::Disabled => "disabled",
        }
    }
}
