//! Matrix products over row-major slices, the one place dme calls into `gemm`.
//!
//! `gemm` picks AVX-512 / AVX2 / SSE kernels at run time, so release builds need no
//! `target-cpu` flag. Products inside dme are always single-threaded: dme parallelises over
//! tiles of sets instead, which keeps results independent of the thread count.

use crate::scalar::Scalar;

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
#[allow(
    clippy::too_many_arguments,
    reason = "a product's sizes, strides and buffers, as BLAS takes them"
)]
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

/// The instruction-set levels dme's own loops are compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Isa {
    /// x86-64-v4 (AVX-512).
    V4,
    /// x86-64-v3 (AVX2 + FMA).
    V3,
    /// The build's baseline (SSE2 on x86-64).
    Base,
}

/// The best level this CPU supports (detected once).
pub(crate) fn isa() -> Isa {
    static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
    *ISA.get_or_init(|| {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            let v3 = has!("avx2")
                && has!("fma")
                && has!("bmi1")
                && has!("bmi2")
                && has!("lzcnt")
                && has!("popcnt");
            if v3 && has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("avx512bw") {
                return Isa::V4;
            }
            if v3 {
                return Isa::V3;
            }
        }
        Isa::Base
    })
}

/// The instruction set dme's own loops use on this CPU: `"x86-64-v4"` (AVX-512),
/// `"x86-64-v3"` (AVX2 + FMA) or `"baseline"`. Results in f32 can differ in the last bits
/// between levels, so experiments record it.
///
/// ```
/// assert!(["x86-64-v4", "x86-64-v3", "baseline"].contains(&dme::instruction_set()));
/// ```
pub fn instruction_set() -> &'static str {
    match isa() {
        Isa::V4 => "x86-64-v4",
        Isa::V3 => "x86-64-v3",
        Isa::Base => "baseline",
    }
}

/// Products with at most this many rows use [`matmul_rows`] on the inference path; above it
/// `gemm`'s packed kernels are faster (measured: 1.5x at 640 x 64 x 64), at the price of the
/// packing buffers it allocates per product.
pub(crate) const ROWS_KERNEL_MAX_ROWS: usize = 256;

/// `c[m×n] = a[m×k] · b[k×n]`, all row-major and contiguous: a register-blocked product with no
/// packing and no allocation, for the inference path (small batches, where `gemm`'s packing
/// and buffers cost more than the arithmetic). Inlined into the caller's instruction set; the
/// block is 4 x 32 with AVX-512 (eight zmm accumulators of f32) and 4 x 16 with AVX2 (eight
/// ymm: a 4 x 32 block needs sixteen and spills to the stack), multiply-adds fused where the
/// CPU has FMA.
#[inline(always)]
pub(crate) fn matmul_rows<F: Scalar>(m: usize, n: usize, k: usize, a: &[F], b: &[F], c: &mut [F]) {
    match isa() {
        Isa::V4 => rows_kernel::<F, 4, 32, true>(m, n, k, a, b, c),
        Isa::V3 => rows_kernel::<F, 4, 16, true>(m, n, k, a, b, c),
        Isa::Base => rows_kernel::<F, 4, 16, false>(m, n, k, a, b, c),
    }
}

#[inline(always)]
fn madd<F: Scalar, const FMA: bool>(acc: F, x: F, y: F) -> F {
    // mul_add is one instruction with FMA and a slow libm call without
    if FMA {
        x.mul_add(y, acc)
    } else {
        acc + x * y
    }
}

#[inline(always)]
fn rows_kernel<F: Scalar, const MR: usize, const NR: usize, const FMA: bool>(
    m: usize,
    n: usize,
    k: usize,
    a: &[F],
    b: &[F],
    c: &mut [F],
) {
    let (a, b, c) = (&a[..m * k], &b[..k * n], &mut c[..m * n]);
    let full_rows = m - m % MR;
    let full_cols = n - n % NR;
    for j in (0..full_cols).step_by(NR) {
        for i in (0..full_rows).step_by(MR) {
            block::<F, MR, NR, FMA>(i, j, n, k, a, b, c);
        }
        for i in full_rows..m {
            block::<F, 1, NR, FMA>(i, j, n, k, a, b, c);
        }
    }
    if full_cols < n {
        // the narrow right edge (a policy or value head): one dot product per entry, with
        // eight partial sums so that the additions do not wait on each other
        for i in 0..m {
            let ar = &a[i * k..(i + 1) * k];
            for jj in full_cols..n {
                let mut part = [F::zero(); 8];
                let chunks = k / 8;
                for ch in 0..chunks {
                    for (u, s) in part.iter_mut().enumerate() {
                        let p = ch * 8 + u;
                        *s = madd::<F, FMA>(*s, ar[p], b[p * n + jj]);
                    }
                }
                let mut total = part.iter().fold(F::zero(), |x, &y| x + y);
                for p in chunks * 8..k {
                    total = madd::<F, FMA>(total, ar[p], b[p * n + jj]);
                }
                c[i * n + jj] = total;
            }
        }
    }
}

/// One `R x NR` block of `c` at row `i`, column `j`.
#[inline(always)]
fn block<F: Scalar, const R: usize, const NR: usize, const FMA: bool>(
    i: usize,
    j: usize,
    n: usize,
    k: usize,
    a: &[F],
    b: &[F],
    c: &mut [F],
) {
    let mut acc = [[F::zero(); NR]; R];
    for p in 0..k {
        let bv: [F; NR] = b[p * n + j..p * n + j + NR].try_into().expect("NR values");
        for (r, accr) in acc.iter_mut().enumerate() {
            let av = a[(i + r) * k + p];
            for q in 0..NR {
                accr[q] = madd::<F, FMA>(accr[q], av, bv[q]);
            }
        }
    }
    for (r, accr) in acc.iter().enumerate() {
        c[(i + r) * n + j..(i + r) * n + j + NR].copy_from_slice(accr);
    }
}

#[cfg(test)]
mod rows_tests {
    #[test]
    fn matmul_rows_matches_naive_on_ragged_shapes() {
        for (m, n, k) in [(1, 1, 1), (5, 17, 3), (4, 16, 8), (9, 33, 0), (10, 4, 192)] {
            let a: Vec<f64> = (0..m * k).map(|i| (i as f64 * 0.3).sin()).collect();
            let b: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.7).cos()).collect();
            let mut c = vec![f64::NAN; m * n];
            super::matmul_rows(m, n, k, &a, &b, &mut c);
            for i in 0..m {
                for j in 0..n {
                    let s: f64 = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
                    assert!((c[i * n + j] - s).abs() < 1e-12);
                }
            }
        }
    }
}
