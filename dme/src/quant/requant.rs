//! Fixed-point requantisation: an int32 accumulator at scale `s_acc` becomes an int8 value at
//! scale `s_out` by multiplying with the real factor `m = s_acc / s_out`, written as an integer
//! multiplier and a right shift:
//!
//! `y = sat8(floor((acc * M + 2^(k-1)) / 2^k))`, with `M / 2^k ≈ m`, `sat8(v) = clamp(v, -127,
//! 127)`
//!
//! (round half up). `M` and `k` are chosen per output channel so that `acc * M + 2^(k-1)` never
//! leaves int32 for any accumulator the layer can produce: the whole computation runs in 32-bit
//! integers, on a PC and on an 8-bit microcontroller alike, with the same result. `M` has at
//! most 16 bits ([`MAX_MULTIPLIER`]): an 8-bit microcontroller then multiplies a 24-bit
//! accumulator by it in six byte products instead of a 32 x 32-bit multiplication, and 16 bits
//! keep `M / 2^k` within 2^-15 of `m`, far below an int8 step.

/// The largest magnitude of an int8 value: values are symmetric, `-127..=127`.
pub const Q_MAX: i32 = 127;

/// Fewest significant bits a multiplier may have: its relative rounding error stays below
/// 2^-8, under a third of an int8 step.
pub const MIN_MULTIPLIER_BITS: u32 = 9;

/// The largest multiplier: 16 bits, unsigned.
pub const MAX_MULTIPLIER: i32 = u16::MAX as i32;

/// One requantisation: `y = sat8(floor((acc * multiplier + 2^(shift-1)) / 2^shift))`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Requant {
    /// `M`, in `1..=`[`MAX_MULTIPLIER`].
    pub multiplier: i32,
    /// `k`, in `0..=31`.
    pub shift: u8,
}

/// Why a factor has no requantisation that fits int32.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum RequantError {
    /// Even with `k = 0` the product of the largest accumulator and `round(m)` leaves int32,
    /// or `round(m)` is beyond [`MAX_MULTIPLIER`].
    TooLarge,
    /// The multiplier that fits has fewer than [`MIN_MULTIPLIER_BITS`] bits.
    TooFewBits(u32),
}

impl Requant {
    /// The multiplier and shift for the real factor `m > 0` and accumulators of magnitude at
    /// most `max_acc`: the largest shift (the most precise multiplier up to [`MAX_MULTIPLIER`])
    /// whose products fit int32.
    pub(crate) fn choose(m: f64, max_acc: u64) -> Result<Requant, RequantError> {
        let limit = i32::MAX as u128;
        for shift in (0..=31u8).rev() {
            let mult = (m * (1u64 << shift) as f64).round();
            if mult < 1.0 || mult > MAX_MULTIPLIER as f64 {
                continue;
            }
            let half = if shift == 0 { 0 } else { 1u128 << (shift - 1) };
            if (max_acc as u128) * (mult as u128) + half <= limit {
                let bits = 32 - (mult as u32).leading_zeros();
                if bits < MIN_MULTIPLIER_BITS {
                    return Err(RequantError::TooFewBits(bits));
                }
                return Ok(Requant { multiplier: mult as i32, shift });
            }
        }
        Err(RequantError::TooLarge)
    }

    /// The requantised value of `acc` (whose magnitude the choice of the multiplier bounds).
    pub fn apply(self, acc: i32) -> i8 {
        let mut v = acc.wrapping_mul(self.multiplier);
        if self.shift > 0 {
            v = v.wrapping_add(1 << (self.shift - 1)) >> self.shift;
        }
        v.clamp(-Q_MAX, Q_MAX) as i8
    }

    /// The real factor it stands for, `M / 2^k`.
    pub fn factor(self) -> f64 {
        self.multiplier as f64 / (1u64 << self.shift) as f64
    }
}

/// `x / scale` rounded half away from zero and saturated to `-127..=127` (how real inputs
/// enter the integer network).
pub fn quantize(x: f32, scale: f64) -> i8 {
    ((x as f64 / scale).round().clamp(-(Q_MAX as f64), Q_MAX as f64)) as i8
}

/// The scale that maps `[-max_abs, max_abs]` onto `-127..=127` (a tensor that is 0 throughout
/// gets `1/127`, so that its zeros stay zeros).
pub(crate) fn scale_of(max_abs: f64) -> f64 {
    if max_abs > 0.0 {
        max_abs / Q_MAX as f64
    } else {
        1.0 / Q_MAX as f64
    }
}

/// The mean of `n` int8 values from their sum, rounded half away from zero (0 for an empty
/// set, dme's convention).
pub fn mean_of(sum: i32, n: usize) -> i8 {
    if n == 0 {
        return 0;
    }
    let n = n as i32;
    let q = if sum >= 0 { (sum + n / 2) / n } else { -((-sum + n / 2) / n) };
    q as i8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requantisation_matches_the_real_factor_to_half_a_step() {
        for &(m, max_acc) in &[
            (0.001234, 3_000_000u64),
            (0.9, 20_000),
            (3.7, 1_000),
            (1e-5, 1_000_000),
            (0.02, 100),
            (60_000.0, 1),
        ] {
            let r = Requant::choose(m, max_acc).unwrap();
            assert!(((r.factor() - m) / m).abs() < 1.0 / 256.0, "{m}: {r:?}");
            for acc in [-(max_acc as i64), -12345, -1, 0, 1, 777, max_acc as i64] {
                let acc = acc.clamp(-(max_acc as i64), max_acc as i64) as i32;
                let exact = (acc as f64 * r.factor()).clamp(-127.0, 127.0);
                let got = r.apply(acc) as f64;
                assert!((got - exact).abs() <= 0.5 + 1e-9, "{m} {acc}: {got} vs {exact}");
                // no intermediate leaves int32
                let wide = acc as i64 * r.multiplier as i64
                    + if r.shift > 0 { 1i64 << (r.shift - 1) } else { 0 };
                assert!(wide.abs() <= i32::MAX as i64);
                assert!((1..=MAX_MULTIPLIER).contains(&r.multiplier), "{m}: {r:?}");
            }
        }
    }

    #[test]
    fn factors_without_an_int32_form_are_refused() {
        assert_eq!(Requant::choose(5000.0, 1 << 20), Err(RequantError::TooLarge));
        assert_eq!(Requant::choose(70_000.0, 1), Err(RequantError::TooLarge));
        assert!(matches!(
            Requant::choose(1e-9, 1 << 30),
            Err(RequantError::TooFewBits(_)) | Err(RequantError::TooLarge)
        ));
    }

    /// The exported C divides for the mean by a multiplication (`MEAN` in c.rs): it must give
    /// `mean_of` for every set size and every sum.
    #[test]
    fn the_c_mean_by_reciprocal_is_mean_of() {
        for n in 1..=crate::quant::MAX_ROWS as u32 {
            let l = 32 - (n - 1).leading_zeros();
            let r = ((1u64 << (16 + l)) / n as u64 + 1).checked_sub(1 << 16).expect("2^16 <= r");
            assert!(r <= u16::MAX as u64, "n {n}: r {r}");
            let bound = Q_MAX * n as i32;
            for sum in -bound..=bound {
                let x = sum.unsigned_abs() as u64 + n as u64 / 2;
                let q = ((((x * r) >> 16) + x) >> l) as i32;
                let c = if sum >= 0 { q } else { -q };
                assert_eq!(c, mean_of(sum, n as usize) as i32, "n {n}, sum {sum}");
            }
        }
    }

    #[test]
    fn means_round_half_away_from_zero() {
        assert_eq!(
            [mean_of(5, 2), mean_of(-5, 2), mean_of(4, 3), mean_of(-4, 3), mean_of(0, 0)],
            [3, -3, 1, -1, 0]
        );
        assert_eq!(quantize(0.5, 1.0), 1);
        assert_eq!(quantize(-1e9, 1.0), -127);
    }
}
