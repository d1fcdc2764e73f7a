//! Property-testing helpers (feature `testing`): proptest strategies for ragged batches and the
//! invariance and gradient-check assertions that dme's own test suites use, so that users can
//! run the same checks on their networks.
//!
//! ```
//! use dme::testing::{assert_permutation_invariant, permute_within_sets};
//! use dme::{pool, Pooling, SetBatch};
//! use ndarray::array;
//! let x = SetBatch::new(array![[1.0, 2.0], [3.0, -1.0], [0.5, 0.0]], vec![0, 3])?;
//! let sum = |b: &SetBatch<f64>| pool::forward(&[Pooling::Sum], b, None).unwrap();
//! assert_permutation_invariant(sum, &x, 42, 1e-12).unwrap();
//! assert_eq!(permute_within_sets(&x, 42).n_rows(), 3);
//! # Ok::<(), dme::Error>(())
//! ```
//!
//! Gradient checks compare against central differences and accept a coordinate where the
//! central, forward or backward difference agrees: when a ReLU kink or a change of argmax
//! falls inside `[x - eps, x + eps]` the central difference is meaningless but the one-sided
//! difference on the side without it still agrees with a correct derivative, while a wrong
//! derivative agrees with none of them.

use crate::network::{InputArrays, NetworkInput, SetNetwork};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use crate::spec::Pooling;
use ndarray::Array2;
use proptest::prelude::*;
use rand::seq::SliceRandom;
use rand::SeedableRng;

/// Ragged batches of 1..=`max_sets` sets with 0..=`max_len` elements of width `dim`, values in
/// `[-2, 2]`.
pub fn ragged_batch(
    dim: usize,
    max_sets: usize,
    max_len: usize,
) -> impl Strategy<Value = SetBatch<f64>> {
    ragged_batch_with(dim, 1..=max_sets, 0..=max_len)
}

/// Like [`ragged_batch`] with no empty set.
pub fn nonempty_ragged_batch(
    dim: usize,
    max_sets: usize,
    max_len: usize,
) -> impl Strategy<Value = SetBatch<f64>> {
    ragged_batch_with(dim, 1..=max_sets, 1..=max_len.max(1))
}

/// Ragged batches with the number of sets and the set lengths drawn from the given ranges.
pub fn ragged_batch_with(
    dim: usize,
    sets: std::ops::RangeInclusive<usize>,
    len: std::ops::RangeInclusive<usize>,
) -> impl Strategy<Value = SetBatch<f64>> {
    prop::collection::vec(len, sets).prop_flat_map(move |lens| {
        let rows: usize = lens.iter().sum();
        prop::collection::vec(-2.0f64..2.0, rows * dim).prop_map(move |vals| {
            let data = Array2::from_shape_vec((rows, dim), vals).expect("shape");
            SetBatch::from_lengths(data, &lens).expect("valid by construction")
        })
    })
}

/// Shuffles the elements inside every set (not across sets), reproducibly from `seed`.
pub fn permute_within_sets<F: Scalar>(x: &SetBatch<F>, seed: u64) -> SetBatch<F> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut order: Vec<usize> = Vec::with_capacity(x.n_rows());
    for s in 0..x.n_sets() {
        let mut idx: Vec<usize> = (x.offsets()[s]..x.offsets()[s + 1]).collect();
        idx.shuffle(&mut rng);
        order.extend(idx);
    }
    let data = x.data().select(ndarray::Axis(0), &order);
    SetBatch::new(data, x.offsets().to_vec()).expect("a permutation of a valid batch")
}

/// Repeats every element of every set `k` times (the multiplicity test: mean, max, min and
/// softmax are unchanged, sum is multiplied by `k`).
pub fn repeat_elements<F: Scalar>(x: &SetBatch<F>, k: usize) -> SetBatch<F> {
    let order: Vec<usize> = (0..x.n_rows()).flat_map(|r| std::iter::repeat_n(r, k)).collect();
    let data = x.data().select(ndarray::Axis(0), &order);
    let offsets = x.offsets().iter().map(|o| o * k).collect();
    SetBatch::new(data, offsets).expect("valid")
}

/// The largest `|a - b| / max(1, |a|, |b|)` over two equally shaped arrays.
pub fn max_rel_diff<F: Scalar>(a: &Array2<F>, b: &Array2<F>) -> f64 {
    assert_eq!(a.dim(), b.dim(), "shapes differ");
    a.iter()
        .zip(b.iter())
        .map(|(&x, &y)| {
            let (x, y) = (x.as_f64(), y.as_f64());
            (x - y).abs() / 1f64.max(x.abs()).max(y.abs())
        })
        .fold(0.0, f64::max)
}

/// Checks `f(x) == f(permute_within_sets(x, seed))` to relative tolerance `tol`.
pub fn assert_permutation_invariant<F: Scalar>(
    f: impl Fn(&SetBatch<F>) -> Array2<F>,
    x: &SetBatch<F>,
    seed: u64,
    tol: f64,
) -> Result<(), String> {
    let d = max_rel_diff(&f(x), &f(&permute_within_sets(x, seed)));
    if d <= tol {
        Ok(())
    } else {
        Err(format!(
            "output changed by {d:e} (tolerance {tol:e}) when elements were shuffled \
            within their sets"
        ))
    }
}

/// Checks that a network's output is unchanged when the elements of every set input are
/// shuffled within their sets.
pub fn assert_network_permutation_invariant<F: Scalar>(
    net: &SetNetwork<F>,
    input: &NetworkInput<F>,
    seed: u64,
    tol: f64,
) -> Result<(), String> {
    let a = net.forward(input).map_err(|e| e.to_string())?;
    let sets = input
        .sets()
        .iter()
        .enumerate()
        .map(|(i, s)| permute_within_sets(s, seed.wrapping_add(i as u64)))
        .collect();
    let shuffled =
        input.with_data(sets, input.flat().map(|f| f.to_owned())).map_err(|e| e.to_string())?;
    let b = net.forward(&shuffled).map_err(|e| e.to_string())?;
    let d = max_rel_diff(&a, &b);
    if d <= tol {
        Ok(())
    } else {
        Err(format!(
            "network output changed by {d:e} (tolerance {tol:e}) under within-set shuffles"
        ))
    }
}

/// Tolerances of the finite-difference checks.
#[derive(Clone, Copy, Debug)]
pub struct FdConfig {
    /// The step.
    pub eps: f64,
    /// Allowed `|analytic - numeric| / max(1, |analytic|, |numeric|)` for central differences.
    pub tol: f64,
    /// The same for the second-order one-sided differences used where the central one fails.
    pub one_sided_tol: f64,
}

impl Default for FdConfig {
    fn default() -> Self {
        FdConfig { eps: 1e-6, tol: 1e-6, one_sided_tol: 1e-6 }
    }
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / 1f64.max(a.abs()).max(b.abs())
}

/// Checks one coordinate: `g` against differences of `h(t)` around t = 0. The one-sided
/// differences are second order, `(-3h(0) + 4h(e/2) - h(e)) / e`, and stay on one side.
fn check_coord(
    what: &str,
    g: f64,
    h: &mut dyn FnMut(f64) -> f64,
    c: FdConfig,
) -> Result<(), String> {
    let e = c.eps;
    let (fp, fm) = (h(e), h(-e));
    let central = (fp - fm) / (2.0 * e);
    if rel(g, central) <= c.tol {
        return Ok(());
    }
    let f0 = h(0.0);
    let fwd = (-3.0 * f0 + 4.0 * h(e / 2.0) - fp) / e;
    let bwd = (3.0 * f0 - 4.0 * h(-e / 2.0) + fm) / e;
    if rel(g, fwd) <= c.one_sided_tol || rel(g, bwd) <= c.one_sided_tol {
        return Ok(());
    }
    Err(format!(
        "{what}: analytic {g:e}, central difference {central:e} (one-sided {fwd:e}, {bwd:e})"
    ))
}

fn dot(a: &Array2<f64>, b: &Array2<f64>) -> f64 {
    a.iter().zip(b.iter()).map(|(x, y)| x * y).sum()
}

fn perturbed_input(
    input: &NetworkInput<f64>,
    which: Option<usize>,
    idx: usize,
    t: f64,
) -> NetworkInput<f64> {
    let mut sets: Vec<SetBatch<f64>> = input.sets().to_vec();
    let mut flat = input.flat().map(|f| f.to_owned());
    match which {
        Some(s) => {
            let mut d = sets[s].data().to_owned();
            d.as_slice_mut().expect("standard")[idx] += t;
            sets[s] = sets[s].with_data(d).expect("same shape");
        }
        None => {
            let f = flat.as_mut().expect("flat input");
            f.as_slice_mut().expect("standard")[idx] += t;
        }
    }
    input.with_data(sets, flat).expect("same shapes")
}

/// Checks [`SetNetwork::vjp`] — parameter and input gradients of `<u, f(θ, x)>` — against
/// finite differences.
pub fn check_vjp(
    net: &SetNetwork<f64>,
    input: &NetworkInput<f64>,
    u: &Array2<f64>,
    c: FdConfig,
) -> Result<(), String> {
    let tape = net.forward_tape(input).map_err(|e| e.to_string())?;
    let g = net.vjp(&tape, u.view(), true).map_err(|e| e.to_string())?;
    let mut probe = net.clone();
    for k in 0..net.num_params() {
        let name =
            &net.layout().entries().iter().find(|e| e.range().contains(&k)).expect("covered").name;
        let mut h = |t: f64| {
            let mut p = net.params().to_vec();
            p[k] += t;
            probe.set_params(&p).expect("finite");
            dot(u, &probe.forward(input).expect("valid"))
        };
        check_coord(&format!("d/d{name}[{k}]"), g.params[k], &mut h, c)?;
    }
    let gi = g.inputs.expect("asked for");
    for (s, arr) in gi.sets.iter().enumerate() {
        for (idx, &gv) in arr.iter().enumerate() {
            let mut h = |t: f64| {
                dot(u, &net.forward(&perturbed_input(input, Some(s), idx, t)).expect("valid"))
            };
            check_coord(&format!("d/d(set {s} value {idx})"), gv, &mut h, c)?;
        }
    }
    if let Some(f) = &gi.flat {
        for (idx, &gv) in f.iter().enumerate() {
            let mut h = |t: f64| {
                dot(u, &net.forward(&perturbed_input(input, None, idx, t)).expect("valid"))
            };
            check_coord(&format!("d/d(flat value {idx})"), gv, &mut h, c)?;
        }
    }
    Ok(())
}

fn along(
    net: &SetNetwork<f64>,
    input: &NetworkInput<f64>,
    v: &[f64],
    dx: Option<&InputArrays<f64>>,
    t: f64,
) -> Array2<f64> {
    let mut probe = net.clone();
    let p: Vec<f64> = net.params().iter().zip(v).map(|(a, b)| a + t * b).collect();
    probe.set_params(&p).expect("finite");
    let moved = match dx {
        None => input.clone(),
        Some(d) => {
            let sets = input
                .sets()
                .iter()
                .zip(&d.sets)
                .map(|(s, ds)| s.with_data(&s.data() + &(ds * t)).expect("same shape"))
                .collect();
            let flat = input.flat().map(|f| &f + &(d.flat.as_ref().expect("flat tangent") * t));
            input.with_data(sets, flat).expect("same shapes")
        }
    };
    probe.forward(&moved).expect("valid")
}

/// Checks [`SetNetwork::jvp`] against finite differences along `(v, dx)`, output by output.
pub fn check_jvp(
    net: &SetNetwork<f64>,
    input: &NetworkInput<f64>,
    v: &[f64],
    dx: Option<&InputArrays<f64>>,
    c: FdConfig,
) -> Result<(), String> {
    let tape = net.forward_tape(input).map_err(|e| e.to_string())?;
    let j = net.jvp(&tape, v, dx).map_err(|e| e.to_string())?;
    let steps = [c.eps, -c.eps, c.eps / 2.0, -c.eps / 2.0, 0.0];
    let outs: Vec<Array2<f64>> = steps.iter().map(|&t| along(net, input, v, dx, t)).collect();
    for (i, &jv) in j.iter().enumerate() {
        let mut h = |t: f64| {
            let k = steps.iter().position(|&s| s == t).expect("one of the steps");
            outs[k].as_slice().expect("standard")[i]
        };
        check_coord(&format!("output value {i}"), jv, &mut h, c)?;
    }
    Ok(())
}

/// Checks `u · (J v) == (Jᵀ u) · v` (parameters and inputs together) to relative `tol`.
pub fn check_vjp_jvp_consistent(
    net: &SetNetwork<f64>,
    input: &NetworkInput<f64>,
    u: &Array2<f64>,
    v: &[f64],
    dx: &InputArrays<f64>,
    tol: f64,
) -> Result<(), String> {
    let tape = net.forward_tape(input).map_err(|e| e.to_string())?;
    let jv = net.jvp(&tape, v, Some(dx)).map_err(|e| e.to_string())?;
    let g = net.vjp(&tape, u.view(), true).map_err(|e| e.to_string())?;
    let lhs = dot(u, &jv);
    let gi = g.inputs.expect("asked for");
    let mut rhs: f64 = g.params.iter().zip(v).map(|(a, b)| a * b).sum();
    rhs += gi.sets.iter().zip(&dx.sets).map(|(a, b)| dot(a, b)).sum::<f64>();
    if let (Some(a), Some(b)) = (&gi.flat, &dx.flat) {
        rhs += dot(a, b);
    }
    let scale = 1f64.max(lhs.abs()).max(rhs.abs());
    if (lhs - rhs).abs() <= tol * scale {
        Ok(())
    } else {
        Err(format!("u·(Jv) = {lhs:e} but (Jᵀu)·v = {rhs:e}"))
    }
}

/// Arrays shaped like `input` with values from `rng` in `[-1, 1]` (tangents and cotangents).
pub fn random_input_arrays<R: rand::Rng>(
    input: &NetworkInput<f64>,
    rng: &mut R,
) -> InputArrays<f64> {
    let mut fill =
        |r: usize, c: usize| Array2::from_shape_fn((r, c), |_| rng.random_range(-1.0..1.0));
    InputArrays {
        sets: input.sets().iter().map(|s| fill(s.n_rows(), s.dim())).collect(),
        flat: input.flat().map(|f| fill(f.nrows(), f.ncols())),
    }
}

/// A random batch of `batch` samples for `net`'s inputs: every set of 0..=`max_rows` rows and
/// every value uniform in `[-scale, scale)`, drawn from `seed` (what the quantisation tests
/// calibrate and check on).
///
/// ```
/// use dme::{testing::random_input, SetNetwork, SetNetworkSpec};
/// use rand::SeedableRng;
/// let spec: SetNetworkSpec =
///     toml::from_str("[[sets]]\nname = \"a\"\ninput_dim = 2\nphi = [4]\npooling = \"max\"\n")
///         .unwrap();
/// let net = SetNetwork::<f32>::new(spec, &mut rand::rngs::StdRng::seed_from_u64(0))?;
/// let x = random_input(&net, 10, 5, 1.0, 7);
/// assert_eq!(x.batch_size(), 10);
/// # Ok::<(), dme::Error>(())
/// ```
pub fn random_input(
    net: &SetNetwork<f32>,
    batch: usize,
    max_rows: usize,
    scale: f32,
    seed: u64,
) -> NetworkInput<f32> {
    use rand::Rng;
    let mut r = rand::rngs::StdRng::seed_from_u64(seed);
    let s = net.spec();
    let sets: Vec<(&str, SetBatch<f32>)> = s
        .sets
        .iter()
        .map(|e| {
            let lengths: Vec<usize> = (0..batch).map(|_| r.random_range(0..=max_rows)).collect();
            let x = Array2::from_shape_fn((lengths.iter().sum(), e.input_dim), |_| {
                r.random_range(-scale..scale)
            });
            (e.name.as_str(), SetBatch::from_lengths(x, &lengths).expect("whole rows"))
        })
        .collect();
    let flat = s
        .flat
        .as_ref()
        .map(|f| Array2::from_shape_fn((batch, f.input_dim), |_| r.random_range(-scale..scale)));
    NetworkInput::new(sets, flat).expect("the network's own inputs")
}

/// The pooling shares of one set's elements ([`crate::shares`]) the long way, feature by
/// feature: the arg-max or arg-min counted by brute force (ties split evenly), the softmax
/// weights `exp(beta_j h_ij) / sum_k exp(beta_j h_kj)` recomputed from phi's outputs `h`
/// (`[elements, features]`) and `beta`, uniform shares for mean and sum. A reference for tests.
///
/// ```
/// use dme::{testing::reference_shares, Pooling};
/// let h = ndarray::array![[0.0, 1.0], [2.0, 1.0]];
/// assert_eq!(reference_shares(Pooling::Max, h.view(), &[]), vec![0.25, 0.75]);
/// ```
pub fn reference_shares(p: Pooling, h: ndarray::ArrayView2<f64>, beta: &[f64]) -> Vec<f64> {
    let (n, d) = h.dim();
    let mut share = vec![0.0; n];
    for (j, col) in h.columns().into_iter().enumerate() {
        let weights: Vec<f64> = match p {
            Pooling::Mean | Pooling::Sum => vec![1.0 / n as f64; n],
            Pooling::Max | Pooling::Min => {
                let best = match p {
                    Pooling::Max => col.iter().cloned().fold(f64::MIN, f64::max),
                    _ => col.iter().cloned().fold(f64::MAX, f64::min),
                };
                let ties = col.iter().filter(|&&v| v == best).count() as f64;
                col.iter().map(|&v| if v == best { 1.0 / ties } else { 0.0 }).collect()
            }
            Pooling::Softmax => {
                let e: Vec<f64> = col.iter().map(|v| (beta[j] * v).exp()).collect();
                let z: f64 = e.iter().sum();
                e.iter().map(|v| v / z).collect()
            }
        };
        share.iter_mut().zip(&weights).for_each(|(s, w)| *s += w / d as f64);
    }
    share
}
