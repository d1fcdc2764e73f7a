//! Two defects of the original code, as opt-in variants for reproducing its results
//! (`network.defect`; the default `"none"` is the correct network). Both sit on the path of the
//! paper's first finding, that a mean embedding of the objects prevents learning to push.
//!
//! - `"batch-divisor-mean"`: the original's masked mean divided each sample's sum of valid
//!   object rows by the valid rows of the *whole batch* it was called on, not the sample's.
//!   Every push sample sees all its objects, so the object mean comes out divided by the
//!   batch's sample count `B`; here the object set's mean is scaled by `1 / B`
//!   ([`dme::SetNetwork::set_mean_scale`]) with the `B` the original had at each call, in the
//!   policy and the value network as it did:
//!   - acting (sampling, evaluation, rendering) and the values GAE uses, which the original
//!     computed while acting: one env's agents (its `act` took one env's observations);
//!   - the policy step (surrogate, gradient, line search): [`ORIGINAL_WORKER_BATCH`], the
//!     samples of one of its MPI workers; its Fisher-vector products took every `fvp_every`-th
//!     of them, `ceil(32,768 / fvp_every)` (6,554 at the default 5);
//!   - the value fit: one minibatch of one worker (`trpo.value_minibatch`, else 64: a config
//!     whose `value_steps_per_epoch` stands for the workers' averaged gradients still had
//!     calls of 64 in each worker).
//! - `"raw-object-rows"`: the original's object branch tested the *agents'* pooling for its
//!   softmax case, so a softmax object embedding under mean or max agents fell through to no
//!   embedding: the object rows went raw, in the world's object order, into the concatenation.
//!   Here each object is a set input of one row with no feature layers (`object0`, `object1`,
//!   ...), which pools to that row. It needs the objects pooled by softmax and the agents not,
//!   the only cells the original fed this way, and a fixed object count.

use super::{Architecture, Critic, TrainParams};
use crate::rl::policy::{GaussianPolicy, PolicyError};
use crate::rl::trpo::StepMeanScales;
use crate::rl::value::ORIGINAL_MINIBATCH;
use crate::sim::scenario::Count;
use dme::{Pooling, SetNetwork};
use serde::{Deserialize, Serialize};

/// A defect of the original code to reproduce (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Defect {
    /// The correct networks.
    #[default]
    None,
    /// The object mean divided by the call's batch size as well.
    BatchDivisorMean,
    /// The object rows, unembedded, in the concatenation.
    RawObjectRows,
}

impl Defect {
    /// Whether this is the correct network (the config leaves the key out then).
    pub fn is_none(&self) -> bool {
        *self == Defect::None
    }
}

/// The samples of one MPI worker in the original's TRPO batch: the `B` of its policy step.
pub const ORIGINAL_WORKER_BATCH: usize = 32_768;

/// The set input the batch-divisor defect scales.
pub const OBJECTS: &str = "objects";

/// The `B` of each call of a batch-divisor run (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BatchDivisor {
    /// Acting and the values GAE uses: one env's agents.
    pub acting: usize,
    /// The policy step: [`ORIGINAL_WORKER_BATCH`].
    pub policy_step: usize,
    /// The Fisher-vector products: every `fvp_every`-th sample of the policy step's.
    pub fisher: usize,
    /// The value fit: one minibatch.
    pub value_fit: usize,
}

/// How a run's networks scale the object mean in each kind of call: by 1 (the correct
/// networks), or by `1 / B` with the original's `B` of that call ([`BatchDivisor`]). The
/// checked config makes it once ([`super::TrainConfig::defect_scales`]); the trainer and
/// [`super::RunDir::load`] apply it, and nothing else sets a mean scale.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DefectScales(Option<BatchDivisor>);

impl DefectScales {
    /// The scales of a config (checked by [`check`] first).
    pub(super) fn of(params: &TrainParams) -> DefectScales {
        if params.network.defect != Defect::BatchDivisorMean {
            return DefectScales(None);
        }
        let acting = params.env.scenario.as_ref().map_or(1, |s| s.max_counts().0);
        let fvp_every = params.trpo.fvp_every.max(1);
        // one worker's minibatch: where `value_steps_per_epoch` stands for the original's
        // workers averaging their minibatch gradients, each worker's call still had 64 samples
        let value_fit = params.trpo.value_minibatch.unwrap_or(ORIGINAL_MINIBATCH);
        let fisher = ORIGINAL_WORKER_BATCH.div_ceil(fvp_every);
        DefectScales(Some(BatchDivisor {
            acting,
            policy_step: ORIGINAL_WORKER_BATCH,
            fisher,
            value_fit,
        }))
    }

    /// The batch sizes of a batch-divisor run, `None` for other runs.
    pub fn batch_divisor(&self) -> Option<BatchDivisor> {
        self.0
    }

    /// Both networks as they act (sampling, evaluation, the values GAE uses).
    pub fn act(
        &self,
        policy: &mut GaussianPolicy<f32>,
        value: &mut SetNetwork<f32>,
    ) -> Result<(), PolicyError> {
        self.act_policy(policy)?;
        if let Some(b) = self.0 {
            value.set_mean_scale(OBJECTS, 1.0 / b.acting as f64)?;
        }
        Ok(())
    }

    /// The policy as it acts.
    pub fn act_policy(&self, policy: &mut GaussianPolicy<f32>) -> Result<(), PolicyError> {
        match self.0 {
            Some(b) => policy.set_mean_scale(OBJECTS, 1.0 / b.acting as f64),
            None => Ok(()),
        }
    }

    /// What the policy step sets on the policy: its own scale, the Fisher-vector products',
    /// and the acting one it leaves the policy with.
    pub fn policy_step(&self) -> Option<StepMeanScales> {
        self.0.map(|b| StepMeanScales {
            set: OBJECTS.into(),
            step: 1.0 / b.policy_step as f64,
            fisher: 1.0 / b.fisher as f64,
            acting: 1.0 / b.acting as f64,
        })
    }

    /// Runs the value fit `fit` on `value` with the fit's scale, and leaves the fitted network
    /// acting.
    pub fn fit_value<T, E: From<dme::Error>>(
        &self,
        value: &mut SetNetwork<f32>,
        fit: impl FnOnce(&mut SetNetwork<f32>) -> Result<T, E>,
    ) -> Result<T, E> {
        let Some(b) = self.0 else { return fit(value) };
        value.set_mean_scale(OBJECTS, 1.0 / b.value_fit as f64)?;
        let out = fit(value)?;
        value.set_mean_scale(OBJECTS, 1.0 / b.acting as f64)?;
        Ok(out)
    }
}

/// The object count of a raw-object-rows run (`None` for other runs).
pub(super) fn raw_object_count(params: &TrainParams) -> Option<usize> {
    (params.network.defect == Defect::RawObjectRows)
        .then(|| params.env.scenario.as_ref().map_or(0, |s| s.max_counts().1))
}

/// Why this config's defect cannot be reproduced, if it cannot (see the module docs).
pub(super) fn check(params: &TrainParams) -> Result<(), String> {
    let n = &params.network;
    let key = match n.defect {
        Defect::None => return Ok(()),
        Defect::BatchDivisorMean => "network.defect = \"batch-divisor-mean\"",
        Defect::RawObjectRows => "network.defect = \"raw-object-rows\"",
    };
    let Some(s) = params.env.scenario.as_ref() else {
        return Err(format!("{key} needs a swarm env"));
    };
    if n.architecture != Architecture::Dme {
        return Err(format!("{key} needs network.architecture = \"dme\""));
    }
    if n.critic != Critic::Local {
        return Err(format!(
            "{key} needs network.critic = \"local\", the original's value network"
        ));
    }
    match n.defect {
        Defect::BatchDivisorMean => {
            if !n.objects_pooling.contains(&Pooling::Mean) {
                return Err(format!(
                    "{key} divides the objects' mean: network.objects_pooling must \
                    include \"mean\""
                ));
            }
            if !matches!(s.agents.count, Count::Fixed(_)) {
                return Err(format!(
                    "{key} needs a fixed agent count (acting divides by one env's agents)"
                ));
            }
        }
        Defect::RawObjectRows => {
            if n.objects_pooling != [Pooling::Softmax]
                || n.agents_pooling.contains(&Pooling::Softmax)
            {
                return Err(format!(
                    "{key} is the original's fall-through for objects pooled by softmax under \
                     agents pooled otherwise: \
                     it needs network.objects_pooling = \"softmax\" and no softmax in \
                     network.agents_pooling"
                ));
            }
            if s.objects.iter().any(|o| !matches!(o.count, Count::Fixed(_))) {
                return Err(format!("{key} needs a fixed object count (one input per object)"));
            }
            if s.max_counts().1 == 0 {
                return Err(format!("{key} needs at least one object"));
            }
        }
        Defect::None => {}
    }
    Ok(())
}
