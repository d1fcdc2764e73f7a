//! Adam over a flat parameter buffer (Kingma & Ba, 2015), with bias correction.
//!
//! ```
//! use dme::optim::{Adam, AdamConfig};
//! let mut adam = Adam::new(AdamConfig { lr: 0.1, ..AdamConfig::default() }, 1)?;
//! let mut x = vec![3.0f64];
//! for _ in 0..200 {
//!     let g = vec![2.0 * x[0]]; // d/dx x²
//!     adam.step(&mut x, &g)?;
//! }
//! assert!(x[0].abs() < 0.05);
//! # Ok::<(), dme::Error>(())
//! ```

use crate::error::{check_finite, Error, Result};
use crate::scalar::Scalar;
use serde::{Deserialize, Serialize};

/// Adam's hyperparameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdamConfig {
    /// Step size (1e-3 in the paper's value-function fit).
    pub lr: f64,
    /// Decay of the first-moment average.
    pub beta1: f64,
    /// Decay of the second-moment average.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig { lr: 1e-3, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }
}

impl AdamConfig {
    fn validate(&self) -> Result<()> {
        let bad = |name, value: f64, reason| {
            Err(Error::Hyperparameter { name, value: value.to_string(), reason })
        };
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", self.lr, "must be finite and > 0");
        }
        if !(0.0..1.0).contains(&self.beta1) {
            return bad("beta1", self.beta1, "must be in [0, 1)");
        }
        if !(0.0..1.0).contains(&self.beta2) {
            return bad("beta2", self.beta2, "must be in [0, 1)");
        }
        if !(self.eps > 0.0 && self.eps.is_finite()) {
            return bad("eps", self.eps, "must be finite and > 0");
        }
        Ok(())
    }
}

/// Adam's state: the moment estimates and the step count (serialisable for checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    config: AdamConfig,
    m: Vec<f64>,
    v: Vec<f64>,
    t: u64,
}

impl Adam {
    /// A fresh optimiser for `n` parameters; rejects invalid settings.
    pub fn new(config: AdamConfig, n: usize) -> Result<Self> {
        config.validate()?;
        Ok(Adam { config, m: vec![0.0; n], v: vec![0.0; n], t: 0 })
    }
    /// The settings.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }
    /// Changes the step size (for a schedule); the moments are kept. Rejects a step size that
    /// is not finite and positive, leaving the old one.
    pub fn set_lr(&mut self, lr: f64) -> Result<()> {
        AdamConfig { lr, ..self.config }.validate()?;
        self.config.lr = lr;
        Ok(())
    }
    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }
    /// Checks a state read back from a file: valid settings, moments for `n` parameters, all
    /// finite, second moments not negative.
    pub fn validate_for(&self, n: usize) -> Result<()> {
        self.config.validate()?;
        if self.m.len() != n || self.v.len() != n {
            return Err(Error::Shape {
                what: "Adam moments".into(),
                expected: vec![n],
                found: vec![self.m.len(), self.v.len()],
            });
        }
        check_finite("Adam first moments", &self.m)?;
        check_finite("Adam second moments", &self.v)?;
        if let Some(index) = self.v.iter().position(|&x| x < 0.0) {
            return Err(Error::NonFinite {
                what: "Adam second moments (negative)".into(),
                index,
                value: self.v[index],
            });
        }
        Ok(())
    }
    /// One descent step on `params` along the gradient `grad`. Rejects a gradient of the wrong
    /// length or with non-finite values, leaving everything unchanged.
    pub fn step<F: Scalar>(&mut self, params: &mut [F], grad: &[F]) -> Result<()> {
        if params.len() != self.m.len() || grad.len() != self.m.len() {
            return Err(Error::Shape {
                what: "Adam parameters / gradient".into(),
                expected: vec![self.m.len()],
                found: vec![params.len(), grad.len()],
            });
        }
        check_finite("gradient", grad)?;
        self.t += 1;
        let c = &self.config;
        let b1t = 1.0 - c.beta1.powi(self.t.min(i32::MAX as u64) as i32);
        let b2t = 1.0 - c.beta2.powi(self.t.min(i32::MAX as u64) as i32);
        let step = c.lr * b2t.sqrt() / b1t;
        for ((p, &g), (m, v)) in
            params.iter_mut().zip(grad).zip(self.m.iter_mut().zip(self.v.iter_mut()))
        {
            let g = g.as_f64();
            *m = c.beta1 * *m + (1.0 - c.beta1) * g;
            *v = c.beta2 * *v + (1.0 - c.beta2) * g * g;
            *p = F::cast_from(p.as_f64() - step * *m / (v.sqrt() + c.eps * b2t.sqrt()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_steps_match_hand_computed_values() {
        let c = AdamConfig { lr: 0.1, beta1: 0.9, beta2: 0.999, eps: 1e-8 };
        let mut adam = Adam::new(c, 2).unwrap();
        let mut p = vec![1.0f64, -2.0];
        adam.step(&mut p, &[2.0, -0.5]).unwrap();
        // step 1: m̂ = g, v̂ = g², so each parameter moves by lr * g / (|g| + eps)
        assert!((p[0] - (1.0 - 0.1 * 2.0 / (2.0 + 1e-8))).abs() < 1e-15);
        assert!((p[1] - (-2.0 + 0.1 * 0.5 / (0.5 + 1e-8))).abs() < 1e-15);
        adam.step(&mut p, &[1.0, 0.0]).unwrap();
        // step 2 by the textbook formula
        let m = 0.9 * 0.1 * 2.0 + 0.1 * 1.0;
        let v = 0.999 * 0.001 * 4.0 + 0.001 * 1.0;
        let (mh, vh) = (m / (1.0 - 0.81), v / (1.0 - 0.999f64.powi(2)));
        let want = 1.0 - 0.1 * 2.0 / (2.0 + 1e-8) - 0.1 * mh / (vh.sqrt() + 1e-8);
        assert!((p[0] - want).abs() < 1e-12, "{} vs {want}", p[0]);
        assert_eq!(adam.steps(), 2);
    }

    #[test]
    fn a_new_step_size_scales_the_next_step_and_keeps_the_moments() {
        let mut a = Adam::new(AdamConfig::default(), 1).unwrap();
        let mut b = a.clone();
        let (mut pa, mut pb) = (vec![0.0f64], vec![0.0f64]);
        a.step(&mut pa, &[1.0]).unwrap();
        b.step(&mut pb, &[1.0]).unwrap();
        b.set_lr(0.5e-3).unwrap();
        let (qa, qb) = (pa[0], pb[0]);
        a.step(&mut pa, &[0.3]).unwrap();
        b.step(&mut pb, &[0.3]).unwrap();
        assert!(((pb[0] - qb) - 0.5 * (pa[0] - qa)).abs() < 1e-15);
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(b.set_lr(bad).unwrap_err().to_string().contains("lr"), "{bad}");
        }
        assert_eq!(b.config().lr, 0.5e-3);
    }

    #[test]
    fn bad_settings_and_gradients_are_rejected() {
        let e =
            Adam::new(AdamConfig { lr: -1.0, ..AdamConfig::default() }, 1).unwrap_err().to_string();
        assert!(e.contains("invalid hyperparameter lr = -1: must be finite and > 0"), "{e}");
        let e = Adam::new(AdamConfig { beta2: 1.0, ..AdamConfig::default() }, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("beta2"), "{e}");
        let mut adam = Adam::new(AdamConfig::default(), 2).unwrap();
        let mut p = vec![0.0f32; 2];
        assert!(adam
            .step(&mut p, &[f32::NAN, 0.0])
            .unwrap_err()
            .to_string()
            .contains("non-finite value NaN in gradient"));
        assert!(adam.step(&mut p, &[1.0]).is_err());
        assert_eq!((p, adam.steps()), (vec![0.0, 0.0], 0), "a rejected step changes nothing");
    }
}
