//! Supervised training in a few lines: shuffled minibatches of a ragged dataset, and one step
//! of gradient descent (the forward pass with its tape, a [loss](crate::loss) and its
//! cotangent, the gradient, an Adam step). The examples' training loops are built from these.
//!
//! ```
//! use dme::{
//!     fit, loss,
//!     optim::{Adam, AdamConfig},
//!     NetworkInput, SetBatch, SetNetwork, SetNetworkSpec,
//! };
//! use ndarray::array;
//! use rand::SeedableRng;
//! let spec: SetNetworkSpec = toml::from_str(
//!     "[[sets]]\nname = \"x\"\ninput_dim = 1\nphi = [8]\npooling = \"max\"\n\
//!      [head]\noutput_dim = 1\n",
//! )
//! .unwrap();
//! let mut rng = rand::rngs::StdRng::seed_from_u64(0);
//! let mut net = SetNetwork::<f32>::new(spec, &mut rng)?;
//! let mut adam = Adam::new(AdamConfig::default(), net.num_params())?;
//! let x = SetBatch::from_lengths(array![[0.1f32], [0.9], [0.4]], &[2, 1])?;
//! let data = NetworkInput::new(vec![("x", x)], None)?;
//! let targets = array![[0.9f32], [0.4]];
//! for batch in fit::Minibatches::shuffled(2, 2, &mut rng)? {
//!     let input = data.select(&batch)?;
//!     let t = targets.select(ndarray::Axis(0), &batch);
//!     let l = fit::step(&mut net, &mut adam, &input, |y| loss::mse(y, t.view()))?;
//!     assert!(l.is_finite());
//! }
//! # Ok::<(), dme::Error>(())
//! ```

use crate::error::{Error, Result};
use crate::loss::Loss;
use crate::network::{NetworkInput, SetNetwork};
use crate::optim::Adam;
use crate::scalar::Scalar;
use ndarray::ArrayView2;
use rand::seq::SliceRandom;
use rand::Rng;

/// The sample indices of one pass over a dataset of `n` samples, shuffled, in minibatches of
/// `size` (the last one smaller when `size` does not divide `n`).
#[derive(Clone, Debug)]
pub struct Minibatches {
    order: Vec<usize>,
    size: usize,
    pos: usize,
}

impl Minibatches {
    /// One shuffled pass over `n` samples, `size` at a time.
    pub fn shuffled<R: Rng + ?Sized>(n: usize, size: usize, rng: &mut R) -> Result<Self> {
        if size == 0 {
            return Err(Error::Input("a minibatch needs at least one sample".into()));
        }
        crate::limits::check(
            || "the samples of a pass".into(),
            n as u128,
            crate::limits::MAX_SETS,
            "MAX_SETS",
        )?;
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(rng);
        Ok(Minibatches { order, size, pos: 0 })
    }
}

impl Iterator for Minibatches {
    type Item = Vec<usize>;
    fn next(&mut self) -> Option<Vec<usize>> {
        if self.pos >= self.order.len() {
            return None;
        }
        let end = (self.pos + self.size).min(self.order.len());
        let batch = self.order[self.pos..end].to_vec();
        self.pos = end;
        Some(batch)
    }
}

/// One step on `input`: the forward pass, `loss` of its output (value and cotangent), the
/// parameter gradient and an Adam step. Returns the loss value; on an error (or a loss whose
/// cotangent is not finite, which Adam refuses) the parameters are unchanged.
pub fn step<F: Scalar>(
    net: &mut SetNetwork<F>,
    adam: &mut Adam,
    input: &NetworkInput<F>,
    loss: impl FnOnce(ArrayView2<F>) -> Result<Loss<F>>,
) -> Result<f64> {
    let mut grad = vec![F::zero(); net.num_params()];
    let value = {
        let tape = net.forward_tape(input)?;
        let l = loss(tape.output())?;
        net.vjp_accumulate(&tape, l.cotangent.view(), &mut grad, false)?;
        l.value
    };
    adam.step(net.params_mut(), &grad)?;
    Ok(value)
}
