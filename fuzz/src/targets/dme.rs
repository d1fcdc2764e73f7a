//! Targets of the `dme` library: network files, specs, set batches and pooling.

use super::bytes::{Reader, Writer};
use crate::{Target, Verdict};
use dme::{NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec};
use dme_suite::fixtures::edit_header;
use ndarray::{Array1, Array2};
use rand::SeedableRng;

fn rejected(e: impl std::fmt::Display) -> Verdict {
    Verdict::Rejected(e.to_string())
}

/// A small valid spec: a softmax set, a mean/max set, a flat input and a head.
pub const SPEC_TOML: &str = r#"
[[sets]]
name = "agents"
input_dim = 3
phi = [8, 4]
pooling = "softmax"
beta_init = "constant(1.0)"

[[sets]]
name = "objects"
input_dim = 2
phi = [4]
pooling = ["mean", "max"]

[flat]
input_dim = 2
widths = [4]

[head]
widths = [6]
output_dim = 2
"#;

/// A small valid input of a network's spec: two sets of two rows per set input, two flat rows.
pub fn probe_input(spec: &SetNetworkSpec) -> Result<NetworkInput<f32>, Verdict> {
    let mut sets = Vec::new();
    for s in &spec.sets {
        if s.input_dim > 1 << 16 {
            return Err(Verdict::Wrong(format!(
                "set {} of width {} accepted",
                s.name, s.input_dim
            )));
        }
        let data = Array2::from_shape_fn((4, s.input_dim), |(i, j)| {
            ((i * 7 + j * 3) % 5) as f32 * 0.25 - 0.5
        });
        match SetBatch::new(data, vec![0, 2, 4]) {
            Ok(b) => sets.push((s.name.as_str(), b)),
            Err(e) => {
                return Err(Verdict::Wrong(format!(
                    "a valid batch for set {} refused: {e}",
                    s.name
                )))
            }
        }
    }
    if let Some(f) = &spec.flat {
        if f.input_dim > 1 << 16 {
            return Err(Verdict::Wrong(format!("a flat input of width {} accepted", f.input_dim)));
        }
    }
    let flat = spec.flat.as_ref().map(|f| Array2::from_elem((2, f.input_dim), 0.5f32));
    NetworkInput::new(sets, flat).map_err(|e| Verdict::Wrong(format!("a valid input refused: {e}")))
}

/// What a network built or loaded from untrusted input must do: run forward on a small input
/// with a finite result, give finite derivatives or an error, and save a file that loads back.
fn check_network(net: &SetNetwork<f32>) -> Verdict {
    let input = match probe_input(net.spec()) {
        Ok(i) => i,
        Err(v) => return v,
    };
    match net.forward(&input) {
        Ok(y) if y.iter().all(|v| v.is_finite()) => {}
        Ok(_) => return Verdict::Wrong("forward returned non-finite values as Ok".into()),
        Err(e) => return rejected(e),
    }
    if let Err(v) = check_derivatives(net, &input, 1.0) {
        return v;
    }
    let bytes = match net.to_safetensors() {
        Ok(b) => b,
        Err(e) => return rejected(e),
    };
    match SetNetwork::<f32>::from_safetensors(&bytes) {
        Ok(_) => Verdict::Accepted,
        Err(e) => Verdict::Wrong(format!("the network saved a file that does not load: {e}")),
    }
}

/// `vjp` (with input gradients) and `jvp` (with an input tangent) at cotangents and tangents of
/// `scale`: an error, or finite results. `Err` holds the verdict of a broken promise.
fn check_derivatives(
    net: &SetNetwork<f32>,
    input: &NetworkInput<f32>,
    scale: f32,
) -> Result<(), Verdict> {
    fn finite<'a>(mut xs: impl Iterator<Item = &'a f32>) -> bool {
        xs.all(|v| v.is_finite())
    }
    let Ok(tape) = net.forward_tape(input) else { return Ok(()) };
    let cot = Array2::from_elem((input.batch_size(), net.output_dim()), scale);
    if let Ok(g) = net.vjp(&tape, cot.view(), true) {
        let inputs = g.inputs.as_ref().expect("asked for");
        if !finite(
            g.params.iter().chain(inputs.sets.iter().flatten()).chain(inputs.flat.iter().flatten()),
        ) {
            return Err(Verdict::Wrong("vjp returned a non-finite gradient as Ok".into()));
        }
    }
    let tangent = vec![scale; net.num_params()];
    let dx = dme::InputArrays {
        sets: input
            .sets()
            .iter()
            .map(|s| Array2::from_elem((s.n_rows(), s.dim()), scale))
            .collect(),
        flat: input.flat().map(|f| Array2::from_elem(f.dim(), scale)),
    };
    if let Ok(t) = net.jvp(&tape, &tangent, Some(&dx)) {
        if !finite(t.iter()) {
            return Err(Verdict::Wrong("jvp returned a non-finite tangent as Ok".into()));
        }
    }
    Ok(())
}

/// Specs in TOML (JSON after a leading `{`), built into an f32 network.
pub struct Spec;

impl Target for Spec {
    fn name(&self) -> &'static str {
        "spec"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let json =
            serde_json::to_string(&toml::from_str::<SetNetworkSpec>(SPEC_TOML).expect("valid"))
                .expect("serialises");
        [
            SPEC_TOML.to_string(),
            json,
            // repros: sizes that wrap or overflow, and initial values beyond f32
            "[flat]\ninput_dim = 9223372036854775807\n[head]\noutput_dim = 2\n".into(),
            "[flat]\ninput_dim = 2\n[head]\noutput_dim = 9223372036854775807\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [1, 9223372036854775807]\npooling = \
                \"max\"\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4611686018427387904, \
                4611686018427387904, 4611686018427387904, 4611686018427387904]\npooling = \
                \"max\"\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\nbeta_init = \
                \"constant(1e39)\"\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\ninit = \
                \"normc(1e39)\"\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\nbeta_init = \
                \"uniform(1e38, 3e38)\"\n".into(),
            // repros of the second round: a uniform range of infinite width, elu's alpha beyond
            // f32 in phi and in the head
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\nbeta_init = \
                \"uniform(-1e308, 1e308)\"\n".into(),
            "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"softmax\"\nactivation = \
                \"elu(1e308)\"\n".into(),
            "[flat]\ninput_dim = 2\n[head]\nwidths = [4]\noutput_dim = 2\nactivation = \
                \"elu(1e308)\"\n".into(),
        ]
        .into_iter()
        .map(String::into_bytes)
        .collect()
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let Ok(text) = std::str::from_utf8(input) else { return rejected("not UTF-8") };
        let spec: SetNetworkSpec = if text.trim_start().starts_with('{') {
            match SetNetworkSpec::from_json(text) {
                Ok(s) => s,
                Err(e) => return rejected(e),
            }
        } else {
            match toml::from_str(text) {
                Ok(s) => s,
                Err(e) => return rejected(e),
            }
        };
        match SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(1)) {
            Ok(net) => check_network(&net),
            Err(e) => rejected(e),
        }
    }
}

/// Network files: `SetNetwork::<f32>::from_safetensors`.
pub struct Safetensors;

/// A safetensors file whose tensors are `spec`'s but whose metadata says `edit(spec)`: the file
/// is small, the spec it claims is not.
pub fn network_file_claiming(spec: &str, edit: impl Fn(&str) -> String) -> Vec<u8> {
    let spec: SetNetworkSpec = toml::from_str(spec).expect("valid");
    let net = SetNetwork::<f32>::new(spec.clone(), &mut rand::rngs::StdRng::seed_from_u64(2))
        .expect("valid");
    let json = serde_json::to_string(&spec).expect("serialises");
    edit_header(&net.to_safetensors().expect("serialises"), &json, &edit(&json))
}

impl Target for Safetensors {
    fn name(&self) -> &'static str {
        "safetensors"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let small = "[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \
            \"max\"\n[head]\noutput_dim = 2\n";
        vec![
            network_file_claiming(SPEC_TOML, str::to_string),
            // repro: a 3 kB file whose spec claims a billion features
            network_file_claiming(small, |j| j.replace("\"phi\":[4]", "\"phi\":[1000000000]")),
            network_file_claiming(small, |j| {
                j.replace("\"input_dim\":2", "\"input_dim\":9223372036854775807")
            }),
            network_file_claiming(small, |j| {
                j.replace("\"output_dim\":2", "\"output_dim\":9223372036854775807")
            }),
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        match SetNetwork::<f32>::from_safetensors(input) {
            Ok(net) => check_network(&net),
            Err(e) => rejected(e),
        }
    }
}

fn pooling_list(b: u8) -> Vec<Pooling> {
    match b % 6 {
        0 => vec![Pooling::Mean],
        1 => vec![Pooling::Max],
        2 => vec![Pooling::Softmax],
        3 => vec![Pooling::Mean, Pooling::Max],
        4 => vec![Pooling::Softmax, Pooling::Mean, Pooling::Max],
        _ => vec![],
    }
}

/// Set batches from untrusted shapes and offsets: every constructor, then pooling.
pub struct SetBatches;

impl Target for SetBatches {
    fn name(&self) -> &'static str {
        "set-batch"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        vec![
            // new: 4 rows of width 3 in sets [0, 1, 4]; pooled by mean and max
            Writer::default().u8(0).u8(3).size(4).size(3).size(3).size(0).size(1).size(4).0,
            // repro: zero-width rows in one set of 2
            Writer::default().u8(0).u8(3).size(2).size(0).size(2).size(0).size(2).0,
            // repro: empty(usize::MAX, 1)
            Writer::default().u8(1).u8(0).size(u64::MAX).size(1).0,
            // from_lengths, from_padded, select, with_data, concat
            Writer::default().u8(2).u8(1).size(4).size(2).size(2).size(1).size(3).0,
            Writer::default().u8(3).u8(4).size(2).size(3).size(2).u8(0b0101_1011).0,
            Writer::default()
                .u8(4)
                .u8(0)
                .size(4)
                .size(3)
                .size(2)
                .size(0)
                .size(4)
                .size(3)
                .size(1)
                .size(0)
                .size(2)
                .0,
            Writer::default().u8(5).u8(2).size(4).size(2).size(2).size(0).size(4).size(5).0,
            Writer::default().u8(6).u8(3).size(4).size(2).size(2).size(0).size(4).0,
            // network inputs; repro: a flat input of 0 columns, concatenated and selected
            Writer::default().u8(7).u8(0).size(2).size(3).size(2).u8(0).size(2).size(3).size(0).0,
            Writer::default().u8(7).u8(0).size(2).size(0).size(2).u8(0).size(2).size(3).size(0).0,
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let mut r = Reader::new(input);
        let (how, poolings) = (r.u8(), pooling_list(r.u8()));
        // the caller's own arrays stay small: only what the API is told may be anything
        let small = |n: usize| n.min(64);
        if how % 8 == 7 {
            return network_inputs(&mut r);
        }
        let batch = match how % 7 {
            0 => {
                let (rows, dim) = (small(r.size()), small(r.size()));
                let n = small(r.size());
                let offsets = (0..n).map(|_| r.size()).collect();
                SetBatch::new(Array2::<f32>::from_elem((rows, dim), 0.5), offsets)
            }
            1 => {
                let (n, dim) = (r.size(), r.size());
                SetBatch::empty(n, dim)
            }
            2 => {
                let (rows, dim) = (small(r.size()), small(r.size()));
                let n = small(r.size());
                let lengths: Vec<usize> = (0..n).map(|_| r.size()).collect();
                SetBatch::from_lengths(Array2::<f32>::from_elem((rows, dim), 0.25), &lengths)
            }
            3 => {
                let (n, len, dim) = (small(r.size()), small(r.size()), small(r.size()));
                let bits = r.u8();
                let padded = ndarray::Array3::<f32>::from_elem((n, len, dim), 1.0);
                let mask =
                    Array2::from_shape_fn((n, len), |(i, j)| bits >> ((i * len + j) % 8) & 1 == 1);
                SetBatch::from_padded(padded.view(), mask.view())
            }
            4 => {
                let (rows, dim) = (small(r.size()), small(r.size()));
                let n = small(r.size());
                let offsets = (0..n).map(|_| r.size()).collect();
                let indices: Vec<usize> = (0..small(r.size())).map(|_| r.size()).collect();
                SetBatch::new(Array2::<f32>::from_elem((rows, dim), 0.5), offsets)
                    .and_then(|b| b.select(&indices))
            }
            5 => {
                let (rows, dim) = (small(r.size()), small(r.size()));
                let n = small(r.size());
                let offsets = (0..n).map(|_| r.size()).collect();
                let (rows2, dim2) = (small(r.size()), small(r.size()));
                SetBatch::new(Array2::<f32>::from_elem((rows, dim), 0.5), offsets)
                    .and_then(|b| b.with_data(Array2::from_elem((rows2, dim2), 1.0)))
            }
            _ => {
                let (rows, dim) = (small(r.size()), small(r.size()));
                let n = small(r.size());
                let offsets: Vec<usize> = (0..n).map(|_| r.size()).collect();
                let a = SetBatch::new(Array2::<f32>::from_elem((rows, dim), 0.5), offsets.clone());
                let b =
                    SetBatch::new(Array2::<f32>::from_elem((rows, small(r.size())), 0.5), offsets);
                a.and_then(|a| b.and_then(|b| SetBatch::concat(&[&a, &b])))
            }
        };
        let batch = match batch {
            Ok(b) => b,
            Err(e) => return rejected(e),
        };
        if batch.offsets().windows(2).any(|w| w[0] > w[1])
            || batch.offsets().last() != Some(&batch.n_rows())
        {
            return Verdict::Wrong(format!("inconsistent offsets accepted: {:?}", batch.offsets()));
        }
        let beta = Array1::from_elem(batch.dim(), 1.0f32);
        match dme::pool::forward(&poolings, &batch, Some(beta.view())) {
            Ok(y)
                if y.dim() == (batch.n_sets(), poolings.len() * batch.dim())
                    && y.iter().all(|v| v.is_finite()) =>
            {
                Verdict::Accepted
            }
            Ok(y) => Verdict::Wrong(format!("pooled output of shape {:?} or non-finite", y.dim())),
            Err(e) => rejected(e),
        }
    }
}

/// `NetworkInput::new` with a flat part of any (small) shape beside a set input, then `concat`
/// and `select` of the result: a sample count the parts agree on, or an error.
fn network_inputs(r: &mut Reader) -> Verdict {
    let small = |n: usize| n.min(64);
    let (n, cols, rows) = (small(r.size()), small(r.size()), small(r.size()));
    let set = match SetBatch::new(Array2::<f32>::from_elem((n, 1), 0.5), (0..=n).collect()) {
        Ok(b) => b,
        Err(e) => return rejected(e),
    };
    let with_set = r.u8().is_multiple_of(2);
    let sets = if with_set { vec![("a", set)] } else { vec![] };
    let input = match NetworkInput::new(sets, Some(Array2::from_elem((rows, cols), 1.0))) {
        Ok(i) => i,
        Err(e) => return rejected(e),
    };
    let both = match NetworkInput::concat(&[&input, &input]) {
        Ok(b) => b,
        Err(e) => return rejected(e),
    };
    let picks: Vec<usize> = (0..small(r.size())).map(|_| r.size()).collect();
    match both.select(&picks) {
        Ok(s)
            if s.batch_size() != picks.len()
                || s.flat().is_some_and(|f| f.nrows() != picks.len()) =>
        {
            Verdict::Wrong(format!(
                "a selection of {} samples has {} (flat rows {:?})",
                picks.len(),
                s.batch_size(),
                s.flat().map(|f| f.nrows())
            ))
        }
        Ok(_) => Verdict::Accepted,
        Err(e) => rejected(e),
    }
}

/// Pooling values: inputs, temperatures, cotangents and tangents of any bit pattern.
pub struct Pool;

impl Target for Pool {
    fn name(&self) -> &'static str {
        "pooling"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let plain = |w: Writer| (0..40).fold(w, |w, i| w.f32(0.1 * i as f32 - 2.0));
        let big = |w: Writer| (0..40).fold(w, |w, i| w.f32(if i % 2 == 0 { 1e10 } else { -1e10 }));
        vec![
            plain(Writer::default().u8(4).u8(2).u8(3).u8(2).u8(0)).0,
            // repro: f32 softmax with beta 1e30 and |phi| 1e10
            big(Writer::default().u8(2).u8(2).u8(2).u8(2).u8(1)).0,
            // repro: a NaN cotangent
            plain(Writer::default().u8(3).u8(1).u8(2).u8(2).u8(2)).f32(f32::NAN).0,
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let mut r = Reader::new(input);
        let poolings = pooling_list(r.u8());
        let (n_sets, len, dim) =
            (1 + r.u8() as usize % 4, r.u8() as usize % 5, 1 + r.u8() as usize % 4);
        let scale = [1.0f32, 1e10, 1e30, 1e-30][r.u8() as usize % 4];
        let rows = n_sets * len;
        let values = |n: usize, r: &mut Reader| -> Vec<f32> {
            (0..n).map(|_| if r.is_empty() { 0.5 } else { r.f32() }).collect()
        };
        let data = values(rows * dim, &mut r);
        let beta: Vec<f32> = values(dim, &mut r).into_iter().map(|b| b * scale).collect();
        let cot = values(n_sets * poolings.len() * dim, &mut r);
        let dx = values(rows * dim, &mut r);
        let dbeta = values(dim, &mut r);
        let offsets = (0..=n_sets).map(|s| s * len).collect();
        let batch =
            match SetBatch::new(Array2::from_shape_vec((rows, dim), data).expect("sized"), offsets)
            {
                Ok(b) => b,
                Err(e) => return rejected(e),
            };
        let beta = Array1::from(beta);
        let finite = |a: &[f32]| a.iter().all(|v| v.is_finite());
        match dme::pool::forward(&poolings, &batch, Some(beta.view())) {
            Ok(y) if !finite(y.as_slice().expect("standard")) => {
                return Verdict::Wrong("forward: non-finite output as Ok".into())
            }
            Ok(_) => {}
            Err(e) => return rejected(e),
        }
        let cot = Array2::from_shape_vec((n_sets, poolings.len() * dim), cot).expect("sized");
        match dme::pool::vjp(&poolings, &batch, Some(beta.view()), cot.view()) {
            Ok((g, gb))
                if !finite(g.as_slice().expect("standard"))
                    || gb.as_ref().is_some_and(|b| !finite(b.as_slice().expect("standard"))) =>
            {
                return Verdict::Wrong("vjp: non-finite gradient as Ok".into())
            }
            Ok(_) => {}
            Err(e) => return rejected(e),
        }
        let dx = Array2::from_shape_vec((rows, dim), dx).expect("sized");
        let dbeta = Array1::from(dbeta);
        match dme::pool::jvp(&poolings, &batch, Some(beta.view()), dx.view(), Some(dbeta.view())) {
            Ok(t) if !finite(t.as_slice().expect("standard")) => {
                Verdict::Wrong("jvp: non-finite tangent as Ok".into())
            }
            Ok(_) => Verdict::Accepted,
            Err(e) => rejected(e),
        }
    }
}

/// Derivatives of a network with parameters, inputs, cotangents and tangents of any bit pattern
/// and scale: `vjp` and `jvp` give finite results or an error, as `forward` does.
pub struct Derivatives;

impl Target for Derivatives {
    fn name(&self) -> &'static str {
        "derivatives"
    }

    fn corpus(&self) -> Vec<Vec<u8>> {
        let some = |w: Writer, x: f32| (0..24).fold(w, |w, i| w.f32(x * (i as f32 * 0.37).sin()));
        vec![
            some(Writer::default().u8(0), 0.5).0,
            // repros: cotangents and tangents of 3e38, temperatures of 3.4e38
            some(Writer::default().u8(2), 0.5).0,
            (0..64).fold(Writer::default().u8(0), |w, _| w.f32(3.4e38)).0,
        ]
    }

    fn run(&self, input: &[u8]) -> Verdict {
        let mut r = Reader::new(input);
        let scale = [1.0f32, 1e10, 3e38, 1e-30][r.u8() as usize % 4];
        let spec: SetNetworkSpec = toml::from_str(SPEC_TOML).expect("valid");
        let mut net =
            SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(3)).expect("valid");
        let mut params = net.params().to_vec();
        for p in params.iter_mut() {
            if r.is_empty() {
                break;
            }
            *p = r.f32();
        }
        if let Err(e) = net.set_params(&params) {
            return rejected(e);
        }
        let input = match probe_input(net.spec()) {
            Ok(i) => i,
            Err(v) => return v,
        };
        match net.forward(&input) {
            Ok(y) if !y.iter().all(|v| v.is_finite()) => {
                return Verdict::Wrong("forward returned non-finite values as Ok".into())
            }
            Ok(_) => {}
            Err(e) => return rejected(e),
        }
        match check_derivatives(&net, &input, scale) {
            Ok(()) => Verdict::Accepted,
            Err(v) => v,
        }
    }
}
