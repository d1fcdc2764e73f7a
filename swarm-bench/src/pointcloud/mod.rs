//! Point clouds: surfaces sampled into unordered sets of 3-D points, the other natural input
//! of M-embeddings. The data flows through the files in this order:
//!
//! - `mesh.rs`: a polygon mesh as a file holds it ([`Mesh`]), and its surface as area-weighted
//!   triangles ([`Surface`]);
//! - [`off`] and [`ply`]: the two mesh formats of shape datasets such as ModelNet;
//! - `shapes.rs`: eight synthetic surface classes with documented parameter ranges
//!   ([`ShapeClass`]);
//! - `sample.rs`: area-uniform sampling, normalisation to the unit sphere, jitter
//!   ([`CloudSampler`]);
//! - `dataset.rs`: labelled clouds (synthetic ones seeded per cloud) and their batches as dme
//!   network input ([`CloudSet`]);
//! - `folder.rs`: ModelNet-style dataset folders, written and read, with a content-keyed cache
//!   ([`FolderDataset`]).

// Each item is defined in one of these modules and public here, its one path; the two mesh
// formats keep their modules, whose functions share names.
mod dataset;
mod folder;
mod mesh;
pub mod off;
pub mod ply;
mod sample;
mod shapes;

pub use dataset::{CloudSet, PointCount, SET_NAME};
pub use folder::{
    cache_bytes, parse_cache, read_cache, write_synthetic, FolderDataset, MAX_CACHED_CLOUDS, SPLITS,
};
pub use mesh::{Location, Mesh, MeshError, Surface, MAX_FACE_VERTICES, MAX_MESH_ELEMENTS};
pub use sample::{CloudParams, CloudSampler, MAX_POINTS, MAX_RESOLUTION};
pub use shapes::ShapeClass;

use std::path::Path;

/// Why a point-cloud operation failed.
#[derive(Debug, thiserror::Error)]
pub enum PointCloudError {
    /// A mesh file is malformed or unreadable.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// A setting is out of range.
    #[error("{name} = {value}: {why}")]
    Param {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: String,
        /// The rule it breaks.
        why: &'static str,
    },
    /// A dataset folder is not laid out as `CLASS/train|test/FILE`.
    #[error("{path}: {what}")]
    Folder {
        /// The folder or file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// A cache file is damaged or of another version.
    #[error("cache file {path}: {what}")]
    Cache {
        /// The file.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// A dme error (building the network input).
    #[error(transparent)]
    Dme(#[from] dme::Error),
}

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> PointCloudError {
    PointCloudError::Io { path: path.display().to_string(), source }
}

/// Reads a mesh file by its extension (`.off` or `.ply`, any case).
pub fn read_mesh(path: &Path) -> Result<Mesh, PointCloudError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    Ok(parse_mesh(&bytes, path)?)
}

/// Parses a mesh file's bytes by the extension of `path`.
pub fn parse_mesh(bytes: &[u8], path: &Path) -> Result<Mesh, MeshError> {
    let name = path.display().to_string();
    match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("off") => off::parse(bytes, &name),
        Some("ply") => ply::parse(bytes, &name),
        _ => Err(MeshError::Format { file: name }),
    }
}
