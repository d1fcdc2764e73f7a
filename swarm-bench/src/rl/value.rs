//! The value fit: Adam on shuffled minibatches of the GAE(λ) returns, minimising their mean
//! squared error (`dme::fit::step` with `dme::loss::mse`), with the original's settings
//! (step 1e-3, 5 epochs).
//!
//! Its settings are the `value_*` keys of the `[trpo]` table, taken out as a
//! [`ValueFitConfig`] by [`TrpoConfig::value_fit`](super::trpo::TrpoConfig::value_fit).
//! Minibatches hold 64 samples unless `trpo.value_minibatch` or
//! [`value_steps_per_epoch`](super::trpo::TrpoParams) says otherwise. The original's
//! arithmetic is `value_steps_per_epoch = 512`: each of its MPI workers fitted its own 4,096 x 8
//! samples in minibatches of 64, and every Adam step averaged the workers' gradients, so an
//! epoch was 512 steps on `samples / 512` samples whatever the batch. A minibatch spans one or
//! more of dme's tiles, whose gradients are summed in a fixed order on any number of threads.

use dme::fit::Minibatches;
use dme::optim::Adam;
use dme::{NetworkInput, Scalar, SetNetwork};
use ndarray::{Array2, Axis};
use rand::Rng;
use thiserror::Error;

/// Errors of the value fit.
#[derive(Debug, Error)]
pub enum ValueFitError {
    /// From the network or the optimiser (a non-finite gradient, for example).
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// Inconsistent batch arrays.
    #[error("value fit: {0}")]
    Batch(String),
}

/// The samples of one value minibatch in the original (per MPI worker): the default.
pub const ORIGINAL_MINIBATCH: usize = 64;

/// The value fit's settings (checked with the rest of the `[trpo]` table).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueFitConfig {
    /// Adam's step size (`trpo.value_lr`).
    pub lr: f64,
    /// Passes over the batch (`trpo.value_epochs`).
    pub epochs: usize,
    /// The minibatch size, when set (`trpo.value_minibatch`).
    pub minibatch: Option<usize>,
    /// Adam steps per epoch when the minibatch is not set (`trpo.value_steps_per_epoch`).
    pub steps_per_epoch: Option<usize>,
}

impl ValueFitConfig {
    /// The minibatch size for `samples` samples: `minibatch` when set, else
    /// `samples / steps_per_epoch` but at least 64, else 64.
    ///
    /// ```
    /// use swarm_bench::rl::trpo::TrpoParams;
    /// assert_eq!(TrpoParams::default().check()?.value_fit().minibatch_for(16_384 * 8), 64);
    /// let original =
    ///     TrpoParams { value_steps_per_epoch: Some(512), ..TrpoParams::default() }.check()?;
    /// assert_eq!(original.value_fit().minibatch_for(16_384 * 8), 256);
    /// assert_eq!(original.value_fit().minibatch_for(4_096 * 8), 64);
    /// let cfg = TrpoParams { value_minibatch: Some(100), ..original.params().clone() }.check()?;
    /// assert_eq!(cfg.value_fit().minibatch_for(16_384 * 8), 100);
    /// # Ok::<(), swarm_bench::rl::trpo::TrpoParamsError>(())
    /// ```
    pub fn minibatch_for(&self, samples: usize) -> usize {
        match (self.minibatch, self.steps_per_epoch) {
            (Some(m), _) => m,
            (None, Some(steps)) => (samples / steps).max(ORIGINAL_MINIBATCH),
            (None, None) => ORIGINAL_MINIBATCH,
        }
    }
}

/// Fits the value network to `targets` by Adam: `epochs` passes over shuffled minibatches
/// ([`ValueFitConfig::minibatch_for`]), minimising the mean squared error. Returns the mean
/// minibatch loss. An error (for example a non-finite gradient) leaves the network and `adam`
/// as the last completed minibatch left them: the caller restores them.
pub fn fit_value<F: Scalar, R: Rng + ?Sized>(
    value: &mut SetNetwork<F>,
    adam: &mut Adam,
    obs: &NetworkInput<F>,
    targets: &[f64],
    cfg: &ValueFitConfig,
    rng: &mut R,
) -> Result<f64, ValueFitError> {
    let epochs = shuffled_epochs(obs.batch_size(), cfg, rng)?;
    fit_value_in_order(value, adam, obs, targets, epochs)
}

/// The minibatches of every epoch of a value fit on `n` samples, drawn from the trainer's
/// stream before the fit, so that the fit can run beside other work that draws from it.
pub fn shuffled_epochs<R: Rng + ?Sized>(
    n: usize,
    cfg: &ValueFitConfig,
    rng: &mut R,
) -> Result<Vec<Minibatches>, ValueFitError> {
    let size = cfg.minibatch_for(n);
    Ok((0..cfg.epochs).map(|_| Minibatches::shuffled(n, size, rng)).collect::<Result<_, _>>()?)
}

/// [`fit_value`] with the epochs' minibatches given ([`shuffled_epochs`]).
pub fn fit_value_in_order<F: Scalar>(
    value: &mut SetNetwork<F>,
    adam: &mut Adam,
    obs: &NetworkInput<F>,
    targets: &[f64],
    epochs: Vec<Minibatches>,
) -> Result<f64, ValueFitError> {
    let n = obs.batch_size();
    if targets.len() != n || value.output_dim() != 1 {
        return Err(ValueFitError::Batch(format!(
            "{n} observations, {} targets, value output {}",
            targets.len(),
            value.output_dim()
        )));
    }
    let targets = Array2::from_shape_fn((n, 1), |(i, _)| F::cast_from(targets[i]));
    let (mut loss_sum, mut batches) = (0.0, 0usize);
    for batch in epochs.into_iter().flatten() {
        if let Some(&bad) = batch.iter().find(|&&i| i >= n) {
            return Err(ValueFitError::Batch(format!("minibatch index {bad} for {n} samples")));
        }
        let input = obs.select(&batch)?;
        let t = targets.select(Axis(0), &batch);
        loss_sum += dme::fit::step(value, adam, &input, |y| dme::loss::mse(y, t.view()))?;
        batches += 1;
    }
    Ok(loss_sum / batches.max(1) as f64)
}
