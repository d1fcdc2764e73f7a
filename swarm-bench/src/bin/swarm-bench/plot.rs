//! `swarm-bench plot`: learning curves of run logs.

use clap::Args;
use std::path::PathBuf;
use swarm_bench::viz::plot::plot_runs;

/// Draws one column of runs' logs against the iteration as an SVG (learning curves).
#[derive(Args)]
pub struct PlotArgs {
    /// Run folders (one line each, labelled by the folder's name).
    #[arg(long = "run", required = true)]
    runs: Vec<PathBuf>,
    /// The log column.
    #[arg(long, default_value = "return_mean")]
    column: String,
    /// A horizontal reference line at this value (for example a random policy's).
    #[arg(long, allow_negative_numbers = true)]
    baseline: Option<f64>,
    /// Its legend.
    #[arg(long, default_value = "random policy")]
    baseline_label: String,
    /// Title.
    #[arg(long, default_value = "")]
    title: String,
    /// Output SVG.
    #[arg(long)]
    out: PathBuf,
}

impl PlotArgs {
    pub fn run(self) -> Result<(), Box<dyn std::error::Error>> {
        plot_runs(
            &self.runs,
            &self.column,
            self.baseline.map(|b| (b, self.baseline_label.as_str())),
            &self.title,
            &self.out,
        )?;
        eprintln!("wrote {}", self.out.display());
        Ok(())
    }
}
