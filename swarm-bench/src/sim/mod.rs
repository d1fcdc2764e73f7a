//! The simulator: a [`scenario`] file samples an episode's bodies (a bad one is an
//! [`error::ScenarioError`]); the [`world`] (the only user
//! of rapier2d) steps them with the original simulator's dynamics; [`observe`] turns the state
//! into each agent's dme sets, as far as its [`sensing`] reaches; [`task`] scores each step from
//! the objects before and after it;
//! [`env`](mod@env) ties these together per episode and steps many of them in parallel.
//! [`scripted`] policies drive [`trace`] (roll-outs as CSV) and [`bench`](mod@bench) (env
//! throughput).

pub mod bench;
pub mod env;
pub mod error;
pub mod observe;
pub mod scenario;
pub mod scripted;
pub mod sensing;
pub mod task;
pub mod trace;
pub mod world;
