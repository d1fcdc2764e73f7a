//! SetNetwork and M-embedding: invariances, finite-difference gradient checks of the whole
//! network (VJP and JVP), VJP/JVP consistency, fast path, determinism, save/load.

use dme::testing::{
    assert_network_permutation_invariant, assert_permutation_invariant, check_jvp, check_vjp,
    check_vjp_jvp_consistent, max_rel_diff, ragged_batch, random_input_arrays, FdConfig,
};
use dme::{Activation, FlatSpec, HeadSpec};
use dme::{
    EmbeddingSpec, Init, MEmbedding, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec,
    Workspace,
};
use ndarray::Array2;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

fn head(widths: Vec<usize>, act: Activation, out: usize) -> HeadSpec {
    HeadSpec {
        widths,
        activation: act,
        init: Init::NormalizedColumns(1.0),
        output_dim: out,
        output_activation: Activation::Identity,
        output_init: Init::NormalizedColumns(1.0),
    }
}

/// The paper's policy shape, scaled down: agents and objects sets, proprioception, head.
fn swarm_spec(pa: Vec<Pooling>, po: Vec<Pooling>, act: Activation, width: usize) -> SetNetworkSpec {
    SetNetworkSpec {
        sets: vec![
            EmbeddingSpec::new("agents", 5, vec![width], pa)
                .with_activation(act)
                .with_beta_init(dme::BetaInit::Uniform(-2.0, 2.0)),
            EmbeddingSpec::new("objects", 3, vec![width, width], po)
                .with_activation(act)
                .with_beta_init(dme::BetaInit::Uniform(0.0, 3.0)),
        ],
        flat: Some(FlatSpec {
            input_dim: 4,
            widths: vec![width],
            activation: act,
            init: Init::Orthogonal(1.4),
        }),
        head: Some(head(vec![width], act, 3)),
    }
}

fn random_flat(n: usize, d: usize, r: &mut impl Rng) -> Array2<f64> {
    Array2::from_shape_fn((n, d), |_| r.random_range(-1.0..1.0))
}

fn swarm_input(
    agents: SetBatch<f64>,
    objects: SetBatch<f64>,
    r: &mut impl Rng,
) -> NetworkInput<f64> {
    let n = agents.n_sets();
    NetworkInput::new(vec![("agents", agents), ("objects", objects)], Some(random_flat(n, 4, r)))
        .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Shuffling the elements of every set input leaves a two-set network unchanged (relative
    /// 1e-12 in f64), for every pooling pair.
    #[test]
    fn network_permutation_invariance(
        agents in ragged_batch(5, 6, 7),
        seed in any::<u64>(),
        k in 0usize..5,
    ) {
        let all = [Pooling::Mean, Pooling::Max, Pooling::Softmax, Pooling::Sum, Pooling::Min];
        let n = agents.n_sets();
        let mut r = rng(seed);
        let lens: Vec<usize> = (0..n).map(|_| r.random_range(0..4)).collect();
        let rows: usize = lens.iter().sum();
        let objects = SetBatch::from_lengths(random_flat(rows, 3, &mut r), &lens).unwrap();
        let spec = swarm_spec(vec![all[k]], vec![all[(k + 2) % 5], all[k]], Activation::LEAKY_RELU,
            16);
        let net = SetNetwork::<f64>::new(spec, &mut r).unwrap();
        let input = swarm_input(agents, objects, &mut r);
        prop_assert!(assert_network_permutation_invariant(&net, &input, seed, 1e-12).is_ok());
    }

    /// Every M-embedding (each pooling, and a multi-pooling) is permutation invariant.
    #[test]
    fn embedding_permutation_invariance(x in ragged_batch(4, 8, 9), seed in any::<u64>()) {
        for pool in [vec![Pooling::Mean], vec![Pooling::Max], vec![Pooling::Softmax],
            vec![Pooling::Sum], vec![Pooling::Min], vec![Pooling::Softmax, Pooling::Mean,
                Pooling::Max]] {
            let emb = MEmbedding::<f64>::new(EmbeddingSpec::new("x", 4, vec![16, 8], pool), &mut
                rng(seed)).unwrap();
            prop_assert!(assert_permutation_invariant(|b| emb.forward(b).unwrap(), &x, seed,
                1e-12).is_ok());
        }
    }

    /// The tiled, parallel forward equals the single-tile result for every sample, and the
    /// fast path equals the tape path.
    #[test]
    fn tiling_does_not_change_results(agents in ragged_batch(5, 200, 4), seed in any::<u64>()) {
        let mut r = rng(seed);
        let n = agents.n_sets();
        let lens: Vec<usize> = (0..n).map(|_| r.random_range(0..3)).collect();
        let objects = SetBatch::from_lengths(random_flat(lens.iter().sum(), 3, &mut r),
            &lens).unwrap();
        let net = SetNetwork::<f64>::new(swarm_spec(vec![Pooling::Softmax], vec![Pooling::Max],
            Activation::Tanh, 8), &mut r).unwrap();
        let input = swarm_input(agents.clone(), objects.clone(), &mut r);
        let all = net.forward(&input).unwrap();
        let tape = net.forward_tape(&input).unwrap();
        prop_assert!(max_rel_diff(&all, &tape.output().to_owned()) <= 1e-12);
        for s in [0, n / 2, n - 1] {
            let one = |b: &SetBatch<f64>| SetBatch::from_sets(b.dim(), &[b.set(s)]).unwrap();
            let single = NetworkInput::new(vec![("agents", one(&agents)), ("objects",
                one(&objects))], Some(input.flat().unwrap().slice(ndarray::s![s..s + 1,
                    ..]).to_owned())).unwrap();
            let y = net.forward(&single).unwrap();
            prop_assert!(max_rel_diff(&y, &all.slice(ndarray::s![s..s + 1, ..]).to_owned()) <=
                1e-12);
        }
    }
}

/// VJP against finite differences, JVP with and without an input tangent against finite
/// differences, and the two against each other, for random directions.
fn check_both_modes(
    net: &SetNetwork<f64>,
    input: &NetworkInput<f64>,
    r: &mut impl Rng,
) -> Result<(), String> {
    let u = random_flat(input.batch_size(), net.output_dim(), r);
    check_vjp(net, input, &u, FdConfig::default())?;
    let v: Vec<f64> = (0..net.num_params()).map(|_| r.random_range(-1.0..1.0)).collect();
    let dx = random_input_arrays(input, r);
    check_jvp(net, input, &v, Some(&dx), FdConfig::default())?;
    check_jvp(net, input, &v, None, FdConfig::default())?;
    check_vjp_jvp_consistent(net, input, &u, &v, &dx, 1e-12)
}

/// Finite-difference checks of the whole network, for each pooling and several activations,
/// on random inputs (kinks and argmax changes handled as described in dme::testing).
#[test]
fn whole_network_gradients_match_finite_differences() {
    let cases = [
        (vec![Pooling::Mean], vec![Pooling::Max], Activation::LEAKY_RELU),
        (vec![Pooling::Softmax], vec![Pooling::Softmax], Activation::LEAKY_RELU),
        (vec![Pooling::Max, Pooling::Min], vec![Pooling::Sum], Activation::Relu),
        (vec![Pooling::Softmax, Pooling::Mean], vec![Pooling::Mean], Activation::Tanh),
        (vec![Pooling::Min], vec![Pooling::Softmax, Pooling::Max], Activation::Elu(1.0)),
    ];
    for (i, (pa, po, act)) in cases.into_iter().enumerate() {
        let mut r = rng(100 + i as u64);
        let net = SetNetwork::<f64>::new(swarm_spec(pa, po, act, 6), &mut r).unwrap();
        // 3 samples: agents sets of 2, 0 and 3 elements; objects sets of 1, 2, 0
        let agents = SetBatch::from_lengths(random_flat(5, 5, &mut r), &[2, 0, 3]).unwrap();
        let objects = SetBatch::from_lengths(random_flat(3, 3, &mut r), &[1, 2, 0]).unwrap();
        let input = swarm_input(agents, objects, &mut r);
        check_both_modes(&net, &input, &mut r).unwrap_or_else(|e| panic!("case {i}: {e}"));
    }
}

/// A mean scale (the batch-divisor mean of code that divided by the whole batch's rows) scales
/// the mean pooling's output exactly, leaves other poolings alone, keeps exact gradients in
/// both modes, and is refused for unknown sets and non-positive or non-finite values.
#[test]
fn mean_scale_scales_the_mean_and_its_derivatives() {
    let mut r = rng(41);
    let spec = SetNetworkSpec {
        sets: vec![
            EmbeddingSpec::new("agents", 5, vec![], vec![Pooling::Mean, Pooling::Max]),
            EmbeddingSpec::new("objects", 3, vec![], vec![Pooling::Mean, Pooling::Softmax])
                .with_beta_init(dme::BetaInit::Uniform(0.0, 3.0)),
        ],
        flat: None,
        head: None,
    };
    let mut net = SetNetwork::<f64>::new(spec, &mut r).unwrap();
    let agents = SetBatch::from_lengths(random_flat(5, 5, &mut r), &[2, 0, 3]).unwrap();
    let objects = SetBatch::from_lengths(random_flat(4, 3, &mut r), &[1, 2, 1]).unwrap();
    let input = NetworkInput::new(vec![("agents", agents), ("objects", objects)], None).unwrap();
    let before = net.forward(&input).unwrap();
    net.set_mean_scale("objects", 1.0 / 64.0).unwrap();
    assert_eq!(net.mean_scale(1), Some(1.0 / 64.0));
    let after = net.forward(&input).unwrap();
    // columns: agents mean 0..5, agents max 5..10, objects mean 10..13, objects softmax 13..16
    for s in 0..3 {
        for j in 0..16 {
            let want = if (10..13).contains(&j) { before[[s, j]] / 64.0 } else { before[[s, j]] };
            assert!(
                (after[[s, j]] - want).abs() <= 1e-15 * want.abs().max(1.0),
                "sample {s}, column {j}"
            );
        }
    }
    // a phi network and a head around the scaled mean: exact gradients in both modes
    let mut deep = SetNetwork::<f64>::new(
        swarm_spec(vec![Pooling::Max], vec![Pooling::Mean], Activation::LEAKY_RELU, 6),
        &mut r,
    )
    .unwrap();
    deep.set_mean_scale("objects", 1.0 / 40.0).unwrap();
    deep.set_mean_scale("agents", 3.0).unwrap();
    let agents = SetBatch::from_lengths(random_flat(5, 5, &mut r), &[2, 0, 3]).unwrap();
    let objects = SetBatch::from_lengths(random_flat(3, 3, &mut r), &[1, 2, 0]).unwrap();
    let input = swarm_input(agents, objects, &mut r);
    check_both_modes(&deep, &input, &mut r).unwrap();
    let err = |net: &mut SetNetwork<f64>, set: &str, v: f64| {
        net.set_mean_scale(set, v).unwrap_err().to_string()
    };
    assert!(
        err(&mut net, "boxes", 0.5).contains("no set input \"boxes\" (its sets: agents, objects)")
    );
    for v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(err(&mut net, "objects", v).contains("must be finite and > 0"), "{v}");
    }
    // a stale tape is refused after the scale changed
    let tape = deep.forward_tape(&input).unwrap();
    let mut other = deep.clone();
    other.set_mean_scale("objects", 0.5).unwrap();
    assert!(other.vjp(&tape, Array2::ones((3, 3)).view(), false).is_err());
}

/// `phi = []` pools the raw rows: finite-difference checks of VJP and JVP, with and without an
/// input tangent, with a flat input without layers beside it (the JVP without input tangent
/// once indexed past an empty tangent buffer here, and TRPO's Fisher-vector product calls it).
#[test]
fn raw_row_sets_have_exact_gradients_in_both_modes() {
    let specs = [
        SetNetworkSpec {
            sets: vec![
                EmbeddingSpec::new("agents", 4, vec![], vec![Pooling::Mean, Pooling::Max]),
                EmbeddingSpec::new("objects", 3, vec![5], vec![Pooling::Softmax])
                    .with_beta_init(dme::BetaInit::Uniform(0.0, 2.0)),
            ],
            flat: Some(FlatSpec::new(4, vec![])),
            head: Some(head(vec![6], Activation::Tanh, 3)),
        },
        // raw rows straight to the output: no layer anywhere on the set branch
        SetNetworkSpec {
            sets: vec![
                EmbeddingSpec::new("agents", 4, vec![], vec![Pooling::Softmax, Pooling::Sum])
                    .with_beta_init(dme::BetaInit::Constant(0.7)),
                EmbeddingSpec::new("objects", 3, vec![], vec![Pooling::Min]),
            ],
            flat: None,
            head: None,
        },
    ];
    for (i, spec) in specs.into_iter().enumerate() {
        let mut r = rng(400 + i as u64);
        let has_flat = spec.flat.is_some();
        let net = SetNetwork::<f64>::new(spec, &mut r).unwrap();
        let agents = SetBatch::from_lengths(random_flat(6, 4, &mut r), &[2, 0, 3, 1]).unwrap();
        let objects = SetBatch::from_lengths(random_flat(4, 3, &mut r), &[1, 2, 0, 1]).unwrap();
        let flat = has_flat.then(|| random_flat(4, 4, &mut r));
        let input =
            NetworkInput::new(vec![("agents", agents), ("objects", objects)], flat).unwrap();
        check_both_modes(&net, &input, &mut r).unwrap_or_else(|e| panic!("case {i}: {e}"));
    }
}

/// A network with zero set inputs is a plain MLP (the MLP baseline / Pendulum shape).
#[test]
fn mlp_without_sets_has_exact_gradients() {
    let mut r = rng(5);
    let net =
        SetNetwork::<f64>::new(SetNetworkSpec::mlp(3, vec![7, 5], Activation::Tanh, 2), &mut r)
            .unwrap();
    let input = NetworkInput::new(vec![], Some(random_flat(40, 3, &mut r))).unwrap();
    let u = random_flat(40, 2, &mut r);
    check_vjp(&net, &input, &u, FdConfig::default()).unwrap();
    let v: Vec<f64> = (0..net.num_params()).map(|_| r.random_range(-1.0..1.0)).collect();
    let dx = random_input_arrays(&input, &mut r);
    check_jvp(&net, &input, &v, Some(&dx), FdConfig::default()).unwrap();
    check_vjp_jvp_consistent(&net, &input, &u, &v, &dx, 1e-12).unwrap();
}

/// A batch spanning many tiles: gradients are the same (to rounding) as the sum of per-sample
/// gradients, and bitwise the same whatever the number of threads.
#[test]
fn gradients_are_deterministic_across_thread_counts() {
    let mut r = rng(9);
    let n = 1000;
    let lens: Vec<usize> = (0..n).map(|_| r.random_range(0..6)).collect();
    let agents = SetBatch::from_lengths(random_flat(lens.iter().sum(), 5, &mut r), &lens).unwrap();
    let lens: Vec<usize> = (0..n).map(|_| r.random_range(0..4)).collect();
    let objects = SetBatch::from_lengths(random_flat(lens.iter().sum(), 3, &mut r), &lens).unwrap();
    let input = swarm_input(agents, objects, &mut r);
    let net = SetNetwork::<f32>::new(
        swarm_spec(vec![Pooling::Softmax], vec![Pooling::Max], Activation::LEAKY_RELU, 16),
        &mut r,
    )
    .unwrap();
    let input32 =
        NetworkInput::new(
            input
                .set_names()
                .iter()
                .map(String::as_str)
                .zip(input.sets().iter().map(|s| {
                    SetBatch::new(s.data().mapv(|v| v as f32), s.offsets().to_vec()).unwrap()
                }))
                .collect(),
            input.flat().map(|f| f.mapv(|v| v as f32)),
        )
        .unwrap();
    let u = Array2::from_shape_fn((n, 3), |(i, j)| ((i * 3 + j) as f32 * 0.37).sin());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let tape = net.forward_tape(&input32).unwrap();
            let g = net.vjp(&tape, u.view(), true).unwrap();
            let v: Vec<f32> = (0..net.num_params()).map(|i| (i as f32 * 0.11).cos()).collect();
            let j = net.jvp(&tape, &v, None).unwrap();
            // the fused tangent and backward passes give J^T M J v bit for bit as the two passes
            // do, M scaling each sample's output tangent by its own weights
            let m = |i: usize, k: usize| 0.5 + ((i * 3 + k) as f32 * 0.7).cos().abs();
            let mjv = Array2::from_shape_fn(j.dim(), |(i, k)| j[[i, k]] * m(i, k));
            let two_passes = net.vjp(&tape, mjv.view(), false).unwrap().params;
            let mut fused = vec![0.0f32; net.num_params()];
            let apply_m = |first: usize, jv: &[f32], cot: &mut [f32]| {
                for (e, (c, &t)) in cot.iter_mut().zip(jv).enumerate() {
                    *c = t * m(first + e / 3, e % 3);
                }
            };
            net.jvp_vjp_accumulate(&tape, &v, apply_m, &mut fused).unwrap();
            assert_eq!(fused, two_passes, "fused Jᵀ M J v");
            (tape.output().to_owned(), g, j, net.forward(&input32).unwrap(), fused)
        })
    };
    let one = run(1);
    for t in [2, 3, 8] {
        assert!(one == run(t), "results differ between 1 and {t} threads");
    }
}

#[test]
fn fast_path_matches_training_path_and_reuses_its_workspace() {
    let mut r = rng(11);
    let net = SetNetwork::<f32>::new(
        swarm_spec(vec![Pooling::Mean], vec![Pooling::Softmax], Activation::LEAKY_RELU, 32),
        &mut r,
    )
    .unwrap();
    let mut ws = Workspace::new();
    for n in [1usize, 10, 100, 10] {
        let lens: Vec<usize> = (0..n).map(|i| i % 7).collect();
        let agents = SetBatch::from_lengths(
            Array2::from_shape_fn((lens.iter().sum(), 5), |(i, j)| ((i + 2 * j) as f32).sin()),
            &lens,
        )
        .unwrap();
        let lens: Vec<usize> = (0..n).map(|i| 1 + i % 3).collect();
        let objects = SetBatch::from_lengths(
            Array2::from_shape_fn((lens.iter().sum(), 3), |(i, j)| ((i * j) as f32).cos()),
            &lens,
        )
        .unwrap();
        let input = NetworkInput::new(
            vec![("agents", agents), ("objects", objects)],
            Some(Array2::from_shape_fn((n, 4), |(i, j)| (i as f32 - j as f32) * 0.1)),
        )
        .unwrap();
        let tape = net.forward_tape(&input).unwrap();
        let fast = net.forward_with(&input, &mut ws).unwrap().to_owned();
        assert!(max_rel_diff(&fast, &tape.output().to_owned()) <= 1e-6);
    }
}

#[test]
fn f32_and_f64_agree() {
    let spec = swarm_spec(vec![Pooling::Softmax], vec![Pooling::Max], Activation::LEAKY_RELU, 16);
    let n64 = SetNetwork::<f64>::new(spec.clone(), &mut rng(3)).unwrap();
    let n32 =
        SetNetwork::<f32>::from_params(spec, n64.params().iter().map(|&v| v as f32).collect())
            .unwrap();
    let mut r = rng(4);
    let agents = SetBatch::from_lengths(random_flat(9, 5, &mut r), &[4, 5]).unwrap();
    let objects = SetBatch::from_lengths(random_flat(3, 3, &mut r), &[1, 2]).unwrap();
    let input = swarm_input(agents, objects, &mut r);
    let to32 = |s: &SetBatch<f64>| {
        SetBatch::new(s.data().mapv(|v| v as f32), s.offsets().to_vec()).unwrap()
    };
    let input32 = NetworkInput::new(
        input.set_names().iter().map(String::as_str).zip(input.sets().iter().map(to32)).collect(),
        input.flat().map(|f| f.mapv(|v| v as f32)),
    )
    .unwrap();
    let a = n64.forward(&input).unwrap();
    let b = n32.forward(&input32).unwrap().mapv(|v| v as f64);
    assert!(max_rel_diff(&a, &b) < 1e-5);
}

#[test]
fn stale_tapes_and_bad_inputs_are_rejected() {
    let mut r = rng(1);
    let mut net = SetNetwork::<f64>::new(
        swarm_spec(vec![Pooling::Mean], vec![Pooling::Max], Activation::Relu, 4),
        &mut r,
    )
    .unwrap();
    let agents = SetBatch::from_lengths(random_flat(2, 5, &mut r), &[1, 1]).unwrap();
    let objects = SetBatch::from_lengths(random_flat(2, 3, &mut r), &[2, 0]).unwrap();
    let input = swarm_input(agents.clone(), objects.clone(), &mut r);
    let tape = net.forward_tape(&input).unwrap();
    let other = SetNetwork::<f64>::new(net.spec().clone(), &mut r).unwrap();
    assert!(other
        .vjp(&tape, Array2::ones((2, 3)).view(), false)
        .unwrap_err()
        .to_string()
        .contains("stale tape"));
    let e = net.vjp(&tape, Array2::ones((2, 4)).view(), false).unwrap_err().to_string();
    assert!(e.contains("output cotangent: expected shape [2, 3], found [2, 4]"), "{e}");
    let mut nan = Array2::ones((2, 3));
    nan[[1, 2]] = f64::NAN;
    assert!(net
        .vjp(&tape, nan.view(), false)
        .unwrap_err()
        .to_string()
        .contains("non-finite value NaN in output cotangent"));
    let p = net.params().to_vec();
    net.set_params(&p).unwrap();
    assert!(
        net.vjp(&tape, Array2::ones((2, 3)).view(), false).is_err(),
        "set_params invalidates tapes"
    );
    // wrong number of set inputs, wrong width, wrong batch sizes
    let e = net
        .forward(
            &NetworkInput::new(vec![("agents", agents.clone())], Some(random_flat(2, 4, &mut r)))
                .unwrap(),
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("the network has 2 set inputs (agents, objects), the input has 1"), "{e}");
    let e = net
        .forward(
            &NetworkInput::new(
                vec![("agents", objects.clone()), ("objects", objects.clone())],
                Some(random_flat(2, 4, &mut r)),
            )
            .unwrap(),
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("set input \"agents\" has rows of width 3, the spec says 5"), "{e}");
    // sets of the same width in the wrong order: refused by name (they would pass by width)
    let spec = SetNetworkSpec {
        sets: vec![
            EmbeddingSpec::new("agents", 3, vec![4], vec![Pooling::Mean]),
            EmbeddingSpec::new("objects", 3, vec![4], vec![Pooling::Max]),
        ],
        flat: None,
        head: None,
    };
    let same_width = SetNetwork::<f64>::new(spec, &mut r).unwrap();
    let swapped =
        NetworkInput::new(vec![("objects", objects.clone()), ("agents", objects.clone())], None)
            .unwrap();
    let e = same_width.forward(&swapped).unwrap_err().to_string();
    assert!(
        e.contains("set input 0 is named \"objects\", the network's set input 0 is \"agents\""),
        "{e}"
    );
    let e = NetworkInput::new(vec![("agents", objects.clone()), ("agents", objects.clone())], None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("the name \"agents\" is used twice"), "{e}");
    let e = NetworkInput::new(
        vec![("agents", agents), ("objects", objects)],
        Some(random_flat(3, 4, &mut r)),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("the flat input has 3 rows, the set inputs have 2 samples"), "{e}");
    let e = net.set_params(&[1.0]).unwrap_err().to_string();
    assert!(e.contains("flat parameter buffer: expected shape"), "{e}");
}

#[test]
fn specs_parse_from_toml_and_errors_name_the_field() {
    let good = r#"
        [[sets]]
        name = "objects"
        input_dim = 6
        phi = [64]
        activation = "leaky_relu(0.2)"
        init = "orthogonal(1.41)"
        pooling = "softmax"
        beta_init = "uniform(0, 10)"
        [flat]
        input_dim = 4
        widths = [64]
        [head]
        widths = [64]
        output_dim = 4
        output_init = "normc(0.01)"
    "#;
    let spec: SetNetworkSpec = toml::from_str(good).unwrap();
    assert_eq!(spec.sets[0].pooling, vec![Pooling::Softmax]);
    assert_eq!(spec.concat_dim(), 128);
    let bad_key = good.replace("phi = [64]", "phy = [64]");
    let e = toml::from_str::<SetNetworkSpec>(&bad_key).unwrap_err().to_string();
    assert!(e.contains("unknown field `phy`"), "{e}");
    let bad_pool = good.replace("pooling = \"softmax\"", "pooling = \"median\"");
    let e = toml::from_str::<SetNetworkSpec>(&bad_pool).unwrap_err().to_string();
    assert!(e.contains("pooling must be one of mean, max, softmax, sum, min"), "{e}");
    let bad_act = good.replace("leaky_relu(0.2)", "leaky_relu(2)");
    let e = toml::from_str::<SetNetworkSpec>(&bad_act).unwrap_err().to_string();
    assert!(e.contains("slope must be in [0, 1]"), "{e}");
    let bad_beta = good.replace("uniform(0, 10)", "uniform(10, 0)");
    assert!(toml::from_str::<SetNetworkSpec>(&bad_beta)
        .unwrap_err()
        .to_string()
        .contains("LOW < HIGH"));
    let mut dup = spec.clone();
    dup.sets.push(dup.sets[0].clone());
    let e = SetNetwork::<f32>::new(dup, &mut rng(0)).unwrap_err().to_string();
    assert!(e.contains("set name \"objects\" is used twice"), "{e}");
    let none = SetNetworkSpec { sets: vec![], flat: None, head: spec.head.clone() };
    assert!(SetNetwork::<f32>::new(none, &mut rng(0))
        .unwrap_err()
        .to_string()
        .contains("the network has no input"));
    let mut twice = spec.clone();
    twice.sets[0].pooling = vec![Pooling::Max, Pooling::Max].into();
    assert!(SetNetwork::<f32>::new(twice, &mut rng(0))
        .unwrap_err()
        .to_string()
        .contains("pooling max is listed twice"));
}

#[test]
fn initial_betas_follow_the_spec() {
    let e = MEmbedding::<f64>::new(
        EmbeddingSpec::new("s", 2, vec![64], vec![Pooling::Softmax]),
        &mut rng(2),
    )
    .unwrap();
    let b = e.beta().unwrap();
    assert!(b.iter().all(|&v| (0.0..10.0).contains(&v)));
    assert!(b.iter().any(|&v| v > 5.0) && b.iter().any(|&v| v < 5.0));
    let spec = EmbeddingSpec::new("s", 2, vec![8], vec![Pooling::Softmax])
        .with_beta_init(dme::BetaInit::Constant(1.5));
    assert!(MEmbedding::<f64>::new(spec, &mut rng(2))
        .unwrap()
        .beta()
        .unwrap()
        .iter()
        .all(|&v| v == 1.5));
}

#[test]
fn networks_and_batches_can_be_shared_across_threads() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<SetNetwork<f32>>();
    send_sync::<SetBatch<f64>>();
    send_sync::<NetworkInput<f32>>();
    send_sync::<Workspace<f32>>();
    send_sync::<dme::optim::Adam>();
}
