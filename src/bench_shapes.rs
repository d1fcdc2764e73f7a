//! The network shapes of the benchmarks, built the same way as
//! `benches/peers/torch_set_networks.py` builds their PyTorch twins.

use dme::{NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::{Rng, SeedableRng};

fn randn(rows: usize, cols: usize, r: &mut impl Rng) -> Array2<f32> {
    Array2::from_shape_fn((rows, cols), |_| r.random_range(-1.0f32..1.0))
}

/// Case (a): 2048 sets x 10 elements x 6 dims, phi 64-64 relu, `kind` pooling, head 64 relu - 1.
pub fn toy_case(kind: &str) -> (SetNetwork<f32>, NetworkInput<f32>) {
    let spec: SetNetworkSpec = toml::from_str(&format!(
        r#"
        [[sets]]
        name = "x"
        input_dim = 6
        phi = [64, 64]
        activation = "relu"
        pooling = "{kind}"
        [head]
        widths = [64]
        activation = "relu"
        output_dim = 1
    "#
    ))
    .expect("valid spec");
    let mut r = rand::rngs::StdRng::seed_from_u64(0);
    let net = SetNetwork::new(spec, &mut r).expect("valid");
    let x = SetBatch::from_lengths(randn(2048 * 10, 6, &mut r), &[10; 2048]).expect("valid");
    (net, NetworkInput::new(vec![("x", x)], None).expect("valid"))
}

/// Case (b): the Kilobot policy: agents set 9 x 5, objects set 4 x 6, proprioception 4; phi 64
/// (leaky relu 0.2, relu for max), flat 64, concat 64 (leaky relu), 4 outputs.
pub fn swarm_case(
    agents: &str,
    objects: &str,
    batch: usize,
) -> (SetNetwork<f32>, NetworkInput<f32>) {
    let act = |k: &str| if k == "max" { "relu" } else { "leaky_relu(0.2)" };
    let spec: SetNetworkSpec = toml::from_str(&format!(
        r#"
        [[sets]]
        name = "agents"
        input_dim = 5
        phi = [64]
        activation = "{}"
        pooling = "{agents}"
        [[sets]]
        name = "objects"
        input_dim = 6
        phi = [64]
        activation = "{}"
        pooling = "{objects}"
        [flat]
        input_dim = 4
        widths = [64]
        activation = "leaky_relu(0.2)"
        [head]
        widths = [64]
        activation = "leaky_relu(0.2)"
        output_dim = 4
    "#,
        act(agents),
        act(objects)
    ))
    .expect("valid spec");
    let mut r = rand::rngs::StdRng::seed_from_u64(1);
    let net = SetNetwork::new(spec, &mut r).expect("valid");
    let a = SetBatch::from_lengths(randn(batch * 9, 5, &mut r), &vec![9; batch]).expect("valid");
    let o = SetBatch::from_lengths(randn(batch * 4, 6, &mut r), &vec![4; batch]).expect("valid");
    let p = randn(batch, 4, &mut r);
    (net, NetworkInput::new(vec![("agents", a), ("objects", o)], Some(p)).expect("valid"))
}

/// Case (c): one training step of the point-cloud classifier: 32 clouds x 1,024 points x 3,
/// phi 64-128 relu, `kind` pooling, head 64 relu - 8, with 8 class labels.
pub fn point_cloud_case(kind: &str) -> (SetNetwork<f32>, NetworkInput<f32>, Vec<usize>) {
    let spec: SetNetworkSpec = toml::from_str(&format!(
        r#"
        [[sets]]
        name = "points"
        input_dim = 3
        phi = [64, 128]
        activation = "relu"
        pooling = "{kind}"
        [head]
        widths = [64]
        activation = "relu"
        output_dim = 8
    "#
    ))
    .expect("valid spec");
    let mut r = rand::rngs::StdRng::seed_from_u64(2);
    let net = SetNetwork::new(spec, &mut r).expect("valid");
    let x = SetBatch::from_lengths(randn(32 * 1024, 3, &mut r), &[1024; 32]).expect("valid");
    let labels = (0..32).map(|i| i % 8).collect();
    (net, NetworkInput::new(vec![("points", x)], None).expect("valid"), labels)
}
