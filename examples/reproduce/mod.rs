//! What every reproduction example does: the experiments of one finding at a scale
//! (`swarm_bench::experiment::Scale`), each trained through the resumable runner, then its
//! report and, when its file has a `[transfer]` table, its transfer grid. Started again, it
//! skips finished runs and resumes interrupted ones from their checkpoints.

use clap::Parser;
use std::path::PathBuf;
use swarm_bench::experiment::{
    curves_beside, run_experiment, run_transfer, write_report, write_transfer_report,
    ExperimentOptions, Scale, Shard,
};

/// The arguments of a reproduction example.
#[derive(Parser, Debug)]
pub struct Args {
    /// `smoke` (every policy once, seconds), `quick` (experiments/NAME.toml) or `paper`
    /// (experiments/NAME-paper.toml).
    #[arg(long, default_value = "quick", value_parser = |s: &str| s.parse::<Scale>())]
    pub scale: Scale,
    /// Runs at once (the 2 cores are shared among them).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// This machine's share of the runs, `I/N` (0-based), to split them between machines.
    #[arg(long, default_value = "0/1", value_parser = |s: &str| Shard::parse(s).map_err(|e|
        e.to_string()))]
    pub shard: Shard,
    /// Only gather what is there into the report (the transfer grid from its `transfer.csv`);
    /// train and evaluate nothing.
    #[arg(long)]
    pub report_only: bool,
}

/// Runs the experiments `names` (in order: a transfer grid compared with another experiment's
/// comes after it) as the command line says and prints their summaries.
pub fn main(names: &[&str]) -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    if args.jobs == 0 {
        return Err("--jobs must be at least 1".into());
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    for name in names {
        let experiment = args.scale.experiment(&root, name)?;
        if !args.report_only {
            let t = std::time::Instant::now();
            let options =
                ExperimentOptions { shard: args.shard, jobs: args.jobs, stop: None, verbose: true };
            let s = run_experiment(&experiment, options)?;
            eprintln!(
                "{name}: {} runs trained in {:.0} s ({} finished before)",
                s.finished,
                t.elapsed().as_secs_f64(),
                s.skipped
            );
        }
        let (mut files, summary) = write_report(&experiment)?;
        println!("{summary}");
        if args.scale == Scale::Paper {
            // the paper-scale curves beside the quick ones, by env steps
            let quick = Scale::Quick.experiment(&root, name)?;
            let policies: Vec<&str> =
                experiment.params.policies.iter().map(|p| p.name.as_str()).collect();
            files.extend(curves_beside(
                [&experiment, &quick],
                ["paper", "quick"],
                &policies,
                "beside-quick",
            )?);
        }
        if experiment.params.transfer.is_some() {
            // the committed results keep no policy files: their grid is remade from transfer.csv
            let grid = match args.report_only {
                true => write_transfer_report(&experiment)?,
                false => {
                    Some(run_transfer(&experiment, &mut |line| eprintln!("transfer: {line}"))?)
                }
            };
            match grid {
                Some((more, grid)) => {
                    println!("{grid}");
                    files.extend(more);
                }
                None => eprintln!("{name}: no transfer.csv yet, so no transfer grid"),
            }
        }
        for f in files {
            eprintln!("wrote {}", f.display());
        }
    }
    Ok(())
}
