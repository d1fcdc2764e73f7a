//! A long fuzz campaign on one target (or all), beyond the CI budget of `fuzz/tests/fuzz.rs`:
//!
//! ```text
//! cargo run --release --bin fuzz -- --target safetensors --inputs 100000 [--seed 7]
//! cargo run --release --bin fuzz -- --target all --inputs 5000
//! ```
//!
//! Prints per target the inputs run, how many were accepted and rejected, and every distinct
//! finding with the number of the first input that showed it. `--write-input N FILE` writes
//! input N of the target (and seed) to FILE instead, to reproduce a finding. Exits 1 when
//! anything was found.

use dme_fuzz::{child_main, run_campaign, targets, Campaign, Target};

fn main() {
    let all: Vec<&dyn Target> = targets::all().into_iter().map(|(t, _)| t).collect();
    child_main(&all);
    let (mut target, mut inputs, mut seed) = ("all".to_string(), None, 1u64);
    let mut write_input: Option<(usize, String)> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value =
            |name: &str| args.next().unwrap_or_else(|| fail(&format!("{name} needs a value")));
        match a.as_str() {
            "--target" => target = value("--target"),
            "--inputs" => {
                inputs = Some(
                    value("--inputs").parse().unwrap_or_else(|_| fail("--inputs takes a count")),
                )
            }
            "--seed" => {
                seed = value("--seed").parse().unwrap_or_else(|_| fail("--seed takes an integer"))
            }
            "--write-input" => {
                let n = value("--write-input")
                    .parse()
                    .unwrap_or_else(|_| fail("--write-input takes an input number"));
                write_input = Some((n, value("--write-input")));
            }
            _ => fail(&format!("unknown argument {a:?}")),
        }
    }
    let chosen: Vec<(&dyn Target, usize)> =
        targets::all().into_iter().filter(|(t, _)| target == "all" || t.name() == target).collect();
    if chosen.is_empty() {
        let names: Vec<&str> = all.iter().map(|t| t.name()).collect();
        fail(&format!("no target {target:?}; the targets are {}", names.join(", ")));
    }
    if let Some((n, file)) = write_input {
        let [(t, _)] = chosen[..] else { fail("--write-input needs one --target") };
        let bytes = dme_fuzz::mutate::input(&t.corpus(), seed, n);
        std::fs::write(&file, bytes).unwrap_or_else(|e| fail(&format!("cannot write {file}: {e}")));
        println!("wrote input {n} of {} (seed {seed}) to {file}", t.name());
        return;
    }
    let mut found = false;
    for (t, budget) in chosen {
        let campaign = Campaign { target: t.name().into(), inputs: inputs.unwrap_or(budget), seed };
        let relaunch =
            || std::process::Command::new(std::env::current_exe().expect("this program"));
        let report = run_campaign(&campaign, &relaunch)
            .unwrap_or_else(|e| fail(&format!("cannot start a child: {e}")));
        println!("{}", report.summary());
        found |= !report.findings.is_empty();
    }
    std::process::exit(i32::from(found));
}

fn fail(message: &str) -> ! {
    eprintln!("error: {message}");
    std::process::exit(2)
}
