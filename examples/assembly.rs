//! The assembly task (Section 5.2 of the paper) for users who reproduce through
//! `cargo run --example`: trains the config of a scale on a few seeds with the experiment
//! runner and compares each run with the random policy on the same episodes.
//!
//!     cargo run --release --example assembly -- --scale quick             # 2 seeds
//!     cargo run --release --example assembly -- --scale quick --seeds 5
//!     cargo run --release --example assembly -- --scale paper --jobs 2
//!
//! `quick` is `configs/assembly-quick.toml` (the calibrated settings, docs/results.md) and
//! `paper` is `configs/assembly-paper.toml` (the original's). Runs go into
//! `runs/example-assembly-<scale>/` and resume when the example is started again; the report
//! (results.csv, summary.md, learning curves) is written there too.

use std::path::PathBuf;
use swarm_bench::experiment::{report, run_experiment, ExperimentOptions, ExperimentParams, PolicyParams, Shard};

/// Every setting of the example in one place.
struct Args {
    /// `quick` or `paper`.
    scale: String,
    /// Training seeds 1..=seeds.
    seeds: u64,
    /// Runs at once.
    jobs: usize,
}

fn parse() -> Result<Args, String> {
    let mut a = Args { scale: "quick".into(), seeds: 2, jobs: 1 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or(format!("{flag} needs a value"));
        match flag.as_str() {
            "--scale" => a.scale = value()?,
            "--seeds" => a.seeds = value()?.parse().map_err(|_| "--seeds takes a number")?,
            "--jobs" => a.jobs = value()?.parse().map_err(|_| "--jobs takes a number")?,
            _ => return Err(format!("unknown option {flag}; the options are --scale quick|paper, --seeds N, --jobs K")),
        }
    }
    if !["quick", "paper"].contains(&a.scale.as_str()) {
        return Err(format!("--scale {}: use quick or paper", a.scale));
    }
    if a.seeds == 0 || a.jobs == 0 {
        return Err("--seeds and --jobs must be at least 1".into());
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = parse()?;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let params = ExperimentParams {
        name: format!("example-assembly-{}", args.scale),
        base: root.join(format!("configs/assembly-{}.toml", args.scale)),
        out: Some(root.join(format!("runs/example-assembly-{}", args.scale))),
        seeds: (1..=args.seeds).collect(),
        iterations: None,
        set: vec![],
        eval: Default::default(),
        policies: vec![PolicyParams { name: "mean/max".into(), set: None, seeds: None }],
    };
    let experiment = params.check()?;
    let t = std::time::Instant::now();
    let s = run_experiment(&experiment, ExperimentOptions { shard: Shard::ALL, jobs: args.jobs, stop: None, verbose: true })?;
    eprintln!("{} runs trained in {:.0} s ({} finished before)", s.finished, t.elapsed().as_secs_f64(), s.skipped);
    let (files, summary) = report(&experiment)?;
    println!("{summary}");
    for f in files {
        eprintln!("wrote {}", f.display());
    }
    Ok(())
}
