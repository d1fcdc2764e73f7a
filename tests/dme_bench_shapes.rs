//! The benchmark shapes (`dme_suite::bench_shapes`) build and run: their inputs match their
//! specs, so `cargo bench` and the PyTorch comparison measure what they say; and the point-cloud
//! shape, whose large sets are cut into tiles by rows, stays deterministic.

use dme_suite::bench_shapes::{swarm_case, toy_case};
use ndarray::Array2;

#[test]
fn every_bench_shape_runs_forward_and_backward() {
    for kind in ["mean", "max", "softmax"] {
        let (net, input) = toy_case(kind);
        let tape = net.forward_tape(&input).unwrap();
        assert_eq!(tape.output().dim(), (2048, 1));
        net.vjp(&tape, Array2::ones((2048, 1)).view(), false).unwrap();
    }
    for (ka, ko) in [("mean", "max"), ("softmax", "softmax")] {
        let (net, input) = swarm_case(ka, ko, 10);
        assert_eq!(net.forward(&input).unwrap().dim(), (10, 4));
    }
}

/// A few large sets (point clouds) split into tiles of fewer samples: results are bitwise the same
/// for any thread count, and each cloud's output and gradient are those of the cloud alone (to
/// rounding), wherever the tile boundaries fall.
#[test]
fn batches_of_large_sets_tile_by_rows_and_stay_deterministic() {
    let (net, input, _) = dme_suite::bench_shapes::point_cloud_case("softmax");
    let n = input.batch_size();
    let u = Array2::from_shape_fn((n, 8), |(i, j)| ((i * 8 + j) as f32 * 0.29).sin());
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap().install(|| {
            let tape = net.forward_tape(&input).unwrap();
            (
                tape.output().to_owned(),
                net.vjp(&tape, u.view(), false).unwrap().params,
                net.forward(&input).unwrap(),
            )
        })
    };
    let one = run(1);
    assert!(one == run(2) && one == run(5), "results depend on the thread count");
    let mut sum = vec![0.0f64; net.num_params()];
    for i in 0..n {
        let single = input.select(&[i]).unwrap();
        let tape = net.forward_tape(&single).unwrap();
        for (a, b) in tape.output().iter().zip(one.0.row(i)) {
            assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "cloud {i}: {a} vs {b}");
        }
        let g = net.vjp(&tape, u.slice(ndarray::s![i..i + 1, ..]), false).unwrap().params;
        for (s, v) in sum.iter_mut().zip(g) {
            *s += v as f64;
        }
    }
    let scale = sum.iter().fold(0f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in one.1.iter().zip(&sum).enumerate() {
        assert!((*a as f64 - b).abs() <= 1e-4 * scale, "parameter {k}: {a} vs {b}");
    }
}
