//! `swarm-bench render`: an episode as an animated GIF.

use crate::scripted::{load_scenario, parse_action, PolicyName};
use clap::Args;
use std::path::PathBuf;
use swarm_bench::train::{LoadedRun, RunDir, SwarmActor};
use swarm_bench::viz::render::{render_scenario, Actor, EpisodeOptions};

/// Renders an episode of a scripted policy as an animated GIF (and PNG frames), in the
/// style of the paper's figures.
#[derive(Args)]
pub struct RenderArgs {
    /// Scenario file (TOML); the reference scenario when omitted.
    #[arg(long, conflicts_with = "run")]
    scenario: Option<PathBuf>,
    /// Render a trained run's policy (its mean action) in its scenario instead.
    #[arg(long, conflicts_with_all = ["policy", "action"])]
    run: Option<PathBuf>,
    /// The scripted policy.
    #[arg(long, value_enum, default_value = "random")]
    policy: PolicyName,
    /// The constant policy's action, `a0,a1` in [-1, 1].
    #[arg(long, default_value = "1,0.3", value_parser = parse_action)]
    action: [f32; 2],
    /// Env steps (default: one episode).
    #[arg(long)]
    steps: Option<usize>,
    /// Draw a frame every this many env steps.
    #[arg(long, default_value_t = 4)]
    every: usize,
    /// Image side in pixels.
    #[arg(long, default_value_t = 400)]
    size: usize,
    /// Seed of the env and of the random policy (default: the scenario's seed).
    #[arg(long)]
    seed: Option<u64>,
    /// Output GIF.
    #[arg(long)]
    out: PathBuf,
    /// Also write numbered PNG frames into this folder.
    #[arg(long)]
    frames: Option<PathBuf>,
}

impl RenderArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        let (scenario, actor) = match &self.run {
            Some(dir) => {
                let LoadedRun { config, policy, stale_final, .. } = RunDir::new(dir).load()?;
                if let Some(note) = stale_final {
                    eprintln!("note: {note}");
                }
                let s = config.scenario().cloned().ok_or("render needs a swarm run")?;
                (s, Actor::Trained(Box::new(SwarmActor::new(&config, policy)?)))
            }
            None => {
                (load_scenario(&self.scenario)?, Actor::Scripted(self.policy.with(self.action)))
            }
        };
        let o = EpisodeOptions {
            steps: self.steps,
            every: self.every,
            size: self.size,
            seed: self.seed,
        };
        let s = render_scenario(&scenario, actor, &o, &self.out, self.frames.as_deref())?;
        eprintln!(
            "wrote {} frames of {} env steps to {} (return {:.4})",
            s.frames,
            s.steps,
            self.out.display(),
            s.total_reward
        );
        Ok(())
    }
}
