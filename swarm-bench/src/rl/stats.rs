//! The statistics of the learner and of the reports built on it.
//!
//! Two standard deviations, named apart because both are in use: within one batch (the
//! advantages, the returns of an iteration's episodes) the *population* one, dividing by `n`
//! as the original code and NumPy's default do ([`mean_var`], [`standardize`]); across the
//! seeds of an experiment the *sample* one, dividing by `n - 1` ([`mean_std`]).
//!
//! ```
//! use swarm_bench::rl::stats::{mean_std, mean_var};
//! assert_eq!(mean_var(&[1.0, 3.0]), (2.0, 1.0));
//! assert_eq!(mean_std(&[1.0, 3.0]), Some((2.0, 2f64.sqrt())));
//! ```

/// Mean and population variance (divided by `n`); `(0, 0)` for no values.
pub fn mean_var(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    (m, x.iter().map(|a| (a - m) * (a - m)).sum::<f64>() / n)
}

/// `(x - mean) / (std + 1e-8)` with the population std of [`mean_var`].
pub fn standardize(x: &[f64]) -> Vec<f64> {
    let (m, var) = mean_var(x);
    let sd = var.sqrt();
    x.iter().map(|a| (a - m) / (sd + 1e-8)).collect()
}

/// `1 - Var(y - ŷ) / Var(y)`: 1 is a perfect value function, 0 no better than a constant; NaN
/// when the targets do not vary.
pub fn explained_variance(pred: &[f64], target: &[f64]) -> f64 {
    let (_, vt) = mean_var(target);
    if vt.is_nan() || vt <= 0.0 {
        return f64::NAN;
    }
    let residual: Vec<f64> = target.iter().zip(pred).map(|(t, p)| t - p).collect();
    1.0 - mean_var(&residual).1 / vt
}

/// Mean and sample standard deviation (divided by `n - 1`; 0 for one value), as results over
/// seeds are reported; `None` when empty.
pub fn mean_std(v: &[f64]) -> Option<(f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Some((m, var.sqrt()))
}
