//! Activations as specs write them: `"identity"`, `"relu"`, `"tanh"`, `"leaky_relu"`,
//! `"leaky_relu(0.01)"`, `"elu"`, `"elu(0.5)"`. Their arithmetic (forward and derivative) is in
//! [`crate::layer`].

use super::call::parse_call;
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// An elementwise nonlinearity. Written in specs as `"identity"`, `"relu"`, `"tanh"`,
/// `"leaky_relu"` (slope 0.2, TensorFlow's default that the original code used),
/// `"leaky_relu(0.01)"`, `"elu"` (alpha 1) or `"elu(0.5)"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Activation {
    /// `x`.
    Identity,
    /// `max(x, 0)`.
    Relu,
    /// `x` for `x > 0`, else `slope * x`; slope in `[0, 1]`.
    LeakyRelu(f64),
    /// `tanh(x)`.
    Tanh,
    /// `x` for `x > 0`, else `alpha * (exp(x) - 1)`; alpha > 0.
    Elu(f64),
}

impl Activation {
    /// Leaky relu with TensorFlow's default slope 0.2, as used by the paper's code.
    pub const LEAKY_RELU: Activation = Activation::LeakyRelu(0.2);

    /// The number the activation is written with (leaky relu's slope, elu's alpha).
    pub fn parameter(self) -> Option<f64> {
        match self {
            Activation::LeakyRelu(v) | Activation::Elu(v) => Some(v),
            _ => None,
        }
    }

    pub(crate) fn validate(self) -> std::result::Result<Self, String> {
        match self {
            Activation::LeakyRelu(s) if !(0.0..=1.0).contains(&s) => {
                Err(format!("leaky_relu slope must be in [0, 1], got {s}"))
            }
            Activation::Elu(a) if !(a > 0.0 && a.is_finite()) => {
                Err(format!("elu alpha must be > 0, got {a}"))
            }
            a => Ok(a),
        }
    }
}

impl fmt::Display for Activation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Activation::Identity => write!(f, "identity"),
            Activation::Relu => write!(f, "relu"),
            Activation::LeakyRelu(s) => write!(f, "leaky_relu({})", super::shortest(*s)),
            Activation::Tanh => write!(f, "tanh"),
            Activation::Elu(a) => write!(f, "elu({})", super::shortest(*a)),
        }
    }
}

impl FromStr for Activation {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let call = parse_call("activation", s)?;
        let a = match (call.name.as_str(), call.args.as_slice()) {
            ("identity" | "linear", []) => Activation::Identity,
            ("relu", []) => Activation::Relu,
            ("tanh", []) => Activation::Tanh,
            ("leaky_relu", []) => Activation::LEAKY_RELU,
            ("leaky_relu", &[slope]) => Activation::LeakyRelu(slope),
            ("elu", []) => Activation::Elu(1.0),
            ("elu", &[alpha]) => Activation::Elu(alpha),
            _ => {
                return Err(Error::Parse {
                    what: "activation",
                    text: s.into(),
                    reason: "expected identity, relu, tanh, leaky_relu, leaky_relu(SLOPE), elu or \
                        elu(ALPHA)"
                        .into(),
                })
            }
        };
        a.validate().map_err(|reason| Error::Parse { what: "activation", text: s.into(), reason })
    }
}

impl TryFrom<String> for Activation {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}
impl From<Activation> for String {
    fn from(a: Activation) -> String {
        a.to_string()
    }
}
