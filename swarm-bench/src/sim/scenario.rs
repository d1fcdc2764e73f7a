//! The scenario file (TOML): agents, objects, placement, episode length, substeps, task, seed.
//! Counts may be ranges, drawn anew for every episode (training on variable swarm sizes).
//!
//! ```
//! let s = swarm_bench::sim::scenario::Scenario::from_toml(
//!     r#"
//!     task = "assemble"
//!     episode_length = 512
//!     [agents]
//!     count = 10
//!     [[objects]]
//!     shape = "square"
//!     size = 0.1
//!     count = 4
//! "#,
//! )?;
//! use rand::SeedableRng;
//! let mut rng = rand::rngs::StdRng::seed_from_u64(s.seed);
//! let layout = s.sample(&mut rng)?;
//! assert_eq!((layout.agents.len(), layout.objects.len()), (10, 4));
//! # Ok::<(), swarm_bench::sim::error::ScenarioError>(())
//! ```

use crate::sim::error::ScenarioError;
use crate::sim::sensing::Sensing;
use crate::sim::task::Task;
use crate::sim::world::{AgentKind, ObjectShape, ObjectSpec, Pose, WorldConfig, ARENA_HALF};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A fixed count or an inclusive range `[low, high]` drawn per episode.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Count {
    /// Always this many.
    Fixed(usize),
    /// Uniform in `[low, high]`.
    Range([usize; 2]),
}

impl Count {
    fn sample<R: Rng + ?Sized>(self, rng: &mut R) -> usize {
        match self {
            Count::Fixed(n) => n,
            Count::Range([a, b]) => rng.random_range(a..=b),
        }
    }
    fn max(self) -> usize {
        match self {
            Count::Fixed(n) => n,
            Count::Range([_, b]) => b,
        }
    }
}

/// The agents' section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentsSpec {
    /// How many.
    pub count: Count,
    /// `"velocity"` (single integrator, default) or `"acceleration"` (double integrator).
    #[serde(default = "default_kind")]
    pub kind: AgentKind,
    /// Explicit poses `[x, y, theta]` instead of random placement (their number must match
    /// a fixed count).
    #[serde(default)]
    pub poses: Vec<[f32; 3]>,
}

fn default_kind() -> AgentKind {
    AgentKind::Velocity
}

/// An object outline as a scenario names it; the sizes come from `size`, `w` and `h`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShapeName {
    /// A `size x size` square.
    Square,
    /// A `w x h` rectangle.
    Rect,
    /// A disc of diameter `size`.
    Circle,
    /// A right triangle with legs `w` and `h`.
    Triangle,
    /// An L in a `w x h` box.
    L,
    /// A T in a `w x h` box.
    T,
    /// A C in a `w x h` box.
    C,
}

/// One group of objects.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectsSpec {
    /// `"square"`, `"rect"`, `"circle"`, `"triangle"`, `"l"`, `"t"` or `"c"`.
    pub shape: ShapeName,
    /// Side of a square, or diameter of a circle (m).
    #[serde(default)]
    pub size: Option<f32>,
    /// Width of a rectangle, triangle, L, T or C (m).
    #[serde(default)]
    pub w: Option<f32>,
    /// Height of a rectangle, triangle, L, T or C (m).
    #[serde(default)]
    pub h: Option<f32>,
    /// The type (colour) for segregation.
    #[serde(default)]
    pub kind: u8,
    /// How many.
    pub count: Count,
    /// Explicit poses `[x, y, theta]`.
    #[serde(default)]
    pub poses: Vec<[f32; 3]>,
}

fn default_episode() -> usize {
    512
}
fn default_substeps() -> usize {
    10
}

/// A whole scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// The reward.
    pub task: Task,
    /// Env steps per episode (fixed length, no early termination).
    #[serde(default = "default_episode")]
    pub episode_length: usize,
    /// Physics steps per env step (10 as the original code ran; the paper says 20).
    #[serde(default = "default_substeps")]
    pub substeps: usize,
    /// Seed of placements and counts.
    #[serde(default)]
    pub seed: u64,
    /// The agents.
    pub agents: AgentsSpec,
    /// The objects, in groups.
    #[serde(default)]
    pub objects: Vec<ObjectsSpec>,
    /// How the reward weighs its object pairs: `"sum"` (default, the paper's formulas) or
    /// `"mean-over-pairs"`. Assembly: the sum over pairs divided by their number (the paper's
    /// transfer figure). Segregation: each group's pair sum divided by its number of pairs
    /// instead of its size (what the original code trained with). Other tasks: an error.
    #[serde(default, skip_serializing_if = "PairReward::is_sum")]
    pub pair_reward: PairReward,
    /// What an agent senses ([`crate::sim::sensing`]): a range, noise, drops and the `kilobot`
    /// mode. Default: the paper's global view, exact.
    #[serde(default, skip_serializing_if = "Sensing::is_global")]
    pub sensing: Sensing,
}

/// How the assembly and segregation rewards weigh their object pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairReward {
    /// `sum_{i<j} (d_ij,t - d_ij,t+1)`: the paper's training reward (Section 5.2). Its scale
    /// grows with the `m (m - 1) / 2` pairs of `m` objects.
    #[default]
    Sum,
    /// Assembly: the sum divided by the number of pairs (the paper's Fig. 12), so that returns
    /// of different object counts compare; 0 with fewer than two objects. Segregation: each
    /// group's sum divided by its number of pairs (the original code's variant).
    MeanOverPairs,
}

impl PairReward {
    fn is_sum(&self) -> bool {
        *self == PairReward::Sum
    }
}

/// One episode's bodies.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    /// Agent poses.
    pub agents: Vec<Pose>,
    /// Objects and their poses.
    pub objects: Vec<(ObjectSpec, Pose)>,
}

/// Most agents of a scenario (with 512 kilobots they cover 44 % of the arena).
pub const MAX_AGENTS: usize = 512;
/// Most objects of a scenario, all groups together.
pub const MAX_OBJECTS: usize = 256;
/// Object types (`kind` 0 or 1): agents observe an object's type as a one-hot of this size.
pub const OBJECT_TYPES: u8 = 2;
/// Most physics steps per env step.
pub const MAX_SUBSTEPS: usize = 100;
/// Longest episode, in env steps.
pub const MAX_EPISODE_LENGTH: usize = 100_000;
/// Objects are placed uniformly in `[-PLACEMENT_HALF, PLACEMENT_HALF]²` (as the original did).
pub const PLACEMENT_HALF: f32 = 0.35;

/// The smallest size, width or height of an object (m): 5 mm, a seventh of a Kilobot. Below it a
/// triangle's hull degenerates in the collision library (a 0.1 m x 10 µm triangle has none) and
/// a body's mass and inertia lose their meaning.
pub const MIN_OBJECT_SIZE: f32 = 0.005;
/// Largest share of the placement square the objects may cover (at their largest counts):
/// denser placements cannot be settled apart.
pub const MAX_OBJECT_AREA_SHARE: f64 = 0.5;

fn invalid(field: impl Into<String>, value: impl ToString, allowed: &'static str) -> ScenarioError {
    ScenarioError::Invalid { field: field.into(), value: value.to_string(), allowed }
}

impl Scenario {
    /// Parses and validates a scenario file.
    pub fn from_toml(text: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// Checks every field; the error names it and the allowed values.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if !(1..=MAX_EPISODE_LENGTH).contains(&self.episode_length) {
            return Err(invalid("episode_length", self.episode_length, "must be in 1..=100000"));
        }
        if !(1..=MAX_SUBSTEPS).contains(&self.substeps) {
            return Err(invalid("substeps", self.substeps, "must be in 1..=100"));
        }
        check_count("agents.count", self.agents.count, 1)?;
        if self.agents.count.max() > MAX_AGENTS {
            return Err(invalid("agents.count", self.agents.count.max(), "at most 512 agents"));
        }
        check_poses("agents.poses", &self.agents.poses, self.agents.count)?;
        let mut objects = 0usize;
        let mut area = 0.0f64;
        for (i, o) in self.objects.iter().enumerate() {
            check_count(&format!("objects[{i}].count"), o.count, 0)?;
            objects = objects.saturating_add(o.count.max());
            if objects > MAX_OBJECTS {
                return Err(invalid(
                    format!("objects[{i}].count"),
                    o.count.max(),
                    "at most 256 objects in all groups together",
                ));
            }
            area += o.count.max() as f64 * self.object_shape(i)?.area() as f64;
            check_poses(&format!("objects[{i}].poses"), &o.poses, o.count)?;
            if o.kind >= OBJECT_TYPES {
                return Err(invalid(
                    format!("objects[{i}].kind"),
                    o.kind,
                    "must be 0 or 1 (agents observe the type as one-hot of 2)",
                ));
            }
        }
        if self.pair_reward != PairReward::Sum
            && !matches!(self.task, Task::Assemble | Task::Segregate)
        {
            return Err(invalid(
                "pair_reward",
                "\"mean-over-pairs\"",
                "only the assemble and segregate tasks weigh object pairs",
            ));
        }
        self.sensing.validate()?;
        let square = (2.0 * PLACEMENT_HALF as f64).powi(2);
        if area > MAX_OBJECT_AREA_SHARE * square {
            return Err(invalid(
                "objects",
                format!("{area:.3} m² of objects"),
                "the objects may cover at most half the 0.7 m x 0.7 m square they are placed in \
                    (0.245 m²)",
            ));
        }
        Ok(())
    }

    /// The reward of one env step from the objects `before` and `after` it: the task's, with
    /// the pair weighting of [`Scenario::pair_reward`].
    pub fn reward(
        &self,
        before: &[crate::sim::world::ObjectState],
        after: &[crate::sim::world::ObjectState],
    ) -> f32 {
        use crate::sim::task::{segregation_reward, GroupWeight};
        let m = before.len();
        match (self.pair_reward, self.task) {
            (PairReward::Sum, task) => task.reward(before, after),
            (PairReward::MeanOverPairs, Task::Segregate) => {
                segregation_reward(before, after, GroupWeight::Pairs)
            }
            (PairReward::MeanOverPairs, _) if m < 2 => 0.0,
            (PairReward::MeanOverPairs, task) => {
                task.reward(before, after) / (m * (m - 1) / 2) as f32
            }
        }
    }

    /// The agents' dynamics.
    pub fn agent_kind(&self) -> AgentKind {
        self.agents.kind
    }

    fn object_shape(&self, i: usize) -> Result<ObjectShape, ScenarioError> {
        let o = &self.objects[i];
        let pos = |name: &str, v: Option<f32>| match v {
            Some(x) if (MIN_OBJECT_SIZE..2.0 * ARENA_HALF).contains(&x) => Ok(x),
            Some(x) => {
                Err(invalid(format!("objects[{i}].{name}"), x, "must be in [0.005, 1) metres"))
            }
            None => {
                Err(invalid(format!("objects[{i}].{name}"), "missing", "required for this shape"))
            }
        };
        match o.shape {
            ShapeName::Square => {
                let s = pos("size", o.size)?;
                Ok(ObjectShape::Rect { w: s, h: s })
            }
            ShapeName::Rect => Ok(ObjectShape::Rect { w: pos("w", o.w)?, h: pos("h", o.h)? }),
            ShapeName::Circle => Ok(ObjectShape::Circle { r: pos("size", o.size)? / 2.0 }),
            ShapeName::Triangle => {
                Ok(ObjectShape::Triangle { w: pos("w", o.w)?, h: pos("h", o.h)? })
            }
            ShapeName::L => Ok(ObjectShape::L { w: pos("w", o.w)?, h: pos("h", o.h)? }),
            ShapeName::T => Ok(ObjectShape::T { w: pos("w", o.w)?, h: pos("h", o.h)? }),
            ShapeName::C => Ok(ObjectShape::C { w: pos("w", o.w)?, h: pos("h", o.h)? }),
        }
    }

    /// The physics settings of this scenario.
    pub fn world_config(&self) -> WorldConfig {
        WorldConfig { substeps: self.substeps, agent: self.agents.kind, ..WorldConfig::default() }
    }

    /// What an agent observes in this scenario: velocities for double integrators, object
    /// types for segregation, and the scenario's sensing.
    pub fn observe_config(&self) -> Result<crate::sim::observe::ObserveConfig, ScenarioError> {
        Ok(crate::sim::observe::ObserveConfig {
            velocities: self.agents.kind == AgentKind::Acceleration,
            object_types: self.task == crate::sim::task::Task::Segregate,
            sensing: self.sensing,
        })
    }

    /// The largest number of agents and objects an episode can have (the MLP baseline pads
    /// to these).
    pub fn max_counts(&self) -> (usize, usize) {
        (self.agents.count.max(), self.objects.iter().map(|o| o.count.max()).sum())
    }

    /// Draws one episode's bodies (an error only when a size is out of range, which
    /// [`Scenario::validate`] reports first): objects first (uniform in `[-0.35, 0.35]²`, uniform
    /// orientation, no overlap check: the engine pushes overlaps apart), then agents (uniform
    /// over the arena, 0.02 m from the walls, uniform orientation), as the original did.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Layout, ScenarioError> {
        use std::f32::consts::PI;
        let mut objects = Vec::new();
        for (i, o) in self.objects.iter().enumerate() {
            let spec = ObjectSpec { shape: self.object_shape(i)?, kind: o.kind };
            if !o.poses.is_empty() {
                objects
                    .extend(o.poses.iter().map(|p| (spec, Pose { x: p[0], y: p[1], theta: p[2] })));
                continue;
            }
            for _ in 0..o.count.sample(rng) {
                let h = PLACEMENT_HALF;
                let pose = Pose {
                    x: rng.random_range(-h..h),
                    y: rng.random_range(-h..h),
                    theta: rng.random_range(-PI..PI),
                };
                objects.push((spec, pose));
            }
        }
        let agents = if !self.agents.poses.is_empty() {
            self.agents.poses.iter().map(|p| Pose { x: p[0], y: p[1], theta: p[2] }).collect()
        } else {
            let m = ARENA_HALF - 0.02;
            (0..self.agents.count.sample(rng))
                .map(|_| Pose {
                    x: rng.random_range(-m..m),
                    y: rng.random_range(-m..m),
                    theta: rng.random_range(-PI..PI),
                })
                .collect()
        };
        Ok(Layout { agents, objects })
    }
}

fn check_count(field: &str, c: Count, min: usize) -> Result<(), ScenarioError> {
    match c {
        Count::Fixed(n) if n < min => {
            Err(invalid(field, n, if min == 1 { "must be >= 1" } else { "must be >= 0" }))
        }
        Count::Range([a, b]) if a > b || a < min => Err(invalid(
            field,
            format!("[{a}, {b}]"),
            "a range [low, high] needs low <= high (and low >= 1 for agents)",
        )),
        _ => Ok(()),
    }
}

fn check_poses(field: &str, poses: &[[f32; 3]], count: Count) -> Result<(), ScenarioError> {
    if poses.is_empty() {
        return Ok(());
    }
    if count != Count::Fixed(poses.len()) {
        return Err(invalid(
            field,
            format!("{} poses", poses.len()),
            "explicit poses need a fixed count equal to their number",
        ));
    }
    for p in poses {
        let inside =
            p.iter().all(|v| v.is_finite()) && p[0].abs() < ARENA_HALF && p[1].abs() < ARENA_HALF;
        if !inside {
            return Err(invalid(
                field,
                format!("{p:?}"),
                "poses [x, y, theta] must be finite and inside the arena (-0.5, 0.5)",
            ));
        }
    }
    Ok(())
}
