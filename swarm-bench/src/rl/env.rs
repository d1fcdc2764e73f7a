//! The trainer's view of an environment ([`TrainEnv`]): every agent acts with the shared
//! policy and all get the same reward. [`SwarmTrainEnv`] lays out the Kilobot world's
//! observations for a policy ([`SwarmObservation`]: sets, the original's flat padded vector,
//! or raw object rows); [`PendulumTrainEnv`] is the sanity task behind the same trait.

use crate::rl::pendulum::Pendulum;
use crate::sim::env::{Env, EnvError};
use crate::sim::observe::{flat_padded, flat_padded_dim, ObserveConfig};
use crate::sim::scenario::Scenario;
use dme::NetworkInput;
use ndarray::Array2;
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
    /// From the policy (observations that do not fit its normalisation statistics).
    #[error(transparent)]
    Policy(#[from] crate::rl::policy::PolicyError),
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
    /// The time limit ended the episode (as
    /// [`StepOutcome::truncated`](crate::sim::env::StepOutcome::truncated)).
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
    pub fn arrange(
        self,
        sets: NetworkInput<f32>,
        observe: ObserveConfig,
        max: (usize, usize),
    ) -> dme::Result<NetworkInput<f32>> {
        match self {
            SwarmObservation::Sets => Ok(sets),
            SwarmObservation::FlatPadded => {
                NetworkInput::new(vec![], Some(flat_padded(&sets, observe, max.0, max.1)?))
            }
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
    let (Some(agents), Some(objects), 2) =
        (sets.set("agents"), sets.set("objects"), sets.sets().len())
    else {
        return Err(dme::Error::Input(format!(
            "raw object rows need the sets [agents, objects], got {:?}",
            sets.set_names()
        )));
    };
    let n = objects.n_sets();
    let count = objects.n_rows().checked_div(n).unwrap_or(0);
    if (0..n).any(|i| objects.set_len(i) != count) {
        return Err(dme::Error::Input(
            "raw object rows need every agent to see the same number of objects".into(),
        ));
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
    pub fn new(
        scenario: &Scenario,
        seed: u64,
        layout: SwarmObservation,
    ) -> Result<Self, SampleError> {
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
        Ok(NetworkInput::new(
            vec![],
            Some(Array2::from_shape_vec((1, 3), o.to_vec()).expect("3 values")),
        )?)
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
        let p: Pendulum =
            postcard::from_bytes(bytes).map_err(|e| SampleError::Snapshot(e.to_string()))?;
        // theta grows without bound over an episode (it is wrapped only for the cost): at most
        // 200 steps of 8 rad/s x 0.05 s from [-pi, pi]
        let theta_max = std::f64::consts::PI
            + crate::rl::pendulum::MAX_SPEED * crate::rl::pendulum::DT * p.t as f64
            + 1e-6;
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
