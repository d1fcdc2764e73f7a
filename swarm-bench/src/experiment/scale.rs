//! The scales a reproduction of the paper runs at. Each finding has one experiment file per
//! scale in `experiments/`: `NAME.toml` at the `quick` budget and `NAME-paper.toml` at the
//! original's batch and iterations; `smoke` cuts the quick file to seconds (one seed, one tiny
//! iteration, two short evaluation episodes, one roll-out per transfer cell, runs under
//! `target/smoke/NAME`) to show that every policy of it runs, as CI does.
//!
//! ```no_run
//! use swarm_bench::experiment::Scale;
//! let experiment = Scale::Smoke.experiment(".".as_ref(), "push")?;
//! assert_eq!(experiment.runs.len(), experiment.params.policies.len());
//! # Ok::<(), swarm_bench::experiment::ExperimentError>(())
//! ```

use super::file::{Experiment, ExperimentParams};
use super::ExperimentError;
use std::path::{Path, PathBuf};

/// A scale of a reproduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// The quick experiment cut to seconds: every policy once, nothing learned.
    Smoke,
    /// The quick budget (`experiments/NAME.toml`).
    Quick,
    /// The original's scale (`experiments/NAME-paper.toml`).
    Paper,
}

/// The overrides of a smoke run: one iteration of 2 envs x 64 steps, episodes of 48 steps (one
/// ends), the temperatures kept before and after it.
pub const SMOKE_SET: [&str; 6] = [
    "iterations=1",
    "envs=2",
    "steps_per_env=64",
    "checkpoint_every=1",
    "env.scenario.episode_length=48",
    "beta_snapshots=[1]",
];

impl std::str::FromStr for Scale {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "smoke" => Ok(Scale::Smoke),
            "quick" => Ok(Scale::Quick),
            "paper" => Ok(Scale::Paper),
            _ => Err(format!("unknown scale {s:?}: use smoke, quick or paper")),
        }
    }
}

impl Scale {
    /// The experiment file of finding `name` at this scale, under `root`.
    pub fn file(self, root: &Path, name: &str) -> PathBuf {
        match self {
            Scale::Smoke | Scale::Quick => root.join("experiments").join(format!("{name}.toml")),
            Scale::Paper => root.join("experiments").join(format!("{name}-paper.toml")),
        }
    }

    /// Reads and checks the experiment of finding `name` at this scale; its paths (written
    /// relative to the repository) are taken relative to `root`.
    pub fn experiment(self, root: &Path, name: &str) -> Result<Experiment, ExperimentError> {
        let path = self.file(root, name);
        let text = std::fs::read_to_string(&path).map_err(|e| ExperimentError::io(&path, e))?;
        let mut params = ExperimentParams::from_toml(&text).map_err(|e| e.in_file(&path))?;
        params.base = root.join(&params.base);
        let out = params.out.take().unwrap_or_else(|| PathBuf::from("runs").join(&params.name));
        params.out = Some(root.join(out));
        if let Some(a) = params.transfer.as_mut().and_then(|t| t.against.as_mut()) {
            a.results = root.join(&a.results);
        }
        if self == Scale::Smoke {
            params.name = format!("{}-smoke", params.name);
            params.out = Some(root.join("target/smoke").join(name));
            params.seeds.truncate(1);
            params.iterations = None;
            params.set.extend(SMOKE_SET.iter().map(|s| s.to_string()));
            params.eval.episodes = 2;
            if let Some(t) = params.transfer.as_mut() {
                // one roll-out per cell, compared with the other finding's smoke grid
                t.episodes = 1;
                if let Some(a) = t.against.as_mut() {
                    let finding = a.results.file_name().map(PathBuf::from).unwrap_or_default();
                    a.results = root.join("target/smoke").join(finding);
                }
            }
            for p in &mut params.policies {
                if let Some(seeds) = p.seeds.as_mut() {
                    seeds.truncate(1);
                }
            }
        }
        params.check()
    }
}
