//! Labelled point clouds and their batches as dme network input.
//!
//! Cloud `i` of class `c` is drawn from its own random stream (ChaCha8 seeded by the dataset
//! seed, stream `c * 2^40 + i`), so a dataset is the same whatever the thread count or the
//! order of generation, and a synthetic shape is the same at every point count: its shape
//! parameters, scale and rotation are drawn before its points.
//!
//! ```
//! use swarm_bench::pointcloud::{CloudParams, CloudSet, PointCount};
//! let sampler = CloudParams::default().check()?;
//! let set = CloudSet::synthetic(&sampler, 2, PointCount::Range(16, 32), 7)?;
//! assert_eq!((set.len(), set.classes.len()), (16, 8));
//! let input = set.input(&[0, 5, 9])?; // one ragged batch of three clouds
//! # Ok::<(), swarm_bench::pointcloud::PointCloudError>(())
//! ```

use super::sample::{CloudSampler, MAX_POINTS};
use super::shapes::ShapeClass;
use super::PointCloudError;
use dme::{NetworkInput, SetBatch};
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The set name of the clouds in a network's input (and spec).
pub const SET_NAME: &str = "points";

/// How many points each cloud gets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PointCount {
    /// Every cloud the same number.
    Fixed(usize),
    /// A number drawn per cloud, uniformly from `lo..=hi`.
    Range(usize, usize),
}

impl PointCount {
    /// Checks the bounds (1 to 2^24 points, `lo <= hi`).
    pub fn validate(self) -> Result<(), PointCloudError> {
        let (lo, hi) = match self {
            PointCount::Fixed(n) => (n, n),
            PointCount::Range(lo, hi) => (lo, hi),
        };
        if lo == 0 || hi > MAX_POINTS || lo > hi {
            return Err(PointCloudError::Param {
                name: "points",
                value: format!("{self:?}"),
                why: "point counts are 1 to 2^24, with lo <= hi",
            });
        }
        Ok(())
    }

    /// The count of one cloud.
    pub fn draw<R: Rng + ?Sized>(self, rng: &mut R) -> usize {
        match self {
            PointCount::Fixed(n) => n,
            PointCount::Range(lo, hi) => rng.random_range(lo..=hi),
        }
    }
}

/// The random stream of item `i` of class `c` under `seed`.
pub(crate) fn stream(seed: u64, class: usize, i: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(((class as u64) << 40) | i as u64);
    rng
}

/// Point clouds (`points x 3` each) with class labels.
#[derive(Clone, Debug, PartialEq)]
pub struct CloudSet {
    /// The clouds.
    pub clouds: Vec<Array2<f32>>,
    /// The label of each cloud: an index into `classes`.
    pub labels: Vec<usize>,
    /// The class names.
    pub classes: Vec<String>,
}

impl CloudSet {
    /// `per_class` synthetic clouds of each of the eight [`ShapeClass`]es.
    pub fn synthetic(
        sampler: &CloudSampler,
        per_class: usize,
        points: PointCount,
        seed: u64,
    ) -> Result<Self, PointCloudError> {
        points.validate()?;
        let jobs: Vec<(usize, usize)> =
            (0..ShapeClass::ALL.len()).flat_map(|c| (0..per_class).map(move |i| (c, i))).collect();
        let clouds = jobs
            .par_iter()
            .map(|&(c, i)| {
                let mut rng = stream(seed, c, i);
                let mesh = sampler.synthetic_mesh(ShapeClass::ALL[c], &mut rng);
                let n = points.draw(&mut rng);
                sampler.sample(&super::Surface::new(&mesh, ShapeClass::ALL[c].name())?, n, &mut rng)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(CloudSet {
            clouds,
            labels: jobs.iter().map(|j| j.0).collect(),
            classes: ShapeClass::ALL.iter().map(|c| c.name().to_string()).collect(),
        })
    }

    /// The number of clouds.
    pub fn len(&self) -> usize {
        self.clouds.len()
    }

    /// Whether there are no clouds.
    pub fn is_empty(&self) -> bool {
        self.clouds.is_empty()
    }

    /// The labels of the clouds at `indices`.
    pub fn labels_of(&self, indices: &[usize]) -> Vec<usize> {
        indices.iter().map(|&i| self.labels[i]).collect()
    }

    /// The clouds at `indices` as one ragged batch of the set [`SET_NAME`].
    pub fn input(&self, indices: &[usize]) -> Result<NetworkInput<f32>, PointCloudError> {
        if let Some(&i) = indices.iter().find(|&&i| i >= self.len()) {
            return Err(PointCloudError::Param {
                name: "index",
                value: i.to_string(),
                why: "beyond the clouds of the set",
            });
        }
        let lens: Vec<usize> = indices.iter().map(|&i| self.clouds[i].nrows()).collect();
        let mut data = Vec::with_capacity(lens.iter().sum::<usize>() * 3);
        for &i in indices {
            data.extend(self.clouds[i].iter().copied());
        }
        let rows = data.len() / 3;
        let x = Array2::from_shape_vec((rows, 3), data)
            .map_err(|e| dme::Error::Input(e.to_string()))?;
        Ok(NetworkInput::new(vec![(SET_NAME, SetBatch::from_lengths(x, &lens)?)], None)?)
    }
}
