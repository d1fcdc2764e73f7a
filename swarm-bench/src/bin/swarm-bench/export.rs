//! `swarm-bench export`: a run's policy as integer C for a Kilobot-class robot.

use crate::Usage;
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use swarm_bench::export::{
    action_errors, quantize_run, record_observations, write_c, ExportParams,
};
use swarm_bench::train::{evaluate, EvalPolicy, EVAL_SEED};

#[derive(Clone, Copy, ValueEnum)]
enum Format {
    /// C99: a header and a source with `PREFIX_act`, integer only.
    C,
}

/// Quantises a run's policy (its mean action) to int8, calibrated on recorded observations,
/// writes it as C99 with `export.json`, and prints how far its actions lie from the f32
/// policy's on 10,000 other observations.
#[derive(Args)]
pub struct ExportArgs {
    /// The run folder.
    #[arg(long)]
    run: PathBuf,
    /// The output format.
    #[arg(long, value_enum, default_value = "c")]
    format: Format,
    /// The folder to write into.
    #[arg(long)]
    out: PathBuf,
    /// Whose limits to check: atmega328p (a Kilobot) or host.
    #[arg(long, default_value = "atmega328p")]
    target: String,
    /// The start of the C symbols and of the file names.
    #[arg(long, default_value = "policy")]
    prefix: String,
    /// Episodes whose observations calibrate the int8 scales.
    #[arg(long, default_value_t = 4)]
    calibration_episodes: usize,
    /// Their seed.
    #[arg(long, default_value_t = 3000)]
    calibration_seed: u64,
    /// Also play the 20 evaluation episodes with the integer, the f32 and the random policy.
    #[arg(long)]
    eval: bool,
}

impl ExportArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        let Format::C = self.format;
        if self.calibration_episodes == 0 {
            return Err(Usage("--calibration-episodes must be >= 1".into()).into());
        }
        let params = ExportParams {
            target: self.target,
            prefix: self.prefix,
            calibration_episodes: self.calibration_episodes,
            calibration_seed: self.calibration_seed,
        };
        params.check()?;
        // one calibration serves the files and the check below
        let (config, policy, q, samples) = quantize_run(&self.run, &params)?;
        let report = write_c(&self.run, &self.out, &params, &config, &q, samples)?;
        println!(
            "wrote {} ({} mode, {} parameters): {} bytes of tables, {} bytes of buffers, \
                calibrated on {} observations",
            report.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(" and "),
            report.sensing_mode,
            report.parameters,
            report.table_bytes,
            report.buffer_bytes,
            report.calibration_samples
        );
        let check = record_observations(&config, &policy, 2, params.calibration_seed + 1)?;
        let e = action_errors(&policy, &q, &check, 10_000)?;
        println!(
            "integer against f32 on {} other observations: mean |error| of the action {:.4} \
                (median {:.4}, 90 % {:.4}, 99 % {:.4}, max {:.4})",
            e.samples, e.mean, e.p50, e.p90, e.p99, e.max
        );
        if self.eval {
            let episodes = 20;
            for (name, how) in [
                ("integer", EvalPolicy::Integer(&q)),
                ("f32", EvalPolicy::Deterministic(&policy)),
                ("random", EvalPolicy::Random),
            ] {
                let r = evaluate(&config, how, episodes, EVAL_SEED)?;
                let d = r.mean_final_pair_distance.map_or("-".into(), |d| format!("{d:.4}"));
                println!(
                    "{name:>8}: mean return {:.4}, final pair distance {d} ({episodes} \
                    episodes, seed {EVAL_SEED})",
                    r.mean_return
                );
            }
        }
        Ok(())
    }
}
