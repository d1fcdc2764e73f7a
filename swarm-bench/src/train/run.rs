//! A whole run in its folder ([`RunDir`]): the loop over iterations with a progress bar, the log,
//! periodic checkpoints, a clean stop on request, and the final networks.

use super::log::{write_log, RunLog};
use super::run_dir::{RunDir, FINAL_ITERATION_KEY};
use super::{io_err, IterationLog, TrainError, Trainer};
use std::sync::atomic::{AtomicBool, Ordering};

/// Options of [`Trainer::run_in`].
#[derive(Clone, Copy, Default)]
pub struct RunOptions<'a> {
    /// Show an indicatif progress bar (with the `cli` feature; ignored without it).
    pub progress_bar: bool,
    /// Set (for example by a SIGINT handler) to checkpoint after the current iteration and stop.
    pub stop: Option<&'a AtomicBool>,
    /// Put before every line printed (which run it is, when several print at once).
    pub label: Option<&'a str>,
    /// Print a line (return, KL, speed) at every checkpoint.
    pub checkpoint_lines: bool,
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// Iterations done in total.
    pub iterations: usize,
    /// The last iteration's log.
    pub last: Option<IterationLog>,
    /// Stopped by the stop flag before the configured iterations.
    pub interrupted: bool,
}

impl Trainer {
    /// Runs to the configured iterations in the run folder `dir`: `config.toml`, `log.csv`
    /// (one row per iteration), `checkpoint/` every `checkpoint_every` iterations, at the end
    /// and when stopped, `betas.csv` at the config's `beta_snapshots`, and
    /// `policy.safetensors` / `value.safetensors` of the final networks.
    pub fn run_in(self, dir: &RunDir, options: RunOptions<'_>) -> Result<RunSummary, TrainError> {
        run_in(self, dir, options)
    }
}

fn run_in(
    mut trainer: Trainer,
    dir: &RunDir,
    options: RunOptions<'_>,
) -> Result<RunSummary, TrainError> {
    let out = dir.path();
    std::fs::create_dir_all(out).map_err(|e| io_err(out, e))?;
    let cfg_path = dir.file(RunDir::CONFIG);
    crate::store::write_atomic(&cfg_path, trainer.config.to_toml().as_bytes())
        .map_err(|e| io_err(&cfg_path, e))?;
    let log_path = dir.file(RunDir::LOG);
    // rows a crashed run wrote after its last checkpoint are dropped
    let mut rewrite = Some(if trainer.iteration == 0 {
        RunLog::empty(&log_path)
    } else {
        RunLog::read_until(&log_path, trainer.iteration)?
    });
    let total = trainer.config.iterations();
    let bar = progress_bar(options.progress_bar, total, trainer.iteration);
    let mut last = None;
    let mut interrupted = false;
    if trainer.iteration == 0 && !trainer.config.beta_snapshots().is_empty() {
        super::betas::record(dir, 0, trainer.policy.net(), &trainer.value)?;
    }
    while trainer.iteration < total {
        if options.stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            interrupted = true;
            break;
        }
        let log = match trainer.iterate() {
            Ok(l) => l,
            Err(e) => {
                bar.abandon();
                return Err(e);
            }
        };
        let (header, row) = log.csv_records();
        write_log(&log_path, rewrite.take(), &header, &row)?;
        bar.set_position(log.iteration as u64);
        bar.set_message(format!(
            "return {} kl {:.4} {:.0} steps/s{}",
            log.return_mean.map_or("-".into(), |r| format!("{r:.3}")),
            log.kl,
            log.steps_per_second,
            if log.rejected.is_empty() { String::new() } else { format!(" [{}]", log.rejected) }
        ));
        if trainer.config.beta_snapshots().contains(&log.iteration) {
            // the value network of this iteration's batch: its fit is still running
            trainer.finish_value_fit()?;
            super::betas::record(dir, log.iteration, trainer.policy.net(), &trainer.value)?;
        }
        if log.iteration.is_multiple_of(trainer.config.checkpoint_every()) {
            trainer.save_checkpoint(dir)?;
            bar.suspend(|| {
                if !options.checkpoint_lines {
                    return;
                }
                eprintln!(
                    "{}iteration {}: return {} kl {:.4} {:.0} env steps/s, checkpoint written",
                    options.label.map_or(String::new(), |l| format!("{l}: ")),
                    log.iteration,
                    log.return_mean.map_or("-".into(), |r| format!("{r:.4}")),
                    log.kl,
                    log.steps_per_second
                )
            });
        }
        last = Some(log);
    }
    if interrupted || !trainer.iteration.is_multiple_of(trainer.config.checkpoint_every()) {
        trainer.save_checkpoint(dir)?;
    }
    trainer.finish_value_fit()?;
    // each final file says which iteration it is of, so that one left behind by a crash after
    // a later checkpoint is never read as the newer one (RunDir::load)
    let meta = || {
        std::collections::HashMap::from([(
            FINAL_ITERATION_KEY.to_string(),
            trainer.iteration.to_string(),
        )])
    };
    let files = [
        (RunDir::POLICY, trainer.policy.to_safetensors_with_metadata(meta())?),
        (RunDir::VALUE, trainer.value.to_safetensors_with_metadata(meta())?),
    ];
    crate::crash::crash_point("final:before-files");
    for (name, bytes) in files {
        let p = dir.file(name);
        crate::store::write_atomic(&p, &bytes).map_err(|e| io_err(&p, e))?;
    }
    bar.finish_and_clear();
    Ok(RunSummary { iterations: trainer.iteration, last, interrupted })
}

#[cfg(feature = "cli")]
type Bar = indicatif::ProgressBar;

#[cfg(feature = "cli")]
fn progress_bar(show: bool, total: usize, done: usize) -> Bar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(total as u64);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] it {pos}/{len} {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    b.set_position(done as u64);
    b
}

/// Without the `cli` feature the library draws no progress bar (and needs no indicatif).
#[cfg(not(feature = "cli"))]
struct Bar;

#[cfg(not(feature = "cli"))]
fn progress_bar(_show: bool, _total: usize, _done: usize) -> Bar {
    Bar
}

#[cfg(not(feature = "cli"))]
impl Bar {
    fn set_position(&self, _: u64) {}
    fn set_message(&self, _: String) {}
    fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        f()
    }
    fn abandon(&self) {}
    fn finish_and_clear(&self) {}
}
