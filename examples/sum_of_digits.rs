//! The sum of digits (the task of Zaheer et al., "Deep Sets", NeurIPS 2017): a set of digits,
//! each given as a one-hot code, and its sum as the target. Trained on sets of 1 to 10 digits,
//! tested on sets of up to 100. Every pooling gets the same network: phi on each digit, the
//! pooling, a linear read-out; MSE loss, Adam.
//!
//!     cargo run --release --example sum_of_digits -- --quick   # one seed, about a second
//!     cargo run --release --example sum_of_digits              # 5 seeds, a few seconds
//!
//! Only sum pooling can count: mean, max and softmax pooling give the same embedding for
//! `{3}` and `{3, 3, 3}`, so their error grows with the set size beyond what they saw, and a
//! constant predictor (the mean training target) is the reference they fall back to. Prints the
//! mean absolute error against the set size (mean ± sample std over seeds) and writes
//! `mae.svg` and `results.json` to `--out`. Passes (exit code 0) when sum pooling's MAE at 100
//! digits is at most 1.0 and below every other pooling's at every size.

use clap::Parser;
use dme::optim::{Adam, AdamConfig};
use dme::{fit, loss, NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::path::PathBuf;
use swarm_bench::rl::stats::mean_std;
use swarm_bench::viz::chart::{plot_lines_log_x, Line, YAxis};

/// Every setting of the experiment in one place.
#[derive(Clone, Debug, Serialize)]
struct Config {
    /// Largest training set (sizes are drawn uniformly from 1..=max_train_size).
    max_train_size: usize,
    /// Test set sizes.
    test_sizes: Vec<usize>,
    /// Test sets per size.
    test_sets: usize,
    /// Adam steps.
    steps: usize,
    /// Sets per step.
    batch: usize,
    /// Adam's step size at the start (cosine decay to 0).
    lr: f64,
    /// Hidden widths of phi.
    phi: Vec<usize>,
    /// The poolings compared.
    poolings: Vec<&'static str>,
    /// Seeds 1..=seeds.
    seeds: u64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            max_train_size: 10,
            test_sizes: vec![1, 2, 5, 10, 20, 50, 100],
            test_sets: 1000,
            steps: 4000,
            batch: 64,
            lr: 3e-3,
            phi: vec![32],
            poolings: vec!["sum", "mean", "max", "softmax"],
            seeds: 5,
        }
    }
}

#[derive(Parser)]
#[command(about = "DeepSets' sum of digits with M-embeddings")]
struct Args {
    /// One seed, fewer steps.
    #[arg(long)]
    quick: bool,
    /// Output folder.
    #[arg(long, default_value = "target/sum-of-digits")]
    out: PathBuf,
}

type Error = Box<dyn std::error::Error>;

/// `n` sets of digits with sizes drawn by `size`, as one-hot rows, and their sums.
fn sample(
    n: usize,
    size: impl Fn(&mut ChaCha8Rng) -> usize,
    rng: &mut ChaCha8Rng,
) -> Result<(NetworkInput<f32>, Vec<f32>), Error> {
    let lens: Vec<usize> = (0..n).map(|_| size(rng)).collect();
    let rows: usize = lens.iter().sum();
    let mut x = Array2::<f32>::zeros((rows, 10));
    let mut sums = Vec::with_capacity(n);
    let mut r = 0;
    for &l in &lens {
        let mut s = 0;
        for _ in 0..l {
            let d = rng.random_range(0..10);
            x[[r, d]] = 1.0;
            s += d;
            r += 1;
        }
        sums.push(s as f32);
    }
    Ok((NetworkInput::new(vec![("digits", SetBatch::from_lengths(x, &lens)?)], None)?, sums))
}

fn spec(c: &Config, pooling: &str) -> Result<SetNetworkSpec, Error> {
    let phi = c.phi.iter().map(|w| w.to_string()).collect::<Vec<_>>().join(", ");
    // a linear read-out: the head has no hidden layer
    Ok(toml::from_str(&format!(
        "[[sets]]\nname = \"digits\"\ninput_dim = 10\nphi = [{phi}]\npooling = \
            \"{pooling}\"\n[head]\nwidths = []\noutput_dim = 1\n"
    ))?)
}

/// Targets are divided by this for the network, so that they are of order 1.
const SCALE: f32 = 10.0;

fn train(c: &Config, pooling: &str, seed: u64) -> Result<SetNetwork<f32>, Error> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut net = SetNetwork::<f32>::new(spec(c, pooling)?, &mut rng)?;
    let mut adam = Adam::new(AdamConfig { lr: c.lr, ..AdamConfig::default() }, net.num_params())?;
    let max = c.max_train_size;
    for step in 0..c.steps {
        adam.set_lr(
            c.lr * 0.5
                * (1.0 + (std::f64::consts::PI * step as f64 / c.steps as f64).cos()).max(1e-6),
        )?;
        let (x, sums) = sample(c.batch, |r| r.random_range(1..=max), &mut rng)?;
        let t = Array2::from_shape_fn((c.batch, 1), |(i, _)| sums[i] / SCALE);
        fit::step(&mut net, &mut adam, &x, |y| loss::mse(y, t.view()))?;
    }
    Ok(net)
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(true) => std::process::ExitCode::SUCCESS,
        Ok(false) => std::process::ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Runs the experiment; false when the expectation is missed.
fn run(args: Args) -> Result<bool, Error> {
    let c = if args.quick {
        Config { seeds: 1, test_sets: 300, ..Config::default() }
    } else {
        Config::default()
    };
    std::fs::create_dir_all(&args.out).map_err(|e| format!("{}: {e}", args.out.display()))?;
    let t0 = std::time::Instant::now();
    // the same test sets for every pooling and seed
    let tests: Vec<(usize, NetworkInput<f32>, Vec<f32>)> = c
        .test_sizes
        .iter()
        .map(|&n| {
            let (x, s) =
                sample(c.test_sets, |_| n, &mut ChaCha8Rng::seed_from_u64(1 << 32 | n as u64))?;
            Ok((n, x, s))
        })
        .collect::<Result<_, Error>>()?;
    // the constant predictor: the mean training target, 4.5 * (1 + max) / 2
    let constant = 4.5 * (1.0 + c.max_train_size as f64) / 2.0;
    let mae = |pred: &[f64], t: &[f32]| {
        pred.iter().zip(t).map(|(p, &t)| (p - t as f64).abs()).sum::<f64>() / t.len() as f64
    };
    println!(
        "sum of digits: train on 1-{} digits ({} Adam steps of {} sets), test on {} sets per size, \
            {} seed(s)",
        c.max_train_size, c.steps, c.batch, c.test_sets, c.seeds
    );
    let mut table: Vec<Line> = Vec::new();
    let mut runs = Vec::new();
    for pooling in &c.poolings {
        let mut per_size: Vec<Vec<f64>> = vec![Vec::new(); tests.len()];
        for seed in 1..=c.seeds {
            let net = train(&c, pooling, seed)?;
            for (k, (n, x, t)) in tests.iter().enumerate() {
                let y = net.forward(x)?;
                let pred: Vec<f64> = y.iter().map(|&v| (v * SCALE) as f64).collect();
                let m = mae(&pred, t);
                per_size[k].push(m);
                runs.push(
                    serde_json::json!({ "pooling": pooling, "seed": seed, "size": n, "mae": m }),
                );
            }
        }
        let points = tests
            .iter()
            .zip(&per_size)
            .map(|((n, ..), v)| {
                let (m, s) = mean_std(v).unwrap_or((f64::NAN, f64::NAN));
                (*n as f64, m, s)
            })
            .collect();
        table.push(Line { label: pooling.to_string(), points });
    }
    table.push(Line {
        label: "constant".into(),
        points: tests
            .iter()
            .map(|(n, _, t)| (*n as f64, mae(&vec![constant; t.len()], t), 0.0))
            .collect(),
    });
    println!("\nmean absolute error against set size (mean ± std over seeds)");
    print!("{:<10}", "pooling");
    for n in &c.test_sizes {
        print!(" {:>15}", format!("{n} digits"));
    }
    println!();
    for line in &table {
        print!("{:<10}", line.label);
        for (_, m, s) in &line.points {
            print!(" {:>15}", format!("{m:.3} ± {s:.3}"));
        }
        println!();
    }
    plot_lines_log_x(
        &table,
        "digits per set (trained on 1-10)",
        "mean absolute error",
        YAxis::Log,
        "Sum of digits: error against set size",
        &args.out.join("mae.svg"),
    )?;
    let json = serde_json::json!({ "config": c, "runs": runs });
    swarm_bench::store::write_atomic(
        &args.out.join("results.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;
    println!(
        "wrote mae.svg and results.json to {} ({:.0} s)",
        args.out.display(),
        t0.elapsed().as_secs_f64()
    );
    let sum = &table[0].points;
    let at_100 = sum.iter().find(|p| p.0 == 100.0).map(|p| p.1);
    let below_all =
        table[1..].iter().all(|line| line.points.iter().zip(sum).all(|(o, s)| s.1 < o.1));
    let ok = at_100.is_some_and(|m| m <= 1.0) && below_all;
    println!(
        "{}: sum pooling's MAE at 100 digits {} (goal at most 1.0), {} every other pooling's at \
            every size",
        if ok { "PASS" } else { "FAIL" },
        at_100.map_or("-".into(), |m| format!("{m:.3}")),
        if below_all { "below" } else { "not below" }
    );
    Ok(ok)
}
