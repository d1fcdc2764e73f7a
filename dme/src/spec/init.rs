//! Initialisers as specs write them: weights (`"normc(1.0)"`, `"orthogonal(1.414)"`,
//! `"xavier"`, `"zeros"`; biases start at zero) and softmax temperatures (`"uniform(0, 10)"`,
//! `"constant(1.5)"`), with the draws they make.

use super::call::parse_call;
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use ndarray::{Array2, ArrayViewMut2};
use ndarray_rand::RandomExt;
use rand::Rng;
use rand_distr::{StandardNormal, Uniform};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How a weight matrix `[out, in]` is initialised (biases start at zero). Written in specs as
/// `"normc(1.0)"`, `"orthogonal(1.414)"`, `"xavier"` or `"zeros"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Init {
    /// Gaussian, then each output unit's weight vector (a row here, a column of TensorFlow's
    /// `[in, out]` matrix) scaled to this norm: the baselines `normc_initializer`.
    NormalizedColumns(f64),
    /// A random orthogonal matrix (orthonormal rows or columns, whichever is fewer) times the gain.
    Orthogonal(f64),
    /// Glorot uniform: U(-a, a), a = sqrt(6 / (in + out)).
    Xavier,
    /// All zeros.
    Zeros,
}

impl Init {
    /// The number the initialiser is written with (normc's scale, orthogonal's gain).
    pub fn parameter(self) -> Option<f64> {
        match self {
            Init::NormalizedColumns(v) | Init::Orthogonal(v) => Some(v),
            Init::Xavier | Init::Zeros => None,
        }
    }

    pub(crate) fn validate(self) -> std::result::Result<(), String> {
        match self.parameter() {
            Some(v) if !(v.is_finite() && v >= 0.0) => {
                Err(format!("the scale must be finite and >= 0, got {v}"))
            }
            _ => Ok(()),
        }
    }

    /// Fills `w` (`[out, in]`) from `rng`.
    pub fn fill<F: Scalar, R: Rng + ?Sized>(self, mut w: ArrayViewMut2<F>, rng: &mut R) {
        let (out, inp) = w.dim();
        match self {
            Init::Zeros => w.fill(F::zero()),
            Init::Xavier => {
                let a = (6.0 / (out + inp).max(1) as f64).sqrt();
                let u = Uniform::new(-a, a).expect("finite bounds");
                let draws = Array2::<f64>::random_using((out, inp), u, rng);
                w.zip_mut_with(&draws, |v, &x| *v = F::cast_from(x));
            }
            Init::NormalizedColumns(scale) => {
                let g = Array2::<f64>::random_using((out, inp), StandardNormal, rng);
                for (mut row, g) in w.rows_mut().into_iter().zip(g.rows()) {
                    let norm = g.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
                    row.iter_mut().zip(g).for_each(|(v, x)| *v = F::cast_from(scale * x / norm));
                }
            }
            Init::Orthogonal(gain) => {
                // Modified Gram-Schmidt on the columns of a tall Gaussian matrix (row j of `q`).
                let (rows, cols) = (out.max(inp), out.min(inp));
                let mut q = Array2::<f64>::random_using((cols, rows), StandardNormal, rng);
                for j in 0..cols {
                    let (done, mut rest) = q.view_mut().split_at(ndarray::Axis(0), j);
                    let mut qj = rest.row_mut(0);
                    for qp in done.rows() {
                        // summed in order, not with ndarray's unrolled `dot`: the draws stay
                        // bit-exact
                        let d: f64 = qj.iter().zip(qp).map(|(a, b)| a * b).sum();
                        qj.zip_mut_with(&qp, |a, &b| *a -= d * b);
                    }
                    let n = qj.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
                    qj.mapv_inplace(|x| x / n);
                }
                for o in 0..out {
                    for i in 0..inp {
                        let v = if out >= inp { q[[i, o]] } else { q[[o, i]] };
                        w[[o, i]] = F::cast_from(gain * v);
                    }
                }
            }
        }
    }
}

impl fmt::Display for Init {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Init::NormalizedColumns(s) => write!(f, "normc({})", super::shortest(*s)),
            Init::Orthogonal(g) => write!(f, "orthogonal({})", super::shortest(*g)),
            Init::Xavier => write!(f, "xavier"),
            Init::Zeros => write!(f, "zeros"),
        }
    }
}

impl FromStr for Init {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let call = parse_call("initialiser", s)?;
        let bad = |reason: &str| Error::Parse {
            what: "initialiser",
            text: s.into(),
            reason: reason.into(),
        };
        let init = match (call.name.as_str(), call.args.as_slice()) {
            ("normc", []) => Init::NormalizedColumns(1.0),
            ("normc", &[scale]) => Init::NormalizedColumns(scale),
            ("orthogonal", []) => Init::Orthogonal(1.0),
            ("orthogonal", &[gain]) => Init::Orthogonal(gain),
            ("xavier" | "glorot", []) => Init::Xavier,
            ("zeros", []) => Init::Zeros,
            _ => return Err(bad("expected normc(SCALE), orthogonal(GAIN), xavier or zeros")),
        };
        init.validate().map_err(|m| bad(&m))?;
        Ok(init)
    }
}

impl TryFrom<String> for Init {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}
impl From<Init> for String {
    fn from(i: Init) -> String {
        i.to_string()
    }
}

/// Initial temperatures of a softmax pooling. Written `"uniform(0, 10)"` (the original's
/// default, one draw per feature) or `"constant(1.5)"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum BetaInit {
    /// Every feature starts at this temperature.
    Constant(f64),
    /// Uniform in `[low, high)`.
    Uniform(f64, f64),
}

impl Default for BetaInit {
    fn default() -> Self {
        BetaInit::Uniform(0.0, 10.0)
    }
}

impl BetaInit {
    /// The numbers it is written with.
    pub fn parameters(self) -> Vec<f64> {
        match self {
            BetaInit::Constant(c) => vec![c],
            BetaInit::Uniform(lo, hi) => vec![lo, hi],
        }
    }

    /// Finite values and, for a uniform range, `LOW < HIGH` with a finite width (the draw
    /// scales by `HIGH - LOW`: `uniform(-1e308, 1e308)` has none).
    pub(crate) fn validate(self) -> std::result::Result<(), String> {
        if self.parameters().iter().any(|v| !v.is_finite()) {
            return Err("values must be finite".into());
        }
        match self {
            BetaInit::Uniform(lo, hi) if lo >= hi => {
                Err("uniform(LOW, HIGH) needs LOW < HIGH".into())
            }
            BetaInit::Uniform(lo, hi) if !(hi - lo).is_finite() => {
                Err(format!("uniform(LOW, HIGH) needs a finite width HIGH - LOW, got {}", hi - lo))
            }
            _ => Ok(()),
        }
    }

    /// Draws `d` temperatures.
    pub fn sample<R: Rng + ?Sized>(self, d: usize, rng: &mut R) -> Vec<f64> {
        match self {
            BetaInit::Constant(c) => vec![c; d],
            BetaInit::Uniform(lo, hi) if hi > lo => {
                (0..d).map(|_| rng.random_range(lo..hi)).collect()
            }
            BetaInit::Uniform(lo, _) => vec![lo; d],
        }
    }
}

impl fmt::Display for BetaInit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BetaInit::Constant(c) => write!(f, "constant({})", super::shortest(*c)),
            BetaInit::Uniform(a, b) => {
                write!(f, "uniform({}, {})", super::shortest(*a), super::shortest(*b))
            }
        }
    }
}

impl FromStr for BetaInit {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = |reason: &str| Error::Parse {
            what: "beta_init",
            text: s.into(),
            reason: reason.into(),
        };
        let call = parse_call("beta_init", s)?;
        let beta = match (call.name.as_str(), call.args.as_slice()) {
            ("constant", [c]) => BetaInit::Constant(*c),
            ("uniform", [a, b]) => BetaInit::Uniform(*a, *b),
            _ => return Err(bad("expected constant(C) or uniform(LOW, HIGH)")),
        };
        beta.validate().map_err(|m| bad(&m))?;
        Ok(beta)
    }
}
impl TryFrom<String> for BetaInit {
    type Error = Error;
    fn try_from(s: String) -> Result<Self> {
        s.parse()
    }
}
impl From<BetaInit> for String {
    fn from(b: BetaInit) -> String {
        b.to_string()
    }
}
