//! The value fit: Adam on minibatches of the GAE(λ) returns (the original's MpiAdam settings).

use super::trpo::{TrpoConfig, TrpoError};
use dme::optim::Adam;
use dme::{NetworkInput, Scalar, SetNetwork};
use ndarray::Array2;
use rand::Rng;

/// Fits the value network to `targets` by Adam: `value_epochs` passes over shuffled minibatches
/// of `value_minibatch` samples, minimising the mean squared error. Returns the mean minibatch
/// loss. An error (for example a non-finite gradient) leaves the network and `adam` as the
/// last completed minibatch left them: the caller restores them.
pub fn fit_value<F: Scalar, R: Rng + ?Sized>(
    value: &mut SetNetwork<F>,
    adam: &mut Adam,
    obs: &NetworkInput<F>,
    targets: &[f64],
    cfg: &TrpoConfig,
    rng: &mut R,
) -> Result<f64, TrpoError> {
    let orders = shuffled_orders(obs.batch_size(), cfg.value_epochs, rng);
    fit_value_in_order(value, adam, obs, targets, cfg, &orders)
}

/// The sample order of every epoch of a value fit: Fisher-Yates with the trainer's stream, each
/// epoch shuffling the previous one's order (the same seed gives the same minibatches). Drawn
/// before the fit, so that the fit can run beside other work that draws from the stream.
pub fn shuffled_orders<R: Rng + ?Sized>(n: usize, epochs: usize, rng: &mut R) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..n).collect();
    (0..epochs)
        .map(|_| {
            for i in (1..n).rev() {
                order.swap(i, rng.random_range(0..=i));
            }
            order.clone()
        })
        .collect()
}

/// [`fit_value`] with the epochs' sample orders given ([`shuffled_orders`]).
pub fn fit_value_in_order<F: Scalar>(
    value: &mut SetNetwork<F>,
    adam: &mut Adam,
    obs: &NetworkInput<F>,
    targets: &[f64],
    cfg: &TrpoConfig,
    orders: &[Vec<usize>],
) -> Result<f64, TrpoError> {
    let n = obs.batch_size();
    if targets.len() != n || value.output_dim() != 1 || orders.iter().any(|o| o.len() != n) {
        return Err(TrpoError::Batch(format!("{n} observations, {} targets, value output {}", targets.len(), value.output_dim())));
    }
    let mut grad = vec![F::zero(); value.num_params()];
    let (mut loss_sum, mut batches) = (0.0, 0usize);
    for order in orders {
        for chunk in order.chunks(cfg.value_minibatch) {
            let mb = obs.select(chunk)?;
            let tape = value.forward_tape(&mb)?;
            let out = tape.output();
            let m = chunk.len() as f64;
            let mut cot = Array2::<F>::zeros((chunk.len(), 1));
            let mut loss = 0.0;
            for (r, &i) in chunk.iter().enumerate() {
                let d = out[[r, 0]].as_f64() - targets[i];
                loss += d * d / m;
                cot[[r, 0]] = F::cast_from(2.0 * d / m);
            }
            grad.iter_mut().for_each(|g| *g = F::zero());
            value.vjp_accumulate(&tape, cot.view(), &mut grad, false)?;
            drop(tape);
            adam.step(value.params_mut(), &grad)?;
            loss_sum += loss;
            batches += 1;
        }
    }
    Ok(loss_sum / batches.max(1) as f64)
}
