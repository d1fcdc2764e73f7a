//! Trust-region policy optimisation (Schulman et al. 2015) with GAE(λ) advantages, as the paper
//! trains its swarm policies (Section 2.1, eq. 1-2): every hyperparameter is in [`TrpoConfig`]
//! with the original's default, and one update reads top to bottom in [`policy_step`]:
//!
//! 1. surrogate gradient `g` at `θ_old` (advantages standardised);
//! 2. conjugate gradient on `F x = g` with exact Fisher-vector products on every
//!    `fvp_every`-th sample, damped by `cg_damping`;
//! 3. step `x` scaled so that `½ xᵀ F x = max_kl`;
//! 4. backtracking line search: accept the first of `1, ½, ¼, …` of the step whose mean KL is
//!    at most `accept_kl_factor · max_kl` and whose surrogate improved; else keep `θ_old`.
//!
//! Advantages come from [`gae`](super::gae); the value function is fitted by Adam on the
//! GAE(λ) returns ([`fit_value`](super::value::fit_value)). The hyperparameters and their
//! checks are in [`TrpoParams`] and [`TrpoConfig`], the errors in [`TrpoError`].

mod config;
mod error;

pub use config::{TrpoConfig, TrpoParams, TrpoParamsError};
pub use error::TrpoError;

use crate::rl::policy::{DiagGaussian, DistGrad, GaussianPolicy};
use crate::rl::stats::standardize;
use dme::{NetworkInput, Scalar, Workspace};
use ndarray::{Array2, ArrayView2};
use serde::{Deserialize, Serialize};

/// Solves `A x = b` for symmetric positive-definite `A`, given only products `A v`, in at most
/// `iters` steps (stopping early when `|r|² < tol`).
pub fn conjugate_gradient<E>(
    mut a: impl FnMut(&[f64]) -> Result<Vec<f64>, E>,
    b: &[f64],
    iters: usize,
    tol: f64,
) -> Result<Vec<f64>, E> {
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    let mut x = vec![0.0; b.len()];
    let mut r = b.to_vec();
    let mut p = b.to_vec();
    let mut rr = dot(&r, &r);
    for _ in 0..iters {
        if rr < tol {
            break;
        }
        let z = a(&p)?;
        let alpha = rr / dot(&p, &z);
        for i in 0..x.len() {
            x[i] += alpha * p[i];
            r[i] -= alpha * z[i];
        }
        let rr_new = dot(&r, &r);
        let mu = rr_new / rr;
        for i in 0..p.len() {
            p[i] = r[i] + mu * p[i];
        }
        rr = rr_new;
    }
    Ok(x)
}

/// Why an update left the policy unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Rejection {
    /// The surrogate gradient had NaN or infinite entries.
    NonFiniteGradient,
    /// The natural-gradient step could not be formed (`xᵀ F x` not finite and positive).
    BadCurvature,
    /// No step of the line search improved the surrogate within the KL bound (or all gave
    /// non-finite values).
    LineSearch,
}

/// What one policy update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepReport {
    /// Surrogate after minus before (0 when rejected).
    pub surrogate_gain: f64,
    /// Mean KL(π_old || π_new) of the accepted step (0 when rejected).
    pub kl: f64,
    /// Mean entropy of π_old.
    pub entropy: f64,
    /// Line-search steps tried (1 = the full step was accepted).
    pub line_search_steps: usize,
    /// `None` when a step was taken.
    pub rejected: Option<Rejection>,
}

/// The surrogate `mean(exp(log π_θ(a) - log π_old(a)) A) + c · mean entropy` and the mean KL
/// from `old`, at the policy's current parameters.
#[allow(
    clippy::too_many_arguments,
    reason = "the step's inputs as Section 2.1 lists them: policy, batch, advantages and settings"
)]
fn surrogate_and_kl<F: Scalar>(
    policy: &GaussianPolicy<F>,
    obs: &NetworkInput<F>,
    ws: &mut Workspace<F>,
    actions: ArrayView2<f64>,
    adv: &[f64],
    old: &DiagGaussian,
    logp_old: &[f64],
    entropy_coef: f64,
) -> Result<(f64, f64), TrpoError> {
    let out = policy.net().forward_with(obs, ws)?;
    let new = policy.dist_from_output(out);
    let logp = new.log_prob(actions)?;
    let n = adv.len() as f64;
    let surr =
        logp.iter().zip(logp_old).zip(adv).map(|((l, lo), a)| (l - lo).exp() * a).sum::<f64>() / n;
    let ent = new.entropy().iter().sum::<f64>() / n;
    let kl = old.kl(&new)?.iter().sum::<f64>() / n;
    Ok((surr + entropy_coef * ent, kl))
}

/// The line search of step 4: tries `θ_old + 2⁻ᵏ full_step` for `k = 0..line_search_steps`;
/// on failure the parameters are restored to `θ_old` exactly. Returns the report (entropy
/// left 0 for the caller).
#[allow(
    clippy::too_many_arguments,
    reason = "the step's inputs as Section 2.1 lists them: policy, batch, advantages and settings"
)]
pub fn line_search<F: Scalar>(
    policy: &mut GaussianPolicy<F>,
    obs: &NetworkInput<F>,
    actions: ArrayView2<f64>,
    adv: &[f64],
    old: &DiagGaussian,
    logp_old: &[f64],
    full_step: &[f64],
    cfg: &TrpoConfig,
) -> Result<StepReport, TrpoError> {
    let theta_old = policy.params();
    if full_step.len() != theta_old.len() {
        return Err(TrpoError::Batch(format!(
            "a step of {} values for {} parameters",
            full_step.len(),
            theta_old.len()
        )));
    }
    let n = adv.len() as f64;
    let surr_old =
        adv.iter().sum::<f64>() / n + cfg.entropy_coef * old.entropy().iter().sum::<f64>() / n;
    let mut ws = Workspace::new();
    let mut theta = theta_old.clone();
    let mut frac = 1.0;
    for k in 0..cfg.line_search_steps {
        for (t, (o, s)) in theta.iter_mut().zip(theta_old.iter().zip(full_step)) {
            *t = F::cast_from(o.as_f64() + frac * s);
        }
        // a step to non-finite parameters is simply not accepted
        if theta.iter().all(|t| t.is_finite()) {
            policy.set_params(&theta)?;
            let (surr, kl) = surrogate_and_kl(
                policy,
                obs,
                &mut ws,
                actions,
                adv,
                old,
                logp_old,
                cfg.entropy_coef,
            )?;
            let gain = surr - surr_old;
            if gain.is_finite()
                && kl.is_finite()
                && kl <= cfg.accept_kl_factor * cfg.max_kl
                && gain > 0.0
            {
                return Ok(StepReport {
                    surrogate_gain: gain,
                    kl,
                    entropy: 0.0,
                    line_search_steps: k + 1,
                    rejected: None,
                });
            }
        }
        frac *= 0.5;
    }
    policy.set_params(&theta_old)?;
    Ok(StepReport {
        surrogate_gain: 0.0,
        kl: 0.0,
        entropy: 0.0,
        line_search_steps: cfg.line_search_steps,
        rejected: Some(Rejection::LineSearch),
    })
}

/// The mean scales ([`dme::SetNetwork::set_mean_scale`]) a policy step sets on one set input
/// of its policy: code whose mean divided by the rows of the whole call saw one scale in the
/// step, another in its Fisher-vector products, which ran on a sub-sample, and a third when
/// acting (see [`crate::train::defect`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StepMeanScales {
    /// The set input.
    pub set: String,
    /// Its mean's scale in the surrogate, its gradient and the line search.
    pub step: f64,
    /// Its mean's scale in the Fisher-vector products.
    pub fisher: f64,
    /// Its mean's scale once the step is done, the policy's scale when it acts.
    pub acting: f64,
}

/// One TRPO update of `policy` on a batch: observations, the actions taken (`[n, act_dim]`)
/// and their advantages (standardised here when the config says so). With `scales`, the
/// policy's mean is scaled as they say, and left at their acting scale.
pub fn policy_step<F: Scalar>(
    policy: &mut GaussianPolicy<F>,
    obs: &NetworkInput<F>,
    actions: ArrayView2<f64>,
    advantages: &[f64],
    cfg: &TrpoConfig,
    scales: Option<&StepMeanScales>,
) -> Result<(StepReport, StepTimes), TrpoError> {
    let set_scale = |policy: &mut GaussianPolicy<F>,
                     which: fn(&StepMeanScales) -> f64|
     -> Result<(), TrpoError> {
        if let Some(m) = scales {
            policy.set_mean_scale(&m.set, which(m))?;
        }
        Ok(())
    };
    let [step, fisher, acting]: [fn(&StepMeanScales) -> f64; 3] =
        [|m| m.step, |m| m.fisher, |m| m.acting];
    set_scale(policy, step)?;
    let n = obs.batch_size();
    if actions.nrows() != n || advantages.len() != n || actions.ncols() != policy.act_dim() {
        return Err(TrpoError::Batch(format!(
            "{n} observations, {} x {} actions, {} advantages (act_dim {})",
            actions.nrows(),
            actions.ncols(),
            advantages.len(),
            policy.act_dim()
        )));
    }
    let mut times = StepTimes::default();
    let t0 = std::time::Instant::now();
    let adv = if cfg.normalize_advantages { standardize(advantages) } else { advantages.to_vec() };

    // 1. the surrogate's gradient at θ_old, where the probability ratio is 1
    let (old, logp_old, g) = {
        let tape = policy.net().forward_tape(obs)?;
        let old = policy.dist_from_output(tape.output());
        let logp_old = old.log_prob(actions)?;
        let inv_n = 1.0 / n as f64;
        let mut gm = Array2::zeros(old.mean.dim());
        let mut gl = Array2::zeros(old.mean.dim());
        for i in 0..n {
            for d in 0..policy.act_dim() {
                let inv_std = (-old.log_std[[i, d]]).exp();
                let z = (actions[[i, d]] - old.mean[[i, d]]) * inv_std;
                gm[[i, d]] = adv[i] * z * inv_std * inv_n;
                gl[[i, d]] = (adv[i] * (z * z - 1.0) + cfg.entropy_coef) * inv_n;
            }
        }
        // NaN advantages or actions make the cotangent non-finite: a rejected step, not an error
        let g = if gm.iter().chain(gl.iter()).all(|x| x.is_finite()) {
            Some(policy.vjp(&tape, &DistGrad { mean: gm, log_std: gl })?)
        } else {
            None
        };
        (old, logp_old, g)
    };
    let entropy = old.entropy().iter().sum::<f64>() / n as f64;
    let rejected = |r| StepReport {
        surrogate_gain: 0.0,
        kl: 0.0,
        entropy,
        line_search_steps: 0,
        rejected: Some(r),
    };
    let g = match g {
        Some(g) if g.iter().all(|x| x.is_finite()) => g,
        _ => {
            set_scale(policy, acting)?;
            return Ok((rejected(Rejection::NonFiniteGradient), times));
        }
    };
    times.gradient = t0.elapsed().as_secs_f64();

    // 2. x ≈ F⁻¹ g, Fisher-vector products on a sub-sample
    let t1 = std::time::Instant::now();
    let idx: Vec<usize> = (0..n).step_by(cfg.fvp_every).collect();
    let sub = obs.select(&idx)?;
    set_scale(policy, fisher)?;
    let (x, xfx) = {
        let tape = policy.net().forward_tape(&sub)?;
        let dist = policy.dist_from_output(tape.output());
        let mut fvp = |v: &[f64]| -> Result<Vec<f64>, TrpoError> {
            let mut r = policy.fisher_vector_product(&tape, &dist, v)?;
            for (ri, vi) in r.iter_mut().zip(v) {
                *ri += cfg.cg_damping * vi;
            }
            Ok(r)
        };
        let x = conjugate_gradient(&mut fvp, &g, cfg.cg_iters, 1e-10)?;
        let fx = fvp(&x)?;
        let xfx = x.iter().zip(&fx).map(|(a, b)| a * b).sum::<f64>();
        (x, xfx)
    };
    times.fvp_cg = t1.elapsed().as_secs_f64();
    set_scale(policy, step)?;
    // 3. scale so that the quadratic model of the KL, ½ xᵀFx, equals max_kl
    if !(xfx > 0.0 && xfx.is_finite()) {
        set_scale(policy, acting)?;
        return Ok((rejected(Rejection::BadCurvature), times));
    }
    let scale = (2.0 * cfg.max_kl / xfx).sqrt();
    let full_step: Vec<f64> = x.iter().map(|v| v * scale).collect();

    // 4. backtracking line search
    let t2 = std::time::Instant::now();
    let mut report = line_search(policy, obs, actions, &adv, &old, &logp_old, &full_step, cfg)?;
    report.entropy = entropy;
    times.line_search = t2.elapsed().as_secs_f64();
    set_scale(policy, acting)?;
    Ok((report, times))
}

/// Seconds spent in the parts of [`policy_step`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepTimes {
    /// Forward pass and surrogate gradient.
    pub gradient: f64,
    /// Fisher-vector products and conjugate gradient.
    pub fvp_cg: f64,
    /// Line search.
    pub line_search: f64,
}
