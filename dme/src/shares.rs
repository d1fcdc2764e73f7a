//! Which elements of a set decide its pooled features: for each element and pooling, the share
//! of the `d` features the element accounts for. The shares of one set's elements sum to 1 for
//! every pooling (an empty set has no elements and no shares).
//!
//! - Max (eq. 8) and min: feature `j` is decided by the element(s) holding its maximum
//!   (minimum); `share_i = (1/d) Σ_j [h_ij = max_k h_kj] / #ties_j`, ties split evenly as the
//!   gradient is ([`crate::pool`]).
//! - Softmax (eq. 9): the mean weight, `share_i = (1/d) Σ_j w_ij` with
//!   `w_ij = exp(beta_j h_ij) / Σ_k exp(beta_j h_kj)`.
//! - Mean (eq. 7) and sum: uniform, `share_i = 1/n`.
//!
//! ```
//! use dme::{shares, Pooling, SetBatch};
//! use ndarray::array;
//! // one set of three elements with two features: element 2 holds both maxima,
//! // elements 0 and 1 one minimum each
//! let h = SetBatch::new(array![[0.0f64, 1.0], [1.0, 0.0], [2.0, 3.0]], vec![0, 3])?;
//! let s = shares::shares(&[Pooling::Max, Pooling::Min, Pooling::Mean], &h, None)?;
//! assert_eq!(s.column(0).to_vec(), vec![0.0, 0.0, 1.0]);
//! assert_eq!(s.column(1).to_vec(), vec![0.5, 0.5, 0.0]);
//! assert!((s[[0, 2]] - 1.0 / 3.0).abs() < 1e-12);
//! # Ok::<(), dme::Error>(())
//! ```
//!
//! [`SetNetwork::pooling_shares`](crate::SetNetwork::pooling_shares) gives them for the features
//! phi computes inside a network.

use crate::error::{check_finite, Error, Result};
use crate::scalar::Scalar;
use crate::set::SetBatch;
use crate::spec::Pooling;
use ndarray::{Array2, ArrayView1};

/// The shares `[n_rows, poolings.len()]` of every element (row of `h`) in each pooling of its
/// set (see the module docs). `beta` (length `h.dim()`) is needed when the list holds softmax.
/// Errors: softmax without beta or with a beta of the wrong length, or a non-finite beta.
pub fn shares<F: Scalar>(
    poolings: &[Pooling],
    h: &SetBatch<F>,
    beta: Option<ArrayView1<F>>,
) -> Result<Array2<F>> {
    let d = h.dim();
    let beta: Vec<f64> = match (poolings.contains(&Pooling::Softmax), beta) {
        (false, _) => Vec::new(),
        (true, None) => return Err(Error::Input("softmax shares need beta".into())),
        (true, Some(b)) if b.len() != d => {
            return Err(Error::Shape {
                what: "beta".into(),
                expected: vec![d],
                found: vec![b.len()],
            })
        }
        (true, Some(b)) => {
            let b: Vec<F> = b.iter().copied().collect();
            check_finite("beta", &b)?;
            b.iter().map(|v| v.as_f64()).collect()
        }
    };
    let mut out = Array2::<F>::zeros((h.n_rows(), poolings.len()));
    let mut share = Vec::new();
    for s in 0..h.n_sets() {
        let x = h.set(s);
        let (n, r0) = (x.nrows(), h.offsets()[s] - h.offsets()[0]);
        if n == 0 {
            continue;
        }
        for (k, &p) in poolings.iter().enumerate() {
            share.clear();
            share.resize(n, 0.0f64);
            match p {
                Pooling::Mean | Pooling::Sum => share.fill(1.0 / n as f64),
                Pooling::Max | Pooling::Min => {
                    for j in 0..d {
                        let col = x.column(j);
                        let pick = |a: F, b: F| if p == Pooling::Max { a.max(b) } else { a.min(b) };
                        let best = col.iter().copied().reduce(pick).expect("n > 0");
                        let ties = col.iter().filter(|&&v| v == best).count() as f64;
                        for (i, &v) in col.iter().enumerate() {
                            if v == best {
                                share[i] += 1.0 / (ties * d as f64);
                            }
                        }
                    }
                }
                Pooling::Softmax => {
                    for (j, &b) in beta.iter().enumerate() {
                        let z: Vec<f64> = x.column(j).iter().map(|v| b * v.as_f64()).collect();
                        let top = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                        let e: Vec<f64> = z.iter().map(|v| (v - top).exp()).collect();
                        let total: f64 = e.iter().sum();
                        for (i, w) in e.iter().enumerate() {
                            share[i] += w / (total * d as f64);
                        }
                    }
                }
            }
            for (i, &v) in share.iter().enumerate() {
                out[[r0 + i, k]] = F::cast_from(v);
            }
        }
    }
    Ok(out)
}
