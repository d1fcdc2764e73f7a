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

use crate::sim::error::ScenarioError;
use crate::sim::observe::Observer;
use crate::sim::scenario::Scenario;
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
    let mut z =
        base ^ index.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The index [`derive_seed`] turns an env's seed into its sensing stream's seed with.
const SENSING_STREAM: u64 = u64::MAX;

/// One environment.
pub struct Env {
    scenario: Scenario,
    world: World,
    rng: EnvRng,
    /// The random stream as it was before this episode's layout was drawn: with `actions`, all a
    /// snapshot needs to rebuild the world.
    episode_rng: EnvRng,
    /// Every agent's action of every step of this episode, step after step.
    actions: Vec<[f32; 2]>,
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
        let episode_rng = rng.clone();
        let world = build_world(scenario, &mut rng)?;
        let observe = scenario.observe_config()?;
        Ok(Env {
            scenario: scenario.clone(),
            world,
            rng,
            episode_rng,
            actions: Vec::new(),
            t: 0,
            episode: 0,
            before: Vec::new(),
            observer: Observer::seeded(observe, derive_seed(seed, SENSING_STREAM)),
        })
    }

    /// Starts a new episode with a fresh draw of counts and placements.
    pub fn reset(&mut self) -> Result<(), EnvError> {
        let episode_rng = self.rng.clone();
        self.world = build_world(&self.scenario, &mut self.rng)?;
        self.episode_rng = episode_rng;
        self.actions.clear();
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
        self.actions.extend_from_slice(actions);
        let after = self.world.objects();
        let reward = self.scenario.reward(&self.before, after);
        let metrics = TaskMetrics::of(after);
        self.t += 1;
        let truncated = self.t >= self.scenario.episode_length;
        Ok(StepOutcome { reward, truncated, metrics })
    }

    /// The env's whole state as bytes: the random stream before this episode's layout was
    /// drawn, the actions of the episode so far, the episode count and the sensing stream. An env
    /// of the same scenario restored from them rebuilds the world by drawing the layout again and
    /// replaying the actions, so it continues bit for bit on the same build, and nothing of the
    /// physics engine's internal state is ever read from a file (docs/reliability.md, "Checkpoints
    /// are data"). A snapshot holds `t x agents` actions: at most an episode's.
    pub fn snapshot(&self) -> Result<Vec<u8>, EnvError> {
        let state = EnvStateRef {
            episode_rng: &self.episode_rng,
            episode: self.episode,
            t: self.t,
            actions: &self.actions,
            sensing: self.observer.stream(),
        };
        let body = postcard::to_stdvec(&state).map_err(|e| EnvError::Snapshot(e.to_string()))?;
        // a checksum tells accidental damage (a cut or flipped file) from a replay that merely
        // goes elsewhere
        let mut bytes = crc32fast::hash(&body).to_le_bytes().to_vec();
        bytes.extend(body);
        Ok(bytes)
    }

    /// Restores an [`Env::snapshot`]: the layout is drawn again from the recorded stream and the
    /// recorded actions are replayed (at most one episode of steps). Every number read is
    /// checked (the step count against the episode length, the number of actions against the
    /// agents the layout has, every action finite); on an error the env is unchanged.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let (sum, body) = bytes
            .split_at_checked(4)
            .ok_or_else(|| EnvError::Snapshot("too short: damaged".into()))?;
        if crc32fast::hash(body).to_le_bytes() != sum {
            return Err(EnvError::Snapshot("its checksum does not match: damaged".into()));
        }
        let state: EnvState = postcard::from_bytes(body)
            .map_err(|e| EnvError::Snapshot(format!("cannot read: {e}")))?;
        if state.t > self.scenario.episode_length {
            return Err(EnvError::Snapshot(format!(
                "{} steps into an episode of {}: damaged",
                state.t, self.scenario.episode_length
            )));
        }
        let mut rng = state.episode_rng.clone();
        let mut world = build_world(&self.scenario, &mut rng)?;
        let n = world.agents().len();
        if state.actions.len() != state.t.saturating_mul(n) {
            return Err(EnvError::Snapshot(format!(
                "{} actions for {} steps of {n} agents: damaged, or of a different scenario",
                state.actions.len(),
                state.t
            )));
        }
        for (k, step) in state.actions.chunks_exact(n.max(1)).enumerate() {
            world.step(step).map_err(|e| EnvError::Snapshot(format!("replaying step {k}: {e}")))?;
        }
        self.world = world;
        self.rng = rng;
        self.episode_rng = state.episode_rng;
        self.actions = state.actions;
        self.t = state.t;
        self.episode = state.episode;
        self.observer.set_stream(state.sensing);
        Ok(())
    }
}

/// Draws an episode's layout from `rng` and builds its world.
fn build_world(scenario: &Scenario, rng: &mut EnvRng) -> Result<World, EnvError> {
    let layout = scenario.sample(rng)?;
    Ok(World::new(scenario.world_config(), &layout.agents, &layout.objects)?)
}

#[derive(serde::Serialize)]
struct EnvStateRef<'a> {
    episode_rng: &'a EnvRng,
    episode: u64,
    t: usize,
    actions: &'a [[f32; 2]],
    sensing: &'a rand_chacha::ChaCha8Rng,
}

#[derive(serde::Deserialize)]
struct EnvState {
    episode_rng: EnvRng,
    episode: u64,
    t: usize,
    actions: Vec<[f32; 2]>,
    sensing: rand_chacha::ChaCha8Rng,
}

/// Many envs of one scenario stepped in parallel.
pub struct VecEnv {
    envs: Vec<Env>,
}

impl VecEnv {
    /// `n` envs; env `i` is seeded by `derive_seed(seed, i)`.
    pub fn new(scenario: &Scenario, n: usize, seed: u64) -> Result<Self, EnvError> {
        let envs = (0..n)
            .map(|i| Env::new(scenario, derive_seed(seed, i as u64)))
            .collect::<Result<_, _>>()?;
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
