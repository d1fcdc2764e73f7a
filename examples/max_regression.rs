//! Max regression (the Set Transformer paper's toy task): a set of 1 to 10 integers drawn from
//! 1..=99, predict its maximum. L1 loss, Adam. Compares mean, sum, max and softmax pooling
//! (softmax with learned per-feature temperatures) by test MAE.
//!
//!     cargo run --release --example max_regression -- --quick   # < 60 s on 2 cores
//!     cargo run --release --example max_regression              # longer training
//!
//! Passes (exit code 0) when max and softmax pooling each reach less than half of mean
//! pooling's test MAE.

use dme::optim::{Adam, AdamConfig};
use dme::{fit, loss, NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::time::Instant;

/// Every setting of the experiment in one place.
struct Config {
    /// Adam steps per pooling.
    steps: usize,
    /// Sets per step.
    batch: usize,
    /// Adam's step size.
    lr: f64,
    /// Test sets.
    test_sets: usize,
    /// Seed of data and initialisation.
    seed: u64,
}

/// `n` random sets and their maxima; values are scaled by 1/100 for the network.
fn sample(n: usize, rng: &mut StdRng) -> (NetworkInput<f32>, Vec<f32>) {
    let lens: Vec<usize> = (0..n).map(|_| rng.random_range(1..=10)).collect();
    let mut data = Vec::new();
    let mut targets = Vec::with_capacity(n);
    for &l in &lens {
        let vals: Vec<u32> = (0..l).map(|_| rng.random_range(1..=99)).collect();
        targets.push(*vals.iter().max().expect("non-empty") as f32);
        data.extend(vals.iter().map(|&v| v as f32 / 100.0));
    }
    let rows = data.len();
    let batch =
        SetBatch::from_lengths(Array2::from_shape_vec((rows, 1), data).expect("shape"), &lens)
            .expect("valid");
    (NetworkInput::new(vec![("numbers", batch)], None).expect("valid"), targets)
}

fn spec(pooling: &str) -> SetNetworkSpec {
    toml::from_str(&format!(
        r#"
        [[sets]]
        name = "numbers"
        input_dim = 1
        phi = [64, 64]
        activation = "relu"
        pooling = "{pooling}"
        [head]
        widths = [64]
        activation = "relu"
        output_dim = 1
    "#
    ))
    .expect("valid spec")
}

fn mae(net: &SetNetwork<f32>, input: &NetworkInput<f32>, targets: &[f32]) -> f64 {
    let y = net.forward(input).expect("valid input");
    y.iter().zip(targets).map(|(p, t)| (p * 100.0 - t).abs() as f64).sum::<f64>()
        / targets.len() as f64
}

fn train(
    pooling: &str,
    c: &Config,
    test: &(NetworkInput<f32>, Vec<f32>),
) -> dme::Result<(f64, SetNetwork<f32>)> {
    let mut rng = StdRng::seed_from_u64(c.seed);
    let mut net = SetNetwork::<f32>::new(spec(pooling), &mut rng)?;
    let mut adam = Adam::new(AdamConfig { lr: c.lr, ..AdamConfig::default() }, net.num_params())?;
    for _ in 0..c.steps {
        let (x, t) = sample(c.batch, &mut rng);
        // L1 loss on the scaled target
        let scaled = Array2::from_shape_fn((c.batch, 1), |(i, _)| t[i] / 100.0);
        fit::step(&mut net, &mut adam, &x, |y| loss::l1(y, scaled.view()))?;
    }
    Ok((mae(&net, &test.0, &test.1), net))
}

/// Learns the maximum of a set of integers with each pooling.
#[derive(clap::Parser)]
struct Args {
    /// 3,000 Adam steps instead of 20,000.
    #[arg(long)]
    quick: bool,
}

fn main() -> dme::Result<()> {
    let quick = <Args as clap::Parser>::parse().quick;
    let c = Config {
        steps: if quick { 3000 } else { 20000 },
        batch: 128,
        lr: 1e-3,
        test_sets: 4000,
        seed: 7,
    };
    let test = sample(c.test_sets, &mut StdRng::seed_from_u64(c.seed ^ 0xdead_beef));
    println!(
        "max regression: sets of 1-10 integers in 1..=99, {} Adam steps of {} sets, test on \
        {} sets",
        c.steps, c.batch, c.test_sets
    );
    println!("{:<10} {:>10} {:>8}", "pooling", "test MAE", "seconds");
    let mut results = Vec::new();
    for pooling in ["mean", "sum", "max", "softmax"] {
        let t = Instant::now();
        let (m, net) = train(pooling, &c, &test)?;
        println!("{pooling:<10} {m:>10.3} {:>8.1}", t.elapsed().as_secs_f64());
        if pooling == "softmax" {
            let b = net.param("numbers.beta")?;
            let v: Vec<f32> = b.iter().copied().collect();
            let mean = v.iter().sum::<f32>() / v.len() as f32;
            let (lo, hi) = v.iter().fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
            let mut sorted = v.clone();
            sorted.sort_by(f32::total_cmp);
            println!(
                "learned beta over {} features: mean {mean:.2}, min {lo:.2}, median {:.2}, max \
                    {hi:.2} (initial: uniform in [0, 10))",
                v.len(),
                sorted[v.len() / 2]
            );
        }
        results.push((pooling, m));
    }
    let get = |p: &str| results.iter().find(|r| r.0 == p).expect("ran").1;
    let ok = get("max") < 0.5 * get("mean") && get("softmax") < 0.5 * get("mean");
    println!(
        "{}: max and softmax MAE {} half of mean pooling's ({:.3})",
        if ok { "PASS" } else { "FAIL" },
        if ok { "below" } else { "not both below" },
        0.5 * get("mean")
    );
    if !ok {
        std::process::exit(1);
    }
    Ok(())
}
