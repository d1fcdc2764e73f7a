//! `swarm-bench render`: an episode as an animated GIF, or as an HTML page to play and inspect.

use crate::scripted::{load_scenario, parse_action, PolicyName};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};
use swarm_bench::sim::scenario::Scenario;
use swarm_bench::store::AtomicFile;
use swarm_bench::train::{Architecture, LoadedRun, RunDir, SwarmActor};
use swarm_bench::viz::page;
use swarm_bench::viz::render::{render_scenario, Actor, EpisodeOptions};

/// What `render` writes.
#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub enum Format {
    /// An animated GIF (and PNG frames with --frames).
    Gif,
    /// One self-contained HTML page: play, scrub, and click an agent to inspect what it sensed
    /// and which bodies its poolings weigh.
    Html,
}

/// Renders an episode of a trained run or a scripted policy as an animated GIF (and PNG
/// frames) in the style of the paper's figures, or as an HTML page to play and inspect.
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
    /// Output file: the GIF, or the HTML page.
    #[arg(long)]
    out: PathBuf,
    /// What to write.
    #[arg(long, value_enum, default_value = "gif")]
    format: Format,
    /// With --format html and --run: a second run shown beside the first on the same episode
    /// (the same scenario, seed and steps).
    #[arg(long, requires = "run")]
    compare: Option<PathBuf>,
    /// Also write numbered PNG frames into this folder.
    #[arg(long)]
    frames: Option<PathBuf>,
}

/// A run's scenario, its policy as an actor, and its label on a page.
fn load_run(dir: &Path) -> Result<(Scenario, Actor, String), Box<dyn std::error::Error>> {
    let LoadedRun { config, policy, stale_final, .. } = RunDir::new(dir).load()?;
    if let Some(note) = stale_final {
        eprintln!("note: {note}");
    }
    let s = config.scenario().cloned().ok_or("render needs a swarm run")?;
    let kind = match config.network().architecture {
        Architecture::Mlp => "MLP".to_string(),
        Architecture::Dme => "M-embeddings".to_string(),
    };
    let label = format!("{} ({kind})", dir.display());
    Ok((s, Actor::Trained(Box::new(SwarmActor::new(&config, policy)?)), label))
}

impl RenderArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        if self.compare.is_some() && self.format != Format::Html {
            return Err("--compare needs --format html".into());
        }
        let (scenario, actor, label) = match &self.run {
            Some(dir) => load_run(dir)?,
            None => {
                let p = self.policy.with(self.action);
                let label = match self.policy {
                    PolicyName::Random => "random policy".to_string(),
                    PolicyName::Constant => format!("constant action {:?}", self.action),
                };
                (load_scenario(&self.scenario)?, Actor::Scripted(p), label)
            }
        };
        if self.format == Format::Html {
            return self.page(scenario, actor, label);
        }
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

    fn page(
        &self,
        scenario: Scenario,
        actor: Actor,
        label: String,
    ) -> Result<(), Box<dyn std::error::Error>> {
        let seed = self.seed.unwrap_or(scenario.seed);
        let steps = self.steps.unwrap_or(scenario.episode_length);
        let mut runs = vec![page::record(&scenario, actor, seed, steps, &label)?];
        if let Some(dir) = &self.compare {
            let (other, actor, label) = load_run(dir)?;
            page::same_scenario(&scenario, &other)?;
            runs.push(page::record(&other, actor, seed, steps, &label)?);
        }
        let html = page::page_html(&scenario, seed, &runs)?;
        let out = &self.out;
        let err = |e: std::io::Error| format!("cannot write {}: {e}", out.display());
        let mut f = AtomicFile::create(out).map_err(err)?;
        std::io::Write::write_all(&mut f, html.as_bytes()).map_err(err)?;
        f.commit().map_err(err)?;
        let returns: Vec<String> = runs
            .iter()
            .map(|r| format!("{:.4}", r.episode.rewards.iter().map(|&x| x as f64).sum::<f64>()))
            .collect();
        eprintln!(
            "wrote {steps} env steps of {} run(s) to {} ({} KB; return {})",
            runs.len(),
            out.display(),
            html.len().div_ceil(1024),
            returns.join(" and ")
        );
        Ok(())
    }
}
