//! Polygon meshes as files hold them, and their surfaces as triangles for sampling.
//!
//! A [`Mesh`] is what a reader returns: finite vertices and polygons whose indices are in
//! range. Its [`Surface`] fan-triangulates every polygon (`v0 v1 v2 v3` becomes `v0 v1 v2` and
//! `v0 v2 v3`), skips degenerate triangles (zero area: repeated or collinear vertices) and
//! counts them, and keeps the cumulative areas that area-uniform sampling draws from.
//!
//! ```
//! use swarm_bench::pointcloud::{Mesh, Surface};
//! // a unit square as one quad, plus a degenerate triangle
//! let m = Mesh::new(
//!     vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]],
//!     vec![vec![0, 1, 2, 3], vec![0, 1, 1]],
//! )?;
//! let s = Surface::new(&m, "square.off")?;
//! assert_eq!((s.triangles(), s.degenerate()), (2, 1));
//! assert!((s.area() - 1.0).abs() < 1e-12);
//! # Ok::<(), swarm_bench::pointcloud::MeshError>(())
//! ```

use std::fmt;

/// The most vertices, and the most faces, a mesh file may declare.
pub const MAX_MESH_ELEMENTS: usize = 1 << 26;
/// The most vertices one face may have.
pub const MAX_FACE_VERTICES: usize = 1 << 16;

/// Where in a file a problem is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// A 1-based line of a text file (or a text header).
    Line(usize),
    /// A 0-based byte offset into a binary file.
    Byte(usize),
    /// The file as a whole (for example: it holds no surface).
    File,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Byte(b) => write!(f, "byte {b}"),
            Location::File => write!(f, "whole file"),
        }
    }
}

/// A mesh file that cannot be used, with the file and the place in it.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The content is malformed.
    #[error("{file}: {at}: {what}")]
    Parse {
        /// The file (or the name the bytes were given).
        file: String,
        /// Where.
        at: Location,
        /// What is wrong.
        what: String,
    },
    /// Reading the file failed.
    #[error("{file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The extension names no format this crate reads.
    #[error("{file}: unknown mesh format (the readers take .off and .ply)")]
    Format {
        /// The file.
        file: String,
    },
}

impl MeshError {
    pub(crate) fn parse(file: &str, at: Location, what: impl Into<String>) -> Self {
        MeshError::Parse { file: file.to_string(), at, what: what.into() }
    }
}

/// Vertices and polygons (each a list of vertex indices), as a mesh file holds them.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    vertices: Vec<[f64; 3]>,
    faces: Vec<Vec<u32>>,
}

impl Mesh {
    /// A mesh from its parts; refuses non-finite coordinates and indices out of range.
    pub fn new(vertices: Vec<[f64; 3]>, faces: Vec<Vec<u32>>) -> Result<Self, MeshError> {
        if let Some(i) = vertices.iter().position(|v| v.iter().any(|c| !c.is_finite())) {
            return Err(MeshError::parse(
                "mesh",
                Location::File,
                format!("vertex {i} has a non-finite coordinate"),
            ));
        }
        let n = vertices.len();
        for (f, face) in faces.iter().enumerate() {
            if let Some(&i) = face.iter().find(|&&i| i as usize >= n) {
                return Err(MeshError::parse(
                    "mesh",
                    Location::File,
                    format!("face {f} names vertex {i} of {n}"),
                ));
            }
        }
        Ok(Mesh { vertices, faces })
    }

    /// Built by a reader that has checked every index and coordinate itself.
    pub(crate) fn from_checked(vertices: Vec<[f64; 3]>, faces: Vec<Vec<u32>>) -> Self {
        Mesh { vertices, faces }
    }

    /// The vertices.
    pub fn vertices(&self) -> &[[f64; 3]] {
        &self.vertices
    }

    /// The polygons.
    pub fn faces(&self) -> &[Vec<u32>] {
        &self.faces
    }

    /// The mesh with every vertex mapped by `f` (a rotation, a scale).
    pub fn map(mut self, f: impl Fn([f64; 3]) -> [f64; 3]) -> Self {
        for v in &mut self.vertices {
            *v = f(*v);
        }
        self
    }
}

/// The text both OFF and ASCII PLY use for a mesh's body: a line `x y z` per vertex (the
/// shortest decimals that read back to the same f32), then a line `n i_1 ... i_n` per face.
pub(crate) fn text_body(mesh: &Mesh) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for v in &mesh.vertices {
        let _ = writeln!(s, "{} {} {}", v[0] as f32, v[1] as f32, v[2] as f32);
    }
    for f in &mesh.faces {
        let _ = write!(s, "{}", f.len());
        for i in f {
            let _ = write!(s, " {i}");
        }
        s.push('\n');
    }
    s
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// A mesh's surface as triangles with cumulative areas: what area-uniform sampling needs.
#[derive(Clone, Debug)]
pub struct Surface {
    corners: Vec<[[f64; 3]; 3]>,
    cumulative: Vec<f64>,
    degenerate: usize,
}

impl Surface {
    /// Fan-triangulates `mesh`, skipping (and counting) triangles of zero area; `file` names the
    /// mesh in the error when nothing of positive area is left.
    pub fn new(mesh: &Mesh, file: &str) -> Result<Self, MeshError> {
        let mut corners = Vec::new();
        let mut cumulative = Vec::new();
        let mut degenerate = 0;
        let mut total = 0.0;
        for face in &mesh.faces {
            if face.len() < 3 {
                degenerate += 1;
                continue;
            }
            let v = |i: usize| mesh.vertices[face[i] as usize];
            for k in 1..face.len() - 1 {
                let t = [v(0), v(k), v(k + 1)];
                let area = 0.5 * norm(cross(sub(t[1], t[0]), sub(t[2], t[0])));
                // relative to the triangle's size, so a tiny mesh keeps its triangles
                let scale = norm(sub(t[1], t[0])).max(norm(sub(t[2], t[0]))).powi(2);
                // NaN areas (from overflowing coordinates) fail the finiteness test
                if !area.is_finite() || area <= 1e-12 * scale {
                    degenerate += 1;
                    continue;
                }
                total += area;
                corners.push(t);
                cumulative.push(total);
            }
        }
        if corners.is_empty() || !total.is_finite() {
            return Err(MeshError::parse(
                file,
                Location::File,
                "no face of positive, finite area: there is no surface to sample",
            ));
        }
        Ok(Surface { corners, cumulative, degenerate })
    }

    /// Triangles kept.
    pub fn triangles(&self) -> usize {
        self.corners.len()
    }

    /// Faces or fan triangles skipped because their area is zero (or that have under 3 vertices).
    pub fn degenerate(&self) -> usize {
        self.degenerate
    }

    /// The total area.
    pub fn area(&self) -> f64 {
        *self.cumulative.last().expect("a surface has a triangle")
    }

    /// The area-weighted centroid of the surface.
    pub fn centroid(&self) -> [f64; 3] {
        let mut c = [0.0; 3];
        let mut prev = 0.0;
        for (t, &cum) in self.corners.iter().zip(&self.cumulative) {
            let a = cum - prev;
            prev = cum;
            for (d, cd) in c.iter_mut().enumerate() {
                *cd += a * (t[0][d] + t[1][d] + t[2][d]) / 3.0;
            }
        }
        c.map(|x| x / self.area())
    }

    /// The largest distance of a kept triangle's corner from `p`.
    pub fn radius_about(&self, p: [f64; 3]) -> f64 {
        self.corners.iter().flatten().map(|&v| norm(sub(v, p))).fold(0.0, f64::max)
    }

    /// A point drawn uniformly by area, from three uniform numbers in [0, 1): the first picks
    /// the triangle (weighted by area), the other two the place in it (`sqrt` makes the
    /// barycentric draw uniform).
    pub fn point(&self, u: [f64; 3]) -> [f64; 3] {
        let target = u[0] * self.area();
        let i = self.cumulative.partition_point(|&c| c <= target).min(self.corners.len() - 1);
        let [a, b, c] = self.corners[i];
        let s = u[1].sqrt();
        let (wa, wb, wc) = (1.0 - s, s * (1.0 - u[2]), s * u[2]);
        [0, 1, 2].map(|d| wa * a[d] + wb * b[d] + wc * c[d])
    }
}
