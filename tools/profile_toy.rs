//! Runs one benchmark shape in a loop, for profilers: `cargo run --release --bin
//! profile_toy -- toy mean fwd_bwd 200` or `-- swarm softmax fwd 20000 10 softmax`; modes
//! `fwd`, `fwd_free` (forward with `Workspace::allocation_free`), `fwd_bwd`, `jvp_vjp` (the passes
//! of one Fisher-vector product on a recorded tape) and `fit` (a value-fit step: forward, MSE,
//! backward, Adam); `-- pointcloud max step 100` runs the classifier's training step (forward,
//! cross-entropy, backward, Adam).
use dme_suite::bench_shapes::{point_cloud_case, swarm_case, toy_case};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let which = args.first().map_or("toy", |s| s.as_str());
    let kind = args.get(1).map_or("mean", |s| s.as_str());
    let mode = args.get(2).map_or("fwd_bwd", |s| s.as_str());
    let iters: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(200);
    let batch: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(4096);
    let kind2 = args.get(5).map_or(kind, |s| s.as_str());
    let (mut net, input, labels) = match which {
        "toy" => {
            let (n, i) = toy_case(kind);
            (n, i, vec![])
        }
        "pointcloud" => point_cloud_case(kind),
        _ => {
            let (n, i) = swarm_case(kind, kind2, batch);
            (n, i, vec![])
        }
    };
    let mut adam =
        dme::optim::Adam::new(dme::optim::AdamConfig::default(), net.num_params()).unwrap();
    let cot = ndarray::Array2::<f32>::ones((input.batch_size(), net.output_dim()));
    let mut grad = vec![0.0f32; net.num_params()];
    let mut ws =
        if mode == "fwd_free" { dme::Workspace::allocation_free() } else { dme::Workspace::new() };
    // 20 rounds; the fastest round is the figure least disturbed by other load on the machine.
    // They run on a thread of rayon's pool (RAYON_NUM_THREADS threads), as the trainer's parts
    // do, so that one thread means no hand-off at all.
    let per = iters.div_ceil(20);
    let pool = rayon::ThreadPoolBuilder::new().build().expect("a thread pool");
    let tangent = vec![0.01f32; net.num_params()];
    let best = pool.install(|| {
        let fvp_tape = (mode == "jvp_vjp").then(|| net.forward_tape(&input).unwrap());
        let mut best = f64::MAX;
        for _ in 0..20 {
            let t = std::time::Instant::now();
            for _ in 0..per {
                if mode == "step" {
                    dme::fit::step(&mut net, &mut adam, &input, |y| {
                        dme::loss::softmax_cross_entropy(y, &labels)
                    })
                    .unwrap();
                } else if mode == "fit" {
                    // a value-fit step: MSE against a constant target, the gradient, Adam
                    let t = ndarray::Array2::<f32>::from_elem(
                        (input.batch_size(), net.output_dim()),
                        0.5,
                    );
                    dme::fit::step(&mut net, &mut adam, &input, |y| dme::loss::mse(y, t.view()))
                        .unwrap();
                } else if mode == "jvp_vjp" {
                    // one Fisher-vector product's passes on a recorded tape
                    let tape = fvp_tape.as_ref().expect("recorded for this mode");
                    let jv = net.jvp(tape, &tangent, None).unwrap();
                    net.vjp_accumulate(tape, jv.view(), &mut grad, false).unwrap();
                } else if mode.starts_with("fwd") && mode != "fwd_bwd" {
                    std::hint::black_box(net.forward_with(&input, &mut ws).unwrap()[[0, 0]]);
                } else {
                    let tape = net.forward_tape(&input).unwrap();
                    net.vjp_accumulate(&tape, cot.view(), &mut grad, false).unwrap();
                }
            }
            best = best.min(t.elapsed().as_secs_f64() / per as f64);
        }
        best
    });
    println!(
        "{which} {kind} {mode}: {:.4} ms per iteration (best of 20 rounds of {per})",
        best * 1e3
    );
}
