//! M-embeddings: a feature network phi applied to every element of a set, then a pooling
//! (or a multi-pooling). The building block of [`crate::SetNetwork`] (Fig. 1 of the paper).

use crate::error::Result;
use crate::network::{NetworkInput, SetNetwork};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use ndarray::{Array1, Array2};
use rand::Rng;

use crate::spec::EmbeddingSpec;
use crate::spec::SetNetworkSpec;

/// A single M-embedding with its own parameters: a [`SetNetwork`] with one set input and no
/// head, so it shares every derivative, the flat parameters and safetensors I/O.
///
/// M-embeddings: a feature network phi applied to every element of a set, then a pooling
/// (or a multi-pooling). The building block of [`crate::SetNetwork`] (Fig. 1 of the paper).
///
/// ```
/// use dme::{EmbeddingSpec, MEmbedding, Pooling, SetBatch};
/// use ndarray::array;
/// use rand::SeedableRng;
/// let spec = EmbeddingSpec::new("objects", 2, vec![16], vec![Pooling::Softmax]);
/// let emb = MEmbedding::<f64>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
/// let x = SetBatch::new(array![[1.0, 2.0], [3.0, 4.0], [0.5, 0.5]], vec![0, 2, 3])?;
/// let m = emb.forward(&x)?;
/// assert_eq!(m.dim(), (2, 16));
/// # Ok::<(), dme::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct MEmbedding<F> {
    net: SetNetwork<F>,
}

impl<F: Scalar> MEmbedding<F> {
    /// Builds and initialises the embedding.
    pub fn new<R: Rng + ?Sized>(spec: EmbeddingSpec, rng: &mut R) -> Result<Self> {
        let spec = SetNetworkSpec { sets: vec![spec], flat: None, head: None };
        Ok(MEmbedding { net: SetNetwork::new(spec, rng)? })
    }
    /// Embeds every set: `[n_sets, output_dim]`.
    pub fn forward(&self, x: &SetBatch<F>) -> Result<Array2<F>> {
        self.net.forward(&NetworkInput::new(
            vec![(self.net.spec().sets[0].name.as_str(), x.clone())],
            None,
        )?)
    }
    /// The temperatures of the softmax pooling, if any.
    pub fn beta(&self) -> Option<Array1<F>> {
        let name = format!("{}.beta", self.net.spec().sets[0].name);
        self.net.param(&name).ok().map(|v| v.iter().copied().collect())
    }
    /// The underlying network (derivatives, parameters, save/load).
    pub fn network(&self) -> &SetNetwork<F> {
        &self.net
    }
    /// Mutable access to the underlying network.
    pub fn network_mut(&mut self) -> &mut SetNetwork<F> {
        &mut self.net
    }
}
