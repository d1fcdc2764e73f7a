//! The paper's segregation findings (Section 5.3, Figs. 9-12): the five policies on sorting two
//! types of squares apart (experiments/segregation.toml), whether one type is preferred, how
//! the softmax temperatures of the policy and the value network moved, and the softmax/softmax
//! policy's transfer to other swarm sizes (docs/results.md).
//!
//!     cargo run --release --example segregation -- --scale smoke    # every policy once, seconds
//!     cargo run --release --example segregation -- --scale quick    # 19 runs, 3-4 minutes each
//!     cargo run --release --example segregation -- --report-only    # the report of what is there
//!
//! Quick runs go into `results/segregation`, where the committed runs are found and skipped;
//! smoke runs into `target/smoke/`. The calibration of the quick budget is
//! experiments/segregation-calibration.toml (`swarm-bench experiment run` it).

#[path = "reproduce/mod.rs"]
mod reproduce;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    reproduce::main(&["segregation"])
}
