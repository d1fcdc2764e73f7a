//! The diagonal Gaussian policy on a dme [`SetNetwork`], shared by every agent (Sections 2.1
//! and 4.2 of the paper), with what TRPO needs of it: log-probabilities, the closed-form KL
//! and entropy, the surrogate's gradient and exact Fisher-vector products `Jᵀ M J v`.
//!
//! The log-std is either part of the network's output (`[mean | log_std]`, the original's
//! state-dependent variant) or a free parameter vector appended to the network's parameters.
//!
//! ```
//! use dme::{Activation, SetNetwork, SetNetworkSpec};
//! use rand::SeedableRng;
//! use swarm_bench::rl::policy::{GaussianPolicy, LogStd};
//! let mut rng = rand::rngs::StdRng::seed_from_u64(0);
//! let net =
//!     SetNetwork::<f64>::new(SetNetworkSpec::mlp(3, vec![8], Activation::Tanh, 1), &mut rng)?;
//! let policy = GaussianPolicy::new(net, 1, LogStd::Free, -0.5)?;
//! let obs = dme::NetworkInput::new(vec![], Some(ndarray::array![[0.1, 0.2, 0.3]]))?;
//! let dist = policy.dist(&obs)?;
//! assert_eq!(dist.log_std[[0, 0]], -0.5);
//! assert!(dist.kl(&dist)?.iter().all(|&k| k == 0.0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::rl::normalize::ObsNormalizer;
use dme::{NetworkInput, Scalar, SetNetwork, Tape};
use ndarray::{s, Array2, ArrayView2};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::collections::HashMap;
use thiserror::Error;

/// Errors of the policy.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// From the network.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// Observation statistics that do not fit.
    #[error(transparent)]
    Normalize(#[from] crate::rl::normalize::NormalizeError),
    /// The network's output does not fit the action dimension and log-std variant.
    #[error(
        "a {mode:?} log-std policy with {act_dim} actions needs a network output of \
        {expected}, the network has {found}"
    )]
    OutputDim {
        /// The variant.
        mode: LogStd,
        /// Action dimension.
        act_dim: usize,
        /// Needed output width.
        expected: usize,
        /// The network's.
        found: usize,
    },
    /// Arrays of the wrong shape.
    #[error("{what}: expected {expected:?}, found {found:?}")]
    Shape {
        /// Which array.
        what: &'static str,
        /// Expected shape.
        expected: Vec<usize>,
        /// Given shape.
        found: Vec<usize>,
    },
    /// A policy file without the policy's metadata, or with bad metadata.
    #[error("policy file: {0}")]
    File(String),
    /// A free log-std beyond [`MAX_LOG_STD`] in magnitude.
    #[error(
        "{key} = {value:?}: a log-std must be within ±{MAX_LOG_STD} (its std e^{MAX_LOG_STD} \
            already overflows f32 actions once sampled)"
    )]
    LogStd {
        /// Where it came from (`network.init_log_std`, `log_std[0]` of a policy file).
        key: String,
        /// The value.
        value: f64,
    },
}

/// The largest magnitude of a free log-std: a std of e^80 = 5.5e34 times a normal draw leaves
/// f32 (3.4e38) within a few draws, and the inverse variance e^-160 is below f32's smallest
/// value. A value beyond it is refused where it enters (a config, a policy file), never clamped.
pub const MAX_LOG_STD: f64 = 80.0;

/// Refuses a log-std beyond [`MAX_LOG_STD`] (or not finite), naming `key`.
pub fn check_log_std(key: impl Fn() -> String, value: f64) -> Result<f64, PolicyError> {
    if value.is_finite() && value.abs() <= MAX_LOG_STD {
        Ok(value)
    } else {
        Err(PolicyError::LogStd { key: key(), value })
    }
}

/// Where the log-std comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogStd {
    /// From the network (its output is `[mean | log_std]`), as the original.
    State,
    /// A free parameter vector, one value per action dimension.
    Free,
}

/// A batch of diagonal Gaussians, `[batch, act_dim]` each.
#[derive(Clone, Debug, PartialEq)]
pub struct DiagGaussian {
    /// Means.
    pub mean: Array2<f64>,
    /// Log standard deviations.
    pub log_std: Array2<f64>,
}

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

impl DiagGaussian {
    fn check_shape(&self, other: ArrayView2<f64>, what: &'static str) -> Result<(), PolicyError> {
        if other.dim() != self.mean.dim() {
            return Err(PolicyError::Shape {
                what,
                expected: self.mean.shape().to_vec(),
                found: other.shape().to_vec(),
            });
        }
        Ok(())
    }

    /// Log-density of each row of `actions`, summed over action dimensions.
    pub fn log_prob(&self, actions: ArrayView2<f64>) -> Result<Vec<f64>, PolicyError> {
        self.check_shape(actions, "actions")?;
        Ok((0..self.mean.nrows())
            .map(|i| {
                let mut lp = 0.0;
                for d in 0..self.mean.ncols() {
                    let ls = self.log_std[[i, d]];
                    let z = (actions[[i, d]] - self.mean[[i, d]]) * (-ls).exp();
                    lp += -0.5 * z * z - ls - HALF_LOG_2PI;
                }
                lp
            })
            .collect())
    }

    /// Entropy of each distribution: `sum_d (log_std_d + ½ log(2πe))`.
    pub fn entropy(&self) -> Vec<f64> {
        self.log_std
            .rows()
            .into_iter()
            .map(|r| r.iter().map(|ls| ls + HALF_LOG_2PI + 0.5).sum())
            .collect()
    }

    /// `KL(self || other)` per sample:
    /// `sum_d [log σ₂/σ₁ + (σ₁² + (μ₁ - μ₂)²) / (2 σ₂²) - ½]`.
    pub fn kl(&self, other: &DiagGaussian) -> Result<Vec<f64>, PolicyError> {
        self.check_shape(other.mean.view(), "means of the other distribution")?;
        self.check_shape(other.log_std.view(), "log-stds of the other distribution")?;
        Ok((0..self.mean.nrows())
            .map(|i| {
                let mut kl = 0.0;
                for d in 0..self.mean.ncols() {
                    let (l1, l2) = (self.log_std[[i, d]], other.log_std[[i, d]]);
                    let dm = self.mean[[i, d]] - other.mean[[i, d]];
                    kl += l2 - l1 + ((2.0 * l1).exp() + dm * dm) * (-2.0 * l2).exp() * 0.5 - 0.5;
                }
                kl
            })
            .collect())
    }
}

/// Gradients of a scalar with respect to the distribution's parameters, `[batch, act_dim]` each.
#[derive(Clone, Debug)]
pub struct DistGrad {
    /// d/d mean.
    pub mean: Array2<f64>,
    /// d/d log_std.
    pub log_std: Array2<f64>,
}

/// The shared Gaussian policy.
#[derive(Clone, Debug)]
pub struct GaussianPolicy<F> {
    net: SetNetwork<F>,
    act_dim: usize,
    mode: LogStd,
    /// The free log-std (empty for [`LogStd::State`]).
    log_std: Vec<F>,
    /// Running statistics that normalise the observations (`network.obs_norm`).
    obs_norm: Option<ObsNormalizer>,
}

impl<F: Scalar> GaussianPolicy<F> {
    /// Wraps a network whose output is `2 * act_dim` wide ([`LogStd::State`]) or `act_dim`
    /// ([`LogStd::Free`], then every log-std starts at `init_log_std`, at most [`MAX_LOG_STD`]
    /// in magnitude).
    pub fn new(
        net: SetNetwork<F>,
        act_dim: usize,
        mode: LogStd,
        init_log_std: f64,
    ) -> Result<Self, PolicyError> {
        check_log_std(|| "init_log_std".into(), init_log_std)?;
        // saturating: an act_dim near usize::MAX (a damaged file) must not wrap to a small width
        let expected = match mode {
            LogStd::State => act_dim.saturating_mul(2),
            LogStd::Free => act_dim,
        };
        if net.output_dim() != expected || act_dim == 0 {
            return Err(PolicyError::OutputDim {
                mode,
                act_dim,
                expected,
                found: net.output_dim(),
            });
        }
        let log_std = match mode {
            LogStd::State => vec![],
            LogStd::Free => vec![F::cast_from(init_log_std); act_dim],
        };
        Ok(GaussianPolicy { net, act_dim, mode, log_std, obs_norm: None })
    }

    /// The network.
    pub fn net(&self) -> &SetNetwork<F> {
        &self.net
    }
    /// The observation statistics, if the policy normalises its observations.
    pub fn obs_norm(&self) -> Option<&ObsNormalizer> {
        self.obs_norm.as_ref()
    }
    /// Normalises observations by `stats` from here on (checked against the network's inputs),
    /// or not with `None`.
    pub fn set_obs_norm(&mut self, stats: Option<ObsNormalizer>) -> Result<(), PolicyError> {
        if let Some(n) = &stats {
            let (sets, flat) = self.input_widths();
            n.validate(&sets, flat)?;
        }
        self.obs_norm = stats;
        Ok(())
    }
    /// Starts normalising observations, from empty statistics of the network's inputs.
    pub fn start_obs_norm(&mut self) {
        let (sets, flat) = self.input_widths();
        self.obs_norm = Some(ObsNormalizer::new(&sets, flat));
    }
    /// The widths of the network's set inputs and of its flat input.
    fn input_widths(&self) -> (Vec<usize>, Option<usize>) {
        let spec = self.net.spec();
        (spec.sets.iter().map(|s| s.input_dim).collect(), spec.flat.as_ref().map(|f| f.input_dim))
    }
    /// Action dimension.
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }
    /// The log-std variant.
    pub fn mode(&self) -> LogStd {
        self.mode
    }
    /// Number of trained parameters: the network's, then the free log-std.
    pub fn num_params(&self) -> usize {
        self.net.num_params() + self.log_std.len()
    }
    /// All parameters in one vector (the network's layout, then the free log-std).
    pub fn params(&self) -> Vec<F> {
        let mut p = self.net.params().to_vec();
        p.extend_from_slice(&self.log_std);
        p
    }
    /// Scales the network's mean pooling of set input `set` ([`SetNetwork::set_mean_scale`]).
    pub fn set_mean_scale(&mut self, set: &str, scale: f64) -> Result<(), PolicyError> {
        Ok(self.net.set_mean_scale(set, scale)?)
    }
    /// Sets all parameters (the layout of [`GaussianPolicy::params`]).
    pub fn set_params(&mut self, params: &[F]) -> Result<(), PolicyError> {
        if params.len() != self.num_params() {
            return Err(PolicyError::Shape {
                what: "policy parameters",
                expected: vec![self.num_params()],
                found: vec![params.len()],
            });
        }
        let n = self.net.num_params();
        self.net.set_params(&params[..n])?;
        self.log_std.copy_from_slice(&params[n..]);
        Ok(())
    }

    /// The distributions given the network's output rows.
    pub fn dist_from_output(&self, out: ArrayView2<F>) -> DiagGaussian {
        let d = self.act_dim;
        let mean = out.slice(s![.., ..d]).mapv(|x| x.as_f64());
        let log_std = match self.mode {
            LogStd::State => out.slice(s![.., d..2 * d]).mapv(|x| x.as_f64()),
            LogStd::Free => {
                let ls: Vec<f64> = self.log_std.iter().map(|x| x.as_f64()).collect();
                Array2::from_shape_fn((out.nrows(), d), |(_, j)| ls[j])
            }
        };
        DiagGaussian { mean, log_std }
    }

    /// The distributions of a batch of observations.
    pub fn dist(&self, obs: &NetworkInput<F>) -> Result<DiagGaussian, PolicyError> {
        Ok(self.dist_from_output(self.net.forward(obs)?.view()))
    }

    /// Back-propagates a gradient with respect to the distributions (recorded in `tape`) to the
    /// parameters, in the layout of [`GaussianPolicy::params`].
    pub fn vjp(&self, tape: &Tape<F>, g: &DistGrad) -> Result<Vec<f64>, PolicyError> {
        let (n, d) = (tape.output().nrows(), self.act_dim);
        if g.mean.dim() != (n, d) || g.log_std.dim() != (n, d) {
            return Err(PolicyError::Shape {
                what: "distribution gradient",
                expected: vec![n, d],
                found: g.mean.shape().to_vec(),
            });
        }
        let cot = match self.mode {
            LogStd::State => Array2::from_shape_fn((n, 2 * d), |(i, j)| {
                F::cast_from(if j < d { g.mean[[i, j]] } else { g.log_std[[i, j - d]] })
            }),
            LogStd::Free => g.mean.mapv(F::cast_from),
        };
        let mut grad = vec![F::zero(); self.net.num_params()];
        self.net.vjp_accumulate(tape, cot.view(), &mut grad, false)?;
        let mut out: Vec<f64> = grad.iter().map(|x| x.as_f64()).collect();
        if self.mode == LogStd::Free {
            out.extend(g.log_std.columns().into_iter().map(|c| c.sum()));
        }
        Ok(out)
    }

    /// The directional derivative of the distributions along a parameter tangent `v` (layout of
    /// [`GaussianPolicy::params`]), at the parameters `tape` was recorded with.
    pub fn jvp(&self, tape: &Tape<F>, v: &[f64]) -> Result<DistGrad, PolicyError> {
        if v.len() != self.num_params() {
            return Err(PolicyError::Shape {
                what: "parameter tangent",
                expected: vec![self.num_params()],
                found: vec![v.len()],
            });
        }
        let n_net = self.net.num_params();
        let tv: Vec<F> = v[..n_net].iter().map(|&x| F::cast_from(x)).collect();
        let jv = self.net.jvp(tape, &tv, None)?;
        let d = self.act_dim;
        let mean = jv.slice(s![.., ..d]).mapv(|x| x.as_f64());
        let log_std = match self.mode {
            LogStd::State => jv.slice(s![.., d..2 * d]).mapv(|x| x.as_f64()),
            LogStd::Free => Array2::from_shape_fn((jv.nrows(), d), |(_, j)| v[n_net + j]),
        };
        Ok(DistGrad { mean, log_std })
    }

    /// The Fisher-vector product `(1/n) Σ Jᵢᵀ Mᵢ Jᵢ v`, exactly: `M` is the Gaussian's Fisher in
    /// (mean, log-std), `diag(1/σ², 2)`, and `J` the network's Jacobian at the parameters of
    /// `tape` (whose distributions are `dist`). It is the Hessian of the mean
    /// `KL(π_old || π_θ)` at `θ = θ_old` (eq. 2 of the paper, TRPO's constraint).
    ///
    /// The network's tangent and backward passes run tile by tile
    /// ([`SetNetwork::jvp_vjp_accumulate`]), each tile's `M J v` formed between them: the same
    /// result as [`GaussianPolicy::jvp`] then [`GaussianPolicy::vjp`], bit for bit, in one pass
    /// over the tape.
    pub fn fisher_vector_product(
        &self,
        tape: &Tape<F>,
        dist: &DiagGaussian,
        v: &[f64],
    ) -> Result<Vec<f64>, PolicyError> {
        if v.len() != self.num_params() {
            return Err(PolicyError::Shape {
                what: "parameter tangent",
                expected: vec![self.num_params()],
                found: vec![v.len()],
            });
        }
        let (rows, d) = (tape.output().nrows(), self.act_dim);
        if dist.log_std.dim() != (rows, d) {
            return Err(PolicyError::Shape {
                what: "distribution",
                expected: vec![rows, d],
                found: dist.log_std.shape().to_vec(),
            });
        }
        let n = rows.max(1) as f64;
        let inv_var = dist.log_std.mapv(|ls| (-2.0 * ls).exp());
        let n_net = self.net.num_params();
        let tv: Vec<F> = v[..n_net].iter().map(|&x| F::cast_from(x)).collect();
        let out = self.net.output_dim();
        let state = self.mode == LogStd::State;
        // M = diag(1/σ², 2) of each sample's (mean, log-std) tangent, over the batch size
        let fisher = |first: usize, jv: &[F], cot: &mut [F]| {
            for (r, (jr, cr)) in jv.chunks_exact(out).zip(cot.chunks_exact_mut(out)).enumerate() {
                for j in 0..d {
                    cr[j] = F::cast_from(jr[j].as_f64() * inv_var[[first + r, j]] / n);
                    if state {
                        cr[d + j] = F::cast_from(jr[d + j].as_f64() * (2.0 / n));
                    }
                }
            }
        };
        let mut grad = vec![F::zero(); n_net];
        self.net.jvp_vjp_accumulate(tape, &tv, fisher, &mut grad)?;
        let mut result: Vec<f64> = grad.iter().map(|x| x.as_f64()).collect();
        if !state {
            // the free log-std's tangent is the same for every sample
            let log_std = Array2::from_shape_fn((rows, d), |(_, j)| v[n_net + j]) * (2.0 / n);
            result.extend(log_std.columns().into_iter().map(|c| c.sum()));
        }
        Ok(result)
    }

    /// The policy as safetensors bytes: the network's file (loadable by
    /// [`SetNetwork::from_safetensors`]) with the action dimension, the variant and a free log-std
    /// under the metadata key `swarm_bench.policy`.
    pub fn to_safetensors(&self) -> Result<Vec<u8>, PolicyError> {
        self.to_safetensors_with_metadata(HashMap::new())
    }

    /// [`GaussianPolicy::to_safetensors`] with extra metadata entries (as
    /// [`SetNetwork::to_safetensors_with_metadata`]; the policy's own key is reserved).
    pub fn to_safetensors_with_metadata(
        &self,
        mut extra: HashMap<String, String>,
    ) -> Result<Vec<u8>, PolicyError> {
        // JSON has no infinity: a file written with one would not load again
        for (i, x) in self.log_std.iter().enumerate() {
            check_log_std(|| format!("log_std[{i}]"), x.as_f64())?;
        }
        if extra.contains_key(POLICY_META_KEY) {
            return Err(PolicyError::File(format!(
                "metadata key {POLICY_META_KEY:?} is reserved for the policy"
            )));
        }
        let meta = PolicyMeta {
            act_dim: self.act_dim,
            log_std_mode: self.mode,
            log_std: self.log_std.iter().map(|x| x.as_f64()).collect(),
            obs_norm: self.obs_norm.clone(),
        };
        extra
            .insert(POLICY_META_KEY.to_string(), serde_json::to_string(&meta).expect("plain data"));
        Ok(self.net.to_safetensors_with_metadata(extra)?)
    }

    /// Reads [`GaussianPolicy::to_safetensors`] bytes.
    pub fn from_safetensors(bytes: &[u8]) -> Result<Self, PolicyError> {
        let net = SetNetwork::from_safetensors(bytes)?;
        let meta = dme::params::read_metadata(bytes)?;
        let text = meta.get(POLICY_META_KEY).ok_or_else(|| {
            PolicyError::File(format!("no {POLICY_META_KEY} metadata: not a policy file"))
        })?;
        let m: PolicyMeta = serde_json::from_str(text)
            .map_err(|e| PolicyError::File(format!("bad {POLICY_META_KEY} metadata: {e}")))?;
        let mut p = GaussianPolicy::new(net, m.act_dim, m.log_std_mode, 0.0)?;
        if m.log_std.len() != p.log_std.len() {
            return Err(PolicyError::File(format!(
                "the free log-std has {} values, {} needed",
                m.log_std.len(),
                p.log_std.len()
            )));
        }
        for (i, &x) in m.log_std.iter().enumerate() {
            check_log_std(|| format!("policy file: log_std[{i}]"), x)?;
        }
        p.log_std = m.log_std.iter().map(|&x| F::cast_from(x)).collect();
        p.set_obs_norm(m.obs_norm).map_err(|e| PolicyError::File(e.to_string()))?;
        Ok(p)
    }
}

const POLICY_META_KEY: &str = "swarm_bench.policy";

#[derive(Serialize, Deserialize)]
struct PolicyMeta {
    act_dim: usize,
    log_std_mode: LogStd,
    log_std: Vec<f64>,
    // absent from the files of policies without it, which keep their bytes
    #[serde(default, skip_serializing_if = "Option::is_none")]
    obs_norm: Option<ObsNormalizer>,
}

impl GaussianPolicy<f32> {
    /// `obs` as the network takes it: normalised by the policy's statistics, if it has them.
    pub fn normalize<'a>(
        &self,
        obs: &'a NetworkInput<f32>,
    ) -> Result<Cow<'a, NetworkInput<f32>>, PolicyError> {
        Ok(match &self.obs_norm {
            Some(n) => Cow::Owned(n.apply(obs)?),
            None => Cow::Borrowed(obs),
        })
    }
    /// Folds raw observations into the statistics (nothing without them).
    pub fn observe(&mut self, obs: &NetworkInput<f32>) -> Result<(), PolicyError> {
        if let Some(n) = &mut self.obs_norm {
            n.update(obs)?;
        }
        Ok(())
    }
}
