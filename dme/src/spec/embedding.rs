//! The spec of one M-embedding: a named set input, its feature network phi and its pooling(s).

use super::{Activation, BetaInit, Init, Poolings};
use serde::{Deserialize, Serialize};

fn default_activation() -> Activation {
    Activation::Relu
}
pub(crate) fn default_init() -> Init {
    Init::NormalizedColumns(1.0)
}

/// One named set input: its feature network phi and its pooling(s). In TOML:
///
/// ```toml
/// [[sets]]
/// name = "objects"
/// input_dim = 6
/// phi = [64]                       # hidden widths of phi; [] pools the raw rows
/// activation = "leaky_relu(0.2)"   # default "relu"
/// init = "orthogonal(1.414)"       # default "normc(1.0)"
/// pooling = "softmax"              # or a list: ["mean", "max"]
/// beta_init = "uniform(0, 10)"     # softmax only; the default
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmbeddingSpec {
    /// The input's name; parameters are named `{name}.phi.{i}.weight` etc.
    pub name: String,
    /// Width of each element's row.
    pub input_dim: usize,
    /// Widths of phi's dense layers (every layer uses `activation`).
    #[serde(default)]
    pub phi: Vec<usize>,
    /// Activation of phi's layers.
    #[serde(default = "default_activation")]
    pub activation: Activation,
    /// Initialiser of phi's weights.
    #[serde(default = "default_init")]
    pub init: Init,
    /// The pooling, or several whose outputs are concatenated.
    pub pooling: Poolings,
    /// Initial softmax temperatures.
    #[serde(default)]
    pub beta_init: BetaInit,
}

impl EmbeddingSpec {
    /// A spec with the defaults (relu, normc(1.0), beta uniform in [0, 10)).
    pub fn new(
        name: &str,
        input_dim: usize,
        phi: Vec<usize>,
        pooling: impl Into<Poolings>,
    ) -> Self {
        EmbeddingSpec {
            name: name.to_string(),
            input_dim,
            phi,
            activation: default_activation(),
            init: default_init(),
            pooling: pooling.into(),
            beta_init: BetaInit::default(),
        }
    }
    /// Sets the activation.
    pub fn with_activation(mut self, a: Activation) -> Self {
        self.activation = a;
        self
    }
    /// Sets the initialiser.
    pub fn with_init(mut self, i: Init) -> Self {
        self.init = i;
        self
    }
    /// Sets the initial temperatures.
    pub fn with_beta_init(mut self, b: BetaInit) -> Self {
        self.beta_init = b;
        self
    }
    /// Width of phi's output (the input width when phi has no layers).
    pub fn feature_dim(&self) -> usize {
        self.phi.last().copied().unwrap_or(self.input_dim)
    }
    /// Width of the embedding: `pooling.len() * feature_dim()`.
    pub fn output_dim(&self) -> usize {
        self.pooling.len() * self.feature_dim()
    }
}
