//! One environment (a world, its scenario, its task) and the vectorised environment that steps
//! many of them in parallel with rayon, resetting each at the end of its episode. Every env
//! has its own random stream derived from the seed and its index, so results do not depend on
//! the number of threads.
//!
//! ```
//! use swarm_bench::{env::VecEnv, scenario::Scenario};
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

use crate::observe::{ObserveConfig, Observer};
use crate::scenario::{Scenario, ScenarioError};
use crate::task::{Task, TaskMetrics};
use crate::world::AgentKind;
use crate::world::{ObjectState, World, WorldError};
use rand::rngs::StdRng;
use rand::SeedableRng;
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
    rng: StdRng,
    t: usize,
    episode: u64,
    before: Vec<ObjectState>,
    observer: Observer,
}

impl Env {
    /// A validated scenario's env, seeded by `seed`, at the start of its first episode.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Self, EnvError> {
        scenario.validate()?;
        let mut rng = StdRng::seed_from_u64(seed);
        let layout = scenario.sample(&mut rng);
        let world = World::new(scenario.world_config(), &layout.agents, &layout.objects)?;
        let observe = ObserveConfig {
            velocities: scenario.agent_kind()? == AgentKind::Acceleration,
            object_types: scenario.task == Task::Segregate,
        };
        Ok(Env { scenario: scenario.clone(), world, rng, t: 0, episode: 0, before: Vec::new(), observer: Observer::new(observe) })
    }

    /// Starts a new episode with a fresh draw of counts and placements.
    pub fn reset(&mut self) -> Result<(), EnvError> {
        let layout = self.scenario.sample(&mut self.rng);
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
        self.before.clear();
        self.before.extend_from_slice(self.world.objects());
        self.world.step(actions)?;
        let after = self.world.objects();
        let reward = self.scenario.task.reward(&self.before, after);
        let metrics = TaskMetrics::of(after);
        self.t += 1;
        let truncated = self.t >= self.scenario.episode_length;
        if truncated {
            self.reset()?;
        }
        Ok(StepOutcome { reward, truncated, metrics })
    }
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
        self.envs.par_iter_mut().zip(actions).map(|(e, a)| e.step(a)).collect()
    }
}
