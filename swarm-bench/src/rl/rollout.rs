//! Collecting a batch: many environments ([`TrainEnv`]) stepped in parallel, the agents of all
//! of them observed as one dme batch (one sample per agent) for a single policy forward pass,
//! and the recorded agents' samples linked into per-agent trajectories for GAE.

use crate::rl::env::{Feedback, SampleError, TrainEnv};
use crate::rl::gae::{Next, TimeLimit};
use crate::rl::policy::GaussianPolicy;
use crate::sim::env::step_all;
use dme::{NetworkInput, Workspace};
use ndarray::Array2;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// One environment with the bookkeeping that survives across batches (and checkpoints).
pub struct Slot {
    /// The env.
    pub env: Box<dyn TrainEnv>,
    /// The state below.
    pub state: SlotState,
}

impl Slot {
    /// Resets the env and starts the bookkeeping of its next episode, drawing the `record`
    /// agents recorded in it.
    pub fn restart_episode<R: Rng + ?Sized>(
        &mut self,
        record: usize,
        rng: &mut R,
    ) -> Result<(), SampleError> {
        self.env.reset()?;
        self.state = SlotState {
            recorded: choose_recorded(self.env.n_agents(), record, rng),
            episode_return: 0.0,
            episode_length: 0,
        };
        Ok(())
    }
}

/// Per-env bookkeeping between batches.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SlotState {
    /// The agents recorded for training in this episode.
    pub recorded: Vec<usize>,
    /// Reward summed so far in this episode.
    pub episode_return: f64,
    /// Steps so far in this episode.
    pub episode_length: usize,
}

/// Draws the `k` agents (of `n`) recorded in an episode; all of them when `n <= k`.
pub fn choose_recorded<R: Rng + ?Sized>(n: usize, k: usize, rng: &mut R) -> Vec<usize> {
    if n <= k {
        return (0..n).collect();
    }
    let mut idx: Vec<usize> = (0..n).collect();
    for i in 0..k {
        idx.swap(i, rng.random_range(i..n));
    }
    let mut out = idx[..k].to_vec();
    out.sort_unstable();
    out
}

/// A collected batch: the recorded agents' samples in time order.
pub struct Batch {
    /// Observations (one sample per recorded agent and step).
    pub obs: NetworkInput<f32>,
    /// With a centralised critic: the global state of every env step (one sample each), and
    /// for every sample the index of its step's state.
    pub states: Option<(NetworkInput<f32>, Vec<usize>)>,
    /// Actions taken, `[n, act_dim]`.
    pub actions: Array2<f64>,
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Trajectory links; `Bootstrap` carries an index into `bootstrap_obs` here.
    pub links: Vec<Next<usize>>,
    /// Observations (global states with a centralised critic) whose values bootstrap cut
    /// trajectories.
    pub bootstrap_obs: Option<NetworkInput<f32>>,
    /// Returns of the episodes that ended during the batch.
    pub episode_returns: Vec<f64>,
    /// Their lengths.
    pub episode_lengths: Vec<usize>,
    /// Mean pairwise object distance at their ends (swarm tasks with objects).
    pub final_pair_distances: Vec<f64>,
    /// Env steps taken.
    pub env_steps: usize,
}

impl Batch {
    /// The links with bootstrap values filled in.
    pub fn resolve(&self, bootstrap_values: &[f64]) -> Vec<Next> {
        self.links
            .iter()
            .map(|l| match *l {
                Next::Sample(j) => Next::Sample(j),
                Next::Bootstrap(i) => Next::Bootstrap(bootstrap_values[i]),
                Next::Terminal => Next::Terminal,
            })
            .collect()
    }
}

/// Steps every slot `steps` times with actions sampled from `policy` (noise from `rng`, drawn
/// in sample order, so results do not depend on the thread count), recording at most
/// `record` agents per episode; with `central`, also every step's global state.
pub fn collect(
    slots: &mut [Slot],
    policy: &mut GaussianPolicy<f32>,
    steps: usize,
    record: usize,
    time_limit: TimeLimit,
    central: bool,
    rng: &mut impl Rng,
) -> Result<Batch, SampleError> {
    let act_dim = policy.act_dim();
    let mut buffer = RolloutBuffer::new(slots.len(), act_dim, central);
    let parallel = slots.iter().any(|s| s.env.heavy());
    let workspaces: Vec<std::sync::Mutex<Workspace<f32>>> =
        slots.iter().map(|_| std::sync::Mutex::new(Workspace::new())).collect();
    let mut noise: Vec<f64> = Vec::new();
    let mut noise_at: Vec<usize> = Vec::with_capacity(slots.len() + 1);
    for _ in 0..steps {
        // the action noise of every agent, drawn in sample order before the parallel stage, so
        // that results do not depend on the thread count
        noise.clear();
        noise_at.clear();
        for slot in slots.iter() {
            noise_at.push(noise.len());
            noise.extend(
                (0..slot.env.n_agents() * act_dim).map(|_| rng.sample::<f64, _>(StandardNormal)),
            );
        }
        noise_at.push(noise.len());
        // each env observes, acts with the policy and steps in one task: one hand-off per step
        let acting = &*policy;
        let stepped: Vec<Stepped> =
            step_all(slots, parallel, |e, s| -> Result<Stepped, SampleError> {
                let raw = s.env.observe()?;
                let obs = acting.normalize(&raw)?;
                let state = if central { Some(s.env.global_state()?) } else { None };
                let mut ws = workspaces[e].lock().expect("one task per env");
                let dist = acting.dist_from_output(acting.net().forward_with(&obs, &mut ws)?);
                let eps = &noise[noise_at[e]..noise_at[e + 1]];
                let actions: Vec<f32> = (0..obs.batch_size() * act_dim)
                    .map(|k| {
                        let (i, d) = (k / act_dim, k % act_dim);
                        (dist.mean[[i, d]] + dist.log_std[[i, d]].exp() * eps[k]) as f32
                    })
                    .collect();
                let feedback = s.env.advance(&actions)?;
                let recorded = obs.select(&s.state.recorded)?;
                // the raw observations, for the statistics after this parallel stage
                let raw = acting.obs_norm().map(|_| raw);
                Ok(Stepped { recorded, raw, state, actions, feedback })
            })?;
        // the statistics take in this step's observations env by env, in a fixed order
        for st in &stepped {
            if let Some(raw) = &st.raw {
                policy.observe(raw)?;
            }
        }
        let acting = &*policy;
        for (e, st) in stepped.into_iter().enumerate() {
            let feedback = st.feedback;
            let slot = &mut slots[e];
            buffer.push(e, &slot.state.recorded, st);
            slot.state.episode_return += feedback.reward;
            slot.state.episode_length += 1;
            if feedback.truncated {
                buffer.end_episode(&slot.state, feedback);
                let boot = match time_limit {
                    TimeLimit::Bootstrap => Some(bootstrap_input(
                        acting,
                        slot.env.as_mut(),
                        &slot.state.recorded,
                        central,
                    )?),
                    TimeLimit::Terminal => None,
                };
                buffer.cut(e, boot);
                slot.restart_episode(record, rng)?;
            }
        }
    }
    // the batch ends mid-episode: bootstrap every open trajectory from its current state
    for (e, slot) in slots.iter_mut().enumerate() {
        if buffer.is_open(e) {
            let boot = bootstrap_input(policy, slot.env.as_mut(), &slot.state.recorded, central)?;
            buffer.cut(e, Some(boot));
        }
    }
    buffer.finish(steps * slots.len())
}

/// The samples of one batch as they are collected: [`RolloutBuffer::push`] appends a step of
/// one env's recorded agents and links each to its previous sample, [`RolloutBuffer::cut`]
/// ends the env's trajectories (bootstrapped or terminal), [`RolloutBuffer::finish`] makes the
/// [`Batch`].
struct RolloutBuffer {
    act_dim: usize,
    /// A centralised critic bootstraps every agent of an env from its one global state.
    central: bool,
    obs: Vec<NetworkInput<f32>>,
    states: Vec<NetworkInput<f32>>,
    state_of: Vec<usize>,
    actions: Vec<f64>,
    rewards: Vec<f64>,
    links: Vec<Next<usize>>,
    bootstrap: Vec<NetworkInput<f32>>,
    /// Samples in `bootstrap` so far.
    n_bootstrap: usize,
    /// Per env and recorded agent: the index of the agent's last sample in an open trajectory.
    last: Vec<Vec<Option<usize>>>,
    episode_returns: Vec<f64>,
    episode_lengths: Vec<usize>,
    final_pair_distances: Vec<f64>,
}

impl RolloutBuffer {
    fn new(n_envs: usize, act_dim: usize, central: bool) -> Self {
        RolloutBuffer {
            act_dim,
            central,
            obs: Vec::new(),
            states: Vec::new(),
            state_of: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            links: Vec::new(),
            bootstrap: Vec::new(),
            n_bootstrap: 0,
            last: vec![Vec::new(); n_envs],
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
            final_pair_distances: Vec::new(),
        }
    }

    /// Appends env `e`'s step: a sample per recorded agent (all rewarded alike), each the next
    /// of the agent's last sample.
    fn push(&mut self, e: usize, recorded: &[usize], step: Stepped) {
        let (act_dim, last) = (self.act_dim, &mut self.last[e]);
        last.resize(recorded.len(), None);
        for (k, &agent) in recorded.iter().enumerate() {
            let idx = self.rewards.len();
            if let Some(prev) = last[k].replace(idx) {
                self.links[prev] = Next::Sample(idx);
            }
            self.actions.extend(
                step.actions[agent * act_dim..(agent + 1) * act_dim].iter().map(|&x| x as f64),
            );
            self.rewards.push(step.feedback.reward);
            self.links.push(Next::Terminal);
        }
        if let Some(g) = step.state {
            self.state_of.extend(std::iter::repeat_n(self.states.len(), recorded.len()));
            self.states.push(g);
        }
        self.obs.push(step.recorded);
    }

    /// Records the statistics of an episode that ended.
    fn end_episode(&mut self, state: &SlotState, feedback: Feedback) {
        self.episode_returns.push(state.episode_return);
        self.episode_lengths.push(state.episode_length);
        if let Some(m) = feedback.metrics {
            self.final_pair_distances.push(m.mean_pairwise_distance as f64);
        }
    }

    /// Whether env `e` has a trajectory not yet cut.
    fn is_open(&self, e: usize) -> bool {
        self.last[e].iter().any(|l| l.is_some())
    }

    /// Cuts every open trajectory of env `e` at its last sample: bootstrapped from `boot` (the
    /// recorded agents' observations, or the global state with a centralised critic), or
    /// terminal without it.
    fn cut(&mut self, e: usize, boot: Option<NetworkInput<f32>>) {
        for (k, l) in self.last[e].iter_mut().enumerate() {
            if let Some(i) = l.take() {
                self.links[i] = match boot {
                    Some(_) => Next::Bootstrap(self.n_bootstrap + if self.central { 0 } else { k }),
                    None => Next::Terminal,
                };
            }
        }
        if let Some(b) = boot {
            self.n_bootstrap += b.batch_size();
            self.bootstrap.push(b);
        }
    }

    /// The batch of everything pushed, `env_steps` env steps.
    fn finish(self, env_steps: usize) -> Result<Batch, SampleError> {
        let concat =
            |parts: &[NetworkInput<f32>]| NetworkInput::concat(&parts.iter().collect::<Vec<_>>());
        let n = self.rewards.len();
        Ok(Batch {
            obs: concat(&self.obs)?,
            states: if self.central { Some((concat(&self.states)?, self.state_of)) } else { None },
            actions: Array2::from_shape_vec((n, self.act_dim), self.actions)
                .expect("act_dim per sample"),
            rewards: self.rewards,
            links: self.links,
            bootstrap_obs: if self.bootstrap.is_empty() {
                None
            } else {
                Some(concat(&self.bootstrap)?)
            },
            episode_returns: self.episode_returns,
            episode_lengths: self.episode_lengths,
            final_pair_distances: self.final_pair_distances,
            env_steps,
        })
    }
}

/// What one env's step in [`collect`] gives back: the recorded agents' observations, the global
/// state (centralised critic), every agent's action and the env's feedback.
struct Stepped {
    recorded: NetworkInput<f32>,
    raw: Option<NetworkInput<f32>>,
    state: Option<NetworkInput<f32>>,
    actions: Vec<f32>,
    feedback: Feedback,
}

/// What a cut trajectory bootstraps from: the recorded agents' observations (normalised as the
/// policy normalises them), or the env's global state for a centralised critic.
fn bootstrap_input(
    policy: &GaussianPolicy<f32>,
    env: &mut dyn TrainEnv,
    recorded: &[usize],
    central: bool,
) -> Result<NetworkInput<f32>, SampleError> {
    if central {
        return env.global_state();
    }
    let obs = env.observe()?.select(recorded)?;
    Ok(policy.normalize(&obs)?.into_owned())
}
