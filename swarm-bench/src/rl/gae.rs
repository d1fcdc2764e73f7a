//! Generalised advantage estimation, GAE(λ) (Schulman et al. 2016; eq. 2 of the paper), over
//! samples linked into per-agent trajectories.
//!
//! ```
//! use swarm_bench::rl::gae::{gae, Next};
//! // two steps of one trajectory, then the time limit: bootstrapped from V = 1.0
//! let (adv, ret) =
//!     gae(&[1.0, 1.0], &[0.5, 0.5], &[Next::Sample(1), Next::Bootstrap(1.0)], 0.9, 0.5)?;
//! let d1 = 1.0 + 0.9 * 1.0 - 0.5;
//! let d0 = 1.0 + 0.9 * 0.5 - 0.5;
//! assert!((adv[1] - d1).abs() < 1e-12 && (adv[0] - (d0 + 0.45 * d1)).abs() < 1e-12);
//! assert!((ret[0] - (adv[0] + 0.5)).abs() < 1e-12);
//! # Ok::<(), swarm_bench::rl::gae::GaeError>(())
//! ```

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How an episode cut by its time limit is treated: what [`Next`] the last sample of a
/// truncated episode gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeLimit {
    /// Bootstrap from the value of the last state: the limit is not part of the task.
    Bootstrap,
    /// Treat the last step as terminal (value 0), as the original code did.
    Terminal,
}

/// Arrays that do not make trajectories.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum GaeError {
    /// The rewards, values and links differ in length.
    #[error("gae: {rewards} rewards, {values} values, {links} links")]
    Lengths {
        /// Rewards.
        rewards: usize,
        /// Values.
        values: usize,
        /// Links.
        links: usize,
    },
    /// A link that does not point to a later sample of the batch.
    #[error("gae: sample {sample} links to {to}: links must point to later samples of the batch")]
    Link {
        /// The sample.
        sample: usize,
        /// Where it points.
        to: usize,
    },
}

/// What follows a sample in its agent's trajectory. While a batch is collected the bootstrap
/// value is not known yet: `Next<usize>` holds an index into the batch's bootstrap
/// observations, and [`Batch::resolve`](super::rollout::Batch::resolve) turns it into the
/// `Next<f64>` that [`gae`] takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Next<B = f64> {
    /// The same agent's next sample (a later index).
    Sample(usize),
    /// The trajectory is cut here (time limit or end of the batch): the value of the state
    /// after it (or, before values are known, which bootstrap observation that state is).
    Bootstrap(B),
    /// The episode ended here.
    Terminal,
}

/// GAE(λ) per trajectory (Schulman et al. 2016, eq. 16): `δᵢ = rᵢ + γ V(next) - V(sᵢ)`,
/// `Aᵢ = δᵢ + γλ A(next)` along [`Next::Sample`] links. Returns advantages and the λ-returns
/// `A + V` (the value targets).
pub fn gae(
    rewards: &[f64],
    values: &[f64],
    next: &[Next],
    gamma: f64,
    lambda: f64,
) -> Result<(Vec<f64>, Vec<f64>), GaeError> {
    let n = rewards.len();
    if values.len() != n || next.len() != n {
        return Err(GaeError::Lengths { rewards: n, values: values.len(), links: next.len() });
    }
    let mut adv = vec![0.0; n];
    for i in (0..n).rev() {
        adv[i] = match next[i] {
            Next::Sample(j) if j > i && j < n => {
                rewards[i] + gamma * values[j] - values[i] + gamma * lambda * adv[j]
            }
            Next::Sample(j) => return Err(GaeError::Link { sample: i, to: j }),
            Next::Bootstrap(v) => rewards[i] + gamma * v - values[i],
            Next::Terminal => rewards[i] - values[i],
        };
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    Ok((adv, ret))
}
