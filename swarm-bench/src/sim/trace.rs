//! Scripted roll-outs as CSV (`swarm-bench rollout`): one row per body and env step, with the
//! state the step starts from and the reward the step earns.
//!
//! ```
//! use swarm_bench::sim::{env::Env, scenario::Scenario, trace::write_rollout};
//! let s = Scenario::from_toml("task = \"push\"\nepisode_length = 4\n[agents]\ncount = 2\n")?;
//! let mut env = Env::new(&s, 7)?;
//! let mut csv = Vec::new();
//! write_rollout(
//!     &mut env,
//!     3,
//!     |env, actions| actions.resize(env.world().agents().len(), [1.0, 0.0]),
//!     &mut csv,
//! )?;
//! assert_eq!(String::from_utf8(csv)?.lines().count(), 1 + 3 * 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use super::env::{Env, EnvError};
use std::io::Write;
use thiserror::Error;

/// Errors of a roll-out.
#[derive(Debug, Error)]
pub enum TraceError {
    /// From the env (bad actions).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// Writing the CSV.
    #[error("writing the trace: {0}")]
    Io(#[from] std::io::Error),
}

/// The CSV header of [`write_rollout`].
pub const HEADER: &str = "step,episode,body,index,x,y,theta,reward";

/// Steps `env` `steps` times with the actions `act` writes for it (into a cleared buffer, one
/// per agent) and writes the CSV to `out`; returns the summed reward.
pub fn write_rollout(
    env: &mut Env,
    steps: usize,
    mut act: impl FnMut(&Env, &mut Vec<[f32; 2]>),
    out: &mut impl Write,
) -> Result<f64, TraceError> {
    writeln!(out, "{HEADER}")?;
    let mut actions = Vec::new();
    let mut total = 0.0f64;
    for step in 0..steps {
        actions.clear();
        act(env, &mut actions);
        let episode = env.episode();
        let (agents, objects) = (env.world().agents().to_vec(), env.world().objects().to_vec());
        let outcome = env.step(&actions)?;
        total += outcome.reward as f64;
        let r = outcome.reward;
        for (i, a) in agents.iter().enumerate() {
            writeln!(
                out,
                "{step},{episode},agent,{i},{},{},{},{r}",
                a.pose.x, a.pose.y, a.pose.theta
            )?;
        }
        for (i, o) in objects.iter().enumerate() {
            writeln!(
                out,
                "{step},{episode},object,{i},{},{},{},{r}",
                o.pose.x, o.pose.y, o.pose.theta
            )?;
        }
    }
    out.flush()?;
    Ok(total)
}
