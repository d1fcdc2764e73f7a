//! swarm-bench: the Kilobot swarm world of the paper's experiments on rapier2d.
//!
//! The data flow: a [`scenario`] file samples an episode's bodies; the [`world`] (the only user
//! of rapier2d) steps them with the original simulator's dynamics; [`observe`] turns the state
//! into each agent's dme sets; [`task`] scores each step from the objects before and after it;
//! [`env`](mod@env) ties these together per episode and vectorises them over cores; [`render`] draws
//! states and episodes. The `swarm-bench` binary exposes roll-outs, rendering and benchmarks.

pub mod env;
pub mod observe;
pub mod pendulum;
pub mod policy;
pub mod render;
pub mod sampling;
pub mod scenario;
pub mod task;
pub mod trainer;
pub mod trpo;
pub mod world;
