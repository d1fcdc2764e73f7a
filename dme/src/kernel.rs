//! Matrix products over row-major slices, the one place dme calls into `gemm`.
//!
//! `gemm` picks AVX-512 / AVX2 / SSE kernels at run time, so release builds need no
//! `target-cpu` flag. Products inside dme are always single-threaded: dme parallelises over
//! tiles of sets instead, which keeps results independent of the thread count.

use crate::Scalar;

/// Strides of a matrix operand: element `(i, j)` is at `i * row + j * col`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Strides {
    pub row: usize,
    pub col: usize,
}

impl Strides {
    /// A row-major `? x cols` matrix.
    pub fn rows(cols: usize) -> Self {
        Strides { row: cols, col: 1 }
    }
    /// The transpose of a row-major `? x cols` matrix.
    pub fn transposed(cols: usize) -> Self {
        Strides { row: 1, col: cols }
    }
    fn last_index(self, r: usize, c: usize) -> usize {
        (r - 1) * self.row + (c - 1) * self.col
    }
}

/// `c = a · b` (or `c += a · b` when `accumulate`), `a` is `m x k`, `b` is `k x n`, `c` is a
/// row-major `m x n` block with row stride `c_row`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul<F: Scalar>(
    m: usize,
    n: usize,
    k: usize,
    a: &[F],
    sa: Strides,
    b: &[F],
    sb: Strides,
    c: &mut [F],
    c_row: usize,
    accumulate: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(c.len() > (m - 1) * c_row + n - 1, "matmul: output too small");
    if k == 0 {
        if !accumulate {
            for i in 0..m {
                c[i * c_row..i * c_row + n].fill(F::zero());
            }
        }
        return;
    }
    assert!(a.len() > sa.last_index(m, k), "matmul: lhs too small");
    assert!(b.len() > sb.last_index(k, n), "matmul: rhs too small");
    // SAFETY: the asserts above keep every index gemm touches inside the three slices, and `c`
    // is borrowed mutably so it cannot alias `a` or `b`.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            c_row as isize,
            accumulate,
            a.as_ptr(),
            sa.col as isize,
            sa.row as isize,
            b.as_ptr(),
            sb.col as isize,
            sb.row as isize,
            F::one(),
            F::one(),
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matmul_matches_naive_with_strides() {
        let (m, n, k) = (5, 7, 3);
        let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.37).sin()).collect();
        let bt: Vec<f64> = (0..n * k).map(|i| (i as f64 * 0.91).cos()).collect(); // n x k row-major
        let mut c = vec![1.0; m * n];
        matmul(m, n, k, &a, Strides::rows(k), &bt, Strides::transposed(k), &mut c, n, true);
        for i in 0..m {
            for j in 0..n {
                let s: f64 = (0..k).map(|p| a[i * k + p] * bt[j * k + p]).sum();
                assert!((c[i * n + j] - 1.0 - s).abs() < 1e-14);
            }
        }
    }
}
