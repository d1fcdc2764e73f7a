//! One environment (a world, its scenario, its task) and the vectorised environment that steps
//! many of them in parallel with rayon, resetting each at the end of its episode. Every env
//! has its own random stream derived from the seed and its index, so results do not depend on
//! the number of threads.
//!
//! ```
//! use swarm_bench::{sim::env::VecEnv, sim::scenario::Scenario};
//! let s = Scenario::from_toml("task = \"push\"\nepisode_length = 3\n[agents]\ncount = 2\n")?;
//! let mut envs = VecEnv::new(&s, 4, 7)?;
//! let actions = vec![vec![[1.0, 0.0]; 2]; 4];
//! for _ in 0..3 {
//!     let out = envs.step(&actions)?;
//!     assert_eq!(out.len(), 4);
//! }
//! assert_eq!(envs.envs()[0].episode(), 1); // the 3-step episode ended and the env reset
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::sim::observe::Observer;
use crate::sim::scenario::{Scenario, ScenarioError};
use crate::sim::task::TaskMetrics;
use crate::sim::world::{ObjectState, World, WorldError};
use rand::SeedableRng;
// StdRng's algorithm (ChaCha12) under its own name, whose state serde can snapshot
use rand_chacha::ChaCha12Rng as EnvRng;
use rayon::prelude::*;
use thiserror::Error;

/// Errors of an env.
#[derive(Debug, Error)]
pub enum EnvError {
    /// From the world (bad actions).
    #[error(transparent)]
    World(#[from] WorldError),
    /// From the scenario.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A snapshot could not be written or read.
    #[error("env snapshot: {0}")]
    Snapshot(String),
    /// The number of action lists differs from the number of envs.
    #[error("{found} action lists for {expected} envs")]
    EnvCount {
        /// Envs.
        expected: usize,
        /// Action lists given.
        found: usize,
    },
}

/// What one env step reports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// The task's reward, the same for every agent.
    pub reward: f32,
    /// True when this step ended the episode (by its time limit); the env has already reset.
    pub truncated: bool,
    /// The task metrics after the step (before any reset).
    pub metrics: TaskMetrics,
}

/// Derives independent seeds (SplitMix64).
pub fn derive_seed(base: u64, index: u64) -> u64 {
    let mut z = base ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One environment.
pub struct Env {
    scenario: Scenario,
    world: World,
    rng: EnvRng,
    t: usize,
    episode: u64,
    before: Vec<ObjectState>,
    observer: Observer,
}

impl Env {
    /// A validated scenario's env, seeded by `seed`, at the start of its first episode.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self, EnvError> {
        scenario.validate()?;
        let mut rng = EnvRng::seed_from_u64(seed);
        let layout = scenario.sample(&mut rng)?;
        let world = World::new(scenario.world_config(), &layout.agents, &layout.objects)?;
        let observe = scenario.observe_config()?;
        Ok(Env { scenario: scenario.clone(), world, rng, t: 0, episode: 0, before: Vec::new(), observer: Observer::new(observe) })
    }

    /// Starts a new episode with a fresh draw of counts and placements.
    pub fn reset(&mut self) -> Result<(), EnvError> {
        let layout = self.scenario.sample(&mut self.rng)?;
        self.world = World::new(self.scenario.world_config(), &layout.agents, &layout.objects)?;
        self.t = 0;
        self.episode += 1;
        Ok(())
    }

    /// The world (poses for observations, rendering, traces).
    pub fn world(&self) -> &World {
        &self.world
    }
    /// Env steps taken in this episode.
    pub fn time(&self) -> usize {
        self.t
    }
    /// Episodes started before the current one.
    pub fn episode(&self) -> u64 {
        self.episode
    }
    /// The scenario.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// Every agent's observation (sets `[agents, objects]`, proprioception as the flat input;
    /// sample i is agent i). Types are observed for segregation, velocities for double
    /// integrators.
    pub fn observe(&mut self) -> dme::Result<dme::NetworkInput<f32>> {
        self.observer.observe(self.world.agents(), self.world.objects())
    }

    /// One env step: the world moves, the task scores it; at the episode's end the env resets.
    pub fn step(&mut self, actions: &[[f32; 2]]) -> Result<StepOutcome, EnvError> {
        let out = self.advance(actions)?;
        if out.truncated {
            self.reset()?;
        }
        Ok(out)
    }

    /// Like [`Env::step`] but without the reset: when `truncated` is set the world still shows
    /// the episode's last state (to observe it, for example to bootstrap a value) and the caller
    /// calls [`Env::reset`].
    pub fn advance(&mut self, actions: &[[f32; 2]]) -> Result<StepOutcome, EnvError> {
        self.before.clear();
        self.before.extend_from_slice(self.world.objects());
        self.world.step(actions)?;
        let after = self.world.objects();
        let reward = self.scenario.task.reward(&self.before, after);
        let metrics = TaskMetrics::of(after);
        self.t += 1;
        let truncated = self.t >= self.scenario.episode_length;
        Ok(StepOutcome { reward, truncated, metrics })
    }

    /// The env's whole state (world, random stream, time, episode count) as bytes; an env of
    /// the same scenario restored from them continues bit for bit.
    pub fn snapshot(&self) -> Result<Vec<u8>, EnvError> {
        let state = EnvStateRef { world: &self.world, rng: &self.rng, t: self.t, episode: self.episode };
        let body = postcard::to_stdvec(&state).map_err(|e| EnvError::Snapshot(e.to_string()))?;
        // the physics engine's sets cannot be checked field by field once read back (a damaged
        // index panics inside rapier later): a checksum over the whole snapshot comes first
        let mut bytes = crc32fast::hash(&body).to_le_bytes().to_vec();
        bytes.extend(body);
        Ok(bytes)
    }

    /// Restores a [`Env::snapshot`].
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let (sum, body) = bytes.split_at_checked(4).ok_or_else(|| EnvError::Snapshot("too short: damaged".into()))?;
        if crc32fast::hash(body).to_le_bytes() != sum {
            return Err(EnvError::Snapshot("its checksum does not match: damaged".into()));
        }
        let state: EnvState = postcard::from_bytes(body).map_err(|e| EnvError::Snapshot(format!("cannot read: {e}")))?;
        if state.world.agents().len() > self.scenario.max_counts().0 || state.world.config() != &self.scenario.world_config() {
            return Err(EnvError::Snapshot("the snapshot is of a different scenario".into()));
        }
        if state.t > self.scenario.episode_length {
            return Err(EnvError::Snapshot(format!("{} steps into an episode of {}: damaged", state.t, self.scenario.episode_length)));
        }
        self.world = state.world;
        self.rng = state.rng;
        self.t = state.t;
        self.episode = state.episode;
        Ok(())
    }
}

#[derive(serde::Serialize)]
struct EnvStateRef<'a> {
    world: &'a World,
    rng: &'a EnvRng,
    t: usize,
    episode: u64,
}

#[derive(serde::Deserialize)]
struct EnvState {
    world: World,
    rng: EnvRng,
    t: usize,
    episode: u64,
}

/// Many envs of one scenario stepped in parallel.
pub struct VecEnv {
    envs: Vec<Env>,
}

impl VecEnv {
    /// `n` envs; env `i` is seeded by `derive_seed(seed, i)`.
    pub fn new(scenario: &Scenario, n: usize, seed: u64) -> Result<Self, EnvError> {
        let envs = (0..n).map(|i| Env::new(scenario, derive_seed(seed, i as u64))).collect::<Result<_, _>>()?;
        Ok(VecEnv { envs })
    }
    /// The envs.
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }
    /// The envs, mutably (to observe or step them in parallel yourself).
    pub fn envs_mut(&mut self) -> &mut [Env] {
        &mut self.envs
    }
    /// Steps every env with its agents' actions, in parallel. On an error no result is
    /// returned (envs before the failing one may have stepped).
    pub fn step(&mut self, actions: &[Vec<[f32; 2]>]) -> Result<Vec<StepOutcome>, EnvError> {
        if actions.len() != self.envs.len() {
            return Err(EnvError::EnvCount { expected: self.envs.len(), found: actions.len() });
        }
        step_all(&mut self.envs, true, |i, e| e.step(&actions[i]))
    }
}

/// Runs `f(i, &mut items[i])` for every item, on all cores when `parallel`, else in order on
/// this thread, and returns the results in item order: the one way envs are stepped side by
/// side, here and in training roll-outs. Each item is touched by one call only, so results do
/// not depend on `parallel` or the thread count. The first error (in item order) is returned.
pub fn step_all<T: Send, R: Send, E: Send>(
    items: &mut [T],
    parallel: bool,
    f: impl Fn(usize, &mut T) -> Result<R, E> + Sync + Send,
) -> Result<Vec<R>, E> {
    if parallel && items.len() > 1 {
        items.par_iter_mut().enumerate().map(|(i, t)| f(i, t)).collect()
    } else {
        items.iter_mut().enumerate().map(|(i, t)| f(i, t)).collect()
    }
}
