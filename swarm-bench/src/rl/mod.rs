//! The learner, in the order of the data: [`env`](mod@env) is the trainer's view of an
//! environment (the Kilobot worlds and [`pendulum`], the sanity task, behind one trait);
//! [`policy`] is the shared Gaussian policy on a dme network (with exact Fisher-vector
//! products); [`rollout`] collects batches from many envs as one dme batch; [`gae`] turns them
//! into advantages; [`trpo`] is the policy update (conjugate gradient, line search) and
//! [`value`] the value fit; [`stats`] holds the statistics they and the reports share.

pub mod env;
pub mod gae;
pub mod normalize;
pub mod pendulum;
pub mod policy;
pub mod rollout;
pub mod stats;
pub mod trpo;
pub mod value;
