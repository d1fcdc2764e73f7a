//! The spec of a whole [`SetNetwork`](crate::SetNetwork) (Fig. 4 of the paper): its set inputs,
//! an optional flat input with its MLP, and an optional head MLP; with the validation that
//! names every problem.

use super::embedding::default_init;
use super::{Activation, EmbeddingSpec, Init};
use crate::error::{Error, Result};
use crate::limits;
use serde::{Deserialize, Serialize};

fn default_hidden_activation() -> Activation {
    Activation::Relu
}
fn default_output_activation() -> Activation {
    Activation::Identity
}

/// The optional flat (non-set) input and its MLP.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlatSpec {
    /// Width of the flat input.
    pub input_dim: usize,
    /// Widths of its MLP; `[]` passes the input straight into the concatenation.
    #[serde(default)]
    pub widths: Vec<usize>,
    /// Activation of every layer.
    #[serde(default = "default_hidden_activation")]
    pub activation: Activation,
    /// Weight initialiser.
    #[serde(default = "default_init")]
    pub init: Init,
}

/// The head MLP on the concatenation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadSpec {
    /// Hidden widths.
    #[serde(default)]
    pub widths: Vec<usize>,
    /// Activation of the hidden layers.
    #[serde(default = "default_hidden_activation")]
    pub activation: Activation,
    /// Initialiser of the hidden layers.
    #[serde(default = "default_init")]
    pub init: Init,
    /// Width of the output.
    pub output_dim: usize,
    /// Activation of the output layer.
    #[serde(default = "default_output_activation")]
    pub output_activation: Activation,
    /// Initialiser of the output layer (the paper's policy head: `normc(0.01)`).
    #[serde(default = "default_init")]
    pub output_init: Init,
}

impl FlatSpec {
    /// A flat input of width `input_dim` through `widths` (relu, normc(1.0)).
    pub fn new(input_dim: usize, widths: Vec<usize>) -> Self {
        FlatSpec {
            input_dim,
            widths,
            activation: default_hidden_activation(),
            init: default_init(),
        }
    }
}

impl HeadSpec {
    /// A head with hidden `widths` (relu, normc(1.0)) and a linear output of `output_dim`.
    pub fn new(widths: Vec<usize>, output_dim: usize) -> Self {
        HeadSpec {
            widths,
            activation: default_hidden_activation(),
            init: default_init(),
            output_dim,
            output_activation: default_output_activation(),
            output_init: default_init(),
        }
    }
}

/// A whole network, as written in TOML or JSON: its set inputs, each with its M-embedding, an
/// optional flat input and the head ([`SetNetwork`](crate::SetNetwork) builds it). Unknown keys
/// are rejected; the parts (activations, initialisers, poolings, softmax temperatures) are read
/// from `name(arg)` strings, and [`SetNetworkSpec::validate`] checks the whole.
///
/// ```
/// use dme::{Activation, Init, Pooling, SetNetworkSpec};
/// let spec: SetNetworkSpec = toml::from_str(
///     r#"
///     [[sets]]
///     name = "objects"
///     input_dim = 4
///     phi = [32]
///     activation = "leaky_relu(0.2)"
///     pooling = ["mean", "softmax"]
///     [head]
///     widths = [16]
///     output_dim = 2
///     output_init = "normc(0.01)"
/// "#,
/// )
/// .unwrap();
/// spec.validate()?;
/// assert_eq!(spec.sets[0].activation, Activation::LEAKY_RELU);
/// assert_eq!(spec.sets[0].pooling, vec![Pooling::Mean, Pooling::Softmax]);
/// assert_eq!(spec.head.as_ref().unwrap().output_init, Init::NormalizedColumns(0.01));
/// assert_eq!(spec.concat_dim(), 64);
/// # Ok::<(), dme::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetNetworkSpec {
    /// The set inputs, each with its M-embedding (may be empty: then the network is an MLP).
    #[serde(default)]
    pub sets: Vec<EmbeddingSpec>,
    /// The flat input.
    #[serde(default)]
    pub flat: Option<FlatSpec>,
    /// The head; without one the output is the concatenation itself.
    #[serde(default)]
    pub head: Option<HeadSpec>,
}

impl SetNetworkSpec {
    /// A plain MLP on a flat input (no set inputs): what the MLP baseline and Pendulum use.
    pub fn mlp(
        input_dim: usize,
        hidden: Vec<usize>,
        activation: Activation,
        output_dim: usize,
    ) -> Self {
        SetNetworkSpec {
            sets: vec![],
            flat: Some(FlatSpec { input_dim, widths: vec![], activation, init: default_init() }),
            head: Some(HeadSpec {
                widths: hidden,
                activation,
                init: default_init(),
                output_dim,
                output_activation: Activation::Identity,
                output_init: default_init(),
            }),
        }
    }

    /// Parses a JSON spec (the form stored in safetensors metadata). For TOML use
    /// `toml::from_str`, as the examples do: the spec is plain serde.
    pub fn from_json(text: &str) -> Result<Self> {
        parse_json_spec(text)
    }

    /// Checks the spec; every problem is named.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Spec(m));
        if self.sets.is_empty() && self.flat.is_none() {
            return bad(
                "the network has no input: give at least one [[sets]] entry or a [flat] input"
                    .into(),
            );
        }
        for (i, s) in self.sets.iter().enumerate() {
            let ok_name = !s.name.is_empty()
                && s.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
            if !ok_name {
                return bad(format!(
                    "sets[{i}].name {:?} must be non-empty and use only letters, \
                    digits, '_' and '-'",
                    s.name
                ));
            }
            if s.name == "flat" || s.name == "head" {
                return bad(format!("sets[{i}].name {:?} is reserved", s.name));
            }
            if self.sets[..i].iter().any(|o| o.name == s.name) {
                return bad(format!("set name {:?} is used twice", s.name));
            }
            if s.input_dim == 0 {
                return bad(format!("sets[{i}] ({}): input_dim must be >= 1", s.name));
            }
            if s.phi.contains(&0) {
                return bad(format!(
                    "sets[{i}] ({}): phi widths must be >= 1, got {:?}",
                    s.name, s.phi
                ));
            }
            super::validate_poolings(&s.pooling)
                .map_err(|m| Error::Spec(format!("sets[{i}] ({}): {m}", s.name)))?;
        }
        if let Some(f) = &self.flat {
            if f.input_dim == 0 {
                return bad("flat.input_dim must be >= 1".into());
            }
            if f.widths.contains(&0) {
                return bad(format!("flat.widths must be >= 1, got {:?}", f.widths));
            }
        }
        if let Some(h) = &self.head {
            if h.output_dim == 0 || h.widths.contains(&0) {
                return bad(format!(
                    "head widths and output_dim must be >= 1, got widths {:?}, output_dim {}",
                    h.widths, h.output_dim
                ));
            }
        }
        for (key, what) in self.numbers() {
            what.validate().map_err(|m| Error::Spec(format!("{key} = \"{what}\": {m}")))?;
        }
        self.check_limits()
    }

    /// [`SetNetworkSpec::validate`] for a network of scalar type `F`: every number the spec is
    /// written with (an activation's parameter, an initialiser's scale, the softmax
    /// temperatures) must also be finite in `F`. `elu(1e308)` is a valid f64 network and no
    /// f32 one: its alpha would be +inf. The error names the field, such as
    /// `sets[0].activation`.
    pub fn validate_for<F: crate::scalar::Scalar>(&self) -> Result<()> {
        self.validate()?;
        for (key, what) in self.numbers() {
            if let Some(v) = what.parameters().into_iter().find(|&v| !F::cast_from(v).is_finite()) {
                return Err(Error::Spec(format!(
                    "{key} = \"{what}\": {v:e} is beyond the range of {}",
                    F::NAME
                )));
            }
        }
        Ok(())
    }

    /// Every field written with numbers, by its path.
    fn numbers(&self) -> Vec<(String, Numbers)> {
        let mut out = Vec::new();
        for (i, s) in self.sets.iter().enumerate() {
            out.push((format!("sets[{i}].activation"), Numbers::Activation(s.activation)));
            out.push((format!("sets[{i}].init"), Numbers::Init(s.init)));
            if s.pooling.contains(&crate::spec::Pooling::Softmax) {
                out.push((format!("sets[{i}].beta_init"), Numbers::Beta(s.beta_init)));
            }
        }
        if let Some(f) = &self.flat {
            out.push(("flat.activation".into(), Numbers::Activation(f.activation)));
            out.push(("flat.init".into(), Numbers::Init(f.init)));
        }
        if let Some(h) = &self.head {
            out.push(("head.activation".into(), Numbers::Activation(h.activation)));
            out.push(("head.init".into(), Numbers::Init(h.init)));
            out.push(("head.output_activation".into(), Numbers::Activation(h.output_activation)));
            out.push(("head.output_init".into(), Numbers::Init(h.output_init)));
        }
        out
    }

    /// Every width within [`limits::MAX_WIDTH`], the parameter count within
    /// [`limits::MAX_PARAMS`] (counted without wrapping, before anything is allocated).
    fn check_limits(&self) -> Result<()> {
        for (i, s) in self.sets.iter().enumerate() {
            limits::width(|| format!("sets[{i}] ({}).input_dim", s.name), s.input_dim)?;
            for (j, &w) in s.phi.iter().enumerate() {
                limits::width(|| format!("sets[{i}] ({}).phi[{j}]", s.name), w)?;
            }
        }
        if let Some(f) = &self.flat {
            limits::width(|| "flat.input_dim".into(), f.input_dim)?;
            for (j, &w) in f.widths.iter().enumerate() {
                limits::width(|| format!("flat.widths[{j}]"), w)?;
            }
        }
        if let Some(h) = &self.head {
            for (j, &w) in h.widths.iter().enumerate() {
                limits::width(|| format!("head.widths[{j}]"), w)?;
            }
            limits::width(|| "head.output_dim".into(), h.output_dim)?;
        }
        limits::check(
            || "the number of parameters".into(),
            self.num_params_u128(),
            limits::MAX_PARAMS,
            "MAX_PARAMS",
        )
    }

    /// The parameter count, as the network lays them out (weights, biases, temperatures), in
    /// u128: with widths within the limit and any number of layers it cannot wrap.
    fn num_params_u128(&self) -> u128 {
        let mlp = |din: usize, widths: &[usize]| -> (u128, usize) {
            let mut d = din as u128;
            let mut n = 0u128;
            for &w in widths {
                n += d * w as u128 + w as u128;
                d = w as u128;
            }
            (n, widths.last().copied().unwrap_or(din))
        };
        let mut total = 0u128;
        let mut concat = 0u128;
        for s in &self.sets {
            let (n, d_phi) = mlp(s.input_dim, &s.phi);
            total += n + if s.pooling.contains(&crate::spec::Pooling::Softmax) {
                d_phi as u128
            } else {
                0
            };
            concat += (s.pooling.len() * d_phi) as u128;
        }
        if let Some(f) = &self.flat {
            let (n, d) = mlp(f.input_dim, &f.widths);
            total += n;
            concat += d as u128;
        }
        if let Some(h) = &self.head {
            // the concatenation's width is at most (sets + 1) * 3 * MAX_WIDTH: no wrap either
            let mut d = concat;
            for &w in h.widths.iter().chain(std::iter::once(&h.output_dim)) {
                total += d * w as u128 + w as u128;
                d = w as u128;
            }
        }
        total
    }

    /// Width of the concatenation fed to the head.
    pub fn concat_dim(&self) -> usize {
        self.sets.iter().map(|s| s.output_dim()).sum::<usize>()
            + self.flat.as_ref().map_or(0, |f| f.widths.last().copied().unwrap_or(f.input_dim))
    }

    /// Width of the network's output.
    pub fn output_dim(&self) -> usize {
        self.head.as_ref().map_or(self.concat_dim(), |h| h.output_dim)
    }
}

/// A spec field written with numbers.
#[derive(Clone, Copy)]
enum Numbers {
    Activation(Activation),
    Init(Init),
    Beta(super::BetaInit),
}

impl Numbers {
    fn parameters(self) -> Vec<f64> {
        match self {
            Numbers::Activation(a) => a.parameter().into_iter().collect(),
            Numbers::Init(i) => i.parameter().into_iter().collect(),
            Numbers::Beta(b) => b.parameters(),
        }
    }
    fn validate(self) -> std::result::Result<(), String> {
        match self {
            Numbers::Activation(a) => a.validate().map(|_| ()),
            Numbers::Init(i) => i.validate(),
            Numbers::Beta(b) => b.validate(),
        }
    }
}

impl std::fmt::Display for Numbers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Numbers::Activation(a) => a.fmt(f),
            Numbers::Init(i) => i.fmt(f),
            Numbers::Beta(b) => b.fmt(f),
        }
    }
}

fn parse_json_spec(text: &str) -> Result<SetNetworkSpec> {
    serde_json::from_str(text).map_err(|e| Error::Spec(format!("cannot parse the spec: {e}")))
}
