//! Poolings as specs write them: `"mean"`, `"max"`, `"softmax"`, `"sum"`, `"min"`, one or a
//! list (a multi-pooling). Their arithmetic is in [`crate::pool`].

use serde::{Deserialize, Deserializer, Serialize};
use std::fmt;

/// One pooling of a set's feature vectors into one vector.
///
/// # Adding a pooling
/// A new variant is written in these places, and the compiler points at each `match` of them:
/// - here: its name (`Display`; parsing is serde's `snake_case`);
/// - `pool.rs`: its forward, VJP and JVP, the arithmetic every network runs;
/// - `network/plan.rs`, if it has parameters of its own (as softmax has its temperatures beta);
/// - the int8 path: `quant/calibrate.rs` refuses it (as softmax is refused) or it gets an integer
///   form in `quant/forward.rs` and the C that `quant/c.rs` writes (with `quant/mod.rs` if its
///   accumulator grows like sum's);
/// - the tests: `dme/tests/pooling.rs` (invariance, gradient checks) and, with an integer form,
///   `dme/tests/quant.rs` and the top-level `tests/quant_c.rs` (the C against the Rust).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pooling {
    /// Mean over the elements (eq. 7).
    Mean,
    /// Elementwise maximum (eq. 8).
    Max,
    /// Softmax-weighted mean with a learnable temperature per feature (eq. 9).
    Softmax,
    /// Sum over the elements.
    Sum,
    /// Elementwise minimum.
    Min,
}

impl fmt::Display for Pooling {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Pooling::Mean => "mean",
            Pooling::Max => "max",
            Pooling::Softmax => "softmax",
            Pooling::Sum => "sum",
            Pooling::Min => "min",
        })
    }
}

/// Checks a multi-pooling list: not empty, no pooling twice.
pub(crate) fn validate_poolings(poolings: &[Pooling]) -> std::result::Result<(), String> {
    if poolings.is_empty() {
        return Err("the pooling list is empty".into());
    }
    for (i, p) in poolings.iter().enumerate() {
        if poolings[..i].contains(p) {
            return Err(format!("pooling {p} is listed twice"));
        }
    }
    Ok(())
}

/// The poolings of one set: one, or several concatenated (a multi-pooling). Specs write one
/// pooling or a list (`pooling = "max"` or `pooling = ["mean", "max"]`); it is written back as a
/// list. Read it as a slice (`Deref`).
///
/// ```
/// use dme::{Pooling, Poolings};
/// let one: Poolings = serde_json::from_str(r#""max""#)?;
/// let two: Poolings = serde_json::from_str(r#"["mean", "max"]"#)?;
/// assert_eq!(one, [Pooling::Max]);
/// assert_eq!(two[1], Pooling::Max);
/// assert_eq!(serde_json::to_string(&one)?, r#"["max"]"#);
/// # Ok::<(), serde_json::Error>(())
/// ```
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, Serialize)]
#[serde(transparent)]
pub struct Poolings(Vec<Pooling>);

impl Poolings {
    /// The list.
    pub fn to_vec(&self) -> Vec<Pooling> {
        self.0.clone()
    }
}

impl std::ops::Deref for Poolings {
    type Target = [Pooling];
    fn deref(&self) -> &[Pooling] {
        &self.0
    }
}

impl From<Vec<Pooling>> for Poolings {
    fn from(v: Vec<Pooling>) -> Self {
        Poolings(v)
    }
}

impl From<Pooling> for Poolings {
    fn from(p: Pooling) -> Self {
        Poolings(vec![p])
    }
}

impl<const N: usize> From<[Pooling; N]> for Poolings {
    fn from(v: [Pooling; N]) -> Self {
        Poolings(v.to_vec())
    }
}

impl FromIterator<Pooling> for Poolings {
    fn from_iter<I: IntoIterator<Item = Pooling>>(iter: I) -> Self {
        Poolings(iter.into_iter().collect())
    }
}

impl<'a> IntoIterator for &'a Poolings {
    type Item = &'a Pooling;
    type IntoIter = std::slice::Iter<'a, Pooling>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter()
    }
}

impl PartialEq<Vec<Pooling>> for Poolings {
    fn eq(&self, other: &Vec<Pooling>) -> bool {
        &self.0 == other
    }
}

impl<const N: usize> PartialEq<[Pooling; N]> for Poolings {
    fn eq(&self, other: &[Pooling; N]) -> bool {
        self.0 == other
    }
}

impl<'de> Deserialize<'de> for Poolings {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum OneOrMany {
            One(Pooling),
            Many(Vec<Pooling>),
        }
        match OneOrMany::deserialize(d).map_err(|_| {
            serde::de::Error::custom(
                "pooling must be one of mean, max, softmax, sum, min, or a list of them",
            )
        })? {
            OneOrMany::One(p) => Ok(Poolings(vec![p])),
            OneOrMany::Many(v) => Ok(Poolings(v)),
        }
    }
}

impl fmt::Display for Poolings {
    /// `mean+max`, as run labels write a multi-pooling.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, p) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("+")?;
            }
            write!(f, "{p}")?;
        }
        Ok(())
    }
}
