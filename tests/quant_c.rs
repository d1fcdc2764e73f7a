//! The C export of integer networks of every shape the integer path takes (each pooling, sum
//! requantised, phi-less sets, no flat input, a flat-only MLP, no head), built with the host's
//! `cc -std=c99 -Wall -Werror` and with avr-gcc (run in simavr): outputs bit for bit those of
//! the Rust integer reference, empty sets included.

use dme::quant::{QuantizedNetwork, HOST};
use dme::{NetworkInput, SetNetwork, SetNetworkSpec};
use dme_suite::c_harness::{avr_run, host_outputs, require, samples};
use dme_suite::fixtures::tmp;
use rand::SeedableRng;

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

#[test]
fn exported_c_matches_the_integer_reference_bit_for_bit() {
    if !require(&["cc"], "the host C build of exported networks") {
        return;
    }
    for (k, text) in SHAPES.iter().enumerate() {
        let spec: SetNetworkSpec = toml::from_str(text).unwrap();
        let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(k as u64)).unwrap();
        let q = QuantizedNetwork::quantize(&net, &[inputs(&net, 300, 10 + k as u64)]).unwrap();
        let x = q.quantize_input(&inputs(&net, 400, 20 + k as u64)).unwrap();
        let want: Vec<Vec<i8>> = q.forward(&x).unwrap().rows().into_iter().map(|r| r.to_vec()).collect();
        let dir = tmp(&format!("quant-c-{k}"));
        let c = q.to_c("net", &HOST).unwrap();
        let got = host_outputs(&q, &c, "net", &samples(&x), &dir);
        assert_eq!(got, want, "shape {k}");
        // the AVR build (its own inner loop in assembly) in simavr, on the first 40 samples
        if require(&["avr-gcc", "avr-size", "simavr"], "the ATmega328P build of exported networks") {
            let avr = avr_run(&q, &c, "net", &samples(&x)[..40], &dir);
            assert_eq!(avr.outputs, want[..40], "shape {k} on the ATmega328P");
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}
