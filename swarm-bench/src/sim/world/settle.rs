//! The reset's settle stage: overlapping placements are separated before the first observation.
//!
//! Placements are drawn without an overlap check, as in the original, which then ran one
//! unrewarded physics step. Box2D's position solver moves overlapping bodies apart there without
//! giving them velocity: two 0.1 m squares placed 3 cm into each other end 1.55 cm apart each,
//! at rest. rapier separates overlaps through its velocity solve instead, so the same push would
//! leave the bodies flying apart and the first env step would reward motion nobody caused. Each
//! settle step therefore starts and ends with every velocity zero: only the separation remains.
//!
//! ```
//! use swarm_bench::sim::world::{ObjectShape, ObjectSpec, Pose, World, WorldConfig};
//! let square = ObjectSpec { shape: ObjectShape::Rect { w: 0.1, h: 0.1 }, kind: 0 };
//! // two 0.1 m squares 3 cm into each other
//! let placed = [
//!     (square, Pose { x: -0.035, y: 0.0, theta: 0.0 }),
//!     (square, Pose { x: 0.035, y: 0.0, theta: 0.0 }),
//! ];
//! let w = World::new(WorldConfig::default(), &[], &placed)?;
//! assert!(w.deepest_overlap().is_none());
//! assert!(w.settle_steps() > 0);
//! assert!(w.object_speed(0) == 0.0 && w.object_speed(1) == 0.0);
//! # Ok::<(), swarm_bench::sim::world::WorldError>(())
//! ```

use super::{World, WorldError};
use rapier2d::parry::query;
use rapier2d::prelude::*;

/// Most unrewarded physics steps a reset spends separating overlapping bodies. A 3 cm overlap of
/// two squares takes 9; of 40,000 placements of the reference scenario none took more than 17.
pub const SETTLE_STEPS: usize = 32;

/// Settling stops once no two bodies interpenetrate by more than this (m): 0.1 mm.
pub const OVERLAP_TOLERANCE: f32 = 1e-4;

/// The deepest overlap (m) a placement may keep after [`SETTLE_STEPS`] steps: 1 mm. Squares
/// pressed together by a third body can rest a few tenths of a millimetre deep in rapier's soft
/// contacts (2 of 40,000 reference placements: 0.3 mm, unchanged after 400 steps), as Box2D's
/// slop lets its contacts rest; anything deeper is [`WorldError::Overlap`].
pub const OVERLAP_LIMIT: f32 = 1e-3;

/// A body of the world, as an overlap names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Body {
    /// Agent `i`.
    Agent(usize),
    /// Object `k`.
    Object(usize),
    /// One of the four walls.
    Wall,
}

impl std::fmt::Display for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Body::Agent(i) => write!(f, "agent {i}"),
            Body::Object(k) => write!(f, "object {k}"),
            Body::Wall => f.write_str("a wall"),
        }
    }
}

/// Two bodies that interpenetrate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overlap {
    /// One body.
    pub a: Body,
    /// The other.
    pub b: Body,
    /// How far they interpenetrate (m).
    pub depth: f32,
}

impl World {
    /// Runs settle steps until no two bodies overlap by more than [`OVERLAP_TOLERANCE`], at most
    /// [`SETTLE_STEPS`]; returns how many it took (0 when nothing overlapped).
    pub(super) fn settle(&mut self) -> Result<usize, WorldError> {
        let mut steps = 0;
        while let Some(overlap) = self.deepest_overlap() {
            if steps == SETTLE_STEPS {
                if overlap.depth > OVERLAP_LIMIT {
                    return Err(WorldError::Overlap {
                        a: overlap.a,
                        b: overlap.b,
                        depth: overlap.depth,
                        steps,
                    });
                }
                break;
            }
            self.zero_velocities();
            self.physics_step();
            self.zero_velocities();
            steps += 1;
        }
        if steps > 0 {
            // Box2D's bodies were awake at the first observation (its one step is shorter than
            // the 0.5 s of rest that sleep takes); settled ones here may have fallen asleep
            for &h in self.object_handles.iter().chain(&self.agent_handles) {
                self.bodies[h].wake_up(true);
            }
        }
        Ok(steps)
    }

    fn zero_velocities(&mut self) {
        for &h in self.object_handles.iter().chain(&self.agent_handles) {
            let body = &mut self.bodies[h];
            body.set_linvel(Vector::ZERO, false);
            body.set_angvel(0.0, false);
        }
    }

    fn body_of(&self, collider: &Collider) -> Body {
        let parent = collider.parent();
        if let Some(i) = self.agent_handles.iter().position(|&h| Some(h) == parent) {
            Body::Agent(i)
        } else if let Some(k) = self.object_handles.iter().position(|&h| Some(h) == parent) {
            Body::Object(k)
        } else {
            Body::Wall
        }
    }

    /// The deepest interpenetration of two bodies beyond [`OVERLAP_TOLERANCE`], if any.
    pub fn deepest_overlap(&self) -> Option<Overlap> {
        let colliders: Vec<(&Collider, Aabb)> =
            self.colliders.iter().map(|(_, c)| (c, c.compute_aabb())).collect();
        let mut deepest: Option<Overlap> = None;
        for (n, (c1, box1)) in colliders.iter().enumerate() {
            for (c2, box2) in &colliders[n + 1..] {
                if c1.parent() == c2.parent() || !box1.intersects(box2) {
                    continue;
                }
                // every pair of our shapes is supported; an unsupported one would not be a contact
                let Ok(Some(contact)) =
                    query::contact(c1.position(), c1.shape(), c2.position(), c2.shape(), 0.0)
                else {
                    continue;
                };
                let depth = -contact.dist;
                if depth > OVERLAP_TOLERANCE && deepest.is_none_or(|d| depth > d.depth) {
                    deepest = Some(Overlap { a: self.body_of(c1), b: self.body_of(c2), depth });
                }
            }
        }
        deepest
    }
}
