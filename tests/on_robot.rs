//! Two trained assembly policies committed under results/ (mean/max: seed 102 with the full
//! observation, and seed 202 of the sensing experiment with the `kilobot` observation) from
//! `export` to a Kilobot's microcontroller: the integer actions against f32 on 10,000 recorded
//! observations, the integer policy driving the simulator, the exported C bit for bit against
//! the Rust integer reference on the host and in simavr, and what it costs the ATmega328P in
//! flash, RAM and cycles. Every figure is printed (`--nocapture`) and the numbers of
//! docs/on-robot.md come from this test.

use dme::quant::{QuantizedNetwork, ATMEGA328P};
use dme::NetworkInput;
use dme_suite::c_harness::{avr_minimal, avr_run, host_outputs, require, samples, Sample};
use dme_suite::fixtures::tmp;
use std::path::Path;
use swarm_bench::export::{
    action_errors, export_run, quantize_run, record_observations, ExportParams,
};
use swarm_bench::rl::policy::GaussianPolicy;
use swarm_bench::train::{evaluate, EvalPolicy, EVAL_SEED};

/// The committed runs and their observation modes.
const FIXTURES: [(&str, &str); 2] = [
    ("results/assembly/mean-max/seed-102", "full"),
    ("results/sensing/kilobot-mean-max/seed-202", "kilobot"),
];

/// A committed run's config, policy and integer network.
type Quantized = (swarm_bench::train::TrainConfig, GaussianPolicy<f32>, QuantizedNetwork);

fn quantized(fixture: &str) -> Quantized {
    let (config, policy, q, samples) =
        quantize_run(Path::new(fixture), &ExportParams::default()).unwrap();
    assert_eq!(samples, 4 * 512 * 10, "4 calibration episodes of 512 steps, 10 agents");
    (config, policy, q)
}

/// Int8 inputs of the first `n` samples of some observations.
fn int_samples(q: &QuantizedNetwork, observations: &[NetworkInput<f32>], n: usize) -> Vec<Sample> {
    let mut out = Vec::new();
    for obs in observations {
        out.extend(samples(&q.quantize_input(obs).unwrap()));
        if out.len() >= n {
            break;
        }
    }
    out.truncate(n);
    out
}

fn reference(q: &QuantizedNetwork, observations: &[NetworkInput<f32>], n: usize) -> Vec<Vec<i8>> {
    let mut out = Vec::new();
    for obs in observations {
        let y = q.forward(&q.quantize_input(obs).unwrap()).unwrap();
        out.extend(y.rows().into_iter().map(|r| r.to_vec()));
        if out.len() >= n {
            break;
        }
    }
    out.truncate(n);
    out
}

#[test]
fn the_integer_policy_acts_as_the_f32_one() {
    for (fixture, mode) in FIXTURES {
        integer_against_f32(fixture, mode);
    }
}

fn integer_against_f32(fixture: &str, mode: &str) {
    let (config, policy, q) = quantized(fixture);
    let check = record_observations(&config, &policy, 2, 3001).unwrap();
    let e = action_errors(&policy, &q, &check, 10_000).unwrap();
    println!(
        "{mode} mode: action error on {} observations: mean {:.4}, median {:.4}, 90 % {:.4}, 99 % \
            {:.4}, max {:.4}",
        e.samples, e.mean, e.p50, e.p90, e.p99, e.max
    );
    assert_eq!(e.samples, 10_000);
    assert!(
        e.mean <= 0.04,
        "the mean absolute error of the mean action is {} (at most 0.04)",
        e.mean
    );
    let distance =
        |how| evaluate(&config, how, 20, EVAL_SEED).unwrap().mean_final_pair_distance.unwrap();
    let (int, real, random) = (
        distance(EvalPolicy::Integer(&q)),
        distance(EvalPolicy::Deterministic(&policy)),
        distance(EvalPolicy::Random),
    );
    println!(
        "{mode} mode: final pair distance on the 20 evaluation episodes: integer {int:.4}, \
        f32 {real:.4}, random {random:.4}"
    );
    assert!(
        (int - real).abs() <= 0.1 * real,
        "the integer policy's {int} is not within 10 % of the f32 policy's {real}"
    );
    assert!(
        int < 0.7 * random,
        "the integer policy's {int} is not below 0.7 x the random policy's {random}"
    );
}

#[test]
fn export_writes_c_that_the_host_runs_bit_for_bit() {
    if !require(&["cc"], "the host C build of the exported policy") {
        return;
    }
    for (fixture, mode) in FIXTURES {
        host_bit_for_bit(fixture, mode);
    }
}

fn host_bit_for_bit(fixture: &str, mode: &str) {
    let dir = tmp(&format!("export-host-{mode}"));
    let report = export_run(Path::new(fixture), &dir, &ExportParams::default()).unwrap();
    assert_eq!(report.sensing_mode, mode);
    let (config, policy, q) = quantized(fixture);
    let c = q.to_c("policy", &ATMEGA328P).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("policy.c")).unwrap(),
        c.source,
        "export writes what the test builds"
    );
    let obs = record_observations(&config, &policy, 1, 3001).unwrap();
    let got = host_outputs(&q, &c, "policy", &int_samples(&q, &obs, 1000), &dir);
    assert_eq!(got.len(), 1000);
    assert_eq!(
        got,
        reference(&q, &obs, 1000),
        "the host build differs from the Rust integer reference"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_exported_policy_fits_a_kilobot_and_runs_bit_for_bit_in_simavr() {
    if !require(&["avr-gcc", "avr-size", "simavr"], "the ATmega328P build of the exported policy") {
        return;
    }
    for (fixture, mode) in FIXTURES {
        on_the_atmega328p(fixture, mode);
    }
}

fn on_the_atmega328p(fixture: &str, mode: &str) {
    let (config, policy, q) = quantized(fixture);
    let c = q.to_c("policy", &ATMEGA328P).unwrap();
    let dir = tmp(&format!("export-avr-{mode}"));
    let minimal = avr_minimal(&q, &c, "policy", &dir);
    println!(
        "{mode} mode on the atmega328p, minimal main: {} bytes of flash, {} bytes of static RAM",
        minimal.flash, minimal.static_ram
    );
    assert!(minimal.flash <= 28 * 1024, "{} bytes of flash, beyond kilolib's 28 KB", minimal.flash);
    // 9 neighbours (the whole swarm of 10) and the same samples with only 4 of them
    let dims: Vec<usize> = q.sets().iter().map(|s| s.din).collect();
    let obs = record_observations(&config, &policy, 1, 3001).unwrap();
    let nine = int_samples(&q, &obs, 60);
    let four: Vec<Sample> = nine
        .iter()
        .map(|s| {
            let mut s = s.clone();
            s.counts[0] = s.counts[0].min(4);
            s.sets[0].truncate(4 * dims[0]);
            s
        })
        .collect();
    assert!(nine.iter().all(|s| s.counts == [9, 4]));
    let all: Vec<Sample> = nine.iter().chain(&four).cloned().collect();
    let run = avr_run(&q, &c, "policy", &all, &dir);
    let host = host_outputs(&q, &c, "policy", &all, &dir);
    assert_eq!(run.outputs, host, "simavr differs from the host build");
    let rust: Vec<Vec<i8>> = all
        .iter()
        .map(|s| {
            let input = dme::quant::IntInput {
                sets: s
                    .sets
                    .iter()
                    .zip(&s.counts)
                    .zip(&dims)
                    .map(|((rows, &n), &d)| dme::quant::IntSets {
                        rows: ndarray::Array2::from_shape_vec((n, d), rows.clone()).unwrap(),
                        offsets: vec![0, n],
                    })
                    .collect(),
                flat: Some(
                    ndarray::Array2::from_shape_vec((1, s.flat.len()), s.flat.clone()).unwrap(),
                ),
            };
            q.forward(&input).unwrap().row(0).to_vec()
        })
        .collect();
    assert_eq!(run.outputs, rust, "simavr differs from the Rust integer reference");
    let mean = |c: &[u32]| c.iter().map(|&v| v as f64).sum::<f64>() / c.len() as f64;
    let (c9, c4) = (mean(&run.cycles[..60]), mean(&run.cycles[60..]));
    println!(
        "{mode} mode: cycles per action: {c9:.0} with 9 neighbours ({:.1} ms at 8 MHz), {c4:.0} \
            with 4 ({:.1} ms)",
        c9 / 8e3,
        c4 / 8e3
    );
    println!(
        "{mode} mode: deepest stack {} bytes; static RAM {} + stack = {} bytes",
        run.stack,
        minimal.static_ram,
        minimal.static_ram + run.stack
    );
    assert!(
        minimal.static_ram + run.stack <= 1536,
        "static RAM {} + stack {} beyond 1.5 KB",
        minimal.static_ram,
        run.stack
    );
    std::fs::remove_dir_all(dir).unwrap();
}
