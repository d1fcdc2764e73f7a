//! Column sums over many rows, accumulated in f64: the pooled sums of mean, sum and softmax
//! pooling (eq. 7, 9), their tangents, the bias gradients and the temperature gradient.
//!
//! A running f32 sum of `n` terms can be off by up to `n · 2⁻²⁴` of the terms' magnitudes: a
//! bias gradient over 65,536 rows by 6e-4, over a million-row point cloud by 1e-2. The same
//! sum kept in f64 is off by at most `n · 2⁻⁵³ ≈ 7e-9` at dme's largest set
//! ([`crate::limits`]: 2²⁶ rows), then rounded once to the network's type, so every sum is
//! within about one rounding (6e-8 for f32) of its exact value at any set size. The terms are
//! added in row order, so the result never depends on the thread count; the gradients of a
//! batch's tiles are combined the same way ([`crate::network`]'s schedule).
//!
//! Converting each term is cheap beside the products around it (`vcvtps2pd` on x86), and,
//! unlike pairwise summation, needs no stack of partial sums per column.

use crate::scalar::Scalar;

/// `acc[j] += row[j]` for every column.
#[inline(always)]
pub(crate) fn add_row<F: Scalar>(acc: &mut [f64], row: &[F]) {
    acc.iter_mut().zip(row).for_each(|(a, &x)| *a += x.as_f64());
}

/// `dst[j] += acc[j]`, rounded once to `F`.
#[inline(always)]
pub(crate) fn add_rounded<F: Scalar>(dst: &mut [F], acc: &[f64]) {
    dst.iter_mut().zip(acc).for_each(|(d, &a)| *d = F::cast_from(d.as_f64() + a));
}

/// `buf` resized to `d` zeros (keeping its allocation).
#[inline(always)]
pub(crate) fn zeros(buf: &mut Vec<f64>, d: usize) -> &mut [f64] {
    buf.clear();
    buf.resize(d, 0.0);
    buf
}
