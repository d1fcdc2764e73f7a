//! Observation normalisation by running statistics, an option of the trainer
//! (`network.obs_norm`, off in every config of the paper): every feature `j` of every set input's
//! rows and of the flat input is mapped to
//! `x'_j = clip((x_j - mean_j) / sqrt(var_j + 1e-8), -10, 10)`,
//! with the mean and population variance of every value seen so far (the defaults of
//! Stable-Baselines3's `VecNormalize`). The statistics travel with the policy (its file), so
//! evaluation and rendering normalise as training did.
//!
//! ```
//! use dme::{NetworkInput, SetBatch};
//! use swarm_bench::rl::normalize::ObsNormalizer;
//! let obs = NetworkInput::new(
//!     vec![("agents", SetBatch::new(ndarray::array![[1.0f32, 10.0], [3.0, 30.0]], vec![0, 2])?)],
//!     None,
//! )?;
//! let mut norm = ObsNormalizer::new(&[2], None);
//! norm.update(&obs)?;
//! let x = norm.apply(&obs)?;
//! assert!((x.sets()[0].data()[[0, 1]] + 1.0).abs() < 1e-4); // (10 - 20) / 10
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use dme::NetworkInput;
use ndarray::{Array2, ArrayView2};
use serde::{Deserialize, Serialize};

/// Added to the variance before its square root.
pub const EPSILON: f64 = 1e-8;
/// Normalised values are clipped to `±CLIP`.
pub const CLIP: f64 = 10.0;

/// The running count, mean and sum of squared deviations of each feature (Chan et al.'s
/// parallel update, in f64).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Moments {
    /// Values seen per feature.
    pub count: f64,
    /// Their mean.
    pub mean: Vec<f64>,
    /// Their sum of squared deviations from the mean.
    pub m2: Vec<f64>,
}

impl Moments {
    fn new(dim: usize) -> Self {
        Moments { count: 0.0, mean: vec![0.0; dim], m2: vec![0.0; dim] }
    }

    /// Folds in the rows of `x` (`[n, dim]`).
    fn update(&mut self, x: ArrayView2<'_, f32>) {
        let n = x.nrows() as f64;
        if n == 0.0 {
            return;
        }
        for (j, col) in x.columns().into_iter().enumerate() {
            let mean = col.iter().map(|&v| v as f64).sum::<f64>() / n;
            let m2 = col.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>();
            let delta = mean - self.mean[j];
            let total = self.count + n;
            self.mean[j] += delta * n / total;
            self.m2[j] += m2 + delta * delta * self.count * n / total;
        }
        self.count += n;
    }

    /// `(x - mean) / sqrt(var + EPSILON)`, clipped; the identity before any update.
    fn apply(&self, x: ArrayView2<'_, f32>) -> Array2<f32> {
        if self.count == 0.0 {
            return x.to_owned();
        }
        let scale: Vec<(f64, f64)> = (0..self.mean.len())
            .map(|j| (self.mean[j], 1.0 / (self.m2[j] / self.count + EPSILON).sqrt()))
            .collect();
        Array2::from_shape_fn(x.dim(), |(i, j)| {
            let (m, s) = scale[j];
            ((x[[i, j]] as f64 - m) * s).clamp(-CLIP, CLIP) as f32
        })
    }

    /// Why these statistics cannot be used for `dim` features, if they cannot.
    fn fault(&self, dim: usize) -> Option<String> {
        if self.mean.len() != dim || self.m2.len() != dim {
            return Some(format!("{} features, {dim} needed", self.mean.len()));
        }
        let finite = self.mean.iter().chain(&self.m2).all(|v| v.is_finite());
        if !(self.count >= 0.0 && self.count.is_finite() && finite)
            || self.m2.iter().any(|&v| v < 0.0)
        {
            return Some("a count, mean or sum of squares that is negative or not finite".into());
        }
        None
    }
}

/// The running statistics of every input of a network: one [`Moments`] per set input (over
/// all its rows) and one for the flat input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNormalizer {
    /// Per set input, in the network's order.
    pub sets: Vec<Moments>,
    /// The flat input's.
    pub flat: Option<Moments>,
}

/// An input that does not fit the normaliser, or statistics that cannot be used.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("observation normalisation: {0}")]
pub struct NormalizeError(pub String);

impl ObsNormalizer {
    /// Empty statistics for set inputs of widths `sets` and a flat input of width `flat`.
    pub fn new(sets: &[usize], flat: Option<usize>) -> Self {
        ObsNormalizer {
            sets: sets.iter().map(|&d| Moments::new(d)).collect(),
            flat: flat.map(Moments::new),
        }
    }

    fn check(&self, obs: &NetworkInput<f32>) -> Result<(), NormalizeError> {
        let widths: Vec<usize> = obs.sets().iter().map(|s| s.dim()).collect();
        let mine: Vec<usize> = self.sets.iter().map(|m| m.mean.len()).collect();
        let flat = obs.flat().map(|f| f.ncols());
        if widths != mine || flat != self.flat.as_ref().map(|m| m.mean.len()) {
            return Err(NormalizeError(format!(
                "an input of set widths {widths:?} and flat width {flat:?}, the statistics are of \
                 {mine:?} and {:?}",
                self.flat.as_ref().map(|m| m.mean.len())
            )));
        }
        Ok(())
    }

    /// Folds the rows of `obs` into the statistics.
    pub fn update(&mut self, obs: &NetworkInput<f32>) -> Result<(), NormalizeError> {
        self.check(obs)?;
        for (m, s) in self.sets.iter_mut().zip(obs.sets()) {
            m.update(s.data());
        }
        if let (Some(m), Some(f)) = (self.flat.as_mut(), obs.flat()) {
            m.update(f);
        }
        Ok(())
    }

    /// `obs` normalised by the statistics so far.
    pub fn apply(&self, obs: &NetworkInput<f32>) -> Result<NetworkInput<f32>, NormalizeError> {
        self.check(obs)?;
        let sets = self
            .sets
            .iter()
            .zip(obs.sets())
            .map(|(m, s)| s.with_data(m.apply(s.data())))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| NormalizeError(e.to_string()))?;
        let flat = match (&self.flat, obs.flat()) {
            (Some(m), Some(f)) => Some(m.apply(f)),
            _ => None,
        };
        obs.with_data(sets, flat).map_err(|e| NormalizeError(e.to_string()))
    }

    /// Checks statistics read from a file against a network's input widths.
    pub fn validate(&self, sets: &[usize], flat: Option<usize>) -> Result<(), NormalizeError> {
        if self.sets.len() != sets.len() || self.flat.is_some() != flat.is_some() {
            return Err(NormalizeError(format!(
                "statistics of {} set inputs and {} flat input, the network has {} and {}",
                self.sets.len(),
                if self.flat.is_some() { "a" } else { "no" },
                sets.len(),
                if flat.is_some() { "one" } else { "none" }
            )));
        }
        let all = self.sets.iter().zip(sets).chain(self.flat.iter().zip(flat.iter()));
        for (k, (m, &d)) in all.enumerate() {
            if let Some(why) = m.fault(d) {
                return Err(NormalizeError(format!("input {k}: {why}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dme::SetBatch;
    use ndarray::array;

    fn input(rows: Array2<f32>, offsets: Vec<usize>, flat: Array2<f32>) -> NetworkInput<f32> {
        NetworkInput::new(vec![("a", SetBatch::new(rows, offsets).unwrap())], Some(flat)).unwrap()
    }

    /// Updates batch by batch give the mean and variance of all values at once.
    #[test]
    fn running_moments_equal_the_moments_of_everything() {
        let a = input(array![[1.0, -2.0], [3.0, 0.5]], vec![0, 1, 2], array![[1.0], [2.0]]);
        let b = input(array![[5.0, 4.0], [0.0, 1.0], [2.0, 2.0]], vec![0, 3], array![[7.0]]);
        let mut n = ObsNormalizer::new(&[2], Some(1));
        n.update(&a).unwrap();
        n.update(&b).unwrap();
        let col = [1.0, 3.0, 5.0, 0.0, 2.0];
        let mean = col.iter().sum::<f64>() / 5.0;
        let var = col.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 5.0;
        let m = &n.sets[0];
        assert_eq!(m.count, 5.0);
        assert!((m.mean[0] - mean).abs() < 1e-12 && (m.m2[0] / m.count - var).abs() < 1e-12);
        let f = n.flat.as_ref().unwrap();
        assert!((f.mean[0] - 10.0 / 3.0).abs() < 1e-12);
        // the normalised values of what was seen have mean 0 and variance 1
        let x = n.apply(&b).unwrap();
        let z = (5.0 - mean) / (var + EPSILON).sqrt();
        assert!((x.sets()[0].data()[[0, 0]] as f64 - z).abs() < 1e-6);
    }

    #[test]
    fn before_any_update_it_is_the_identity_and_values_are_clipped_after() {
        let a = input(array![[1.0, 2.0]], vec![0, 1], array![[3.0]]);
        let mut n = ObsNormalizer::new(&[2], Some(1));
        assert_eq!(n.apply(&a).unwrap(), a);
        n.update(&input(array![[0.0, 0.0], [0.0, 0.0]], vec![0, 2], array![[0.0]])).unwrap();
        let x = n.apply(&a).unwrap();
        assert_eq!(x.sets()[0].data()[[0, 0]], CLIP as f32);
    }

    #[test]
    fn inputs_and_statistics_that_do_not_fit_are_errors() {
        let n = ObsNormalizer::new(&[3], None);
        let a = input(array![[1.0, 2.0]], vec![0, 1], array![[3.0]]);
        assert!(n.apply(&a).unwrap_err().to_string().contains("set widths [2]"));
        assert!(n.validate(&[3], None).is_ok());
        assert!(n.validate(&[2], None).unwrap_err().to_string().contains("3 features, 2 needed"));
        let mut bad = n.clone();
        bad.sets[0].m2[1] = -1.0;
        assert!(bad.validate(&[3], None).unwrap_err().to_string().contains("negative"));
        bad.sets[0].m2[1] = f64::NAN;
        assert!(bad.validate(&[3], None).is_err());
    }
}
