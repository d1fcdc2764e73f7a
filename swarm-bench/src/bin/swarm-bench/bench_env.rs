//! `swarm-bench bench-env`: env throughput.

use crate::print_out;
use crate::scripted::load_scenario;
use clap::Args;
use std::path::PathBuf;
use swarm_bench::sim::bench::bench_env;
use swarm_bench::sim::scenario::Count;

/// Measures env steps per second (random actions, observations and reward every step) for
/// one env on one core and for the vectorised env on all cores; prints JSON.
#[derive(Args)]
pub struct BenchEnvArgs {
    /// Scenario file; the reference case when omitted.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Env steps per env.
    #[arg(long, default_value_t = 4096)]
    steps: usize,
    /// Envs of the vectorised run.
    #[arg(long, default_value_t = 64)]
    envs: usize,
    /// Override the number of agents (fixed count).
    #[arg(long)]
    agents: Option<usize>,
}

impl BenchEnvArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        let mut s = load_scenario(&self.scenario)?;
        if let Some(n) = self.agents {
            s.agents.count = Count::Fixed(n);
            s.validate()?;
        }
        let r = bench_env(&s, self.steps, self.envs)?;
        let json = serde_json::json!({
            "scenario": { "agents": r.agents, "objects": r.objects, "substeps": r.substeps },
            "single_env_one_core": { "env_steps_per_s": r.single_env_steps_per_s,
                "agent_steps_per_s": r.single_env_steps_per_s * r.agents as f64 },
            "vectorised": { "envs": r.envs, "threads": r.threads, "env_steps_per_s":
                r.vectorised_env_steps_per_s, "agent_steps_per_s": r.vectorised_env_steps_per_s *
                    r.agents as f64 },
        });
        print_out(&serde_json::to_string_pretty(&json)?)
    }
}
