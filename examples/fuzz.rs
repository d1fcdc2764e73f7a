//! A long fuzz campaign on one target (or all), beyond the CI budget of `tests/fuzz.rs`:
//!
//! ```text
//! cargo run --release --example fuzz -- --target safetensors --inputs 100000 [--seed 7]
//! cargo run --release --example fuzz -- --target all --inputs 5000
//! ```
//!
//! Prints per target the inputs run, how many were accepted and rejected, and every distinct
//! finding with the number of the first input that showed it (rebuild it with
//! `dme_suite::fuzz::mutate::input`). Exits 1 when anything was found.

use dme_suite::fuzz::{child_main, run_campaign, targets, Campaign, Target};

fn main() {
    let all: Vec<&dyn Target> = targets::all().into_iter().map(|(t, _)| t).collect();
    child_main(&all);
    let (mut target, mut inputs, mut seed) = ("all".to_string(), None, 1u64);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().unwrap_or_else(|| fail(&format!("{name} needs a value")));
        match a.as_str() {
            "--target" => target = value("--target"),
            "--inputs" => inputs = Some(value("--inputs").parse().unwrap_or_else(|_| fail("--inputs takes a count"))),
            "--seed" => seed = value("--seed").parse().unwrap_or_else(|_| fail("--seed takes an integer")),
            _ => fail(&format!("unknown argument {a:?}")),
        }
    }
    let chosen: Vec<(&dyn Target, usize)> = targets::all().into_iter().filter(|(t, _)| target == "all" || t.name() == target).collect();
    if chosen.is_empty() {
        let names: Vec<&str> = all.iter().map(|t| t.name()).collect();
        fail(&format!("no target {target:?}; the targets are {}", names.join(", ")));
    }
    let mut found = false;
    for (t, budget) in chosen {
        let campaign = Campaign { target: t.name().into(), inputs: inputs.unwrap_or(budget), seed };
        let relaunch = || std::process::Command::new(std::env::current_exe().expect("this program"));
        let report = run_campaign(&campaign, &relaunch).unwrap_or_else(|e| fail(&format!("cannot start a child: {e}")));
        println!("{}", report.summary());
        found |= !report.findings.is_empty();
    }
    std::process::exit(i32::from(found));
}

fn fail(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2)
}
