//! The element types dme computes in: `f32` for speed, `f64` for gradient checks.
//!
//! ```
//! use dme::Scalar;
//! let mut xs = [0.0f64, -1.0, 2.5];
//! f64::exp_in_place(&mut xs);
//! assert!((xs[1] - (-1.0f64).exp()).abs() < 1e-15);
//! ```

use ndarray::NdFloat;
use rand_distr::uniform::SampleUniform;
use std::fmt::Debug;

/// A floating-point element type of dme networks (`f32` or `f64`).
///
/// Everything dme needs beyond ndarray's [`NdFloat`]: conversion to and from `f64`, the
/// safetensors dtype, and an exponential over slices written so that the compiler vectorises it
/// (softmax pooling spends most of its time there; `f32::exp` is a scalar libm call).
pub trait Scalar:
    NdFloat + SampleUniform + Default + Debug + Send + Sync + bytemuck_like::Pod + 'static
{
    /// The safetensors dtype of this type.
    const DTYPE: safetensors::Dtype;
    /// The type's name as users write it (`"f32"` or `"f64"`).
    const NAME: &'static str;
    /// Converts from `f64` (rounding for `f32`).
    fn cast_from(x: f64) -> Self;
    /// Converts to `f64` exactly.
    fn as_f64(self) -> f64;
    /// Replaces every `x` by `exp(x)`; relative error about one ulp; results below the smallest
    /// normal number flush to zero.
    fn exp_in_place(xs: &mut [Self]);
    /// Little-endian bytes of a slice, for safetensors.
    fn write_le_bytes(xs: &[Self], out: &mut Vec<u8>);
    /// Reads little-endian bytes written by [`Scalar::write_le_bytes`].
    fn read_le_bytes(bytes: &[u8]) -> Vec<Self>;
}

/// Plain-old-data marker: the types are `Copy` and have no padding (private supertrait).
mod bytemuck_like {
    pub trait Pod: Copy {}
    impl Pod for f32 {}
    impl Pod for f64 {}
}

impl Scalar for f32 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F32;
    const NAME: &'static str = "f32";
    fn cast_from(x: f64) -> Self {
        x as f32
    }
    fn as_f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn exp_in_place(xs: &mut [Self]) {
        for x in xs.iter_mut() {
            *x = exp_f32(*x);
        }
    }
    fn write_le_bytes(xs: &[Self], out: &mut Vec<u8>) {
        out.reserve(xs.len() * 4);
        for x in xs {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn read_le_bytes(bytes: &[u8]) -> Vec<Self> {
        bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
    }
}

impl Scalar for f64 {
    const DTYPE: safetensors::Dtype = safetensors::Dtype::F64;
    const NAME: &'static str = "f64";
    fn cast_from(x: f64) -> Self {
        x
    }
    fn as_f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn exp_in_place(xs: &mut [Self]) {
        for x in xs.iter_mut() {
            *x = exp_f64(*x);
        }
    }
    fn write_le_bytes(xs: &[Self], out: &mut Vec<u8>) {
        out.reserve(xs.len() * 8);
        for x in xs {
            out.extend_from_slice(&x.to_le_bytes());
        }
    }
    fn read_le_bytes(bytes: &[u8]) -> Vec<Self> {
        bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
            .collect()
    }
}

// exp(x) = 2^n * exp(r), n = round(x / ln 2), |r| <= ln2 / 2. The rounding uses the
// "add 1.5 * 2^mantissa_bits" trick and reads n back from the bits, so the loop is branch-free
// integer and float arithmetic that SSE2 vectorises (floor() and `as i32` would not be).
#[inline(always)]
fn exp_f32(x: f32) -> f32 {
    const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let xc = x.clamp(-87.0, 88.5);
    let t = xc * LOG2E + MAGIC;
    let n = t - MAGIC;
    let r = xc - n * LN2_HI - n * LN2_LO;
    // Cephes expf minimax polynomial for exp(r) - 1 - r.
    let mut p = 1.987_569_1e-4f32;
    p = p * r + 1.398_199_9e-3;
    p = p * r + 8.333_452e-3;
    p = p * r + 4.166_579_6e-2;
    p = p * r + 1.666_666_5e-1;
    p = p * r + 5e-1;
    let e = p * r * r + r + 1.0;
    let ni = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let scale = f32::from_bits(((ni + 127) as u32) << 23);
    if x < -87.0 {
        0.0
    } else if x > 88.5 {
        f32::INFINITY
    } else {
        e * scale
    }
}

#[inline(always)]
fn exp_f64(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let xc = x.clamp(-708.0, 709.0);
    let t = xc * LOG2E + MAGIC;
    let n = t - MAGIC;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    // Taylor series to degree 13: |r| <= 0.3466 gives a truncation error below 1e-17.
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    let e = p * r * r + r + 1.0;
    let ni = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i64;
    let scale = f64::from_bits(((ni + 1023) as u64) << 52);
    if x < -708.0 {
        0.0
    } else if x > 709.0 {
        f64::INFINITY
    } else {
        e * scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std_f64() {
        let mut worst = 0.0f64;
        for i in -70_000..=70_000 {
            let x = i as f64 * 0.01;
            let mut v = [x];
            f64::exp_in_place(&mut v);
            let rel = ((v[0] - x.exp()) / x.exp()).abs();
            worst = worst.max(rel);
        }
        assert!(worst < 4e-16, "worst relative error {worst}");
        let mut v = [-1000.0, 0.0, 800.0];
        f64::exp_in_place(&mut v);
        assert_eq!(v, [0.0, 1.0, f64::INFINITY]);
    }

    #[test]
    fn exp_matches_std_f32() {
        let mut worst = 0.0f64;
        for i in -8_700..=8_800 {
            let x = i as f32 * 0.01;
            let mut v = [x];
            f32::exp_in_place(&mut v);
            let exact = (x as f64).exp();
            worst = worst.max(((v[0] as f64 - exact) / exact).abs());
        }
        assert!(worst < 3e-7, "worst relative error {worst}");
        let mut v = [-100.0f32, 0.0];
        f32::exp_in_place(&mut v);
        assert_eq!(v, [0.0, 1.0]);
    }
}
