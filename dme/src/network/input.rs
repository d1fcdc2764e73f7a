//! What goes into a network and what comes back from its derivatives: [`NetworkInput`] (one
//! batch of every set input plus the flat rows), [`InputArrays`] (arrays shaped like those
//! inputs: gradients or tangents) and [`Gradients`].

use crate::error::{check_finite, Error, Result};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use ndarray::{Array2, ArrayView2};

/// The inputs of one batch: one named [`SetBatch`] per set input (in spec order; a network
/// checks the names against its spec's, so two inputs of the same width cannot be swapped
/// silently) and the flat input rows, all with the same number of samples.
#[derive(Clone, Debug, PartialEq)]
pub struct NetworkInput<F> {
    pub(super) names: Vec<String>,
    pub(super) sets: Vec<SetBatch<F>>,
    pub(super) flat: Option<Array2<F>>,
    pub(super) batch: usize,
}

impl<F: Scalar> NetworkInput<F> {
    /// Checks that all parts have the same number of samples, the set names are distinct and
    /// the flat rows are finite and at least one column wide (as a spec's `flat.input_dim`).
    pub fn new(sets: Vec<(&str, SetBatch<F>)>, flat: Option<Array2<F>>) -> Result<Self> {
        let (names, sets): (Vec<String>, Vec<SetBatch<F>>) =
            sets.into_iter().map(|(n, s)| (n.to_string(), s)).unzip();
        if let Some((i, n)) = names.iter().enumerate().find(|(i, n)| names[..*i].contains(n)) {
            return Err(Error::Input(format!("set input {i}: the name {n:?} is used twice")));
        }
        let mut sizes = sets.iter().map(|s| s.n_sets()).chain(flat.iter().map(|f| f.nrows()));
        let batch = sizes.next().ok_or_else(|| {
            Error::Input("an input needs at least one set batch or flat matrix".into())
        })?;
        for (i, s) in sets.iter().enumerate() {
            if s.n_sets() != batch {
                return Err(Error::Input(format!(
                    "set input {:?} has {} samples, the first input has {batch}",
                    names[i],
                    s.n_sets()
                )));
            }
        }
        let flat = match flat {
            Some(f) => {
                if f.nrows() != batch {
                    return Err(Error::Input(format!(
                        "the flat input has {} rows, the set inputs have {batch} samples",
                        f.nrows()
                    )));
                }
                // a 0-column matrix carries no sample count of its own: concatenations and
                // selections of it could not keep one
                if f.ncols() == 0 {
                    return Err(Error::Input(
                        "the flat input has 0 columns: give at least one, or no flat input".into(),
                    ));
                }
                let f =
                    if f.is_standard_layout() { f } else { f.as_standard_layout().into_owned() };
                check_finite("flat input", f.as_slice().expect("standard"))?;
                Some(f)
            }
            None => None,
        };
        Ok(NetworkInput { names, sets, flat, batch })
    }
    /// Number of samples.
    pub fn batch_size(&self) -> usize {
        self.batch
    }
    /// The set inputs.
    pub fn sets(&self) -> &[SetBatch<F>] {
        &self.sets
    }
    /// Their names, in the same order.
    pub fn set_names(&self) -> &[String] {
        &self.names
    }
    /// The set input of this name.
    pub fn set(&self, name: &str) -> Option<&SetBatch<F>> {
        self.names.iter().position(|n| n == name).map(|i| &self.sets[i])
    }
    /// An input of the same names with other data (as many set batches as names, in order).
    pub fn with_data(&self, sets: Vec<SetBatch<F>>, flat: Option<Array2<F>>) -> Result<Self> {
        if sets.len() != self.names.len() {
            return Err(Error::Input(format!(
                "{} set batches for {} named set inputs",
                sets.len(),
                self.names.len()
            )));
        }
        Self::new(self.names.iter().map(|n| n.as_str()).zip(sets).collect(), flat)
    }
    /// The named set inputs, as [`NetworkInput::new`] takes them.
    pub fn named_sets(&self) -> Vec<(&str, SetBatch<F>)> {
        self.names.iter().map(|n| n.as_str()).zip(self.sets.iter().cloned()).collect()
    }
    /// The flat input.
    pub fn flat(&self) -> Option<ArrayView2<'_, F>> {
        self.flat.as_ref().map(|f| f.view())
    }
    /// The samples of several inputs of the same layout, one after the other: the agents of
    /// many environments as one batch.
    ///
    /// ```
    /// use dme::{NetworkInput, SetBatch};
    /// use ndarray::array;
    /// let a = NetworkInput::new(
    ///     vec![("points", SetBatch::from_lengths(array![[1.0f32], [2.0]], &[2])?)],
    ///     None,
    /// )?;
    /// let b = NetworkInput::new(
    ///     vec![("points", SetBatch::from_lengths(array![[3.0f32]], &[0, 1])?)],
    ///     None,
    /// )?;
    /// let ab = NetworkInput::concat(&[&a, &b])?;
    /// assert_eq!(ab.batch_size(), 3);
    /// assert_eq!(ab.sets()[0].offsets(), &[0, 2, 2, 3]);
    /// assert_eq!(ab.select(&[2, 0])?.sets()[0].offsets(), &[0, 1, 3]);
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn concat(parts: &[&NetworkInput<F>]) -> Result<Self> {
        let first =
            parts.first().ok_or_else(|| Error::Input("concat needs at least one input".into()))?;
        for (i, p) in parts.iter().enumerate() {
            if p.names != first.names
                || p.flat.as_ref().map(|f| f.ncols()) != first.flat.as_ref().map(|f| f.ncols())
            {
                return Err(Error::Input(format!(
                    "input {i} of the concatenation has a different layout from input 0"
                )));
            }
        }
        let sets = (0..first.sets.len())
            .map(|k| SetBatch::concat(&parts.iter().map(|p| &p.sets[k]).collect::<Vec<_>>()))
            .collect::<Result<Vec<_>>>()?;
        let batch = parts.iter().map(|p| p.batch).sum();
        let flat = match &first.flat {
            Some(f) => {
                let data: Vec<F> =
                    parts.iter().flat_map(|p| p.flat_slice().iter().copied()).collect();
                Some(
                    Array2::from_shape_vec((batch, f.ncols()), data)
                        .map_err(|e| Error::Input(format!("concat of flat inputs: {e}")))?,
                )
            }
            None => None,
        };
        Ok(NetworkInput { names: first.names.clone(), sets, flat, batch })
    }

    /// The samples at `indices` (in that order, repeats allowed): minibatches and sub-samples.
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.batch) {
            return Err(Error::Input(format!(
                "sample index {bad} out of range for a batch of {}",
                self.batch
            )));
        }
        let sets = self.sets.iter().map(|s| s.select(indices)).collect::<Result<Vec<_>>>()?;
        let flat = self.flat.as_ref().map(|f| f.select(ndarray::Axis(0), indices));
        Ok(NetworkInput { names: self.names.clone(), sets, flat, batch: indices.len() })
    }

    pub(super) fn flat_slice(&self) -> &[F] {
        self.flat.as_ref().map_or(&[], |f| f.as_slice().expect("standard"))
    }
}

/// Arrays shaped like a network's inputs: input gradients (from
/// [`SetNetwork::vjp`](crate::SetNetwork::vjp)) or input
/// tangents (for [`SetNetwork::jvp`](crate::SetNetwork::jvp)). `sets[i]` has the stacked-rows shape
/// of set input `i`.
#[derive(Clone, Debug, PartialEq)]
pub struct InputArrays<F> {
    /// One `[rows, input_dim]` array per set input.
    pub sets: Vec<Array2<F>>,
    /// `[batch, flat_dim]`, when the network has a flat input.
    pub flat: Option<Array2<F>>,
}

/// The result of [`SetNetwork::vjp`](crate::SetNetwork::vjp).
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients<F> {
    /// dL/dθ in the layout's order.
    pub params: Vec<F>,
    /// dL/dx, when asked for.
    pub inputs: Option<InputArrays<F>>,
}
