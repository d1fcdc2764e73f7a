//! `swarm-bench eval`: a run's policy, or the random one, on fresh episodes.

use crate::print_out;
use clap::Args;
use std::path::PathBuf;
use swarm_bench::train::{evaluate, with_counts, EvalPolicy, LoadedRun, RunDir, EVAL_SEED};

/// Evaluates a run's policy deterministically (its mean action), or as it acts in training
/// (`--stochastic`); prints JSON with `mean_return`.
#[derive(Args)]
pub struct EvalArgs {
    /// The run folder.
    #[arg(long)]
    run: PathBuf,
    /// Agents per episode (swarm; DME policies take any count).
    #[arg(long)]
    agents: Option<usize>,
    /// Objects per episode (swarm, one object group).
    #[arg(long)]
    objects: Option<usize>,
    /// Episodes.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of the evaluation episodes.
    #[arg(long, default_value_t = EVAL_SEED)]
    seed: u64,
    /// Uniform random actions instead of the policy (the baseline to beat).
    #[arg(long)]
    random: bool,
    /// Actions sampled from the policy, as in training, instead of its mean action.
    #[arg(long, conflicts_with = "random")]
    stochastic: bool,
}

impl EvalArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        let LoadedRun { config, policy, stale_final, .. } = RunDir::new(&self.run).load()?;
        if let Some(note) = stale_final {
            eprintln!("note: {note}");
        }
        let config = with_counts(&config, self.agents, self.objects)?;
        let how = match (self.random, self.stochastic) {
            (true, _) => EvalPolicy::Random,
            (false, true) => EvalPolicy::Stochastic(&policy),
            (false, false) => EvalPolicy::Deterministic(&policy),
        };
        let report = evaluate(&config, how, self.episodes, self.seed)?;
        print_out(&serde_json::to_string_pretty(&report)?)
    }
}
