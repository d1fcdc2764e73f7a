//! `swarm-bench train`: a run from a config, or resumed from its checkpoint, then what it learned.

use crate::stop::{set_stop_handler, STOP};
use crate::{Outcome, Usage};
use clap::Args;
use std::path::PathBuf;
use std::time::Instant;
use swarm_bench::train::EVAL_SEED;
use swarm_bench::train::{RunDir, RunOptions, TrainConfig, Trainer};
use swarm_bench::viz::learned::show_what_it_learned;

/// Trains a policy with TRPO: progress bar, `log.csv`, checkpoints and the final
/// `policy.safetensors` in the output folder. Ctrl-C checkpoints and stops cleanly.
#[derive(Args)]
pub struct TrainArgs {
    /// Training config (TOML; see configs/).
    #[arg(long, required_unless_present = "resume")]
    config: Option<PathBuf>,
    /// Override a config key, like `--set trpo.max_kl=0.02` or `--set iterations=10`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output folder (a new run).
    #[arg(long, required_unless_present = "resume", conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its checkpoint, bit for bit.
    #[arg(long, conflicts_with = "config")]
    resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Episodes of the final evaluation against the random policy (0: none).
    #[arg(long, default_value_t = 20)]
    eval_episodes: usize,
}

impl TrainArgs {
    pub fn run(self) -> Result<Outcome, Box<dyn std::error::Error>> {
        // held until the process ends: a second process on the same folder is refused
        let _lock;
        let (trainer, dir) = match (self.resume, self.config, self.out) {
            (Some(dir), _, _) => {
                let dir = RunDir::new(dir);
                _lock = dir.lock()?;
                (Trainer::resume(&dir, &self.set)?, dir)
            }
            (None, Some(c), Some(out)) => {
                let text = std::fs::read_to_string(&c)
                    .map_err(|e| format!("cannot read {}: {e}", c.display()))?;
                let out = RunDir::new(out);
                _lock = out.lock()?;
                if let Some(f) = out.run_file() {
                    let shown = out.path().display();
                    return Err(format!(
                        "{shown} already holds a run ({f}): use --resume {shown} or another --out"
                    )
                    .into());
                }
                (Trainer::new(TrainConfig::from_toml(&text, &self.set)?)?, out)
            }
            _ => return Err(Usage("give --config FILE --out DIR, or --resume DIR".into()).into()),
        };
        set_stop_handler()?;
        let c = trainer.config();
        let threads = rayon::current_num_threads();
        eprintln!(
            "training in {} ({} iterations, {} envs x {} steps, {threads} threads)",
            dir.path().display(),
            c.iterations(),
            c.envs(),
            c.steps_per_env()
        );
        let t = Instant::now();
        let summary = trainer.run_in(
            &dir,
            RunOptions {
                progress_bar: !self.quiet,
                stop: Some(&STOP),
                label: None,
                checkpoint_lines: true,
            },
        )?;
        let last = summary.last.as_ref();
        eprintln!(
            "{} after {} iterations in {:.1} s: last mean return {}, checkpoint in {}",
            if summary.interrupted { "stopped" } else { "done" },
            summary.iterations,
            t.elapsed().as_secs_f64(),
            last.and_then(|l| l.return_mean).map_or("-".into(), |r| format!("{r:.4}")),
            dir.file(RunDir::CHECKPOINT).display()
        );
        if summary.interrupted {
            return Ok(Outcome::Interrupted);
        }
        if self.eval_episodes > 0 {
            let l = show_what_it_learned(dir.path(), self.eval_episodes)?;
            if let Some(note) = &l.note {
                eprintln!("note: {note}");
            }
            eprintln!(
                "evaluated on {} episodes (seed {EVAL_SEED}) in {:.1} s: {}",
                self.eval_episodes,
                l.eval_seconds,
                l.comparison.summary()
            );
            eprintln!(
                "wrote {}",
                l.written.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
            );
        }
        Ok(Outcome::Done)
    }
}
