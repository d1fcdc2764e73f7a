//! Criterion benches of the shapes in `benches/peers/torch_set_networks.py` (PyTorch side):
//! case (a) a toy set network, 2048 sets x 10 elements x 6 dims; case (b) the Kilobot policy
//! shape; case (c) a training step of the point-cloud classifier. Names match the PyTorch script's
//! output lines. f32, rayon's default thread count
//! (set RAYON_NUM_THREADS=1 for one thread).
//!
//!     cargo bench --bench dme_network

use criterion::{criterion_group, criterion_main, Criterion};
use dme_suite::bench_shapes::{point_cloud_case, swarm_case, toy_case};
use ndarray::Array2;

fn toy(c: &mut Criterion) {
    for kind in ["mean", "max", "softmax"] {
        let (net, input) = toy_case(kind);
        let ones = Array2::<f32>::ones((2048, 1));
        let mut grad = vec![0.0f32; net.num_params()];
        c.bench_function(&format!("toy_{kind}_fwd_bwd_2048x10x6"), |b| {
            b.iter(|| {
                grad.fill(0.0);
                let tape = net.forward_tape(&input).unwrap();
                net.vjp_accumulate(&tape, ones.view(), &mut grad, false).unwrap();
            })
        });
        let mut ws = dme::Workspace::new();
        c.bench_function(&format!("toy_{kind}_fwd_2048x10x6"), |b| {
            b.iter(|| net.forward_with(&input, &mut ws).unwrap()[[0, 0]])
        });
    }
}

fn swarm(c: &mut Criterion) {
    for (ka, ko) in [("mean", "max"), ("softmax", "softmax")] {
        for batch in [10usize, 4096] {
            let (net, input) = swarm_case(ka, ko, batch);
            let mut ws = dme::Workspace::new();
            c.bench_function(&format!("swarm_{ka}_{ko}_fwd_B{batch}"), |b| {
                b.iter(|| net.forward_with(&input, &mut ws).unwrap()[[0, 0]])
            });
            let ones = Array2::<f32>::ones((batch, 4));
            let mut grad = vec![0.0f32; net.num_params()];
            c.bench_function(&format!("swarm_{ka}_{ko}_fwd_bwd_B{batch}"), |b| {
                b.iter(|| {
                    grad.fill(0.0);
                    let tape = net.forward_tape(&input).unwrap();
                    net.vjp_accumulate(&tape, ones.view(), &mut grad, false).unwrap();
                })
            });
        }
    }
}

/// One classifier training step: forward, softmax cross-entropy, backward, Adam.
fn point_cloud(c: &mut Criterion) {
    for kind in ["max", "softmax"] {
        let (mut net, input, labels) = point_cloud_case(kind);
        let mut adam =
            dme::optim::Adam::new(dme::optim::AdamConfig::default(), net.num_params()).unwrap();
        c.bench_function(&format!("pointcloud_{kind}_train_step_32x1024"), |b| {
            b.iter(|| {
                dme::fit::step(&mut net, &mut adam, &input, |y| {
                    dme::loss::softmax_cross_entropy(y, &labels)
                })
                .unwrap()
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(30)
        .warm_up_time(std::time::Duration::from_millis(500))
        .measurement_time(std::time::Duration::from_secs(2));
    targets = toy, swarm, point_cloud
}
criterion_main!(benches);
