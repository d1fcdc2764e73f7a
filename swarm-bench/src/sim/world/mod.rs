//! The Kilobot world: a 1 m x 1 m arena closed by walls, disc-shaped kilobots and dynamic
//! objects, stepped by rapier2d (the only module that uses it). Constants and dynamics follow
//! the original gym-kilobots simulator (Box2D), as docs/architecture.md lists them.
//!
//! ```
//! use swarm_bench::sim::world::{AgentKind, ObjectShape, ObjectSpec, Pose, World, WorldConfig};
//! let mut w = World::new(
//!     WorldConfig::default(),
//!     &[Pose { x: 0.0, y: 0.0, theta: 0.0 }],
//!     &[(
//!         ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 },
//!         Pose { x: 0.3, y: 0.3, theta: 0.0 },
//!     )],
//! )?;
//! w.step(&[[1.0, 0.0]])?; // full speed ahead for one env step (10 physics steps of 0.1 s)
//! assert!((w.agents()[0].pose.x - 0.0092).abs() < 1e-5);
//! # Ok::<(), swarm_bench::sim::world::WorldError>(())
//! ```
//!
//! How Box2D's behaviour is reproduced in rapier (measured; the tests check the figures):
//! - Box2D (as bundled with pybox2d) sets the velocity, then multiplies it by
//!   `1 - h * damping` = 0.92 before moving the body. rapier moves with the undamped velocity
//!   and damps afterwards, so agents get damping 0 and their commanded velocity times 0.92,
//!   and objects get rapier damping 0.869565, for which `1 / (1 + h d)` = 0.92 per step.
//! - rapier integrates a 2-d rotation so that one solver substep of length h' turns by
//!   `atan(w h')`; commanding `tan(0.92 w h') / h'` turns by exactly `0.92 w h'`, as Box2D does.
//! - `length_unit` 0.04 (Box2D's 25 units per metre) and the geometric-mean friction rule
//!   (Box2D's `sqrt(f1 f2)`: kilobots have friction 0, so their contacts are frictionless).

use rapier2d::prelude::*;
use thiserror::Error;

mod settle;
mod shape;
pub use settle::{Body, Overlap, OVERLAP_LIMIT, OVERLAP_TOLERANCE, SETTLE_STEPS};
pub use shape::ObjectShape;

/// Kilobot disc radius (m).
pub const AGENT_RADIUS: f32 = 0.0165;
/// Density of kilobots and objects (only mass ratios matter).
pub const DENSITY: f32 = 2.0;
/// Half the arena side (m): the arena is `[-0.5, 0.5]^2`.
pub const ARENA_HALF: f32 = 0.5;
/// The original's damping of kilobots and objects.
pub const DAMPING: f32 = 0.8;
/// Object friction (Box2D); walls have Box2D's default 0.2, kilobots 0.
pub const OBJECT_FRICTION: f32 = 0.01;
/// Wall friction (Box2D's default).
pub const WALL_FRICTION: f32 = 0.2;
/// Top linear speed of a kilobot (m/s); it cannot reverse.
pub const MAX_SPEED: f32 = 0.01;
/// Top turning rate (rad/s).
pub const MAX_TURN: f32 = std::f32::consts::FRAC_PI_2;
/// Acceleration limits of the double integrator (m/s², rad/s²).
pub const MAX_ACCEL: f32 = 0.005;
/// Angular acceleration limit of the double integrator.
pub const MAX_ANG_ACCEL: f32 = 0.2 * std::f32::consts::PI;

/// Errors of the world.
#[derive(Debug, Error, PartialEq)]
pub enum WorldError {
    /// An action with a NaN or infinite component.
    #[error("action of agent {agent} is not finite: {action:?}")]
    NonFiniteAction {
        /// The agent.
        agent: usize,
        /// Its action.
        action: [f32; 2],
    },
    /// The number of actions differs from the number of agents.
    #[error("{found} actions for {expected} agents")]
    ActionCount {
        /// Agents in the world.
        expected: usize,
        /// Actions given.
        found: usize,
    },
    /// An invalid setting.
    #[error("invalid world setting {name} = {value}: {reason}")]
    Config {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// The allowed range.
        reason: &'static str,
    },
    /// A placement whose bodies still interpenetrate after the settle steps.
    #[error(
        "{a} and {b} still overlap by {depth} m after {steps} settle steps: the placement does \
        not fit"
    )]
    Overlap {
        /// One body.
        a: Body,
        /// The other.
        b: Body,
        /// How deep (m).
        depth: f32,
        /// Settle steps taken.
        steps: usize,
    },
}

/// How actions drive an agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentKind {
    /// Single integrator: the action is the linear and angular velocity.
    Velocity,
    /// Double integrator: the action is the linear and angular acceleration.
    Acceleration,
}

/// The physics settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WorldConfig {
    /// Physics steps per env step (the original code: 10; the paper's text: 20).
    pub substeps: usize,
    /// Length of one physics step (s).
    pub dt: f32,
    /// rapier solver iterations per physics step.
    pub solver_iterations: usize,
    /// How actions drive the agents.
    pub agent: AgentKind,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig { substeps: 10, dt: 0.1, solver_iterations: 1, agent: AgentKind::Velocity }
    }
}

/// A position and heading.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// x (m).
    pub x: f32,
    /// y (m).
    pub y: f32,
    /// Heading (rad).
    pub theta: f32,
}

/// An object to place: its shape and its type (colour) for segregation.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectSpec {
    /// The outline.
    pub shape: ObjectShape,
    /// The type.
    pub kind: u8,
}

/// What the observation and reward code read of an agent.
#[derive(Clone, Copy, Debug, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct AgentState {
    /// Where it is.
    pub pose: Pose,
    /// Commanded linear velocity (m/s): the double integrator's state.
    pub v: f32,
    /// Commanded angular velocity (rad/s).
    pub w: f32,
}

/// What the observation and reward code read of an object.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ObjectState {
    /// Where it is.
    pub pose: Pose,
    /// Its shape and type.
    pub spec: ObjectSpec,
}

/// The simulated world: rapier's sets and pipeline, plus plain state for everything else.
///
/// It is never serialised: a checkpoint keeps an episode in progress as the random stream its
/// layout was drawn from and the actions taken since, and rebuilds the world from them
/// ([`crate::sim::env::Env::snapshot`]), so no file can hand rapier a damaged set.
pub struct World {
    config: WorldConfig,
    params: IntegrationParameters,
    pipeline: PhysicsPipeline,
    islands: IslandManager,
    broad_phase: BroadPhaseBvh,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    agent_handles: Vec<RigidBodyHandle>,
    object_handles: Vec<RigidBodyHandle>,
    agents: Vec<AgentState>,
    objects: Vec<ObjectState>,
    settle_steps: usize,
}

fn pose_of(b: &RigidBody) -> Pose {
    let t = b.translation();
    Pose { x: t.x, y: t.y, theta: b.rotation().angle() }
}

impl World {
    /// Builds the arena with agents and objects at the given poses, then settles it: overlapping
    /// bodies are pushed apart by up to [`SETTLE_STEPS`] unrewarded physics steps that leave
    /// every body at rest (see `settle.rs`); a placement that still overlaps is
    /// [`WorldError::Overlap`].
    pub fn new(
        config: WorldConfig,
        agents: &[Pose],
        objects: &[(ObjectSpec, Pose)],
    ) -> Result<Self, WorldError> {
        if config.substeps == 0 {
            return Err(WorldError::Config {
                name: "substeps",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        if !(config.dt > 0.0 && config.dt.is_finite()) {
            return Err(WorldError::Config {
                name: "dt",
                value: config.dt.to_string(),
                reason: "must be finite and > 0",
            });
        }
        if config.solver_iterations == 0 {
            return Err(WorldError::Config {
                name: "solver_iterations",
                value: "0".into(),
                reason: "must be >= 1",
            });
        }
        let mut params = IntegrationParameters {
            dt: config.dt,
            length_unit: 0.04,
            ..IntegrationParameters::default()
        };
        params.num_solver_iterations = config.solver_iterations;
        // Kilobots move 1 mm per physics step against a 16.5 mm radius: nothing can tunnel,
        // so continuous collision detection is pure cost.
        params.max_ccd_substeps = 0;
        // The velocity solve's soft position correction already separates overlaps (tested:
        // overlapping placements come apart within 10 env steps); the extra stabilisation
        // pass cost 10 % of the step.
        params.num_internal_stabilization_iterations = 0;
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        // walls: four zero-thickness segments, as the original's chain shape. (One closed
        // polyline would be a single composite shape whose bounding box holds the whole arena,
        // so every body would be paired with it at every step.)
        let walls = bodies.insert(RigidBodyBuilder::fixed());
        let a = ARENA_HALF;
        let corners =
            [Vector::new(-a, -a), Vector::new(a, -a), Vector::new(a, a), Vector::new(-a, a)];
        for k in 0..4 {
            colliders.insert_with_parent(
                ColliderBuilder::segment(corners[k], corners[(k + 1) % 4])
                    .friction(WALL_FRICTION)
                    .friction_combine_rule(CoefficientCombineRule::GeometricMean),
                walls,
                &mut bodies,
            );
        }
        // objects before kilobots, as in the original
        let mut object_handles = Vec::with_capacity(objects.len());
        for (spec, p) in objects {
            let damping = DAMPING / (1.0 - config.dt * DAMPING); // 1 / (1 + h d') = 1 - h d
            let h = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(p.x, p.y))
                    .rotation(p.theta)
                    .linear_damping(damping)
                    .angular_damping(damping),
            );
            // Box2D's sleep tolerances (0.01 length units/s, 2 degrees/s, after 0.5 s) with the
            // linear one halved: rapier compares half the per-step drift of the body's farthest
            // point with it, which is twice as loose, and at 0.01 a coasting square stopped 5 %
            // short of the original's 5.15 mm (rapier's defaults: 2.7 mm). Resting objects still
            // cost nothing.
            let act = bodies[h].activation_mut();
            act.normalized_linear_threshold = 0.005;
            act.angular_threshold = 2f32.to_radians();
            act.time_until_sleep = 0.5;
            let shape = spec.shape.collider().ok_or_else(|| WorldError::Config {
                name: "object shape",
                value: format!("{:?}", spec.shape),
                reason: "too thin to have a convex hull",
            })?;
            colliders.insert_with_parent(
                shape
                    .density(DENSITY)
                    .friction(OBJECT_FRICTION)
                    .friction_combine_rule(CoefficientCombineRule::GeometricMean)
                    .restitution(0.0),
                h,
                &mut bodies,
            );
            object_handles.push(h);
        }
        let mut agent_handles = Vec::with_capacity(agents.len());
        for p in agents {
            let h = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(Vector::new(p.x, p.y))
                    .rotation(p.theta)
                    .can_sleep(false),
            );
            colliders.insert_with_parent(
                ColliderBuilder::ball(AGENT_RADIUS)
                    .density(DENSITY)
                    .friction(0.0)
                    .friction_combine_rule(CoefficientCombineRule::GeometricMean)
                    .restitution(0.0),
                h,
                &mut bodies,
            );
            agent_handles.push(h);
        }
        let mut world = World {
            config,
            params,
            pipeline: PhysicsPipeline::new(),
            islands: IslandManager::new(),
            broad_phase: {
                // a few dozen slow bodies: re-optimising the BVH costs more than it saves
                let mut bp =
                    BroadPhaseBvh::with_optimization_strategy(BvhOptimizationStrategy::None);
                bp.adaptive_change_detection_margin = true;
                bp
            },
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            agent_handles,
            object_handles,
            agents: agents.iter().map(|&pose| AgentState { pose, v: 0.0, w: 0.0 }).collect(),
            objects: objects.iter().map(|&(spec, pose)| ObjectState { pose, spec }).collect(),
            settle_steps: 0,
        };
        world.settle_steps = world.settle()?;
        world.read_state();
        Ok(world)
    }

    /// How many settle steps [`World::new`] took to separate overlapping placements.
    pub fn settle_steps(&self) -> usize {
        self.settle_steps
    }

    /// The settings.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }
    /// The agents after the last step.
    pub fn agents(&self) -> &[AgentState] {
        &self.agents
    }
    /// The objects after the last step.
    pub fn objects(&self) -> &[ObjectState] {
        &self.objects
    }

    /// One env step: `substeps` physics steps with the actions held. Actions are in
    /// `[-1, 1]^2` and mapped linearly onto the agent's bounds (not clipped before the
    /// mapping; the agent clips afterwards, as the original did).
    pub fn step(&mut self, actions: &[[f32; 2]]) -> Result<(), WorldError> {
        if actions.len() != self.agents.len() {
            return Err(WorldError::ActionCount {
                expected: self.agents.len(),
                found: actions.len(),
            });
        }
        if let Some(agent) = actions.iter().position(|a| !(a[0].is_finite() && a[1].is_finite())) {
            return Err(WorldError::NonFiniteAction { agent, action: actions[agent] });
        }
        let h = self.config.dt;
        // rapier splits a physics step into `solver_iterations` substeps of h'
        let hs = h / self.config.solver_iterations as f32;
        let box2d_factor = 1.0 - h * DAMPING;
        for _ in 0..self.config.substeps {
            for (i, &handle) in self.agent_handles.iter().enumerate() {
                let st = &mut self.agents[i];
                let a = actions[i];
                match self.config.agent {
                    AgentKind::Velocity => {
                        st.v = (0.5 * MAX_SPEED + 0.5 * MAX_SPEED * a[0]).clamp(0.0, MAX_SPEED);
                        st.w = (MAX_TURN * a[1]).clamp(-MAX_TURN, MAX_TURN);
                    }
                    AgentKind::Acceleration => {
                        let acc = (MAX_ACCEL * a[0]).clamp(-MAX_ACCEL, MAX_ACCEL);
                        let alpha = (MAX_ANG_ACCEL * a[1]).clamp(-MAX_ANG_ACCEL, MAX_ANG_ACCEL);
                        st.v = (st.v + acc * h).clamp(0.0, MAX_SPEED);
                        st.w = (st.w + alpha * h).clamp(-MAX_TURN, MAX_TURN);
                    }
                }
                let body = &mut self.bodies[handle];
                let rot = body.rotation();
                let (c, s) = (rot.cos(), rot.sin());
                let v = box2d_factor * st.v;
                body.set_linvel(Vector::new(v * c, v * s), true);
                body.set_angvel((box2d_factor * st.w * hs).tan() / hs, true);
            }
            self.physics_step();
        }
        self.read_state();
        Ok(())
    }

    fn physics_step(&mut self) {
        self.pipeline.step(
            Vector::ZERO,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    fn read_state(&mut self) {
        for (st, &h) in self.agents.iter_mut().zip(&self.agent_handles) {
            st.pose = pose_of(&self.bodies[h]);
        }
        for (st, &h) in self.objects.iter_mut().zip(&self.object_handles) {
            st.pose = pose_of(&self.bodies[h]);
        }
    }

    /// Mass of object `k` in the engine's units (only ratios matter).
    pub fn object_mass(&self, k: usize) -> f32 {
        self.bodies[self.object_handles[k]].mass()
    }
    /// Mass of agent `i` in the engine's units.
    pub fn agent_mass(&self, i: usize) -> f32 {
        self.bodies[self.agent_handles[i]].mass()
    }
    /// Where object `k`'s centre of mass sits in its own frame (zero: shapes are centred on
    /// their centroid).
    pub fn object_center_of_mass_offset(&self, k: usize) -> (f32, f32) {
        let c = self.bodies[self.object_handles[k]].local_center_of_mass();
        (c.x, c.y)
    }

    /// The velocity (m/s) of object `k`, for tests and metrics.
    pub fn object_speed(&self, k: usize) -> f32 {
        self.bodies[self.object_handles[k]].linvel().length()
    }
}
