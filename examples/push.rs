//! The paper's first finding (Section 5.1, Fig. 5): which agent x object poolings learn to push
//! four squares, whether a mean embedding of the objects prevents it, and whether either defect
//! of the original code makes it so (experiments/push.toml; docs/results.md, "Push").
//!
//!     cargo run --release --example push -- --scale smoke    # every policy once, seconds
//!     cargo run --release --example push -- --scale quick    # 49 runs, about 2.5 minutes each
//!     cargo run --release --example push -- --scale paper --shard 0/4
//!     cargo run --release --example push -- --report-only    # the report of what is there
//!
//! Quick and paper runs go into `results/push` and `results/push-paper`, where the committed
//! runs are found and skipped; smoke runs into `target/smoke/push`.

#[path = "reproduce/mod.rs"]
mod reproduce;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    reproduce::main(&["push"])
}
