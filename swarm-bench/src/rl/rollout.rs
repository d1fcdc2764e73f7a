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
    pub fn restart_episode<R: Rng + ?Sized>(&mut self, record: usize, rng: &mut R) -> Result<(), SampleError> {
        self.env.reset()?;
        self.state = SlotState { recorded: choose_recorded(self.env.n_agents(), record, rng), episode_return: 0.0, episode_length: 0 };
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
    policy: &GaussianPolicy<f32>,
    steps: usize,
    record: usize,
    time_limit: TimeLimit,
    central: bool,
    rng: &mut impl Rng,
) -> Result<Batch, SampleError> {
    let act_dim = policy.act_dim();
    let mut parts: Vec<NetworkInput<f32>> = Vec::with_capacity(steps * slots.len());
    let mut boot_parts: Vec<NetworkInput<f32>> = Vec::new();
    let (mut states, mut state_of): (Vec<NetworkInput<f32>>, Vec<usize>) = (Vec::new(), Vec::new());
    let mut n_boot = 0usize;
    let (mut actions, mut rewards, mut links) = (Vec::new(), Vec::new(), Vec::new());
    let mut last: Vec<Vec<Option<usize>>> = slots.iter().map(|s| vec![None; s.state.recorded.len()]).collect();
    let (mut episode_returns, mut episode_lengths, mut final_pair_distances) = (Vec::new(), Vec::new(), Vec::new());
    let parallel = slots.iter().any(|s| s.env.heavy());

    // cuts every recorded trajectory of slot e at its last sample (a centralised critic's one
    // bootstrap state serves every agent)
    let cut =
        |e: usize, last: &mut [Vec<Option<usize>>], links: &mut Vec<Next<usize>>, boot: Option<&NetworkInput<f32>>, n_boot: &mut usize| {
            for (k, l) in last[e].iter_mut().enumerate() {
                if let Some(i) = l.take() {
                    links[i] = match boot {
                        Some(_) => Next::Bootstrap(*n_boot + if central { 0 } else { k }),
                        None => Next::Terminal,
                    };
                }
            }
            if let Some(b) = boot {
                *n_boot += b.batch_size();
            }
        };

    let workspaces: Vec<std::sync::Mutex<Workspace<f32>>> = slots.iter().map(|_| std::sync::Mutex::new(Workspace::new())).collect();
    let mut noise: Vec<f64> = Vec::new();
    let mut noise_at: Vec<usize> = Vec::with_capacity(slots.len() + 1);
    for _ in 0..steps {
        // the action noise of every agent, drawn in sample order before the parallel stage, so
        // that results do not depend on the thread count
        noise.clear();
        noise_at.clear();
        for slot in slots.iter() {
            noise_at.push(noise.len());
            noise.extend((0..slot.env.n_agents() * act_dim).map(|_| rng.sample::<f64, _>(StandardNormal)));
        }
        noise_at.push(noise.len());
        // each env observes, acts with the policy and steps in one task: one hand-off per step
        let stepped: Vec<Stepped> = step_all(slots, parallel, |e, s| -> Result<Stepped, SampleError> {
            let obs = s.env.observe()?;
            let state = if central { Some(s.env.global_state()?) } else { None };
            let mut ws = workspaces[e].lock().expect("one task per env");
            let dist = policy.dist_from_output(policy.net().forward_with(&obs, &mut ws)?);
            let eps = &noise[noise_at[e]..noise_at[e + 1]];
            let actions: Vec<f32> = (0..obs.batch_size() * act_dim)
                .map(|k| {
                    let (i, d) = (k / act_dim, k % act_dim);
                    (dist.mean[[i, d]] + dist.log_std[[i, d]].exp() * eps[k]) as f32
                })
                .collect();
            let feedback = s.env.advance(&actions)?;
            Ok(Stepped { recorded: obs.select(&s.state.recorded)?, state, actions, feedback })
        })?;
        let feedback: Vec<Feedback> = stepped.iter().map(|st| st.feedback).collect();
        for (e, st) in stepped.into_iter().enumerate() {
            let slot = &slots[e];
            for (k, &agent) in slot.state.recorded.iter().enumerate() {
                let idx = rewards.len();
                if let Some(prev) = last[e][k].replace(idx) {
                    links[prev] = Next::Sample(idx);
                }
                actions.extend(st.actions[agent * act_dim..(agent + 1) * act_dim].iter().map(|&x| x as f64));
                rewards.push(0.0);
                links.push(Next::Terminal);
            }
            if let Some(g) = st.state {
                state_of.extend(std::iter::repeat_n(states.len(), slot.state.recorded.len()));
                states.push(g);
            }
            parts.push(st.recorded);
        }
        let step_base = rewards.len() - slots.iter().map(|s| s.state.recorded.len()).sum::<usize>();
        let mut r0 = step_base;
        for (e, fb) in feedback.iter().enumerate() {
            let k = slots[e].state.recorded.len();
            rewards[r0..r0 + k].iter_mut().for_each(|r| *r = fb.reward);
            r0 += k;
            let st = &mut slots[e].state;
            st.episode_return += fb.reward;
            st.episode_length += 1;
            if fb.truncated {
                episode_returns.push(st.episode_return);
                episode_lengths.push(st.episode_length);
                if let Some(m) = fb.metrics {
                    final_pair_distances.push(m.mean_pairwise_distance as f64);
                }
                let boot = match time_limit {
                    TimeLimit::Bootstrap => Some(bootstrap_input(slots[e].env.as_mut(), &slots[e].state.recorded, central)?),
                    TimeLimit::Terminal => None,
                };
                cut(e, &mut last, &mut links, boot.as_ref(), &mut n_boot);
                boot_parts.extend(boot);
                slots[e].restart_episode(record, rng)?;
                last[e] = vec![None; slots[e].state.recorded.len()];
            }
        }
    }
    // the batch ends mid-episode: bootstrap every open trajectory from its current state
    for e in 0..slots.len() {
        if last[e].iter().any(|l| l.is_some()) {
            let boot = bootstrap_input(slots[e].env.as_mut(), &slots[e].state.recorded, central)?;
            cut(e, &mut last, &mut links, Some(&boot), &mut n_boot);
            boot_parts.push(boot);
        }
    }
    let obs = NetworkInput::concat(&parts.iter().collect::<Vec<_>>())?;
    let n = rewards.len();
    let bootstrap_obs = if boot_parts.is_empty() { None } else { Some(NetworkInput::concat(&boot_parts.iter().collect::<Vec<_>>())?) };
    let states = if central { Some((NetworkInput::concat(&states.iter().collect::<Vec<_>>())?, state_of)) } else { None };
    Ok(Batch {
        obs,
        states,
        actions: Array2::from_shape_vec((n, act_dim), actions).expect("act_dim per sample"),
        rewards,
        links,
        bootstrap_obs,
        episode_returns,
        episode_lengths,
        final_pair_distances,
        env_steps: steps * slots.len(),
    })
}

/// What one env's step in [`collect`] gives back: the recorded agents' observations, the global
/// state (centralised critic), every agent's action and the env's feedback.
struct Stepped {
    recorded: NetworkInput<f32>,
    state: Option<NetworkInput<f32>>,
    actions: Vec<f32>,
    feedback: Feedback,
}

/// What a cut trajectory bootstraps from: the recorded agents' observations, or the env's
/// global state for a centralised critic.
fn bootstrap_input(env: &mut dyn TrainEnv, recorded: &[usize], central: bool) -> Result<NetworkInput<f32>, SampleError> {
    if central {
        env.global_state()
    } else {
        Ok(env.observe()?.select(recorded)?)
    }
}
