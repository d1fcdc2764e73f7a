//! Env throughput (`swarm-bench bench-env`): env steps per second with random actions, each
//! step followed by the observation a policy would need, for one env on one core and for many
//! envs on all cores.

use super::env::{step_all, Env, EnvError};
use super::scenario::Scenario;
use super::scripted::random_actions;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Serialize;
use std::time::Instant;
use thiserror::Error;

/// Errors of [`bench_env`].
#[derive(Debug, Error)]
pub enum BenchError {
    /// From an env (its scenario or a step).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// From building the observations.
    #[error(transparent)]
    Observe(#[from] dme::Error),
    /// The one-thread pool for the single-env run could not start.
    #[error("cannot start a one-thread pool: {0}")]
    ThreadPool(#[from] rayon::ThreadPoolBuildError),
}

/// What [`bench_env`] measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EnvBenchReport {
    /// Agents per env.
    pub agents: usize,
    /// Objects per env.
    pub objects: usize,
    /// Physics substeps per env step.
    pub substeps: usize,
    /// One env stepped on one core: env steps per second.
    pub single_env_steps_per_s: f64,
    /// Envs stepped side by side.
    pub envs: usize,
    /// Threads they ran on.
    pub threads: usize,
    /// Env steps per second summed over all envs.
    pub vectorised_env_steps_per_s: f64,
}

struct Bench {
    env: Env,
    rng: StdRng,
    actions: Vec<[f32; 2]>,
}

impl Bench {
    fn step(&mut self) -> Result<(), BenchError> {
        random_actions(self.env.world().agents().len(), &mut self.rng, &mut self.actions);
        self.env.step(&self.actions)?;
        std::hint::black_box(self.env.observe()?);
        Ok(())
    }
}

/// Times `steps` steps of one env on one core, then `steps / 4` steps of each of `n_envs` envs
/// on the current rayon pool.
pub fn bench_env(
    scenario: &Scenario,
    steps: usize,
    n_envs: usize,
) -> Result<EnvBenchReport, BenchError> {
    let (agents, objects) = scenario.max_counts();
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let single = one.install(|| -> Result<f64, BenchError> {
        let mut b = Bench {
            env: Env::new(scenario, 1)?,
            rng: StdRng::seed_from_u64(2),
            actions: Vec::new(),
        };
        let t = Instant::now();
        for _ in 0..steps {
            b.step()?;
        }
        Ok(steps as f64 / t.elapsed().as_secs_f64())
    })?;
    let mut all = (0..n_envs)
        .map(|i| {
            Ok(Bench {
                env: Env::new(scenario, super::env::derive_seed(3, i as u64))?,
                rng: StdRng::seed_from_u64(100 + i as u64),
                actions: Vec::new(),
            })
        })
        .collect::<Result<Vec<_>, EnvError>>()?;
    let vsteps = (steps / 4).max(1);
    let t = Instant::now();
    for _ in 0..vsteps {
        step_all(&mut all, true, |_, b| b.step())?;
    }
    Ok(EnvBenchReport {
        agents,
        objects,
        substeps: scenario.substeps,
        single_env_steps_per_s: single,
        envs: n_envs,
        threads: rayon::current_num_threads(),
        vectorised_env_steps_per_s: (vsteps * n_envs) as f64 / t.elapsed().as_secs_f64(),
    })
}
