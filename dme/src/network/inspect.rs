//! What a forward pass does inside the set branches, for people who want to look: phi's
//! outputs per element and the pooling shares of each element ([`crate::shares`]).

use super::chain::chain_forward;
use super::input::NetworkInput;
use super::SetNetwork;
use crate::error::{Error, Result};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use ndarray::{Array2, ArrayView1};

impl<F: Scalar> SetNetwork<F> {
    /// phi's outputs for every element of set input `set` (the rows its poolings pool), in the
    /// input's order and with its offsets; the input rows themselves when phi has no layers.
    /// They come from the tape path's kernels (equal to [`SetNetwork::forward_tape`]'s, and to
    /// [`SetNetwork::forward_with`]'s up to rounding). Errors: an input that does not fit the
    /// network, or an unknown set name.
    ///
    /// ```
    /// use dme::{EmbeddingSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
    /// use ndarray::array;
    /// # use rand::SeedableRng;
    /// let spec = SetNetworkSpec {
    ///     sets: vec![EmbeddingSpec::new("agents", 2, vec![4], vec![Pooling::Softmax])],
    ///     flat: None,
    ///     head: None,
    /// };
    /// let net = SetNetwork::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
    /// let rows = SetBatch::new(array![[0.1, 0.2], [0.3, -0.4], [0.5, 0.0]], vec![0, 2, 3])?;
    /// let x = NetworkInput::new(vec![("agents", rows)], None)?;
    /// assert_eq!(net.phi(&x, "agents")?.data().dim(), (3, 4));
    /// let shares = net.pooling_shares(&x)?; // one [rows, poolings] array per set input
    /// assert!((shares[0][[0, 0]] + shares[0][[1, 0]] - 1.0).abs() < 1e-12);
    /// assert_eq!(shares[0][[2, 0]], 1.0); // the only element of the second sample's set
    /// # Ok::<(), dme::Error>(())
    /// ```
    pub fn phi(&self, input: &NetworkInput<F>, set: &str) -> Result<SetBatch<F>> {
        self.check_input(input)?;
        let Some(bi) = self.spec.sets.iter().position(|s| s.name == set) else {
            let names: Vec<&str> = self.spec.sets.iter().map(|s| s.name.as_str()).collect();
            return Err(Error::Input(format!(
                "phi: the network has no set input {set:?} (its sets: {})",
                names.join(", ")
            )));
        };
        let (b, x) = (&self.plan.branches[bi], &input.sets[bi]);
        let mut acts = Vec::new();
        chain_forward(&b.layers, &self.params, None, x.as_slice(), x.n_rows(), &mut acts);
        let h = match acts.pop() {
            Some(h) => Array2::from_shape_vec((x.n_rows(), b.d_phi), h).expect("phi's rows"),
            None => x.data().to_owned(),
        };
        SetBatch::new(h, x.offsets().to_vec())
    }

    /// For each set input, the shares `[rows, poolings]` of its elements in each of its
    /// poolings, computed from [`SetNetwork::phi`] and the set's beta (see [`crate::shares`]):
    /// how much of each pooled feature each neighbour decides.
    pub fn pooling_shares(&self, input: &NetworkInput<F>) -> Result<Vec<Array2<F>>> {
        self.check_input(input)?;
        let mut out = Vec::with_capacity(self.spec.sets.len());
        for (b, spec) in self.plan.branches.iter().zip(&self.spec.sets) {
            let h = self.phi(input, &spec.name)?;
            let beta = b.beta.map(|o| ArrayView1::from(&self.params[o..o + b.d_phi]));
            out.push(crate::shares::shares(&b.poolings, &h, beta)?);
        }
        Ok(out)
    }
}
