//! swarm-bench: the Kilobot swarm world of the paper's experiments on rapier2d.
//!
//! Built so far (issue 3, first steps): [`world`], the arena, kilobots and objects with the
//! original simulator's dynamics, checked against its measured figures; [`observe`], each
//! agent's observation as dme sets. Scenarios, tasks, the vectorised env, the CLI and TRPO
//! follow in later steps.

pub mod env;
pub mod observe;
pub mod render;
pub mod scenario;
pub mod task;
pub mod world;
