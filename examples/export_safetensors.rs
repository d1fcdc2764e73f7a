//! Writes a model, a ragged input batch and the model's outputs as safetensors files, so that
//! the numbers can be checked outside Rust (`docs/check_in_pytorch.py` rebuilds the forward
//! pass in PyTorch from these files).
//!
//!     cargo run --release --example export_safetensors -- OUT_DIR
//!     python3 docs/check_in_pytorch.py OUT_DIR
//!
//! Files: `model.safetensors` (tensors named as in `dme::params`, the spec as JSON under the
//! metadata key `dme.spec`), `inputs.safetensors` (`{set}.data` `[rows, dim]` f32 and
//! `{set}.offsets` `[n_sets + 1]` i64 for each set input, `flat` `[batch, dim]`),
//! `outputs.safetensors` (`output` `[batch, output_dim]`).

use dme::params::RawTensor;
use dme::{NetworkInput, SetBatch, SetNetwork, SetNetworkSpec};
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use std::collections::HashMap;

fn f32s(a: &Array2<f32>) -> RawTensor {
    RawTensor::from_scalars(a.shape().to_vec(), &a.iter().copied().collect::<Vec<_>>())
}

/// Writes a two-set network, its input and its output for PyTorch to check.
#[derive(clap::Parser)]
struct Args {
    /// The folder to write into.
    #[arg(default_value = "target/dme-export")]
    out: std::path::PathBuf,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = <Args as clap::Parser>::parse().out;
    std::fs::create_dir_all(&out)?;
    let spec: SetNetworkSpec = toml::from_str(
        r#"
        [[sets]]
        name = "agents"
        input_dim = 5
        phi = [64]
        activation = "leaky_relu(0.2)"
        pooling = ["mean", "max"]
        [[sets]]
        name = "objects"
        input_dim = 6
        phi = [32, 64]
        activation = "elu"
        pooling = "softmax"
        [flat]
        input_dim = 4
        widths = [64]
        activation = "tanh"
        [head]
        widths = [64]
        activation = "leaky_relu(0.2)"
        output_dim = 4
    "#,
    )?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(2024);
    let net = SetNetwork::<f32>::new(spec, &mut rng)?;
    let batch = 50;
    let ragged = |dim: usize, max_len: usize, rng: &mut rand::rngs::StdRng| {
        // lengths include empty sets, and the last set is empty
        let mut lens: Vec<usize> = (0..batch).map(|_| rng.random_range(0..=max_len)).collect();
        lens[batch - 1] = 0;
        let rows = lens.iter().sum();
        SetBatch::from_lengths(
            Array2::from_shape_fn((rows, dim), |_| rng.random_range(-1.0f32..1.0)),
            &lens,
        )
    };
    let agents = ragged(5, 12, &mut rng)?;
    let objects = ragged(6, 5, &mut rng)?;
    let flat = Array2::from_shape_fn((batch, 4), |_| rng.random_range(-1.0f32..1.0));
    let input = NetworkInput::new(
        vec![("agents", agents.clone()), ("objects", objects.clone())],
        Some(flat.clone()),
    )?;
    let output = net.forward(&input)?;

    net.save(out.join("model.safetensors"))?;
    let inputs = vec![
        ("agents.data".to_string(), f32s(&agents.data().to_owned())),
        ("agents.offsets".to_string(), RawTensor::from_indices(agents.offsets())),
        ("objects.data".to_string(), f32s(&objects.data().to_owned())),
        ("objects.offsets".to_string(), RawTensor::from_indices(objects.offsets())),
        ("flat".to_string(), f32s(&flat)),
    ];
    std::fs::write(
        out.join("inputs.safetensors"),
        safetensors::serialize(inputs, None::<HashMap<String, String>>)?,
    )?;
    std::fs::write(
        out.join("outputs.safetensors"),
        safetensors::serialize(
            vec![("output".to_string(), f32s(&output))],
            None::<HashMap<String, String>>,
        )?,
    )?;
    println!(
        "wrote model.safetensors ({} parameters), inputs.safetensors ({batch} samples) and \
            outputs.safetensors to {}",
        net.num_params(),
        out.display()
    );
    Ok(())
}
