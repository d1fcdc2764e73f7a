//! `swarm-bench rollout`: a scripted episode as a CSV trace.

use crate::scripted::{load_scenario, parse_action, PolicyName};
use clap::Args;
use std::path::PathBuf;
use swarm_bench::sim::env::Env;
use swarm_bench::sim::scripted::policy_rng;
use swarm_bench::sim::trace::write_rollout;
use swarm_bench::store::AtomicFile;

/// Runs a scripted policy and writes a CSV trace: one row per body and env step with the
/// pose the step starts from and the reward it earns.
#[derive(Args)]
pub struct RolloutArgs {
    /// Scenario file (TOML); the reference scenario when omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// The scripted policy.
    #[arg(long, value_enum, default_value = "random")]
    policy: PolicyName,
    /// The constant policy's action, `a0,a1` in [-1, 1].
    #[arg(long, default_value = "1,0", value_parser = parse_action)]
    action: [f32; 2],
    /// Env steps.
    #[arg(long, default_value_t = 512)]
    steps: usize,
    /// Seed of the env and of the random policy (default: the scenario's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output CSV.
    #[arg(long)]
    out: PathBuf,
}

impl RolloutArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        let scenario = load_scenario(&self.scenario)?;
        let seed = self.seed.unwrap_or(scenario.seed);
        let mut env = Env::new(&scenario, seed)?;
        let mut rng = policy_rng(seed);
        let policy = self.policy.with(self.action);
        let out = &self.out;
        let mut f =
            AtomicFile::create(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
        let total = write_rollout(
            &mut env,
            self.steps,
            |env, actions| policy.actions(env.world().agents().len(), &mut rng, actions),
            &mut f,
        )?;
        f.commit().map_err(|e| format!("cannot write {}: {e}", out.display()))?;
        eprintln!("wrote {} env steps to {} (return {total:.4})", self.steps, out.display());
        Ok(())
    }
}
