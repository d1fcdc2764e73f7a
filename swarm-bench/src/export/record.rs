//! Observations recorded while a policy acts (what calibrates an integer policy and what it is
//! checked on), and how far the integer actions lie from the f32 ones.

use crate::rl::policy::GaussianPolicy;
use crate::sim::env::derive_seed;
use crate::train::{TrainConfig, TrainError};
use dme::quant::QuantizedNetwork;
use dme::{NetworkInput, Workspace};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Every step's observations of `episodes` whole episodes (episode `k` seeded by
/// `derive_seed(seed, k)`, as in evaluation) in which `policy`'s mean action acts: one
/// [`NetworkInput`] per step, a sample per agent, in episode then step order.
pub fn record_observations(
    config: &TrainConfig,
    policy: &GaussianPolicy<f32>,
    episodes: usize,
    seed: u64,
) -> Result<Vec<NetworkInput<f32>>, TrainError> {
    let length =
        config.scenario().map_or(crate::rl::pendulum::EPISODE_LENGTH, |s| s.episode_length);
    let per_episode = (0..episodes)
        .into_par_iter()
        .map(|k| -> Result<Vec<NetworkInput<f32>>, TrainError> {
            let mut env = config.make_env(derive_seed(seed, k as u64))?;
            let mut ws = Workspace::new();
            let mut seen = Vec::with_capacity(length);
            for _ in 0..length {
                let obs = env.observe()?;
                let x = policy.normalize(&obs)?;
                let d = policy.dist_from_output(policy.net().forward_with(&x, &mut ws)?);
                let actions: Vec<f32> = d.mean.iter().map(|&m| m as f32).collect();
                seen.push(obs);
                if env.advance(&actions)?.truncated {
                    break;
                }
            }
            Ok(seen)
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(per_episode.into_iter().flatten().collect())
}

/// The distribution of `|integer - f32|` over every action component of some observations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActionErrors {
    /// Observations (samples) compared.
    pub samples: usize,
    /// Mean absolute error of the mean action.
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// How far `q`'s actions lie from `policy`'s mean actions on the first `limit` samples of
/// `observations`.
pub fn action_errors(
    policy: &GaussianPolicy<f32>,
    q: &QuantizedNetwork,
    observations: &[NetworkInput<f32>],
    limit: usize,
) -> Result<ActionErrors, TrainError> {
    let mut errors = Vec::new();
    let mut samples = 0;
    for obs in observations {
        if samples >= limit {
            break;
        }
        let real = policy.dist(obs)?.mean;
        let int = q.forward_f32(obs)?;
        let take = (limit - samples).min(obs.batch_size());
        for i in 0..take {
            errors.extend(real.row(i).iter().zip(int.row(i)).map(|(&r, &q)| (r - q as f64).abs()));
        }
        samples += take;
    }
    if errors.is_empty() {
        return Err(TrainError::Config("no observations to compare".into()));
    }
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    errors.sort_by(f64::total_cmp);
    let at = |p: f64| errors[((errors.len() - 1) as f64 * p).round() as usize];
    Ok(ActionErrors { samples, mean, p50: at(0.5), p90: at(0.9), p99: at(0.99), max: at(1.0) })
}
