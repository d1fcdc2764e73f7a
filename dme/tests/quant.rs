//! Integer inference: the int8 network follows the f32 one, is exactly permutation invariant,
//! pools empty sets to zeros, and refuses what it cannot run by naming the layer and figure.

use dme::quant::{QuantizedNetwork, ATMEGA328P, HOST, MAX_ROWS};
use dme::{Error, NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::SeedableRng;

fn spec(text: &str) -> SetNetworkSpec {
    toml::from_str(text).unwrap()
}

/// The assembly policy's shape: mean-pooled agents, max-pooled objects, proprioception.
const POLICY: &str = r#"
    [[sets]]
    name = "agents"
    input_dim = 5
    phi = [64]
    activation = "leaky_relu(0.2)"
    pooling = "mean"
    [[sets]]
    name = "objects"
    input_dim = 5
    phi = [64]
    pooling = "max"
    [flat]
    input_dim = 4
    widths = [64]
    activation = "leaky_relu(0.2)"
    [head]
    widths = [64]
    activation = "leaky_relu(0.2)"
    output_dim = 2
"#;

/// Every integer pooling, two phi layers, identity phi output, no flat input.
const POOLINGS: &str = r#"
    [[sets]]
    name = "points"
    input_dim = 3
    phi = [16, 8]
    activation = "relu"
    pooling = ["mean", "max", "min", "sum"]
    [[sets]]
    name = "raw"
    input_dim = 2
    phi = []
    pooling = ["max", "mean"]
    [head]
    widths = [12]
    output_dim = 3
"#;

fn net(text: &str, seed: u64) -> SetNetwork<f32> {
    SetNetwork::new(spec(text), &mut rand::rngs::StdRng::seed_from_u64(seed)).unwrap()
}

/// A batch of `batch` samples of random sets (0 to `most` rows each) for `net`'s inputs.
fn inputs(net: &SetNetwork<f32>, batch: usize, most: usize, seed: u64) -> NetworkInput<f32> {
    dme::testing::random_input(net, batch, most, 1.0, seed)
}

#[test]
fn the_integer_network_follows_the_float_one() {
    for (text, tolerance) in [(POLICY, 0.03), (POOLINGS, 0.05)] {
        for seed in 0..3 {
            let n = net(text, seed);
            let q = QuantizedNetwork::quantize(&n, &[inputs(&n, 400, 9, 100 + seed)]).unwrap();
            let x = inputs(&n, 300, 9, 200 + seed);
            let (real, int) = (n.forward(&x).unwrap(), q.forward_f32(&x).unwrap());
            let range = real.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let mae = (&real - &int).iter().map(|e| e.abs()).sum::<f32>() / real.len() as f32;
            assert!(
                mae < tolerance * range,
                "seed {seed}: mean error {mae} of outputs up to {range}"
            );
        }
    }
}

#[test]
fn integer_outputs_are_exactly_permutation_invariant_and_empty_sets_pool_to_zero() {
    let n = net(POOLINGS, 1);
    let x = inputs(&n, 50, 9, 7);
    let q = QuantizedNetwork::quantize(&n, std::slice::from_ref(&x)).unwrap();
    let qx = q.quantize_input(&x).unwrap();
    let y = q.forward(&qx).unwrap();
    // reverse every set's rows
    let mut rev = qx.clone();
    for s in &mut rev.sets {
        for w in s.offsets.clone().windows(2) {
            let block = s.rows.slice(ndarray::s![w[0]..w[1], ..]).to_owned();
            for (k, row) in block.rows().into_iter().rev().enumerate() {
                s.rows.row_mut(w[0] + k).assign(&row);
            }
        }
    }
    assert_eq!(q.forward(&rev).unwrap(), y);
    // a sample with no rows at all: the head sees zeros
    let empty = NetworkInput::new(
        n.spec()
            .sets
            .iter()
            .map(|e| (e.name.as_str(), SetBatch::empty(1, e.input_dim).unwrap()))
            .collect(),
        None,
    )
    .unwrap();
    let head_of_zeros = q.forward(&q.quantize_input(&empty).unwrap()).unwrap();
    let real = n.forward(&empty).unwrap();
    let err = (head_of_zeros.mapv(|v| v as f32 * q.output_scale() as f32) - &real)
        .iter()
        .fold(0.0f32, |m, e| m.max(e.abs()));
    assert!(
        err <= 2.0 * q.output_scale() as f32
            + 0.02 * real.iter().fold(0.0f32, |m, v| m.max(v.abs())),
        "{err}"
    );
}

fn quantize_err(n: &SetNetwork<f32>) -> String {
    let x = inputs(n, 20, 4, 1);
    QuantizedNetwork::quantize(n, &[x]).unwrap_err().to_string()
}

#[test]
fn softmax_pooling_is_refused_by_its_set() {
    let n = net(&POLICY.replace("pooling = \"max\"", "pooling = [\"max\", \"softmax\"]"), 0);
    let e = quantize_err(&n);
    assert!(e.contains("integer network: objects: its softmax pooling has no integer form"), "{e}");
}

#[test]
fn an_activation_without_an_integer_form_is_refused_by_its_layer() {
    let n = net(
        &POLICY.replace(
            "widths = [64]\n    activation = \"leaky_relu(0.2)\"\n    output_dim",
            "widths = [64]\n    activation = \"tanh\"\n    output_dim",
        ),
        0,
    );
    let e = quantize_err(&n);
    assert!(e.contains("integer network: head.0: its activation tanh has no integer form"), "{e}");
}

#[test]
fn a_scaled_mean_is_refused() {
    let mut n = net(POLICY, 0);
    n.set_mean_scale("agents", 0.5).unwrap();
    assert!(quantize_err(&n).contains("agents: its mean pooling is scaled by Some(0.5)"));
}

#[test]
fn a_bias_beyond_int32_is_refused_with_its_figure() {
    let mut n = net(POLICY, 0);
    // tiny weights make tiny weight scales: a bias of 1000 is then ~1e32 int32 units
    let (w, b) = {
        let l = n.layout().entries().iter().find(|e| e.name == "head.1.weight").unwrap().clone();
        let bl = n.layout().entries().iter().find(|e| e.name == "head.1.bias").unwrap().clone();
        (l.range(), bl.range())
    };
    let p = n.params_mut();
    p[w].iter_mut().for_each(|v| *v = 1e-30);
    p[b.start] = 1000.0;
    let e = quantize_err(&n);
    assert!(
        e.contains("integer network: head.1: the bias of output 0 is")
            && e.contains("beyond int32"),
        "{e}"
    );
}

#[test]
fn a_multiplier_with_too_few_bits_is_refused() {
    let mut n = net(POLICY, 0);
    let x = inputs(&n, 20, 4, 1);
    let q = QuantizedNetwork::quantize(&n, std::slice::from_ref(&x)).unwrap();
    let out = &q.head()[1];
    // a bias of 2^27 int32 units bounds the accumulator so high that the multiplier keeps
    // 31 - 27 = 4 bits
    let b = (1u64 << 27) as f64 * out.in_scale * out.weight_scales[0];
    let bias = n.layout().entries().iter().find(|e| e.name == "head.1.bias").unwrap().offset;
    n.params_mut()[bias] = b as f32;
    let e = QuantizedNetwork::quantize(&n, &[x]).unwrap_err().to_string();
    assert!(
        e.contains(
            "integer network: head.1 (output 0): its requantisation multiplier has 4 \
        bits, fewer than the 9"
        ),
        "{e}"
    );
}

#[test]
fn inputs_that_do_not_fit_are_errors() {
    let n = net(POLICY, 0);
    let x = inputs(&n, 10, 4, 1);
    let q = QuantizedNetwork::quantize(&n, std::slice::from_ref(&x)).unwrap();
    let mut qx = q.quantize_input(&x).unwrap();
    qx.sets[0].offsets[3] = 1000;
    assert!(q
        .forward(&qx)
        .unwrap_err()
        .to_string()
        .contains("offsets that must start at 0, never decrease"));
    // more rows than the integer path takes
    let big = NetworkInput::new(
        vec![
            (
                "agents",
                SetBatch::new(Array2::zeros((MAX_ROWS + 1, 5)), vec![0, MAX_ROWS + 1]).unwrap(),
            ),
            ("objects", SetBatch::empty(1, 5).unwrap()),
        ],
        Some(Array2::zeros((1, 4))),
    )
    .unwrap();
    let e = q.forward_f32(&big).unwrap_err().to_string();
    assert!(
        e.contains("set 0 of input \"agents\" has 256 rows, beyond the 255 of the integer path"),
        "{e}"
    );
    assert!(QuantizedNetwork::quantize(&n, &[])
        .unwrap_err()
        .to_string()
        .contains("the calibration holds no sample"));
}

#[test]
fn export_refuses_what_the_target_cannot_hold() {
    let wide = net(
        &POLICY.replace(
            "widths = [64]\n    activation = \"leaky_relu(0.2)\"\n    output_dim",
            "widths = [300]\n    output_dim",
        ),
        0,
    );
    let q = QuantizedNetwork::quantize(&wide, &[inputs(&wide, 20, 4, 1)]).unwrap();
    let e = q.to_c("policy", &ATMEGA328P).unwrap_err();
    assert!(matches!(&e, Error::Quantize { layer, .. } if layer == "head.0"), "{e}");
    assert!(e.to_string().contains("it is 300 x 192 wide, beyond the 255 of atmega328p"), "{e}");
    assert!(q.to_c("policy", &HOST).is_ok());
    let big = net(
        &POLICY.replace(
            "widths = [64]\n    activation = \"leaky_relu(0.2)\"\n    output_dim",
            "widths = [250, 250]\n    output_dim",
        ),
        0,
    );
    let q = QuantizedNetwork::quantize(&big, &[inputs(&big, 20, 4, 1)]).unwrap();
    let e = q.to_c("policy", &ATMEGA328P).unwrap_err().to_string();
    assert!(
        e.contains("the tables take") && e.contains("beyond the 26624 of flash of atmega328p"),
        "{e}"
    );
    let small = net(POLICY, 0);
    let q = QuantizedNetwork::quantize(&small, &[inputs(&small, 20, 4, 1)]).unwrap();
    assert!(q.to_c("2fast", &HOST).unwrap_err().to_string().contains("C prefix \"2fast\""));
    let c = q.to_c("policy", &ATMEGA328P).unwrap();
    assert!(c.header.contains(
        "void policy_act(const int8_t *x_agents, uint8_t n_agents, const \
        int8_t *x_objects, uint8_t n_objects, const int8_t *flat, int8_t *out);"
    ));
    assert!(
        !c.source.contains("float") && !c.source.contains("double") && !c.source.contains("malloc")
    );
}
