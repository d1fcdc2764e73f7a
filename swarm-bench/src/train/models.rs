//! The networks a config describes (Fig. 4 of the paper): M-embeddings of the agent and object
//! sets plus proprioception for DME policies, or the flat padded observation through an MLP;
//! the policy's `[mean | log_std]` head and the value function's single output.

use super::{Architecture, Critic, EnvKind, TrainError, TrainParams};
use crate::rl::env::{raw_object_names, SwarmTrainEnv};
use crate::rl::policy::LogStd;
use dme::{Activation, EmbeddingSpec, FlatSpec, HeadSpec, Init, Pooling, Poolings, SetNetworkSpec};

/// Width of one agent's action: the policy's mean.
pub(super) fn act_dim(params: &TrainParams) -> usize {
    match params.env.kind {
        EnvKind::Swarm => 2,
        EnvKind::Pendulum => 1,
    }
}

/// The spec of either network of `params`: `output_dim` outputs initialised by `output_init`.
fn spec(
    params: &TrainParams,
    output_dim: usize,
    output_init: Init,
    is_value: bool,
) -> Result<SetNetworkSpec, TrainError> {
    let n = &params.network;
    // mean and softmax features use leaky ReLU (slope 0.2), max uses ReLU
    let embedding = |name: &str, dim: usize, pooling: Poolings| {
        let act = if pooling.iter().all(|p| *p == Pooling::Max) {
            Activation::Relu
        } else {
            Activation::LEAKY_RELU
        };
        EmbeddingSpec::new(name, dim, n.phi.clone(), pooling)
            .with_activation(act)
            .with_beta_init(n.beta_init)
    };
    let mut spec = match (n.architecture, &params.env.scenario) {
        (_, Some(s)) if is_value && n.critic == Critic::Central => {
            // the global state: agents and objects in the world frame, no proprioception
            let observe = s.observe_config()?;
            SetNetworkSpec {
                sets: vec![
                    embedding("agents", observe.global_agent_dim(), n.agents_pooling.clone()),
                    embedding("objects", observe.global_object_dim(), n.objects_pooling.clone()),
                ],
                flat: None,
                head: Some(HeadSpec {
                    activation: Activation::LEAKY_RELU,
                    ..HeadSpec::new(n.head.clone(), 1)
                }),
            }
        }
        (Architecture::Mlp, scenario) => {
            let input = match scenario {
                Some(s) => SwarmTrainEnv::flat_dim(s)?,
                None => 3,
            };
            let mut spec =
                SetNetworkSpec::mlp(input, n.mlp_hidden.clone(), n.mlp_activation, output_dim);
            // Xavier for tanh layers, as the original
            if let Some(h) = spec.head.as_mut() {
                h.init = Init::Xavier;
            }
            spec
        }
        (Architecture::Dme, Some(s)) => {
            let observe = s.observe_config()?;
            let mut sets = vec![embedding("agents", observe.agent_dim(), n.agents_pooling.clone())];
            match super::defect::raw_object_count(params) {
                // the original's fall-through: each object's row, unembedded (train::defect)
                Some(count) => sets.extend(raw_object_names(count).iter().map(|name| {
                    EmbeddingSpec::new(name, observe.object_dim(), vec![], vec![Pooling::Mean])
                })),
                None => {
                    sets.push(embedding("objects", observe.object_dim(), n.objects_pooling.clone()))
                }
            }
            SetNetworkSpec {
                sets,
                flat: Some(FlatSpec {
                    activation: Activation::LEAKY_RELU,
                    ..FlatSpec::new(observe.proprio_dim(), n.proprio.clone())
                }),
                head: Some(HeadSpec {
                    activation: Activation::LEAKY_RELU,
                    ..HeadSpec::new(n.head.clone(), output_dim)
                }),
            }
        }
        (Architecture::Dme, None) => {
            return Err(TrainError::Config(
                "network.architecture = \"dme\" needs a swarm env".into(),
            ))
        }
    };
    if let Some(h) = spec.head.as_mut() {
        h.output_init = output_init;
    }
    Ok(spec)
}

/// The policy network's spec: output `[mean | log_std]` or `mean`, head scaled 0.01.
pub(super) fn policy_spec(params: &TrainParams) -> Result<SetNetworkSpec, TrainError> {
    let out = match params.network.log_std {
        LogStd::State => 2 * act_dim(params),
        LogStd::Free => act_dim(params),
    };
    spec(params, out, Init::NormalizedColumns(0.01), false)
}

/// The value network's spec: the same architecture with one output, last layer scaled 0.1;
/// with `critic = "central"` on a swarm, M-embeddings of the global state's two sets
/// (Pendulum's one agent sees the whole state already).
pub(super) fn value_spec(params: &TrainParams) -> Result<SetNetworkSpec, TrainError> {
    spec(params, 1, Init::NormalizedColumns(0.1), true)
}
