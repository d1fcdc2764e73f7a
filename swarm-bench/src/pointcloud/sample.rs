//! From surfaces to point clouds: area-uniform points on a [`Surface`], centred on the
//! surface's area-weighted centroid and scaled so that its farthest vertex lies on the unit
//! sphere, then jittered. Normalising the surface rather than each cloud makes clouds of any
//! size from one shape agree in position and scale.
//!
//! A synthetic shape is a class's mesh ([`ShapeClass::mesh`]) scaled per axis by factors drawn
//! uniformly between [`CloudParams`]' `min_scale` and `max_scale` and turned by a uniformly
//! random rotation.
//!
//! ```
//! use rand::SeedableRng;
//! use swarm_bench::pointcloud::{CloudParams, ShapeClass};
//! let sampler = CloudParams::default().check()?;
//! let cloud = |seed| {
//!     sampler.synthetic(ShapeClass::Torus, 256, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
//! };
//! let a = cloud(1)?;
//! assert_eq!(a.dim(), (256, 3));
//! assert_eq!(a, cloud(1)?);
//! assert!(a.rows().into_iter().all(|p| p.dot(&p).sqrt() < 1.1));
//! # Ok::<(), swarm_bench::pointcloud::PointCloudError>(())
//! ```

use super::mesh::{Mesh, Surface};
use super::shapes::ShapeClass;
use super::PointCloudError;
use ndarray::Array2;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The most points one cloud may have.
pub const MAX_POINTS: usize = 1 << 24;
/// The finest tessellation of the synthetic shapes.
pub const MAX_RESOLUTION: usize = 1024;

/// How clouds are drawn, unchecked: [`CloudParams::check`] makes the [`CloudSampler`] that draws
/// them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CloudParams {
    /// Standard deviation of the Gaussian noise added to every coordinate, in units of the
    /// unit sphere. Default 0.01.
    pub jitter: f64,
    /// Smallest per-axis scale of a synthetic shape. Default 0.8.
    pub min_scale: f64,
    /// Largest per-axis scale of a synthetic shape. Default 1.25.
    pub max_scale: f64,
    /// Segments around the axis of the round synthetic shapes. Default 48.
    pub resolution: usize,
}

impl Default for CloudParams {
    fn default() -> Self {
        CloudParams { jitter: 0.01, min_scale: 0.8, max_scale: 1.25, resolution: 48 }
    }
}

impl CloudParams {
    /// Checks every field.
    pub fn check(self) -> Result<CloudSampler, PointCloudError> {
        let bad = |name: &'static str, value: String, why: &'static str| {
            Err(PointCloudError::Param { name, value, why })
        };
        if !(self.jitter.is_finite() && self.jitter >= 0.0) {
            return bad("jitter", self.jitter.to_string(), "must be finite and at least 0");
        }
        if !(self.min_scale.is_finite() && self.min_scale > 0.0) {
            return bad("min_scale", self.min_scale.to_string(), "must be finite and above 0");
        }
        if !(self.max_scale.is_finite() && self.max_scale >= self.min_scale) {
            return bad(
                "max_scale",
                self.max_scale.to_string(),
                "must be finite and at least min_scale",
            );
        }
        if !(3..=MAX_RESOLUTION).contains(&self.resolution) {
            return bad("resolution", self.resolution.to_string(), "must be in 3..=1024");
        }
        Ok(CloudSampler { params: self })
    }
}

/// Draws point clouds; made by [`CloudParams::check`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloudSampler {
    params: CloudParams,
}

/// A uniformly random rotation matrix (from a uniformly random unit quaternion).
fn random_rotation<R: Rng + ?Sized>(rng: &mut R) -> [[f64; 3]; 3] {
    let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-300);
    let [w, x, y, z] = q.map(|v| v / n);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

impl CloudSampler {
    /// The settings.
    pub fn params(&self) -> &CloudParams {
        &self.params
    }

    /// One synthetic shape of `class`: its mesh, scaled per axis and randomly rotated.
    pub fn synthetic_mesh<R: Rng + ?Sized>(&self, class: ShapeClass, rng: &mut R) -> Mesh {
        let mesh = class.mesh(self.params.resolution, rng);
        let (lo, hi) = (self.params.min_scale, self.params.max_scale);
        let s: [f64; 3] =
            std::array::from_fn(|_| if hi > lo { rng.random_range(lo..=hi) } else { lo });
        let r = random_rotation(rng);
        mesh.map(|v| {
            let v = [v[0] * s[0], v[1] * s[1], v[2] * s[2]];
            [0, 1, 2].map(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
        })
    }

    /// `points` points of one synthetic shape of `class`.
    pub fn synthetic<R: Rng + ?Sized>(
        &self,
        class: ShapeClass,
        points: usize,
        rng: &mut R,
    ) -> Result<Array2<f32>, PointCloudError> {
        let mesh = self.synthetic_mesh(class, rng);
        let surface = Surface::new(&mesh, class.name())?;
        self.sample(&surface, points, rng)
    }

    /// `points` points drawn uniformly by area from `surface`, normalised to the unit sphere
    /// and jittered (`points x 3`).
    pub fn sample<R: Rng + ?Sized>(
        &self,
        surface: &Surface,
        points: usize,
        rng: &mut R,
    ) -> Result<Array2<f32>, PointCloudError> {
        if !(1..=MAX_POINTS).contains(&points) {
            return Err(PointCloudError::Param {
                name: "points",
                value: points.to_string(),
                why: "a cloud has 1 to 2^24 points",
            });
        }
        let c = surface.centroid();
        let radius = surface.radius_about(c).max(f64::MIN_POSITIVE);
        let jitter = self.params.jitter;
        let mut out = Array2::<f32>::zeros((points, 3));
        for mut row in out.rows_mut() {
            let p = surface.point([rng.random(), rng.random(), rng.random()]);
            for d in 0..3 {
                let z: f64 = if jitter > 0.0 { StandardNormal.sample(rng) } else { 0.0 };
                let noise = jitter * z;
                row[d] = ((p[d] - c[d]) / radius + noise) as f32;
            }
        }
        Ok(out)
    }
}
