//! What a finished run learned, as `swarm-bench train` shows it at the end: the trained policy
//! and the random one on the same evaluation episodes (`eval.json`), the learning curve
//! (`curve.svg`) and, for swarms, an episode of the trained policy (`episode.gif`).

use super::plot::{plot_runs, PlotError};
use super::render::{render_scenario, Actor, EpisodeOptions, RenderError};
use crate::train::{compare, Comparison, LoadedRun, RunDir, SwarmActor, TrainError, EVAL_SEED};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors of [`show_what_it_learned`].
#[derive(Debug, Error)]
pub enum LearnedError {
    /// Loading or evaluating the run.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// Drawing the curve.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Rendering the episode.
    #[error(transparent)]
    Render(#[from] RenderError),
}

/// What [`show_what_it_learned`] found and wrote.
pub struct Learned {
    /// The trained policy against the random one.
    pub comparison: Comparison,
    /// Seconds the evaluation took.
    pub eval_seconds: f64,
    /// Set when the final policy file was older than the checkpoint (see [`LoadedRun`]).
    pub note: Option<String>,
    /// The files written: `eval.json`, `curve.svg` and, for swarms, `episode.gif`.
    pub written: Vec<PathBuf>,
}

/// Evaluates the run in `dir` on `episodes` episodes of [`EVAL_SEED`] against the random
/// policy, and writes `eval.json`, `curve.svg` (the final pair distance of the training
/// episodes where the task has one, else their return, with the random policy's as the
/// baseline) and, for swarms, `episode.gif` (one evaluation episode).
pub fn show_what_it_learned(dir: &Path, episodes: usize) -> Result<Learned, LearnedError> {
    let LoadedRun { config, policy, iteration, stale_final } = RunDir::new(dir).load()?;
    let t = std::time::Instant::now();
    let mut comparison = compare(&config, &policy, episodes, EVAL_SEED)?;
    comparison.iteration = iteration;
    let eval_seconds = t.elapsed().as_secs_f64();
    let mut written = vec![comparison.write(dir)?];
    let (column, baseline) = match comparison.random.mean_final_pair_distance {
        Some(d) => ("final_pair_distance", d),
        None => ("return_mean", comparison.random.mean_return),
    };
    let curve = dir.join(RunDir::CURVE);
    plot_runs(
        &[dir.to_path_buf()],
        column,
        Some((baseline, "random policy (eval)")),
        &format!("{column} of the training episodes"),
        &curve,
    )?;
    written.push(curve);
    if let Some(s) = config.scenario().cloned() {
        let gif = dir.join(RunDir::EPISODE);
        let actor = Actor::Trained(Box::new(SwarmActor::new(&config, policy)?));
        let o = EpisodeOptions { size: 300, seed: Some(EVAL_SEED), ..EpisodeOptions::default() };
        render_scenario(&s, actor, &o, &gif, None)?;
        written.push(gif);
    }
    Ok(Learned { comparison, eval_seconds, note: stale_final, written })
}
