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
//! GAE(λ) returns ([`fit_value`](super::value::fit_value)).

use crate::rl::policy::{DiagGaussian, DistGrad, GaussianPolicy, PolicyError};

use super::gae::standardize;
use dme::{NetworkInput, Scalar, Workspace};
use ndarray::{Array2, ArrayView2};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors of the algorithm.
#[derive(Debug, Error)]
pub enum TrpoError {
    /// From the policy.
    #[error(transparent)]
    Policy(#[from] PolicyError),
    /// From a network or the optimiser.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// A hyperparameter out of range.
    #[error(transparent)]
    Params(#[from] TrpoParamsError),
    /// Inconsistent batch arrays.
    #[error("batch: {0}")]
    Batch(String),
}

/// A [`TrpoParams`] value out of range: one variant per check, each naming the key, the value
/// and what is allowed.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum TrpoParamsError {
    /// `max_kl` must be finite and > 0.
    #[error("trpo.max_kl = {0}: must be finite and > 0")]
    MaxKl(f64),
    /// `cg_iters` must be in `1..=1000`.
    #[error("trpo.cg_iters = {0}: must be in 1..=1000")]
    CgIters(usize),
    /// `cg_damping` must be finite and >= 0.
    #[error("trpo.cg_damping = {0}: must be finite and >= 0")]
    CgDamping(f64),
    /// `fvp_every` must be at least 1 (0 would take no sample).
    #[error("trpo.fvp_every = 0: must be >= 1")]
    FvpEvery,
    /// `line_search_steps` must be in `1..=100`.
    #[error("trpo.line_search_steps = {0}: must be in 1..=100")]
    LineSearchSteps(usize),
    /// `accept_kl_factor` must be finite and >= 1.
    #[error("trpo.accept_kl_factor = {0}: must be finite and >= 1")]
    AcceptKlFactor(f64),
    /// `entropy_coef` must be finite.
    #[error("trpo.entropy_coef = {0}: must be finite")]
    EntropyCoef(f64),
    /// `gamma` must be in (0, 1].
    #[error("trpo.gamma = {0}: must be in (0, 1]")]
    Gamma(f64),
    /// `lambda` must be in [0, 1].
    #[error("trpo.lambda = {0}: must be in [0, 1]")]
    Lambda(f64),
    /// `value_lr` must be finite and > 0.
    #[error("trpo.value_lr = {0}: must be finite and > 0")]
    ValueLr(f64),
    /// `value_epochs` must be in `1..=1000` (each epoch is a shuffled order of the batch).
    #[error("trpo.value_epochs = {0}: must be in 1..=1000")]
    ValueEpochs(usize),
    /// `value_minibatch` must be in `1..=16777216` (0 would make no minibatch).
    #[error("trpo.value_minibatch = {0}: must be in 1..=16777216")]
    ValueMinibatch(usize),
    /// `value_steps_per_epoch` must be in `1..=16777216`.
    #[error("trpo.value_steps_per_epoch = {0}: must be in 1..=16777216")]
    ValueStepsPerEpoch(usize),
}

/// How an episode cut by its time limit is treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeLimit {
    /// Bootstrap from the value of the last state: the limit is not part of the task.
    Bootstrap,
    /// Treat the last step as terminal (value 0), as the original code did.
    Terminal,
}

/// Every TRPO, GAE and value-fit hyperparameter as written (the `[trpo]` table of a run
/// config), not yet checked; defaults are the original code's. [`TrpoParams::check`] turns it
/// into the [`TrpoConfig`] that [`policy_step`] and [`fit_value`](super::value::fit_value) take.
///
/// ```
/// use swarm_bench::rl::trpo::TrpoParams;
/// let cfg = TrpoParams { max_kl: 0.02, ..TrpoParams::default() }.check()?;
/// assert_eq!(cfg.max_kl, 0.02);
/// assert!(TrpoParams { fvp_every: 0, ..TrpoParams::default() }.check().is_err());
/// # Ok::<(), swarm_bench::rl::trpo::TrpoError>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrpoParams {
    /// Trust region: mean KL(π_old || π_new) the full step is scaled to. Default 0.01.
    pub max_kl: f64,
    /// Conjugate-gradient iterations (at most 1000). Default 10.
    pub cg_iters: usize,
    /// Added to the Fisher-vector product: `(F + damping I) v`. Default 0.01.
    pub cg_damping: f64,
    /// Fisher-vector products use every `fvp_every`-th sample. Default 5.
    pub fvp_every: usize,
    /// Halvings of the step tried by the line search (at most 100). Default 10.
    pub line_search_steps: usize,
    /// A step is accepted when its KL is at most this times `max_kl`. Default 1.5.
    pub accept_kl_factor: f64,
    /// Weight of the mean entropy in the surrogate. Default 0.
    pub entropy_coef: f64,
    /// Standardise the advantages of each batch. Default true.
    pub normalize_advantages: bool,
    /// Discount γ. Default 0.99.
    pub gamma: f64,
    /// GAE λ. Default 0.95.
    pub lambda: f64,
    /// Time-limit handling: `"bootstrap"` (default) or `"terminal"`.
    pub time_limit: TimeLimit,
    /// Adam step size of the value fit. Default 1e-3.
    pub value_lr: f64,
    /// Passes over the batch per value fit (at most 1000). Default 5.
    pub value_epochs: usize,
    /// Minibatch size of the value fit; when set it wins over `value_steps_per_epoch`.
    /// Default unset.
    pub value_minibatch: Option<usize>,
    /// Adam steps per epoch of the value fit when `value_minibatch` is unset: the minibatch is
    /// the fit's samples / this, at least 64. 512 is the original's arithmetic (512 steps of 64
    /// samples on each of its MPI workers, their gradients averaged; `configs/assembly-paper.toml`).
    /// Unset: minibatches of 64, one worker's, which learned on more seeds at the quick scale
    /// (docs/results.md). Default unset.
    pub value_steps_per_epoch: Option<usize>,
}

impl Default for TrpoParams {
    fn default() -> Self {
        TrpoParams {
            max_kl: 0.01,
            cg_iters: 10,
            cg_damping: 0.01,
            fvp_every: 5,
            line_search_steps: 10,
            accept_kl_factor: 1.5,
            entropy_coef: 0.0,
            normalize_advantages: true,
            gamma: 0.99,
            lambda: 0.95,
            time_limit: TimeLimit::Bootstrap,
            value_lr: 1e-3,
            value_epochs: 5,
            value_minibatch: None,
            value_steps_per_epoch: None,
        }
    }
}

/// Checked hyperparameters: every range of [`TrpoParams`] holds (read them through `Deref`).
/// The only way to make one is [`TrpoParams::check`] (or `default()`).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
#[serde(transparent)]
pub struct TrpoConfig(TrpoParams);

impl std::ops::Deref for TrpoConfig {
    type Target = TrpoParams;
    fn deref(&self) -> &TrpoParams {
        &self.0
    }
}

impl TrpoConfig {
    /// The hyperparameters, unchecked again (to change one and check anew).
    pub fn params(&self) -> &TrpoParams {
        &self.0
    }

    /// The value fit's minibatch size for `samples` samples: `value_minibatch` when set, else
    /// `samples / value_steps_per_epoch` but at least 64, else 64.
    ///
    /// ```
    /// use swarm_bench::rl::trpo::TrpoParams;
    /// assert_eq!(TrpoParams::default().check()?.value_minibatch_for(16_384 * 8), 64);
    /// let original = TrpoParams { value_steps_per_epoch: Some(512), ..TrpoParams::default() }.check()?;
    /// assert_eq!(original.value_minibatch_for(16_384 * 8), 256);
    /// assert_eq!(original.value_minibatch_for(4_096 * 8), 64);
    /// let cfg = TrpoParams { value_minibatch: Some(100), ..original.params().clone() }.check()?;
    /// assert_eq!(cfg.value_minibatch_for(16_384 * 8), 100);
    /// # Ok::<(), swarm_bench::rl::trpo::TrpoError>(())
    /// ```
    pub fn value_minibatch_for(&self, samples: usize) -> usize {
        const ORIGINAL_MINIBATCH: usize = 64;
        match (self.value_minibatch, self.value_steps_per_epoch) {
            (Some(m), _) => m,
            (None, Some(steps)) => (samples / steps).max(ORIGINAL_MINIBATCH),
            (None, None) => ORIGINAL_MINIBATCH,
        }
    }
}

impl TrpoParams {
    /// Checks every range into a [`TrpoConfig`]; the error names the key.
    pub fn check(self) -> Result<TrpoConfig, TrpoParamsError> {
        self.validate()?;
        Ok(TrpoConfig(self))
    }

    fn validate(&self) -> Result<(), TrpoParamsError> {
        use TrpoParamsError as E;
        let pos = |x: f64| x > 0.0 && x.is_finite();
        let checks = [
            (pos(self.max_kl), E::MaxKl(self.max_kl)),
            ((1..=1000).contains(&self.cg_iters), E::CgIters(self.cg_iters)),
            (self.cg_damping >= 0.0 && self.cg_damping.is_finite(), E::CgDamping(self.cg_damping)),
            (self.fvp_every >= 1, E::FvpEvery),
            ((1..=100).contains(&self.line_search_steps), E::LineSearchSteps(self.line_search_steps)),
            (self.accept_kl_factor >= 1.0 && self.accept_kl_factor.is_finite(), E::AcceptKlFactor(self.accept_kl_factor)),
            (self.entropy_coef.is_finite(), E::EntropyCoef(self.entropy_coef)),
            (self.gamma > 0.0 && self.gamma <= 1.0, E::Gamma(self.gamma)),
            ((0.0..=1.0).contains(&self.lambda), E::Lambda(self.lambda)),
            (pos(self.value_lr), E::ValueLr(self.value_lr)),
            ((1..=1000).contains(&self.value_epochs), E::ValueEpochs(self.value_epochs)),
            (self.value_minibatch.is_none_or(|m| (1..=1 << 24).contains(&m)), E::ValueMinibatch(self.value_minibatch.unwrap_or(0))),
            (
                self.value_steps_per_epoch.is_none_or(|m| (1..=1 << 24).contains(&m)),
                E::ValueStepsPerEpoch(self.value_steps_per_epoch.unwrap_or(0)),
            ),
        ];
        checks.into_iter().find(|(ok, _)| !ok).map_or(Ok(()), |(_, e)| Err(e))
    }
}

/// Solves `A x = b` for symmetric positive-definite `A`, given only products `A v`, in at most
/// `iters` steps (stopping early when `|r|² < tol`).
pub fn conjugate_gradient<E>(mut a: impl FnMut(&[f64]) -> Result<Vec<f64>, E>, b: &[f64], iters: usize, tol: f64) -> Result<Vec<f64>, E> {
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
#[allow(clippy::too_many_arguments, reason = "the step's inputs as Section 2.1 lists them: policy, batch, advantages and settings")]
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
    let surr = logp.iter().zip(logp_old).zip(adv).map(|((l, lo), a)| (l - lo).exp() * a).sum::<f64>() / n;
    let ent = new.entropy().iter().sum::<f64>() / n;
    let kl = old.kl(&new)?.iter().sum::<f64>() / n;
    Ok((surr + entropy_coef * ent, kl))
}

/// The line search of step 4: tries `θ_old + 2⁻ᵏ full_step` for `k = 0..line_search_steps`;
/// on failure the parameters are restored to `θ_old` exactly. Returns the report (entropy
/// left 0 for the caller).
#[allow(clippy::too_many_arguments, reason = "the step's inputs as Section 2.1 lists them: policy, batch, advantages and settings")]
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
        return Err(TrpoError::Batch(format!("a step of {} values for {} parameters", full_step.len(), theta_old.len())));
    }
    let n = adv.len() as f64;
    let surr_old = adv.iter().sum::<f64>() / n + cfg.entropy_coef * old.entropy().iter().sum::<f64>() / n;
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
            let (surr, kl) = surrogate_and_kl(policy, obs, &mut ws, actions, adv, old, logp_old, cfg.entropy_coef)?;
            let gain = surr - surr_old;
            if gain.is_finite() && kl.is_finite() && kl <= cfg.accept_kl_factor * cfg.max_kl && gain > 0.0 {
                return Ok(StepReport { surrogate_gain: gain, kl, entropy: 0.0, line_search_steps: k + 1, rejected: None });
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

/// One TRPO update of `policy` on a batch: observations, the actions taken (`[n, act_dim]`)
/// and their advantages (standardised here when the config says so).
pub fn policy_step<F: Scalar>(
    policy: &mut GaussianPolicy<F>,
    obs: &NetworkInput<F>,
    actions: ArrayView2<f64>,
    advantages: &[f64],
    cfg: &TrpoConfig,
) -> Result<(StepReport, StepTimes), TrpoError> {
    policy_step_scaled(policy, obs, actions, advantages, cfg, None)
}

/// The mean scales ([`dme::SetNetwork::set_mean_scale`]) a policy step sets on one set input
/// of its policy: code whose mean divided by the rows of the whole call saw one scale in the
/// step and another in its Fisher-vector products, which ran on a sub-sample (see
/// [`crate::train::defect`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StepMeanScales {
    /// The set input.
    pub set: String,
    /// Its mean's scale in the surrogate, its gradient and the line search.
    pub step: f64,
    /// Its mean's scale in the Fisher-vector products.
    pub fisher: f64,
}

/// [`policy_step`] with the policy's mean scaled as `scales` says; the policy keeps the step's
/// scale afterwards.
pub fn policy_step_scaled<F: Scalar>(
    policy: &mut GaussianPolicy<F>,
    obs: &NetworkInput<F>,
    actions: ArrayView2<f64>,
    advantages: &[f64],
    cfg: &TrpoConfig,
    scales: Option<&StepMeanScales>,
) -> Result<(StepReport, StepTimes), TrpoError> {
    let scale = |policy: &mut GaussianPolicy<F>, fisher: bool| -> Result<(), TrpoError> {
        if let Some(m) = scales {
            policy.set_mean_scale(&m.set, if fisher { m.fisher } else { m.step })?;
        }
        Ok(())
    };
    scale(policy, false)?;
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
    let rejected = |r| StepReport { surrogate_gain: 0.0, kl: 0.0, entropy, line_search_steps: 0, rejected: Some(r) };
    let g = match g {
        Some(g) if g.iter().all(|x| x.is_finite()) => g,
        _ => return Ok((rejected(Rejection::NonFiniteGradient), times)),
    };
    times.gradient = t0.elapsed().as_secs_f64();

    // 2. x ≈ F⁻¹ g, Fisher-vector products on a sub-sample
    let t1 = std::time::Instant::now();
    let idx: Vec<usize> = (0..n).step_by(cfg.fvp_every).collect();
    let sub = obs.select(&idx)?;
    scale(policy, true)?;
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
    scale(policy, false)?;
    // 3. scale so that the quadratic model of the KL, ½ xᵀFx, equals max_kl
    if !(xfx > 0.0 && xfx.is_finite()) {
        return Ok((rejected(Rejection::BadCurvature), times));
    }
    let scale = (2.0 * cfg.max_kl / xfx).sqrt();
    let full_step: Vec<f64> = x.iter().map(|v| v * scale).collect();

    // 4. backtracking line search
    let t2 = std::time::Instant::now();
    let mut report = line_search(policy, obs, actions, &adv, &old, &logp_old, &full_step, cfg)?;
    report.entropy = entropy;
    times.line_search = t2.elapsed().as_secs_f64();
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
