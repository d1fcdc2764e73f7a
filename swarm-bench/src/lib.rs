//! swarm-bench: the Kilobot swarm world of the paper's experiments on rapier2d, and TRPO
//! training of dme set-embedding policies on it.
//!
//! The folders follow the data flow:
//! - [`sim`]: scenario → world → observations and task rewards → env (episodes, many in parallel);
//! - [`rl`]: policy, rollouts, the TRPO update with GAE and the value fit, Pendulum as a sanity
//!   env;
//! - [`train`]: a run — config, networks, loop, log, checkpoints, evaluation;
//! - [`experiment`]: many runs (policies x seeds) from one file, sharded, resumable, reported;
//! - [`export`]: a trained policy in integers, as C for a Kilobot's microcontroller;
//! - [`pointcloud`]: meshes (OFF, PLY), synthetic shapes, surface sampling, labelled clouds;
//! - [`viz`]: rendering of states and episodes, learning curves, charts and heat maps, and what
//!   a finished run learned.
//!
//! Beside them: [`store`] writes every file atomically, and [`crash`] names the points where the
//! crash test stops a process.
//!
//! The `swarm-bench` binary exposes training, evaluation, roll-outs, rendering, plots and
//! benchmarks.

pub mod crash;
pub mod experiment;
pub mod export;
pub mod pointcloud;
pub mod rl;
pub mod sim;
pub mod store;
pub mod train;
#[cfg(feature = "viz")]
pub mod viz;
