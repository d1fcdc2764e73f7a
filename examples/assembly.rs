//! The paper's assembly findings (Section 5.2, Figs. 7 and 8): M-embedding policies against
//! the MLP on the assembly task (experiments/assembly.toml; docs/results.md).
//!
//!     cargo run --release --example assembly -- --scale smoke    # every policy once, seconds
//!     cargo run --release --example assembly -- --scale quick    # 25 runs, about 2.5 minutes each
//!     cargo run --release --example assembly -- --scale paper --shard 0/4
//!     cargo run --release --example assembly -- --report-only    # the report of what is there
//!
//! Quick and paper runs go into `results/assembly` and `results/assembly-paper`, where the
//! committed runs are found and skipped; smoke runs into `target/smoke/assembly`.

#[path = "reproduce/mod.rs"]
mod reproduce;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    reproduce::main("assembly")
}
