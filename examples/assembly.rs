//! The paper's assembly findings (Section 5.2, Figs. 7, 8 and 12): M-embedding policies against
//! the MLP on the assembly task and the mean/max policy's transfer to other swarm sizes
//! (experiments/assembly.toml), then the same policy trained on sizes drawn per episode
//! (experiments/assembly-variable.toml) and its transfer against the fixed-size one's
//! (docs/results.md).
//!
//!     cargo run --release --example assembly -- --scale smoke    # every policy once, seconds
//!     cargo run --release --example assembly -- --scale quick    # 30 runs, about 3 minutes each
//!     cargo run --release --example assembly -- --scale paper --shard 0/4
//!     cargo run --release --example assembly -- --report-only    # the report of what is there
//!
//! Quick runs go into `results/assembly` and `results/assembly-variable`, paper runs into
//! `results/assembly-paper`, where the committed runs are found and skipped; smoke runs into
//! `target/smoke/`.

#[path = "reproduce/mod.rs"]
mod reproduce;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    reproduce::main(&["assembly", "assembly-variable"])
}
