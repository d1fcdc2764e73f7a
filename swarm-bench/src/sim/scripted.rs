//! Scripted policies, for roll-outs, renders and benchmarks: uniform random actions, or one
//! constant action for every agent.
//!
//! ```
//! use rand::SeedableRng;
//! use swarm_bench::sim::scripted::ScriptedPolicy;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(0);
//! let mut actions = Vec::new();
//! ScriptedPolicy::Constant([1.0, 0.0]).actions(3, &mut rng, &mut actions);
//! assert_eq!(actions, vec![[1.0, 0.0]; 3]);
//! ScriptedPolicy::Random.actions(2, &mut rng, &mut actions);
//! assert!(actions.len() == 2 && actions.iter().flatten().all(|a| a.abs() <= 1.0));
//! ```

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A policy that ignores what the agents see.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScriptedPolicy {
    /// Uniform random actions in `[-1, 1]^2`.
    Random,
    /// The same action for every agent at every step.
    Constant([f32; 2]),
}

impl ScriptedPolicy {
    /// The actions of `n` agents for one step, into `out` (which may hold old ones).
    pub fn actions(&self, n: usize, rng: &mut impl Rng, out: &mut Vec<[f32; 2]>) {
        match self {
            ScriptedPolicy::Random => random_actions(n, rng, out),
            ScriptedPolicy::Constant(a) => {
                out.clear();
                out.resize(n, *a);
            }
        }
    }
}

/// The random policy's own stream for an episode of env seed `seed`, apart from the env's.
pub fn policy_rng(seed: u64) -> StdRng {
    StdRng::seed_from_u64(seed ^ 0x5eed)
}

/// Uniform random actions in `[-1, 1]^2` for `n` agents.
pub fn random_actions(n: usize, rng: &mut impl Rng, out: &mut Vec<[f32; 2]>) {
    out.clear();
    out.extend((0..n).map(|_| [rng.random_range(-1.0f32..1.0), rng.random_range(-1.0f32..1.0)]));
}
