//! The sums over a set's rows in f32 networks (pooled sums, bias and temperature gradients,
//! pooled tangents) stay within 1e-6 of the sum of their terms' magnitudes at 65,536 rows
//! (a feature's magnitude being that of the products it is made of, as its own f32 rounding
//! is relative to those), against an f64 reference computed here from the same f32 values: once in
//! one set of 65,536 rows (sums inside a tile) and once over 65,536 sets of one row (sums across
//! 1,024 tiles and their groups). A running f32 sum is off by about 6e-4 there.

use dme::Activation;
use dme::{
    BetaInit, EmbeddingSpec, Init, NetworkInput, Pooling, SetBatch, SetNetwork, SetNetworkSpec,
};
use ndarray::Array2;
use rand::{Rng, SeedableRng};

const D_IN: usize = 3;
const D_PHI: usize = 6;
const ROWS: usize = 65_536;
const TOLERANCE: f64 = 1e-6;

/// phi is one dense layer without activation, so every term is computable here; no head, so
/// the output is `[mean | softmax]` of the features.
fn network() -> SetNetwork<f32> {
    let set = EmbeddingSpec::new("x", D_IN, vec![D_PHI], vec![Pooling::Mean, Pooling::Softmax])
        .with_activation(Activation::Identity)
        .with_init(Init::Xavier)
        .with_beta_init(BetaInit::Uniform(0.5, 2.0));
    let spec = SetNetworkSpec { sets: vec![set], flat: None, head: None };
    let mut net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(5)).unwrap();
    // a bias of the size of the features' spread, so that the mean does not cancel to 0
    let bias = net.layout().entry("x.phi.0.bias").unwrap().range();
    let mut r = rand::rngs::StdRng::seed_from_u64(6);
    for b in &mut net.params_mut()[bias] {
        *b = r.random_range(-1.0..1.0);
    }
    net
}

fn param(net: &SetNetwork<f32>, name: &str) -> Vec<f64> {
    net.param(name).unwrap().iter().map(|&v| v as f64).collect()
}

/// `|found - exact| <= TOLERANCE * magnitude`, for every feature.
fn assert_close(what: &str, found: &[f32], exact: &[f64], magnitude: &[f64]) {
    for j in 0..exact.len() {
        let err = (found[j] as f64 - exact[j]).abs();
        assert!(
            err <= TOLERANCE * magnitude[j],
            "{what}[{j}]: {} against {} (error {:.2e} of the terms' magnitude)",
            found[j],
            exact[j],
            err / magnitude[j]
        );
    }
}

/// Checks the forward pass, the VJP (phi's bias, beta) and the JVP in beta of `net` on
/// `rows` split into sets by `lengths`.
fn check(net: &SetNetwork<f32>, lengths: &[usize]) {
    let mut r = rand::rngs::StdRng::seed_from_u64(7);
    let x = Array2::<f32>::from_shape_fn((ROWS, D_IN), |_| r.random_range(-1.0..1.0));
    let batch = SetBatch::from_lengths(x.clone(), lengths).unwrap();
    let offsets = batch.offsets().to_vec();
    let input = NetworkInput::new(vec![("x", batch)], None).unwrap();
    let (w, b, beta) =
        (param(net, "x.phi.0.weight"), param(net, "x.phi.0.bias"), param(net, "x.beta"));
    let sets = lengths.len();
    let g: Vec<f64> =
        (0..2 * D_PHI).map(|k| if k % 3 == 0 { -1.0 } else { 0.5 + k as f64 / 7.0 }).collect();
    let cot = Array2::<f32>::from_shape_fn((sets, 2 * D_PHI), |(_, k)| g[k] as f32);
    let t_beta: Vec<f64> = (0..D_PHI).map(|j| if j % 2 == 0 { 0.3 } else { -0.8 }).collect();

    let tape = net.forward_tape(&input).unwrap();
    let out = tape.output().to_owned();
    let grads = net.vjp(&tape, cot.view(), false).unwrap().params;
    let mut tangent = vec![0.0f32; net.num_params()];
    let beta_range = net.layout().entry("x.beta").unwrap().range();
    for (t, &v) in tangent[beta_range.clone()].iter_mut().zip(&t_beta) {
        *t = v as f32;
    }
    let jvp = net.jvp(&tape, &tangent, None).unwrap();

    // the f64 reference and the magnitudes of its terms, summed over every set
    let mut exact = [vec![0.0; D_PHI], vec![0.0; D_PHI], vec![0.0; D_PHI], vec![0.0; D_PHI]];
    let mut size = exact.clone();
    let mut checked_forward = 0;
    for s in 0..sets {
        let (r0, r1) = (offsets[s], offsets[s + 1]);
        let n = (r1 - r0) as f64;
        let h: Vec<Vec<f64>> = (r0..r1)
            .map(|i| {
                (0..D_PHI)
                    .map(|j| {
                        b[j] + (0..D_IN).map(|k| w[j * D_IN + k] * x[[i, k]] as f64).sum::<f64>()
                    })
                    .collect()
            })
            .collect();
        // the magnitude of the terms of each feature: its rounding in f32 is relative to it
        let hmag: Vec<Vec<f64>> = (r0..r1)
            .map(|i| {
                (0..D_PHI)
                    .map(|j| {
                        b[j].abs()
                            + (0..D_IN)
                                .map(|k| (w[j * D_IN + k] * x[[i, k]] as f64).abs())
                                .sum::<f64>()
                    })
                    .collect()
            })
            .collect();
        let mut mean = vec![0.0; D_PHI];
        let mut mean_size = vec![0.0; D_PHI];
        let mut soft = vec![0.0; D_PHI];
        let mut soft_size = vec![0.0; D_PHI];
        let mut soft_tangent = vec![0.0; D_PHI];
        let mut soft_tangent_size = vec![0.0; D_PHI];
        for j in 0..D_PHI {
            let z = h.iter().map(|hi| beta[j] * hi[j]).fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = h.iter().map(|hi| (beta[j] * hi[j] - z).exp()).collect();
            let total: f64 = e.iter().sum();
            let m: f64 = h.iter().zip(&e).map(|(hi, ei)| ei * hi[j]).sum::<f64>() / total;
            mean[j] = h.iter().map(|hi| hi[j]).sum::<f64>() / n;
            mean_size[j] = hmag.iter().map(|hi| hi[j]).sum::<f64>() / n;
            soft[j] = m;
            soft_size[j] = hmag.iter().zip(&e).map(|(hi, ei)| ei * hi[j]).sum::<f64>() / total;
            for ((hi, ei), hm) in h.iter().zip(&e).zip(&hmag) {
                let (wi, c, cmag) = (ei / total, hi[j] - m, hm[j] + m.abs());
                // dL/dh_ij: its sum over every row is phi's bias gradient (eq. 7, 9)
                let dh = g[j] / n + g[D_PHI + j] * wi * (1.0 + beta[j] * c);
                exact[0][j] += dh;
                size[0][j] +=
                    (g[j] / n).abs() + (g[D_PHI + j] * wi).abs() * (1.0 + (beta[j] * cmag).abs());
                let db = g[D_PHI + j] * wi * c * c;
                exact[1][j] += db;
                size[1][j] += (g[D_PHI + j] * wi).abs() * cmag * cmag;
                soft_tangent[j] += wi * t_beta[j] * c * c;
                soft_tangent_size[j] += (wi * t_beta[j]).abs() * cmag * cmag;
            }
        }
        if s < 64 || s % 997 == 0 {
            let o: Vec<f32> = out.row(s).to_vec();
            let jv: Vec<f32> = jvp.row(s).to_vec();
            assert_close("mean pooling", &o[..D_PHI], &mean, &mean_size);
            assert_close("softmax pooling", &o[D_PHI..], &soft, &soft_size);
            assert_close("softmax tangent", &jv[D_PHI..], &soft_tangent, &soft_tangent_size);
            checked_forward += 1;
        }
    }
    assert!(checked_forward > 0);
    let bias_grad: Vec<f32> = grads[net.layout().entry("x.phi.0.bias").unwrap().range()].to_vec();
    let beta_grad: Vec<f32> = grads[beta_range].to_vec();
    assert_close("phi's bias gradient", &bias_grad, &exact[0], &size[0]);
    assert_close("beta's gradient", &beta_grad, &exact[1], &size[1]);
}

#[test]
fn sums_over_one_set_of_65536_rows_are_accurate() {
    check(&network(), &[ROWS]);
}

#[test]
fn sums_over_65536_sets_across_tiles_are_accurate() {
    check(&network(), &vec![1; ROWS]);
}

#[test]
fn sums_over_sets_of_1024_rows_are_accurate() {
    check(&network(), &vec![1024; ROWS / 1024]);
}
