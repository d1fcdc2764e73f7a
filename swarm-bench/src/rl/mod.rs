//! The learner, in the order of the data: [`policy`] is the shared Gaussian policy on a dme
//! network (with exact Fisher-vector products); [`rollout`] collects batches from many envs as
//! one dme batch; [`gae`] turns them into advantages; [`trpo`] is the policy update (conjugate
//! gradient, line search) and [`value`] the value fit; [`stats`] holds the statistics they and
//! the reports share; [`pendulum`] is the sanity task behind the same env trait. No module
//! imports one that comes after it.

pub mod gae;
pub mod pendulum;
pub mod policy;
pub mod rollout;
pub mod stats;
pub mod trpo;
pub mod value;
