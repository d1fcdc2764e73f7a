//! gymnasium's Pendulum-v1, ported: the sanity task for TRPO (one agent, one torque).
//!
//! State `(θ, θ̇)`, observation `(cos θ, sin θ, θ̇)`; the torque is clipped to `[-2, 2]`;
//! `θ̇ ← clip(θ̇ + (3g/2l sin θ + 3/(m l²) u) dt, -8, 8)`, `θ ← θ + θ̇ dt` with g 10, m 1, l 1,
//! dt 0.05; reward `-(θ² + 0.1 θ̇² + 0.001 u²)` with θ normalised to `[-π, π)`; episodes end
//! after 200 steps; starts uniform in `θ ∈ [-π, π]`, `θ̇ ∈ [-1, 1]`.
//!
//! ```
//! use swarm_bench::rl::pendulum::Pendulum;
//! let mut p = Pendulum::new(3);
//! let (r, over) = p.step(0.0);
//! assert!(r <= 0.0 && !over);
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Largest angular speed.
pub const MAX_SPEED: f64 = 8.0;
/// Largest torque.
pub const MAX_TORQUE: f64 = 2.0;
/// Time step.
pub const DT: f64 = 0.05;
/// Gravity.
pub const G: f64 = 10.0;
/// Mass.
pub const M: f64 = 1.0;
/// Length.
pub const L: f64 = 1.0;
/// Steps per episode (gymnasium's TimeLimit).
pub const EPISODE_LENGTH: usize = 200;

/// One pendulum with its own random stream for resets.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Pendulum {
    /// Angle (0 = upright).
    pub theta: f64,
    /// Angular speed.
    pub theta_dot: f64,
    /// Steps taken in this episode.
    pub t: usize,
    rng: ChaCha8Rng,
}

/// `θ` wrapped into `[-π, π)`.
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

impl Pendulum {
    /// A pendulum at the start of an episode drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        let mut p =
            Pendulum { theta: 0.0, theta_dot: 0.0, t: 0, rng: ChaCha8Rng::seed_from_u64(seed) };
        p.reset();
        p
    }

    /// A new episode.
    pub fn reset(&mut self) {
        self.theta = self.rng.random_range(-PI..=PI);
        self.theta_dot = self.rng.random_range(-1.0..=1.0);
        self.t = 0;
    }

    /// `(cos θ, sin θ, θ̇)`.
    pub fn observation(&self) -> [f64; 3] {
        [self.theta.cos(), self.theta.sin(), self.theta_dot]
    }

    /// Applies a torque (clipped to `±MAX_TORQUE`); returns the reward and whether the time limit
    /// ended the episode (the caller resets).
    pub fn step(&mut self, u: f64) -> (f64, bool) {
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        let th = angle_normalize(self.theta);
        let cost = th * th + 0.1 * self.theta_dot * self.theta_dot + 0.001 * u * u;
        let dot =
            self.theta_dot + (3.0 * G / (2.0 * L) * self.theta.sin() + 3.0 / (M * L * L) * u) * DT;
        self.theta_dot = dot.clamp(-MAX_SPEED, MAX_SPEED);
        self.theta += self.theta_dot * DT;
        self.t += 1;
        (-cost, self.t >= EPISODE_LENGTH)
    }
}
