//! swarm-bench: the Kilobot swarm world of the paper's experiments on rapier2d.
//!
//! The data flow: a [`scenario`] file samples an episode's bodies; the [`world`] (the only user
//! of rapier2d) steps them with the original simulator's dynamics; [`observe`] turns the state
//! into each agent's dme sets; [`task`] scores each step from the objects before and after it;
//! [`env`](mod@env) ties these together per episode and vectorises them over cores; [`render`] draws
//! states and episodes.
//!
//! Training: [`policy`] is the shared Gaussian policy on a dme network (with exact
//! Fisher-vector products), [`sampling`] collects batches from many envs as one dme batch,
//! [`trpo`] is the update (GAE, conjugate gradient, line search, value fit), [`trainer`] the
//! config, loop, logs, checkpoints and evaluation, [`pendulum`] the sanity task and [`plot`] the
//! learning curves. The `swarm-bench` binary exposes training, evaluation, roll-outs, rendering,
//! plots and benchmarks.

pub mod env;
pub mod observe;
pub mod pendulum;
pub mod plot;
pub mod policy;
pub mod render;
pub mod sampling;
pub mod scenario;
pub mod task;
pub mod trainer;
pub mod trpo;
pub mod world;
