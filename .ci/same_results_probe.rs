//! Prints, as exact bit patterns, SetNetwork forward, VJP and JVP outputs on fixed inputs, and
//! the parameters of saved networks given on the command line. `.ci/same-results` copies this
//! file into two checkouts and compares what they print: a move that changes any bit shows.
//!
//! It uses only the crate-root API (`dme::SetNetwork` and friends), which both sides have.

use dme::{InputArrays, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::{Rng, SeedableRng};

include!("same_results_input.rs");

fn bits32(label: &str, xs: impl IntoIterator<Item = f32>) {
    let v: Vec<String> = xs.into_iter().map(|x| format!("{:08x}", x.to_bits())).collect();
    println!("{label} [{}] {}", v.len(), v.join(" "));
}

fn bits64(label: &str, xs: impl IntoIterator<Item = f64>) {
    let v: Vec<String> = xs.into_iter().map(|x| format!("{:016x}", x.to_bits())).collect();
    println!("{label} [{}] {}", v.len(), v.join(" "));
}

const SPECS: &[(&str, &str)] = &[
    (
        "mean-max-flat-head",
        r#"
        [[sets]]
        name = "agents"
        input_dim = 5
        phi = [16, 8]
        activation = "leaky_relu(0.2)"
        pooling = ["mean", "max"]
        [[sets]]
        name = "objects"
        input_dim = 4
        phi = [12]
        pooling = "softmax"
        [flat]
        input_dim = 3
        widths = [6]
        activation = "tanh"
        [head]
        widths = [10]
        output_dim = 4
    "#,
    ),
    (
        "softmax-sum-min",
        r#"
        [[sets]]
        name = "points"
        input_dim = 3
        phi = [8]
        activation = "elu"
        pooling = ["softmax", "sum", "min"]
        [head]
        widths = []
        output_dim = 2
    "#,
    ),
    (
        "raw-rows",
        r#"
        [[sets]]
        name = "raw"
        input_dim = 4
        phi = []
        pooling = ["mean", "max", "softmax"]
        [flat]
        input_dim = 2
        [head]
        widths = [5]
        output_dim = 3
    "#,
    ),
];

fn batch(rng: &mut impl Rng, dim: usize, lengths: &[usize]) -> SetBatch<f32> {
    let rows: usize = lengths.iter().sum();
    let x = Array2::from_shape_fn((rows, dim), |_| rng.random_range(-1.0f32..1.0));
    SetBatch::from_lengths(x, lengths).expect("valid batch")
}

fn networks() {
    for (name, text) in SPECS {
        let spec: SetNetworkSpec = toml::from_str(text).expect("spec parses");
        let net = SetNetwork::<f32>::new(spec.clone(), &mut rand::rngs::StdRng::seed_from_u64(3))
            .expect("network");
        let mut rng = rand::rngs::StdRng::seed_from_u64(11);
        // 150 samples: three tiles, the last one partial; some empty sets
        let n = 150;
        let sets: Vec<(String, SetBatch<f32>)> = spec
            .sets
            .iter()
            .map(|s| {
                let lengths: Vec<usize> =
                    (0..n).map(|i| if i % 17 == 5 { 0 } else { rng.random_range(1..9) }).collect();
                (s.name.clone(), batch(&mut rng, s.input_dim, &lengths))
            })
            .collect();
        let flat = spec
            .flat
            .as_ref()
            .map(|f| Array2::from_shape_fn((n, f.input_dim), |_| rng.random_range(-1.0f32..1.0)));
        let input = make_input(sets.clone(), flat.clone());
        bits32(&format!("{name} params"), net.params().iter().copied());
        bits32(&format!("{name} forward"), net.forward(&input).expect("forward").iter().copied());
        let tape = net.forward_tape(&input).expect("tape");
        let cot = Array2::from_shape_fn((n, net.output_dim()), |_| rng.random_range(-1.0f32..1.0));
        let g = net.vjp(&tape, cot.view(), true).expect("vjp");
        bits32(&format!("{name} vjp params"), g.params.iter().copied());
        let dx = g.inputs.expect("input grads");
        for (k, a) in dx.sets.iter().enumerate() {
            bits32(&format!("{name} vjp set {k}"), a.iter().copied());
        }
        if let Some(f) = &dx.flat {
            bits32(&format!("{name} vjp flat"), f.iter().copied());
        }
        let v: Vec<f32> = (0..net.num_params()).map(|_| rng.random_range(-1.0f32..1.0)).collect();
        let tangent = InputArrays {
            sets: sets
                .iter()
                .map(|(_, s)| {
                    Array2::from_shape_fn((s.n_rows(), s.dim()), |_| rng.random_range(-1.0f32..1.0))
                })
                .collect(),
            flat: flat
                .as_ref()
                .map(|f| Array2::from_shape_fn(f.dim(), |_| rng.random_range(-1.0f32..1.0))),
        };
        bits32(
            &format!("{name} jvp with input tangent"),
            net.jvp(&tape, &v, Some(&tangent)).expect("jvp").iter().copied(),
        );
        // a raw-rows set input made the tangent-free JVP panic before the redesign
        if spec.sets.iter().all(|s| !s.phi.is_empty()) {
            bits32(&format!("{name} jvp"), net.jvp(&tape, &v, None).expect("jvp").iter().copied());
        }
        let net64 = SetNetwork::<f64>::new(spec.clone(), &mut rand::rngs::StdRng::seed_from_u64(3))
            .expect("network");
        let sets64 = sets
            .iter()
            .map(|(k, s)| {
                (
                    k.clone(),
                    SetBatch::new(s.data().mapv(f64::from), s.offsets().to_vec()).expect("batch"),
                )
            })
            .collect();
        let input64 = make_input(sets64, flat.as_ref().map(|f| f.mapv(f64::from)));
        bits64(
            &format!("{name} f64 forward"),
            net64.forward(&input64).expect("forward").iter().copied(),
        );
    }
}

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    if files.is_empty() {
        networks();
    }
    for path in files {
        match SetNetwork::<f32>::load(&path) {
            Ok(net) => bits32(
                &format!("{} params", path.rsplit('/').take(2).collect::<Vec<_>>().join("<")),
                net.params().iter().copied(),
            ),
            Err(_) => {
                let net = SetNetwork::<f64>::load(&path).expect("a saved network");
                bits64(
                    &format!("{} params", path.rsplit('/').take(2).collect::<Vec<_>>().join("<")),
                    net.params().iter().copied(),
                )
            }
        }
    }
}
