//! A trained swarm policy acting on a world outside training (rendering, the episode page): its
//! mean action, and on request what each agent perceived and which sensed bodies its poolings
//! weighed.

use super::{TrainConfig, TrainError};
use crate::rl::env::SwarmObservation;
use crate::rl::policy::GaussianPolicy;
use dme::{NetworkInput, Pooling, Workspace};
use ndarray::Array2;

/// What every agent of a world perceived at one step, as [`SwarmActor::perceive`] reports it.
#[derive(Clone, Debug)]
pub struct Perception {
    /// The observation as sensed (before the policy's normalisation): sets `[agents, objects]`
    /// and the proprioception, sample `i` being agent `i`.
    pub sets: NetworkInput<f32>,
    /// The body behind each row of the agent set and of the object set
    /// ([`Observer::sources`](crate::sim::observe::Observer::sources)).
    pub sources: [Vec<u32>; 2],
    /// For the agent set and the object set, when the policy pools it: its poolings and the
    /// shares `[rows, poolings]` of each row ([`dme::SetNetwork::pooling_shares`]).
    pub shares: [Option<(Vec<Pooling>, Array2<f32>)>; 2],
}

/// Acts with a trained swarm policy's mean action on a world (for rendering).
pub struct SwarmActor {
    policy: GaussianPolicy<f32>,
    observer: crate::sim::observe::Observer,
    layout: SwarmObservation,
    max: (usize, usize),
    ws: Workspace<f32>,
}

impl SwarmActor {
    /// The actor of a swarm run's policy.
    pub fn new(config: &TrainConfig, policy: GaussianPolicy<f32>) -> Result<Self, TrainError> {
        let s = config.scenario().ok_or_else(|| TrainError::Config("not a swarm run".into()))?;
        Ok(SwarmActor {
            policy,
            observer: crate::sim::observe::Observer::new(s.observe_config()?),
            layout: config.observation(),
            max: s.max_counts(),
            ws: Workspace::new(),
        })
    }

    /// Every agent's mean action.
    /// Every agent's mean action and what each agent perceived: the same observation as
    /// [`SwarmActor::act`] (the sensing stream advances once), with the pooling shares of a set
    /// policy (none for the MLP, whose input is flat).
    pub fn perceive(
        &mut self,
        world: &crate::sim::world::World,
    ) -> Result<(Vec<[f32; 2]>, Perception), TrainError> {
        let sets = self.observer.observe(world.agents(), world.objects())?;
        let (a, o) = self.observer.sources();
        let sources = [a.to_vec(), o.to_vec()];
        let obs = self.layout.arrange(sets.clone(), self.observer.config(), self.max)?;
        let obs = self.policy.normalize(&obs)?;
        let net = self.policy.net();
        let d = self.policy.dist_from_output(net.forward_with(&obs, &mut self.ws)?);
        let actions = d.mean.rows().into_iter().map(|r| [r[0] as f32, r[1] as f32]).collect();
        let mut shares = [None, None];
        if !net.spec().sets.is_empty() {
            for (spec, s) in net.spec().sets.iter().zip(net.pooling_shares(&obs)?) {
                let slot = match spec.name.as_str() {
                    "agents" => 0,
                    "objects" => 1,
                    _ => continue, // the raw object rows of a defect run: one row each
                };
                shares[slot] = Some((spec.pooling.to_vec(), s));
            }
        }
        Ok((actions, Perception { sets, sources, shares }))
    }

    /// Every agent's mean action.
    pub fn act(&mut self, world: &crate::sim::world::World) -> Result<Vec<[f32; 2]>, TrainError> {
        let sets = self.observer.observe(world.agents(), world.objects())?;
        let obs = self.layout.arrange(sets, self.observer.config(), self.max)?;
        let obs = self.policy.normalize(&obs)?;
        let d = self.policy.dist_from_output(self.policy.net().forward_with(&obs, &mut self.ws)?);
        Ok(d.mean.rows().into_iter().map(|r| [r[0] as f32, r[1] as f32]).collect())
    }
}
