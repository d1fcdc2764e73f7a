//! The `[trpo]` table of a run config: every TRPO, GAE and value-fit hyperparameter with the
//! original code's default ([`TrpoParams`]), checked into the [`TrpoConfig`] the algorithm takes.

use crate::rl::gae::TimeLimit;
use crate::rl::value::ValueFitConfig;
use serde::{Deserialize, Serialize};
use thiserror::Error;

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

/// Every TRPO, GAE and value-fit hyperparameter as written (the `[trpo]` table of a run
/// config), not yet checked; defaults are the original code's. [`TrpoParams::check`] turns it
/// into the [`TrpoConfig`] that [`policy_step`](super::policy_step) takes (and, through
/// [`TrpoConfig::value_fit`], [`fit_value`](crate::rl::value::fit_value)).
///
/// ```
/// use swarm_bench::rl::trpo::TrpoParams;
/// let cfg = TrpoParams { max_kl: 0.02, ..TrpoParams::default() }.check()?;
/// assert_eq!(cfg.max_kl, 0.02);
/// assert!(TrpoParams { fvp_every: 0, ..TrpoParams::default() }.check().is_err());
/// # Ok::<(), swarm_bench::rl::trpo::TrpoParamsError>(())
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
    /// Weight of the mean entropy in the surrogate. Default 0.0.
    pub entropy_coef: f64,
    /// Standardise the advantages of each batch. Default true.
    pub normalize_advantages: bool,
    /// Discount γ. Default 0.99.
    pub gamma: f64,
    /// GAE λ. Default 0.95.
    pub lambda: f64,
    /// Time-limit handling: `"bootstrap"` or `"terminal"`. Default `"bootstrap"`.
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
    /// samples on each of its MPI workers, their gradients averaged;
    /// `configs/assembly-paper-run.toml`).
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

    /// The value fit's settings: the `value_*` keys.
    pub fn value_fit(&self) -> ValueFitConfig {
        ValueFitConfig {
            lr: self.value_lr,
            epochs: self.value_epochs,
            minibatch: self.value_minibatch,
            steps_per_epoch: self.value_steps_per_epoch,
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
            (
                (1..=100).contains(&self.line_search_steps),
                E::LineSearchSteps(self.line_search_steps),
            ),
            (
                self.accept_kl_factor >= 1.0 && self.accept_kl_factor.is_finite(),
                E::AcceptKlFactor(self.accept_kl_factor),
            ),
            (self.entropy_coef.is_finite(), E::EntropyCoef(self.entropy_coef)),
            (self.gamma > 0.0 && self.gamma <= 1.0, E::Gamma(self.gamma)),
            ((0.0..=1.0).contains(&self.lambda), E::Lambda(self.lambda)),
            (pos(self.value_lr), E::ValueLr(self.value_lr)),
            ((1..=1000).contains(&self.value_epochs), E::ValueEpochs(self.value_epochs)),
            (
                self.value_minibatch.is_none_or(|m| (1..=1 << 24).contains(&m)),
                E::ValueMinibatch(self.value_minibatch.unwrap_or(0)),
            ),
            (
                self.value_steps_per_epoch.is_none_or(|m| (1..=1 << 24).contains(&m)),
                E::ValueStepsPerEpoch(self.value_steps_per_epoch.unwrap_or(0)),
            ),
        ];
        checks.into_iter().find(|(ok, _)| !ok).map_or(Ok(()), |(_, e)| Err(e))
    }
}
