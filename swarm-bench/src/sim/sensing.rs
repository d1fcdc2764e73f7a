//! What an agent can sense (`[env.scenario.sensing]`): the paper's global view by default, or a
//! Kilobot's local one, with a range, noisy distances and bearings, and neighbours missed.
//!
//! A neighbour (another agent, or an object by its centre) is in a sample's set only when its
//! true distance is at most `range`; then it is missed with probability `drop` (a lost infrared
//! message), and its distance and bearing are read with Gaussian noise:
//! `r' = max(0, r + N(0, distance_noise²))`, the bearing turned by `N(0, bearing_noise²)`.
//! An empty set pools to zeros in dme, so an agent that senses nothing still acts.
//!
//! The draws come from the observer's own random stream, seeded per env and saved in its
//! snapshot, and are made only for what is configured: a scenario without noise and drops
//! draws nothing, and its observations are those of the global view.
//!
//! ```
//! use swarm_bench::sim::scenario::Scenario;
//! use swarm_bench::sim::sensing::SensingMode;
//! let s = Scenario::from_toml(
//!     r#"
//!     task = "assemble"
//!     [agents]
//!     count = 10
//!     [sensing]
//!     range = 0.2
//!     drop = 0.1
//!     mode = "kilobot"
//! "#,
//! )?;
//! assert_eq!(s.sensing.range, Some(0.2));
//! assert_eq!(s.sensing.mode, SensingMode::Kilobot);
//! let negative = "task = \"assemble\"\n[agents]\ncount = 2\n[sensing]\nrange = -1.0\n";
//! assert!(Scenario::from_toml(negative).is_err());
//! # Ok::<(), swarm_bench::sim::error::ScenarioError>(())
//! ```

use crate::sim::error::ScenarioError;
use serde::{Deserialize, Serialize};

/// The longest range (m): the arena's diagonal is 1.41 m, so a longer range senses everything.
pub const MAX_RANGE: f32 = 1.5;
/// The largest distance noise (standard deviation, m).
pub const MAX_DISTANCE_NOISE: f32 = 0.1;

/// Which observation inputs an agent has (every input of both modes and where a robot would
/// get it are listed in `docs/on-robot.md`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensingMode {
    /// The paper's observation (Section 4.1): each other agent's distance, bearing and relative
    /// heading, each object's distance, bearing and relative orientation, and the agent's own
    /// pose in the world frame.
    #[default]
    Full,
    /// What a Kilobot can measure: each other agent's distance only (infrared message strength;
    /// no bearing, no heading), the objects as in `full` (they need an extra sensor), and, in
    /// place of the world-frame pose, the agent's own commanded `(v, w)`.
    Kilobot,
}

impl SensingMode {
    fn is_full(&self) -> bool {
        *self == SensingMode::Full
    }
}

/// The `[sensing]` section of a scenario. Every field is optional; without the section an
/// agent sees the whole arena, exactly, as in the paper.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensing {
    /// Neighbours farther than this (m, centre to centre) are not sensed; in `(0, 1.5]`.
    /// Default: none, the whole arena.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<f32>,
    /// Standard deviation of the noise on every sensed distance (m), in `[0, 0.1]`. Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub distance_noise: f32,
    /// Standard deviation of the noise on every sensed bearing (rad), in `[0, pi]`. Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub bearing_noise: f32,
    /// Probability that a neighbour in range is missed at a step, in `[0, 1)`. Default 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub drop: f32,
    /// `"full"` (default, the paper's inputs) or `"kilobot"` (what the robot can sense).
    #[serde(default, skip_serializing_if = "SensingMode::is_full")]
    pub mode: SensingMode,
}

fn is_zero(x: &f32) -> bool {
    *x == 0.0
}

fn invalid(field: &str, value: f32, allowed: &'static str) -> ScenarioError {
    ScenarioError::Invalid { field: format!("sensing.{field}"), value: value.to_string(), allowed }
}

impl Sensing {
    /// Checks every field; the error names it and its allowed values.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if let Some(r) = self.range {
            if !(r > 0.0 && r <= MAX_RANGE) {
                return Err(invalid(
                    "range",
                    r,
                    "must be in (0, 1.5] metres (the arena's diagonal is 1.41 m)",
                ));
            }
        }
        if !(0.0..=MAX_DISTANCE_NOISE).contains(&self.distance_noise) {
            return Err(invalid(
                "distance_noise",
                self.distance_noise,
                "must be in [0, 0.1] metres",
            ));
        }
        if !(0.0..=std::f32::consts::PI).contains(&self.bearing_noise) {
            return Err(invalid("bearing_noise", self.bearing_noise, "must be in [0, pi] radians"));
        }
        if !(0.0..1.0).contains(&self.drop) {
            return Err(invalid("drop", self.drop, "must be in [0, 1)"));
        }
        Ok(())
    }

    /// True for the default: the whole arena, exact, in the full mode.
    pub fn is_global(&self) -> bool {
        *self == Sensing::default()
    }

    /// True when a set may miss members that exist (a range or drops): the MLP's padded layout
    /// then flags its agent slots as valid.
    pub fn is_partial(&self) -> bool {
        self.range.is_some() || self.drop > 0.0
    }

    /// True when observing draws random numbers (noise or drops).
    pub fn is_random(&self) -> bool {
        self.drop > 0.0 || self.distance_noise > 0.0 || self.bearing_noise > 0.0
    }
}
