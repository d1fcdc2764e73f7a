//! The eight synthetic surface classes, as triangle meshes in their own frame (axis of
//! symmetry along z), with each class's shape parameters drawn from a documented range.
//!
//! | class | surface | parameters drawn per shape |
//! |---|---|---|
//! | sphere | radius 1 | none |
//! | ellipsoid | semi-axes `1 : a : b` | `a` in [1.6, 1.9], `b` in [2.5, 3.0] |
//! | cube | side 2, 6 square faces | none |
//! | pyramid | square base of side 2, apex above its centre | height in [1.5, 2.5] |
//! | cylinder | radius 1, with both caps | height in [1.6, 2.4] |
//! | cone | base radius 1, with the base disc | height in [1.5, 2.5] |
//! | torus | tube circle of radius `r` about a circle of radius 1 | `r` in [0.25, 0.45] |
//! | capsule | radius 1: a cylinder with two hemispheres | straight length in [1.5, 2.5] |
//!
//! Why no two classes give the same shape after the generator's per-axis scale in
//! [0.8, 1.25] (see [`CloudParams`](super::CloudParams)): a scaled sphere has axis ratios of at
//! most 1.25/0.8 = 1.5625, a scaled ellipsoid at least 2.5/1.5625 = 1.6; the cube and the
//! pyramid are the only shapes with edges, the pyramid the only one with a vertex; the torus the
//! only one with a hole; the cylinder and the cone have flat caps and circular edges, the cone a
//! point; the capsule is smooth with a straight section, the ellipsoid smooth without one.
//!
//! Round surfaces are tessellated with `resolution` segments around the axis (and
//! `resolution / 2` along curved profiles). At the default 48 a chord lies at most
//! `1 - cos(pi/48)` = 0.2 % of the radius inside the true surface: below the default jitter.

use super::mesh::Mesh;
use rand::Rng;
use std::f64::consts::PI;

/// A synthetic surface class.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ShapeClass {
    /// A sphere.
    Sphere,
    /// An ellipsoid with distinct axes.
    Ellipsoid,
    /// A cube.
    Cube,
    /// A square pyramid.
    Pyramid,
    /// A closed cylinder.
    Cylinder,
    /// A closed cone.
    Cone,
    /// A ring torus.
    Torus,
    /// A capsule (a cylinder with hemispherical ends).
    Capsule,
}

impl ShapeClass {
    /// Every class, in label order.
    pub const ALL: [ShapeClass; 8] = [
        ShapeClass::Sphere,
        ShapeClass::Ellipsoid,
        ShapeClass::Cube,
        ShapeClass::Pyramid,
        ShapeClass::Cylinder,
        ShapeClass::Cone,
        ShapeClass::Torus,
        ShapeClass::Capsule,
    ];

    /// The class's name (also its folder name in a written dataset).
    pub fn name(self) -> &'static str {
        match self {
            ShapeClass::Sphere => "sphere",
            ShapeClass::Ellipsoid => "ellipsoid",
            ShapeClass::Cube => "cube",
            ShapeClass::Pyramid => "pyramid",
            ShapeClass::Cylinder => "cylinder",
            ShapeClass::Cone => "cone",
            ShapeClass::Torus => "torus",
            ShapeClass::Capsule => "capsule",
        }
    }

    /// The class of a name, if it is one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// One shape of this class in its own frame, its parameters drawn from `rng`.
    pub fn mesh<R: Rng + ?Sized>(self, resolution: usize, rng: &mut R) -> Mesh {
        let k = resolution.max(3);
        let arc = |from: f64, to: f64, centre: f64| {
            (0..=k / 2)
                .map(move |i| from + (to - from) * i as f64 / (k / 2) as f64)
                .map(move |t| (t.sin(), centre - t.cos()))
        };
        match self {
            ShapeClass::Sphere => revolve(&arc(0.0, PI, 0.0).collect::<Vec<_>>(), false, k),
            ShapeClass::Ellipsoid => {
                let (a, b) = (rng.random_range(1.6..=1.9), rng.random_range(2.5..=3.0));
                revolve(&arc(0.0, PI, 0.0).collect::<Vec<_>>(), false, k)
                    .map(|v| [v[0], v[1] * a, v[2] * b])
            }
            ShapeClass::Cube => {
                let v: Vec<[f64; 3]> = (0..8)
                    .map(|i| {
                        [
                            (i & 1) as f64 * 2.0 - 1.0,
                            (i >> 1 & 1) as f64 * 2.0 - 1.0,
                            (i >> 2) as f64 * 2.0 - 1.0,
                        ]
                    })
                    .collect();
                let f = [
                    [0, 2, 3, 1],
                    [4, 5, 7, 6],
                    [0, 1, 5, 4],
                    [2, 6, 7, 3],
                    [0, 4, 6, 2],
                    [1, 3, 7, 5],
                ];
                Mesh::from_checked(v, f.iter().map(|q| q.to_vec()).collect())
            }
            ShapeClass::Pyramid => {
                let h = rng.random_range(1.5..=2.5);
                let v = vec![
                    [-1.0, -1.0, 0.0],
                    [1.0, -1.0, 0.0],
                    [1.0, 1.0, 0.0],
                    [-1.0, 1.0, 0.0],
                    [0.0, 0.0, h],
                ];
                Mesh::from_checked(
                    v,
                    vec![
                        vec![0, 3, 2, 1],
                        vec![0, 1, 4],
                        vec![1, 2, 4],
                        vec![2, 3, 4],
                        vec![3, 0, 4],
                    ],
                )
            }
            ShapeClass::Cylinder => {
                let h = rng.random_range(1.6..=2.4) / 2.0;
                revolve(&[(0.0, -h), (1.0, -h), (1.0, h), (0.0, h)], false, k)
            }
            ShapeClass::Cone => {
                let h = rng.random_range(1.5..=2.5);
                revolve(&[(0.0, 0.0), (1.0, 0.0), (0.0, h)], false, k)
            }
            ShapeClass::Torus => {
                let r = rng.random_range(0.25..=0.45);
                let profile: Vec<(f64, f64)> = (0..k / 2)
                    .map(|i| 2.0 * PI * i as f64 / (k / 2) as f64)
                    .map(|t| (1.0 + r * t.cos(), r * t.sin()))
                    .collect();
                revolve(&profile, true, k)
            }
            ShapeClass::Capsule => {
                let l = rng.random_range(1.5..=2.5) / 2.0;
                // the lower hemisphere ends at (1, -l), the upper one starts at (1, l)
                let profile: Vec<(f64, f64)> =
                    arc(0.0, PI / 2.0, -l).chain(arc(PI / 2.0, PI, l)).collect();
                revolve(&profile, false, k)
            }
        }
    }
}

/// The surface swept by the profile `(r, z)` turning about the z axis in `segments` steps;
/// profile points with `r = 0` are single vertices on the axis. A `closed` profile joins its
/// last point to its first (the torus).
fn revolve(profile: &[(f64, f64)], closed: bool, segments: usize) -> Mesh {
    let mut vertices = Vec::new();
    let mut rings: Vec<Vec<u32>> = Vec::new();
    for &(r, z) in profile {
        let start = vertices.len() as u32;
        if r.abs() < 1e-12 {
            vertices.push([0.0, 0.0, z]);
            rings.push(vec![start]);
        } else {
            vertices.extend(
                (0..segments)
                    .map(|j| 2.0 * PI * j as f64 / segments as f64)
                    .map(|a| [r * a.cos(), r * a.sin(), z]),
            );
            rings.push((start..start + segments as u32).collect());
        }
    }
    let mut faces = Vec::new();
    let pairs = if closed { profile.len() } else { profile.len() - 1 };
    for i in 0..pairs {
        let (a, b) = (&rings[i], &rings[(i + 1) % rings.len()]);
        for j in 0..segments {
            let at = |ring: &Vec<u32>, j: usize| ring[j % ring.len()];
            let mut face = vec![at(a, j), at(a, j + 1), at(b, j + 1), at(b, j)];
            face.dedup();
            if face.first() == face.last() {
                face.pop();
            }
            if face.len() >= 3 {
                faces.push(face);
            }
        }
    }
    Mesh::from_checked(vertices, faces)
}
