//! Collecting a batch: many environments stepped in parallel, the agents of all of them
//! observed as one dme batch (one sample per agent) for a single policy forward pass, and the
//! recorded agents' samples linked into per-agent trajectories for GAE.
//!
//! [`TrainEnv`] is what the trainer needs of an environment; [`SwarmTrainEnv`] (the Kilobot
//! worlds, set or flat observations) and [`PendulumTrainEnv`] implement it.

use crate::rl::gae::Next;
use crate::rl::pendulum::Pendulum;
use crate::rl::policy::GaussianPolicy;
use crate::rl::trpo::TimeLimit;
use crate::sim::env::{step_all, Env, EnvError};
use crate::sim::observe::{flat_padded, flat_padded_dim, ObserveConfig};
use crate::sim::scenario::Scenario;
use dme::{NetworkInput, Workspace};
use ndarray::Array2;
use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Errors while sampling.
#[derive(Debug, Error)]
pub enum SampleError {
    /// From an env.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// From a network.
    #[error(transparent)]
    Network(#[from] dme::Error),
    /// A snapshot could not be read.
    #[error("env snapshot: {0}")]
    Snapshot(String),
    /// A centralised critic on an env that has no global state.
    #[error("this env has no global state for a centralised critic")]
    NoGlobalState,
}

/// The trainer's view of an environment: every agent acts with the shared policy and all get
/// the same reward.
pub trait TrainEnv: Send {
    /// Agents in the current episode.
    fn n_agents(&self) -> usize;
    /// Width of one agent's action.
    fn act_dim(&self) -> usize;
    /// Every agent's observation (sample i is agent i).
    fn observe(&mut self) -> Result<NetworkInput<f32>, SampleError>;
    /// One step with `act_dim` values per agent (row-major): the reward and whether the time
    /// limit ended the episode. Like [`Env::advance`] it never resets: at an episode's end the
    /// state still shows it, and the caller calls [`TrainEnv::reset`].
    fn advance(&mut self, actions: &[f32]) -> Result<Feedback, SampleError>;
    /// Starts the next episode.
    fn reset(&mut self) -> Result<(), SampleError>;
    /// The whole state as bytes.
    fn snapshot(&self) -> Result<Vec<u8>, SampleError>;
    /// Restores [`TrainEnv::snapshot`] bytes.
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SampleError>;
    /// The whole state as one sample, for a centralised critic. Envs without one say so.
    fn global_state(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        Err(SampleError::NoGlobalState)
    }
    /// Whether a step costs enough to be worth a thread hand-off (microseconds, as a physics
    /// world does); cheap envs are stepped in order on one thread. Results are the same.
    fn heavy(&self) -> bool {
        true
    }
}

/// What one step reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feedback {
    /// The shared reward.
    pub reward: f64,
    /// The time limit ended the episode (as [`StepOutcome::truncated`](crate::sim::env::StepOutcome::truncated)).
    pub truncated: bool,
    /// How the objects lie after the step (swarm tasks with two or more objects).
    pub metrics: Option<crate::sim::task::TaskMetrics>,
}

/// How a swarm agent's observation is laid out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SwarmObservation {
    /// The agent and object sets plus proprioception, for DME policies (any counts).
    Sets,
    /// The original's flat padded vector, for the MLP baseline (counts up to the scenario's
    /// maxima).
    FlatPadded,
    /// The agent set, then each object's row as its own one-row set (`object0`, `object1`, ...,
    /// in the world's object order), plus proprioception: the original's unembedded object
    /// rows (`network.defect = "raw-object-rows"`, see [`crate::train::defect`]).
    RawObjectRows,
}

impl SwarmObservation {
    /// Lays out the observations of a world's agents (the sets `Observer::observe` gives) for a
    /// policy of this kind; `max` are the agent and object counts the flat layout pads to.
    pub fn arrange(self, sets: NetworkInput<f32>, observe: ObserveConfig, max: (usize, usize)) -> dme::Result<NetworkInput<f32>> {
        match self {
            SwarmObservation::Sets => Ok(sets),
            SwarmObservation::FlatPadded => NetworkInput::new(vec![], Some(flat_padded(&sets, observe, max.0, max.1)?)),
            SwarmObservation::RawObjectRows => raw_object_rows(sets),
        }
    }
}

/// The names of the one-row object inputs of [`SwarmObservation::RawObjectRows`].
pub fn raw_object_names(count: usize) -> Vec<String> {
    (0..count).map(|k| format!("object{k}")).collect()
}

/// `[agents, objects]` as `[agents, object0, object1, ...]`: row `k` of every sample's object
/// set becomes sample's only row of input `objectk`. Every sample must see the same objects.
fn raw_object_rows(sets: NetworkInput<f32>) -> dme::Result<NetworkInput<f32>> {
    let (Some(agents), Some(objects), 2) = (sets.set("agents"), sets.set("objects"), sets.sets().len()) else {
        return Err(dme::Error::Input(format!("raw object rows need the sets [agents, objects], got {:?}", sets.set_names())));
    };
    let n = objects.n_sets();
    let count = objects.n_rows().checked_div(n).unwrap_or(0);
    if (0..n).any(|i| objects.set_len(i) != count) {
        return Err(dme::Error::Input("raw object rows need every agent to see the same number of objects".into()));
    }
    let (d, rows) = (objects.dim(), objects.as_slice());
    let names = raw_object_names(count);
    let mut inputs = vec![("agents", agents.clone())];
    for (k, name) in names.iter().enumerate() {
        let mut values = Vec::with_capacity(n * d);
        for i in 0..n {
            values.extend_from_slice(&rows[(i * count + k) * d..(i * count + k + 1) * d]);
        }
        let x = ndarray::Array2::from_shape_vec((n, d), values).expect("whole rows");
        inputs.push((name.as_str(), dme::SetBatch::new(x, (0..=n).collect())?));
    }
    NetworkInput::new(inputs, sets.flat().map(|f| f.to_owned()))
}

/// A Kilobot env for training.
pub struct SwarmTrainEnv {
    env: Env,
    layout: SwarmObservation,
    observe: ObserveConfig,
    max: (usize, usize),
    buf: Vec<[f32; 2]>,
}

impl SwarmTrainEnv {
    /// The env of `scenario` seeded by `seed`.
    pub fn new(scenario: &Scenario, seed: u64, layout: SwarmObservation) -> Result<Self, SampleError> {
        let env = Env::new(scenario, seed)?;
        let observe = scenario.observe_config().map_err(EnvError::from)?;
        Ok(SwarmTrainEnv { env, layout, observe, max: scenario.max_counts(), buf: Vec::new() })
    }
    /// The wrapped env.
    pub fn env(&self) -> &Env {
        &self.env
    }
    /// Width of the flat padded observation of this scenario.
    pub fn flat_dim(scenario: &Scenario) -> Result<usize, SampleError> {
        let observe = scenario.observe_config().map_err(EnvError::from)?;
        let (a, o) = scenario.max_counts();
        Ok(flat_padded_dim(observe, a, o))
    }
}

impl TrainEnv for SwarmTrainEnv {
    fn n_agents(&self) -> usize {
        self.env.world().agents().len()
    }
    fn act_dim(&self) -> usize {
        2
    }
    fn observe(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        let sets = self.env.observe()?;
        Ok(self.layout.arrange(sets, self.observe, self.max)?)
    }
    fn advance(&mut self, actions: &[f32]) -> Result<Feedback, SampleError> {
        self.buf.clear();
        self.buf.extend(actions.chunks_exact(2).map(|a| [a[0], a[1]]));
        let out = self.env.advance(&self.buf)?;
        let metrics = (self.env.world().objects().len() >= 2).then_some(out.metrics);
        Ok(Feedback { reward: out.reward as f64, truncated: out.truncated, metrics })
    }
    fn reset(&mut self) -> Result<(), SampleError> {
        Ok(self.env.reset()?)
    }
    fn global_state(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        let w = self.env.world();
        Ok(crate::sim::observe::global_state(w.agents(), w.objects(), self.observe)?)
    }
    fn snapshot(&self) -> Result<Vec<u8>, SampleError> {
        Ok(self.env.snapshot()?)
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SampleError> {
        Ok(self.env.restore(bytes)?)
    }
}

/// Pendulum-v1 for training: one agent, flat observation `(cos θ, sin θ, θ̇)`.
pub struct PendulumTrainEnv(pub Pendulum);

impl TrainEnv for PendulumTrainEnv {
    fn n_agents(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn observe(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        let o = self.0.observation().map(|x| x as f32);
        Ok(NetworkInput::new(vec![], Some(Array2::from_shape_vec((1, 3), o.to_vec()).expect("3 values")))?)
    }
    fn advance(&mut self, actions: &[f32]) -> Result<Feedback, SampleError> {
        let (reward, truncated) = self.0.step(actions[0] as f64);
        Ok(Feedback { reward, truncated, metrics: None })
    }
    fn reset(&mut self) -> Result<(), SampleError> {
        self.0.reset();
        Ok(())
    }
    fn snapshot(&self) -> Result<Vec<u8>, SampleError> {
        postcard::to_stdvec(&self.0).map_err(|e| SampleError::Snapshot(e.to_string()))
    }
    fn restore(&mut self, bytes: &[u8]) -> Result<(), SampleError> {
        let p: Pendulum = postcard::from_bytes(bytes).map_err(|e| SampleError::Snapshot(e.to_string()))?;
        // theta grows without bound over an episode (it is wrapped only for the cost): at most
        // 200 steps of 8 rad/s x 0.05 s from [-pi, pi]
        let theta_max = std::f64::consts::PI + crate::rl::pendulum::MAX_SPEED * crate::rl::pendulum::DT * p.t as f64 + 1e-6;
        if p.t > crate::rl::pendulum::EPISODE_LENGTH
            || !(p.theta.is_finite() && p.theta_dot.is_finite())
            || p.theta.abs() > theta_max
            || p.theta_dot.abs() > crate::rl::pendulum::MAX_SPEED
        {
            return Err(SampleError::Snapshot(format!(
                "a pendulum {} steps into its episode at angle {} and speed {}: damaged",
                p.t, p.theta, p.theta_dot
            )));
        }
        self.0 = p;
        Ok(())
    }
    fn heavy(&self) -> bool {
        false
    }
    fn global_state(&mut self) -> Result<NetworkInput<f32>, SampleError> {
        // one agent: its observation is the whole state
        self.observe()
    }
}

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
