//! `swarm-bench experiment …`: many runs from one experiment file.

use crate::stop::{set_stop_handler, STOP};
use crate::{print_out, Outcome, Usage};
use clap::Subcommand;
use std::path::PathBuf;
use swarm_bench::experiment::{self as exp, Experiment, ExperimentOptions, Shard, SlurmOptions};

/// Experiments: policies x seeds from one TOML file, sharded, resumable, reported.
#[derive(Subcommand)]
pub enum ExperimentCommand {
    /// Runs the experiment's runs (or one shard of them): finished runs are skipped, interrupted
    /// ones resume from their checkpoint. Ctrl-C checkpoints the runs in progress and stops.
    Run {
        /// The experiment file (TOML; see experiments/).
        file: PathBuf,
        /// Only shard I of N (0-based): the runs whose index is I modulo N.
        #[arg(long, value_name = "I/N")]
        shard: Option<String>,
        /// Runs at once; the threads are shared among them. Results do not depend on it.
        #[arg(long, default_value_t = 1)]
        jobs: usize,
        /// A line per checkpoint of every run, not only per run.
        #[arg(long)]
        verbose: bool,
    },
    /// Shows where every run stands.
    Status {
        /// The experiment file.
        file: PathBuf,
    },
    /// Gathers the run folders into results.csv, summary.md and learning curves (SVG).
    Report {
        /// The experiment file.
        file: PathBuf,
    },
    /// Evaluates the finished runs of the file's `[transfer]` policies over its grid of agent
    /// and object counts: transfer.csv, transfer.md and heat maps (SVG).
    Transfer {
        /// The experiment file.
        file: PathBuf,
    },
    /// Writes a SLURM job-array script: one array task per shard.
    Slurm {
        /// The experiment file.
        file: PathBuf,
        /// Array tasks (shards); default one per run.
        #[arg(long)]
        shards: Option<usize>,
        /// CPUs per task (rayon's threads).
        #[arg(long, default_value_t = 2)]
        cpus_per_task: usize,
        /// Time limit of each task.
        #[arg(long, default_value = "04:00:00")]
        time: String,
        /// The script to write (default: <experiment name>.slurm).
        #[arg(long)]
        out: Option<PathBuf>,
        /// A script for any clone of the repository: it runs in the folder sbatch is called in,
        /// with that clone's release build, instead of this folder and this binary.
        #[arg(long)]
        portable: bool,
    },
}

/// Prints a report's summary and names its files.
fn show(files: Vec<PathBuf>, summary: &str) -> Result<Outcome, Box<dyn std::error::Error>> {
    print_out(summary)?;
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(Outcome::Done)
}

impl ExperimentCommand {
    pub fn run(self) -> Result<Outcome, Box<dyn std::error::Error>> {
        match self {
            ExperimentCommand::Run { file, shard, jobs, verbose } => {
                let e = Experiment::load(&file)?;
                let shard = shard.as_deref().map(Shard::parse).transpose()?.unwrap_or(Shard::ALL);
                set_stop_handler()?;
                let s = exp::run_experiment(
                    &e,
                    ExperimentOptions { shard, jobs, stop: Some(&STOP), verbose },
                )?;
                eprintln!(
                    "shard {}/{}: {} run{}, {} finished now, {} before{}",
                    shard.index,
                    shard.count,
                    s.runs,
                    if s.runs == 1 { "" } else { "s" },
                    s.finished,
                    s.skipped,
                    if s.interrupted { "; stopped, checkpoints written" } else { "" }
                );
                Ok(if s.interrupted { Outcome::Interrupted } else { Outcome::Done })
            }
            ExperimentCommand::Status { file } => {
                print_out(&exp::status(&Experiment::load(&file)?)?)?;
                Ok(Outcome::Done)
            }
            ExperimentCommand::Report { file } => {
                let (files, summary) = exp::write_report(&Experiment::load(&file)?)?;
                show(files, &summary)
            }
            ExperimentCommand::Transfer { file } => {
                let (files, summary) =
                    exp::run_transfer(&Experiment::load(&file)?, &mut |line| eprintln!("{line}"))?;
                show(files, &summary)
            }
            ExperimentCommand::Slurm { file, shards, cpus_per_task, time, out, portable } => {
                let e = Experiment::load(&file)?;
                let shards = shards.unwrap_or(e.runs.len());
                if shards == 0 || cpus_per_task == 0 {
                    return Err(
                        Usage("--shards and --cpus-per-task must be at least 1".into()).into()
                    );
                }
                let o = SlurmOptions::here(shards, cpus_per_task, time, portable)?;
                let out = out.unwrap_or_else(|| PathBuf::from(format!("{}.slurm", e.params.name)));
                swarm_bench::store::write_atomic(&out, exp::slurm_script(&e, &file, &o).as_bytes())
                    .map_err(|err| format!("cannot write {}: {err}", out.display()))?;
                let from = if portable {
                    " from the repository (after cargo build --release --bin swarm-bench)"
                } else {
                    ""
                };
                eprintln!(
                    "wrote {} ({} runs in {shards} array tasks); submit it{from} with: sbatch {}",
                    out.display(),
                    e.runs.len(),
                    out.display()
                );
                Ok(Outcome::Done)
            }
        }
    }
}
