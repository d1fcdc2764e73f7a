//! The C export of integer networks of every shape the integer path takes (each pooling, sum
//! requantised, phi-less sets, no flat input, a flat-only MLP, no head), built with the host's
//! `cc -std=c99 -Wall -Werror` and with avr-gcc (run in simavr): outputs bit for bit those of
//! the Rust integer reference, empty sets included.

use dme::quant::{CSource, IntInput, QuantizedNetwork, HOST};
use dme::{NetworkInput, SetNetwork, SetNetworkSpec};
use dme_suite::c_harness::{avr_run, host_outputs, require, samples};
use dme_suite::fixtures::tmp;
use rand::{Rng, SeedableRng};

const SHAPES: [&str; 4] = [
    r#"
    [[sets]]
    name = "points"
    input_dim = 3
    phi = [16, 8]
    activation = "leaky_relu(0.1)"
    pooling = ["mean", "max", "min", "sum"]
    [[sets]]
    name = "raw"
    input_dim = 2
    phi = []
    pooling = ["max", "mean"]
    [head]
    widths = [12]
    output_dim = 3
    "#,
    r#"
    [[sets]]
    name = "summed"
    input_dim = 2
    phi = []
    pooling = "sum"
    [flat]
    input_dim = 3
    widths = []
    [head]
    widths = [6, 5]
    activation = "relu"
    output_dim = 2
    "#,
    r#"
    [flat]
    input_dim = 7
    widths = [9]
    activation = "relu"
    [head]
    widths = [4]
    output_dim = 2
    "#,
    r#"
    [[sets]]
    name = "only"
    input_dim = 4
    phi = [5]
    pooling = ["max", "min"]
    "#,
];

fn inputs(net: &SetNetwork<f32>, batch: usize, seed: u64) -> NetworkInput<f32> {
    dme::testing::random_input(net, batch, 12, 2.0, seed)
}

/// The host build and, when avr-gcc and simavr are there, the AVR build of `q` give the Rust
/// integer reference's outputs on `x` (the AVR build on its first 40 samples).
fn check_bit_for_bit(q: &QuantizedNetwork, x: &IntInput, label: &str) -> CSource {
    let want: Vec<Vec<i8>> = q.forward(x).unwrap().rows().into_iter().map(|r| r.to_vec()).collect();
    let dir = tmp(&format!("quant-c-{label}"));
    let c = q.to_c("net", &HOST).unwrap();
    let got = host_outputs(q, &c, "net", &samples(x), &dir);
    assert_eq!(got, want, "{label}");
    // the AVR build (its own inner loop and requantisation in assembly) in simavr
    if require(&["avr-gcc", "avr-size", "simavr"], "the ATmega328P build of exported networks") {
        let avr = avr_run(q, &c, "net", &samples(x)[..40], &dir);
        assert_eq!(avr.outputs, want[..40], "{label} on the ATmega328P");
    }
    std::fs::remove_dir_all(dir).unwrap();
    c
}

#[test]
fn exported_c_matches_the_integer_reference_bit_for_bit() {
    if !require(&["cc"], "the host C build of exported networks") {
        return;
    }
    for (k, text) in SHAPES.iter().enumerate() {
        let spec: SetNetworkSpec = toml::from_str(text).unwrap();
        let net =
            SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(k as u64)).unwrap();
        let q = QuantizedNetwork::quantize(&net, &[inputs(&net, 300, 10 + k as u64)]).unwrap();
        let x = q.quantize_input(&inputs(&net, 400, 20 + k as u64)).unwrap();
        let c = check_bit_for_bit(&q, &x, &format!("shape {k}"));
        // these shapes take the usual path: every shift in 16..=24, folded into the multiplier
        assert!(c.source.contains("#define DME_REQ24 1"), "shape {k}");
    }
}

/// A layer whose two inputs are always equal and whose weights on them nearly cancel: its output
/// range is a small part of one product's, so its requantisation factors exceed 1, the shifts
/// fall below 16, and the export takes the general requantisation (a 16-bit multiplier and a
/// shift byte per output).
#[test]
fn the_general_requantisation_matches_bit_for_bit() {
    if !require(&["cc"], "the host C build of exported networks") {
        return;
    }
    let spec: SetNetworkSpec = toml::from_str(
        "[flat]\ninput_dim = 2\nwidths = [4]\n[head]\nwidths = []\noutput_dim = 2\n",
    )
    .unwrap();
    let mut net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(5)).unwrap();
    let w = net.param("flat.0.weight").unwrap();
    assert_eq!(w.shape(), [4, 2]);
    let at = (w.as_ptr() as usize - net.params().as_ptr() as usize) / std::mem::size_of::<f32>();
    for o in 0..4 {
        let a = 0.5 + 0.1 * o as f32;
        net.params_mut()[at + 2 * o..at + 2 * o + 2].copy_from_slice(&[a, -a * 0.995]);
    }
    let twins = |batch: usize, seed: u64| {
        let mut r = rand::rngs::StdRng::seed_from_u64(seed);
        let x: Vec<f32> = (0..batch).map(|_| r.random_range(-2.0..2.0)).collect();
        NetworkInput::new(vec![], Some(ndarray::Array2::from_shape_fn((batch, 2), |(i, _)| x[i])))
            .unwrap()
    };
    let q = QuantizedNetwork::quantize(&net, &[twins(300, 1)]).unwrap();
    let x = q.quantize_input(&twins(100, 2)).unwrap();
    let c = check_bit_for_bit(&q, &x, "twins");
    let shifts: Vec<u8> = q.layers().flat_map(|l| l.requant.iter().map(|r| r.shift)).collect();
    assert!(
        c.source.contains("#define DME_REQ24 0"),
        "the general path is not taken: shifts {shifts:?}"
    );
}

/// The prefix is the symbols' and the files' as given: `P_2` makes `P_2.h`, which `P_2.c`
/// includes, and `P_2_act` (it was lowercased in the C but not in the file names).
#[test]
fn a_prefix_keeps_its_case() {
    if !require(&["cc"], "the host C build of exported networks") {
        return;
    }
    let spec: SetNetworkSpec = toml::from_str(SHAPES[0]).unwrap();
    let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(7)).unwrap();
    let q = QuantizedNetwork::quantize(&net, &[inputs(&net, 100, 1)]).unwrap();
    let x = q.quantize_input(&inputs(&net, 20, 2)).unwrap();
    let c = q.to_c("P_2", &HOST).unwrap();
    assert!(
        c.source.contains("#include \"P_2.h\""),
        "the source includes the header by its file name"
    );
    assert!(c.header.contains("P_2_act("), "the documented PREFIX_act");
    let dir = tmp("quant-c-prefix");
    let want: Vec<Vec<i8>> =
        q.forward(&x).unwrap().rows().into_iter().map(|r| r.to_vec()).collect();
    assert_eq!(host_outputs(&q, &c, "P_2", &samples(&x), &dir), want);
    std::fs::remove_dir_all(dir).unwrap();
}
