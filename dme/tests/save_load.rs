//! Flat parameters and safetensors: bit-exact round trips, named tensors, rejected mismatches.

use dme::{EmbeddingSpec, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use rand::SeedableRng;

fn spec() -> SetNetworkSpec {
    toml::from_str(
        r#"
        [[sets]]
        name = "agents"
        input_dim = 5
        phi = [16]
        activation = "leaky_relu"
        pooling = ["mean", "softmax"]
        [[sets]]
        name = "objects"
        input_dim = 6
        phi = [16, 8]
        pooling = "max"
        [flat]
        input_dim = 4
        widths = [8]
        [head]
        widths = [12]
        output_dim = 4
        output_init = "normc(0.01)"
    "#,
    )
    .unwrap()
}

fn net() -> SetNetwork<f32> {
    SetNetwork::new(spec(), &mut rand::rngs::StdRng::seed_from_u64(17)).unwrap()
}

#[test]
fn names_and_order_are_documented_ones() {
    let n = net();
    let names: Vec<&str> = n.layout().entries().iter().map(|e| e.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "agents.phi.0.weight",
            "agents.phi.0.bias",
            "agents.beta",
            "objects.phi.0.weight",
            "objects.phi.0.bias",
            "objects.phi.1.weight",
            "objects.phi.1.bias",
            "flat.0.weight",
            "flat.0.bias",
            "head.0.weight",
            "head.0.bias",
            "head.1.weight",
            "head.1.bias",
        ]
    );
    assert_eq!(n.param("objects.phi.1.weight").unwrap().shape(), &[8, 16]);
    assert_eq!(n.param("head.0.weight").unwrap().shape(), &[12, 16 * 2 + 8 + 8]);
    let e = n.param("objects.beta").unwrap_err().to_string();
    assert!(
        e.contains("unknown parameter \"objects.beta\"; the network has: agents.phi.0.weight"),
        "{e}"
    );
    // offsets tile the buffer in order
    let mut next = 0;
    for e in n.layout().entries() {
        assert_eq!(e.offset, next);
        next += e.len();
    }
    assert_eq!(next, n.num_params());
}

#[test]
fn flat_and_safetensors_round_trips_are_bit_exact() {
    let n = net();
    let again = SetNetwork::<f32>::from_params(n.spec().clone(), n.params().to_vec()).unwrap();
    assert_eq!(again.params(), n.params());
    let bytes = n.to_safetensors().unwrap();
    let back = SetNetwork::<f32>::from_safetensors(&bytes).unwrap();
    assert_eq!(back.spec(), n.spec());
    assert!(back.params().iter().zip(n.params()).all(|(a, b)| a.to_bits() == b.to_bits()));
    let dir = std::env::temp_dir().join(format!("dme-save-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    n.save(&path).unwrap();
    let loaded = SetNetwork::<f32>::load(&path).unwrap();
    assert!(loaded.params().iter().zip(n.params()).all(|(a, b)| a.to_bits() == b.to_bits()));
    // same outputs, bit for bit
    let a = SetBatch::from_lengths(ndarray::Array2::from_elem((3, 5), 0.25f32), &[2, 1]).unwrap();
    let o = SetBatch::from_lengths(ndarray::Array2::from_elem((2, 6), -0.5f32), &[0, 2]).unwrap();
    let input = NetworkInput::new(
        vec![("agents", a), ("objects", o)],
        Some(ndarray::Array2::from_elem((2, 4), 1.0f32)),
    )
    .unwrap();
    assert_eq!(n.forward(&input).unwrap(), loaded.forward(&input).unwrap());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn mismatched_files_are_rejected_with_the_reason() {
    let n = net();
    let bytes = n.to_safetensors().unwrap();
    // wrong dtype
    let e = SetNetwork::<f64>::from_safetensors(&bytes).unwrap_err().to_string();
    assert!(e.contains("is F32 in the file, the network is f64"), "{e}");
    // a network with another shape
    let mut other_spec = spec();
    other_spec.sets[1].phi = vec![16, 9];
    let mut other =
        SetNetwork::<f32>::new(other_spec, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
    let e = other.load_params_safetensors(&bytes).unwrap_err().to_string();
    assert!(
        e.contains(
            "tensor objects.phi.1.weight has shape [8, 16] in the file, the network needs [9, 16]"
        ),
        "{e}"
    );
    // a network with another set name: missing and extra tensors
    let mut renamed = spec();
    renamed.sets[0].name = "swarm".into();
    let mut r = SetNetwork::<f32>::new(renamed, &mut rand::rngs::StdRng::seed_from_u64(1)).unwrap();
    let e = r.load_params_safetensors(&bytes).unwrap_err().to_string();
    assert!(e.contains("the file has tensors the network does not: agents.beta"), "{e}");
    // a file without the spec, and garbage
    let plain = n.layout().to_safetensors(n.params(), Default::default()).unwrap();
    assert!(SetNetwork::<f32>::from_safetensors(&plain)
        .unwrap_err()
        .to_string()
        .contains("no dme.spec metadata"));
    assert!(SetNetwork::<f32>::from_safetensors(b"not a file").is_err());
    let e = SetNetwork::<f32>::load("/nonexistent/model.safetensors").unwrap_err().to_string();
    assert!(e.contains("i/o error on /nonexistent/model.safetensors"), "{e}");
}

#[test]
fn embedding_saves_like_a_network() {
    let e = dme::MEmbedding::<f64>::new(
        EmbeddingSpec::new("objects", 3, vec![4], vec![Pooling::Softmax]),
        &mut rand::rngs::StdRng::seed_from_u64(0),
    )
    .unwrap();
    let bytes = e.network().to_safetensors().unwrap();
    let back = SetNetwork::<f64>::from_safetensors(&bytes).unwrap();
    assert_eq!(back.params(), e.network().params());
    assert_eq!(back.param("objects.beta").unwrap().shape(), &[4]);
}
