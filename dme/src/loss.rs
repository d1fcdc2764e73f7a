//! Losses for supervised learning on set networks, each returned as its value and its
//! cotangent: the gradient with respect to the network's output, which
//! [`SetNetwork::vjp`](crate::SetNetwork::vjp) takes. All three average over the batch.
//!
//! - Softmax cross-entropy over logits `z` (`n x k`) and labels `y`:
//!   `L = (1/n) Σ_i [log Σ_c exp(z_ic) − z_{i,y_i}]`, `dL/dz_ic = (softmax(z_i)_c − [c = y_i]) /
//! n`.
//!   The row maximum is subtracted before `exp`, so any finite logits give finite results.
//! - Mean squared error: `L = (1/(n d)) Σ (p − t)²`, `dL/dp = 2 (p − t) / (n d)`.
//! - L1: `L = (1/(n d)) Σ |p − t|`, `dL/dp = sign(p − t) / (n d)` (0 where `p = t`).
//!
//! ```
//! use ndarray::array;
//! let l = dme::loss::softmax_cross_entropy(array![[0.0f32, 0.0], [10.0, -10.0]].view(), &[0, 0])?;
//! assert!((l.value - (2f64.ln() + 0.0) / 2.0).abs() < 1e-6);
//! assert_eq!(l.cotangent.dim(), (2, 2));
//! assert!(dme::loss::softmax_cross_entropy(array![[0.0f32, 0.0]].view(), &[2]).is_err());
//! # Ok::<(), dme::Error>(())
//! ```

use crate::error::{check_finite, Error, Result};
use crate::scalar::Scalar;
use ndarray::{Array2, ArrayView2};

/// A loss value and its cotangent (shaped like the output it was computed from).
#[derive(Clone, Debug, PartialEq)]
pub struct Loss<F> {
    /// The mean loss, in f64.
    pub value: f64,
    /// dL/d(output).
    pub cotangent: Array2<F>,
}

fn finite_rows<F: Scalar>(what: &str, x: ArrayView2<F>) -> Result<()> {
    if x.nrows() == 0 {
        return Err(Error::Input(format!("{what}: an empty batch has no loss")));
    }
    if x.ncols() == 0 {
        return Err(Error::Input(format!("{what}: rows of 0 columns have no loss")));
    }
    let v: Vec<F> = x.iter().copied().collect();
    check_finite(what, &v)
}

/// Softmax cross-entropy of `logits` (`n x classes`) against integer `labels` (one per row).
pub fn softmax_cross_entropy<F: Scalar>(
    logits: ArrayView2<F>,
    labels: &[usize],
) -> Result<Loss<F>> {
    finite_rows("logits", logits)?;
    let (n, k) = logits.dim();
    if labels.len() != n {
        return Err(Error::Shape {
            what: "labels".into(),
            expected: vec![n],
            found: vec![labels.len()],
        });
    }
    if let Some((sample, &label)) = labels.iter().enumerate().find(|&(_, &l)| l >= k) {
        return Err(Error::Label { sample, label, classes: k });
    }
    let mut cot = Array2::<F>::zeros((n, k));
    let mut total = 0.0f64;
    for (i, (z, mut g)) in logits.rows().into_iter().zip(cot.rows_mut()).enumerate() {
        let m = z.iter().fold(f64::NEG_INFINITY, |m, &v| m.max(v.as_f64()));
        let e: Vec<f64> = z.iter().map(|&v| (v.as_f64() - m).exp()).collect();
        let s: f64 = e.iter().sum();
        total += s.ln() + m - z[labels[i]].as_f64();
        for (c, gc) in g.iter_mut().enumerate() {
            let p = e[c] / s - if c == labels[i] { 1.0 } else { 0.0 };
            *gc = F::cast_from(p / n as f64);
        }
    }
    Ok(Loss { value: total / n as f64, cotangent: cot })
}

fn elementwise<F: Scalar>(
    pred: ArrayView2<F>,
    target: ArrayView2<F>,
    f: impl Fn(f64) -> (f64, f64),
) -> Result<Loss<F>> {
    finite_rows("predictions", pred)?;
    if target.dim() != pred.dim() {
        return Err(Error::Shape {
            what: "targets".into(),
            expected: pred.shape().to_vec(),
            found: target.shape().to_vec(),
        });
    }
    finite_rows("targets", target)?;
    let count = pred.len() as f64;
    let mut total = 0.0;
    let mut cot = Array2::<F>::zeros(pred.dim());
    for ((g, &p), &t) in cot.iter_mut().zip(pred.iter()).zip(target.iter()) {
        let (v, d) = f(p.as_f64() - t.as_f64());
        total += v;
        *g = F::cast_from(d / count);
    }
    Ok(Loss { value: total / count, cotangent: cot })
}

/// Mean squared error of `pred` against `target` (the same shape).
pub fn mse<F: Scalar>(pred: ArrayView2<F>, target: ArrayView2<F>) -> Result<Loss<F>> {
    elementwise(pred, target, |r| (r * r, 2.0 * r))
}

/// Mean absolute error of `pred` against `target` (the same shape).
pub fn l1<F: Scalar>(pred: ArrayView2<F>, target: ArrayView2<F>) -> Result<Loss<F>> {
    elementwise(pred, target, |r| {
        (
            r.abs(),
            if r > 0.0 {
                1.0
            } else if r < 0.0 {
                -1.0
            } else {
                0.0
            },
        )
    })
}
