//! ModelNet-style dataset folders: `ROOT/CLASS/train/*.off|*.ply` and `ROOT/CLASS/test/...`,
//! one folder per class (hidden folders such as `.cache` are skipped). [`write_synthetic`]
//! writes the synthetic shapes in this layout; [`FolderDataset`] reads any such folder, so
//! ModelNet10 or ModelNet40 (as unpacked from the Princeton archive) work as they are.
//!
//! Sampling every mesh of a split takes a while, so [`FolderDataset::load`] keeps the clouds in
//! one cache file per split and settings: `CACHE/SPLIT-KEY.safetensors`, where `KEY` is a BLAKE3
//! hash of every file's relative path and content, the sampler settings, the point count and the
//! seed. Any change to a file or a setting gives another key, so a cache is never stale; the
//! file is written atomically, and a damaged one is reported and sampled again.
//!
//! ```
//! use swarm_bench::pointcloud::{write_synthetic, CloudParams, FolderDataset, PointCount};
//! let root = std::env::temp_dir().join(format!("folder-doc-{}", std::process::id()));
//! let sampler = CloudParams { resolution: 8, ..CloudParams::default() }.check()?;
//! write_synthetic(&root, &sampler, 2, 1, 3)?;
//! let ds = FolderDataset::scan(&root)?;
//! assert_eq!((ds.classes.len(), ds.files("train").len(), ds.files("test").len()), (8, 16, 8));
//! let cache = root.join(".cache");
//! let test = ds.load("test", &sampler, PointCount::Fixed(64), 1, Some(&cache))?;
//! let again = ds.load("test", &sampler, PointCount::Fixed(64), 1, Some(&cache))?; // cached
//! assert_eq!(test, again);
//! # std::fs::remove_dir_all(&root).unwrap();
//! # Ok::<(), swarm_bench::pointcloud::PointCloudError>(())
//! ```

use super::dataset::{stream, CloudSet, PointCount};
use super::mesh::Surface;
use super::sample::{CloudSampler, MAX_POINTS};
use super::shapes::ShapeClass;
use super::{io_err, off, parse_mesh, ply, PointCloudError};
use ndarray::Array2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The split folders a class folder may hold.
pub const SPLITS: [&str; 2] = ["train", "test"];
/// The most clouds one cache file may hold.
pub const MAX_CACHED_CLOUDS: usize = 1 << 20;

/// Writes `train` and `test` synthetic shapes per class under `root`, as meshes: three of every
/// four as OFF, every fourth as PLY (ASCII, binary little-endian and big-endian in turn).
/// Returns the number of files written.
pub fn write_synthetic(
    root: &Path,
    sampler: &CloudSampler,
    train: usize,
    test: usize,
    seed: u64,
) -> Result<usize, PointCloudError> {
    let mut jobs = Vec::new();
    for (c, class) in ShapeClass::ALL.iter().enumerate() {
        for (s, (split, count)) in [("train", train), ("test", test)].into_iter().enumerate() {
            let dir = root.join(class.name()).join(split);
            std::fs::create_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
            jobs.extend((0..count).map(|i| (c, s, dir.clone(), i)));
        }
    }
    jobs.par_iter().try_for_each(|(c, s, dir, i)| {
        let class = ShapeClass::ALL[*c];
        // the test shapes come from other streams than the training shapes
        let mesh = sampler.synthetic_mesh(class, &mut stream(seed, c * 2 + s, *i));
        let (ext, bytes) = match i % 4 {
            3 => (
                "ply",
                ply::to_bytes(
                    &mesh,
                    [ply::Encoding::Ascii, ply::Encoding::LittleEndian, ply::Encoding::BigEndian]
                        [i / 4 % 3],
                ),
            ),
            _ => ("off", off::to_bytes(&mesh)),
        };
        let path = dir.join(format!("{}_{:04}.{ext}", class.name(), i + 1));
        crate::store::write_atomic(&path, &bytes).map_err(|e| io_err(&path, e))
    })?;
    Ok(jobs.len())
}

/// A ModelNet-style folder: its classes and the mesh files of each split.
#[derive(Clone, Debug)]
pub struct FolderDataset {
    /// The folder.
    pub root: PathBuf,
    /// The class names (the class folders, sorted).
    pub classes: Vec<String>,
    files: Vec<(String, usize, PathBuf)>,
}

fn read_dir_sorted(dir: &Path) -> Result<Vec<PathBuf>, PointCloudError> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| io_err(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|e| io_err(dir, e)))
        .collect::<Result<_, _>>()?;
    v.sort();
    Ok(v)
}

fn is_hidden(p: &Path) -> bool {
    p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with('.'))
}

impl FolderDataset {
    /// Lists the classes and mesh files under `root`.
    pub fn scan(root: &Path) -> Result<Self, PointCloudError> {
        let folder =
            |what: String| PointCloudError::Folder { path: root.display().to_string(), what };
        let mut classes = Vec::new();
        let mut files = Vec::new();
        for class_dir in read_dir_sorted(root)?.into_iter().filter(|p| p.is_dir() && !is_hidden(p))
        {
            let name = class_dir.file_name().and_then(|n| n.to_str()).ok_or_else(|| {
                folder(format!("{}: a class folder name that is not UTF-8", class_dir.display()))
            })?;
            let c = classes.len();
            let mut any = false;
            for split in SPLITS {
                let dir = class_dir.join(split);
                if !dir.is_dir() {
                    continue;
                }
                for f in read_dir_sorted(&dir)? {
                    let ext = f.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
                    if matches!(ext.as_deref(), Some("off" | "ply")) && !is_hidden(&f) {
                        let rel = f.strip_prefix(root).expect("listed under root").to_path_buf();
                        files.push((split.to_string(), c, rel));
                        any = true;
                    }
                }
            }
            if any {
                classes.push(name.to_string());
            }
        }
        if classes.is_empty() {
            return Err(folder(
                "no class folder holds train/ or test/ with .off or .ply files \
                (expected ROOT/CLASS/train/*.off)"
                    .into(),
            ));
        }
        Ok(FolderDataset { root: root.to_path_buf(), classes, files })
    }

    /// The files of a split, relative to the root.
    pub fn files(&self, split: &str) -> Vec<&Path> {
        self.files.iter().filter(|f| f.0 == split).map(|f| f.2.as_path()).collect()
    }

    /// The clouds of `split`: `points` points per file, drawn area-uniformly from its surface
    /// with a random stream keyed by the file's content and `seed`. With `cache`, the clouds
    /// are read from (or written to) a cache file in that folder.
    pub fn load(
        &self,
        split: &str,
        sampler: &CloudSampler,
        points: PointCount,
        seed: u64,
        cache: Option<&Path>,
    ) -> Result<CloudSet, PointCloudError> {
        points.validate()?;
        let entries: Vec<&(String, usize, PathBuf)> =
            self.files.iter().filter(|f| f.0 == split).collect();
        if entries.is_empty() {
            return Err(PointCloudError::Folder {
                path: self.root.display().to_string(),
                what: format!("no files in any CLASS/{split}/"),
            });
        }
        // a first pass hashes every file (holding one file per thread, not the whole split)
        let read = |rel: &Path| {
            let path = self.root.join(rel);
            std::fs::read(&path).map_err(|e| io_err(&path, e))
        };
        let hashes: Vec<blake3::Hash> = entries
            .par_iter()
            .map(|(_, _, rel)| Ok(blake3::hash(&read(rel)?)))
            .collect::<Result<_, PointCloudError>>()?;
        let settings = serde_json::json!({ "format": 1, "sampler": sampler.params(), "points":
            points, "seed": seed })
        .to_string();
        let mut key = blake3::Hasher::new();
        key.update(settings.as_bytes());
        for ((_, c, rel), hash) in entries.iter().zip(&hashes) {
            key.update(self.classes[*c].as_bytes())
                .update(b"/")
                .update(rel.to_string_lossy().as_bytes())
                .update(b"\0")
                .update(hash.as_bytes());
        }
        let key = key.finalize().to_hex().to_string();
        let cache_file = cache.map(|dir| dir.join(format!("{split}-{}.safetensors", &key[..16])));
        if let Some(file) = &cache_file {
            if file.exists() {
                match read_cache(file, &key) {
                    Ok(set) if set.len() == entries.len() => return Ok(set),
                    Ok(_) => eprintln!(
                        "cache file {}: holds another number of clouds; sampling again",
                        file.display()
                    ),
                    Err(e) => eprintln!("{e}; sampling again"),
                }
            }
        }
        let clouds = entries
            .par_iter()
            .zip(&hashes)
            .map(|((_, _, rel), hash)| {
                let path = self.root.join(rel);
                let bytes = read(rel)?;
                if blake3::hash(&bytes) != *hash {
                    return Err(PointCloudError::Folder {
                        path: path.display().to_string(),
                        what: "changed while the dataset was read".into(),
                    });
                }
                let mesh = parse_mesh(&bytes, &path)?;
                let surface = Surface::new(&mesh, &path.display().to_string())?;
                let mut seed_bytes = *blake3::Hasher::new()
                    .update(hash.as_bytes())
                    .update(&seed.to_le_bytes())
                    .finalize()
                    .as_bytes();
                seed_bytes[0] ^= 1; // a stream apart from any other use of the content hash
                let mut rng = ChaCha8Rng::from_seed(seed_bytes);
                let n = points.draw(&mut rng);
                sampler.sample(&surface, n, &mut rng)
            })
            .collect::<Result<Vec<Array2<f32>>, PointCloudError>>()?;
        let set = CloudSet {
            clouds,
            labels: entries.iter().map(|e| e.1).collect(),
            classes: self.classes.clone(),
        };
        if let (Some(file), Some(dir)) = (&cache_file, cache) {
            std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
            crate::store::write_atomic(file, &cache_bytes(&set, &key)?)
                .map_err(|e| io_err(file, e))?;
        }
        Ok(set)
    }
}

fn to_bytes_u32(v: impl Iterator<Item = usize>) -> Vec<u8> {
    v.flat_map(|x| (x as u32).to_le_bytes()).collect()
}

/// The bytes of a cache file holding `set` under `key`.
pub fn cache_bytes(set: &CloudSet, key: &str) -> Result<Vec<u8>, PointCloudError> {
    let points: Vec<u8> =
        set.clouds.iter().flat_map(|c| c.iter().flat_map(|v| v.to_le_bytes())).collect();
    let rows: usize = set.clouds.iter().map(|c| c.nrows()).sum();
    let lengths = to_bytes_u32(set.clouds.iter().map(|c| c.nrows()));
    let labels = to_bytes_u32(set.labels.iter().copied());
    let n = set.len();
    fn view(
        dtype: Dtype,
        shape: Vec<usize>,
        data: &[u8],
    ) -> Result<TensorView<'_>, PointCloudError> {
        TensorView::new(dtype, shape, data)
            .map_err(|e| PointCloudError::Cache { path: "(new)".into(), what: e.to_string() })
    }
    let tensors = vec![
        ("labels", view(Dtype::U32, vec![n], &labels)?),
        ("lengths", view(Dtype::U32, vec![n], &lengths)?),
        ("points", view(Dtype::F32, vec![rows, 3], &points)?),
    ];
    let meta = HashMap::from([
        ("key".to_string(), key.to_string()),
        ("classes".to_string(), serde_json::to_string(&set.classes).expect("strings serialise")),
    ]);
    safetensors::serialize(tensors, Some(meta))
        .map_err(|e| PointCloudError::Cache { path: "(new)".into(), what: e.to_string() })
}

/// Reads a cache file, checking everything before trusting it: the key, the tensors' types and
/// shapes, lengths that add up to the points, labels that name a class, finite coordinates.
pub fn read_cache(path: &Path, key: &str) -> Result<CloudSet, PointCloudError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    parse_cache(&bytes, key)
        .map_err(|what| PointCloudError::Cache { path: path.display().to_string(), what })
}

/// [`read_cache`] on bytes; the error says what is wrong.
pub fn parse_cache(bytes: &[u8], key: &str) -> Result<CloudSet, String> {
    let st = safetensors::SafeTensors::deserialize(bytes)
        .map_err(|e| format!("not a cache file ({e})"))?;
    let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| e.to_string())?;
    let meta = meta.metadata().clone().unwrap_or_default();
    if meta.get("key").map(String::as_str) != Some(key) {
        return Err("made from other files or settings (its key differs)".into());
    }
    let classes: Vec<String> = serde_json::from_str(meta.get("classes").ok_or("no class names")?)
        .map_err(|e| format!("class names: {e}"))?;
    let tensor = |name: &str, dtype: Dtype| {
        let t = st.tensor(name).map_err(|_| format!("no tensor {name}"))?;
        if t.dtype() != dtype {
            return Err(format!("tensor {name} is {:?}, not {dtype:?}", t.dtype()));
        }
        Ok(t)
    };
    let (labels, lengths, points) = (
        tensor("labels", Dtype::U32)?,
        tensor("lengths", Dtype::U32)?,
        tensor("points", Dtype::F32)?,
    );
    let n = labels.shape().first().copied().unwrap_or(0);
    if labels.shape() != [n] || lengths.shape() != [n] || n > MAX_CACHED_CLOUDS {
        return Err(format!(
            "labels {:?} and lengths {:?} do not describe one list of at most 2^20 clouds",
            labels.shape(),
            lengths.shape()
        ));
    }
    let u32s = |t: &TensorView| {
        t.data()
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4 bytes")) as usize)
            .collect::<Vec<_>>()
    };
    let (labels, lengths) = (u32s(&labels), u32s(&lengths));
    if let Some(l) = labels.iter().find(|&&l| l >= classes.len()) {
        return Err(format!("label {l}, but there are {} classes", classes.len()));
    }
    if lengths.iter().any(|&l| l == 0 || l > MAX_POINTS) {
        return Err("a cloud length of 0 or above 2^24".into());
    }
    let rows: usize = lengths.iter().sum();
    if points.shape() != [rows, 3] {
        return Err(format!("points are {:?}, the lengths add up to [{rows}, 3]", points.shape()));
    }
    let values: Vec<f32> = points
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
        .collect();
    if values.iter().any(|v| !v.is_finite()) {
        return Err("a non-finite coordinate".into());
    }
    let mut clouds = Vec::with_capacity(n);
    let mut at = 0;
    for &l in &lengths {
        clouds.push(
            Array2::from_shape_vec((l, 3), values[at * 3..(at + l) * 3].to_vec())
                .expect("lengths checked"),
        );
        at += l;
    }
    Ok(CloudSet { clouds, labels, classes })
}
