//! swarm-bench: the Kilobot swarm world of the paper's experiments on rapier2d.
//!
//! Built so far (issue 3, first step): [`world`], the arena, kilobots and objects with the
//! original simulator's dynamics, checked against its measured figures. Scenarios, tasks,
//! observations, the vectorised env, the CLI and TRPO follow in later steps.

pub mod world;
