//! The fuzz suites at their CI budgets: every target's corpus (valid inputs and the repro of
//! every defect found so far) and then seeded mutants run in child processes under a 1 GiB
//! address-space limit and a 10 s timeout per input; any panic, abort, hang or broken promise
//! fails the test with the inputs that showed it. A long campaign:
//! `cargo run --release --bin fuzz -- --target T --inputs N`.

use dme_fuzz::{child_main, run_campaign, targets, Campaign, Target};
use std::process::Command;

/// Fixed, so that CI runs the same inputs every time (the example draws other seeds).
const SEED: u64 = 20261215;

fn campaign(name: &str) {
    let all: Vec<&dyn Target> = targets::all().into_iter().map(|(t, _)| t).collect();
    // in a child process started below, this runs its inputs and exits
    child_main(&all);
    let (_, budget) = targets::all().into_iter().find(|(t, _)| t.name() == name).expect("a target");
    let test = format!("fuzz_{}", name.replace('-', "_"));
    let relaunch = || {
        let mut c = Command::new(std::env::current_exe().expect("this test"));
        c.args([test.as_str(), "--exact", "--nocapture", "--test-threads=1"]);
        c
    };
    let report =
        run_campaign(&Campaign { target: name.into(), inputs: budget, seed: SEED }, &relaunch)
            .expect("children start");
    eprintln!("{}", report.summary());
    assert_eq!(
        report.accepted + report.rejected + report.findings.len(),
        budget,
        "{}",
        report.summary()
    );
    assert!(report.findings.is_empty(), "{}", report.summary());
}

#[test]
fn fuzz_spec() {
    campaign("spec");
}

#[test]
fn fuzz_safetensors() {
    campaign("safetensors");
}

#[test]
fn fuzz_set_batch() {
    campaign("set-batch");
}

#[test]
fn fuzz_pooling() {
    campaign("pooling");
}

#[test]
fn fuzz_derivatives() {
    campaign("derivatives");
}

#[test]
fn fuzz_scenario() {
    campaign("scenario");
}

#[test]
fn fuzz_train_config() {
    campaign("train-config");
}

#[test]
fn fuzz_experiment() {
    campaign("experiment");
}

#[test]
fn fuzz_policy() {
    campaign("policy");
}

#[test]
fn fuzz_log() {
    campaign("log");
}

#[test]
fn fuzz_eval_json() {
    campaign("eval-json");
}

#[test]
fn fuzz_env_snapshot() {
    campaign("env-snapshot");
}

#[test]
fn fuzz_experiment_folder() {
    campaign("experiment-folder");
}

#[test]
fn fuzz_checkpoint() {
    campaign("checkpoint");
}

#[test]
fn fuzz_cli() {
    campaign("cli");
}
