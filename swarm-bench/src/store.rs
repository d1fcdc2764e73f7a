//! How run and experiment files are written: atomically, so that a crash leaves either the old
//! file or the new one, never a truncated one.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("store-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! swarm_bench::store::write_atomic(&dir.join("a.json"), b"{}")?;
//! assert_eq!(std::fs::read(dir.join("a.json"))?, b"{}");
//! # std::fs::remove_dir_all(dir)?;
//! # Ok::<(), std::io::Error>(())
//! ```

use atomic_write_file::AtomicWriteFile;
use std::io::Write;
use std::path::Path;

/// Writes `bytes` to a temporary file beside `path`, flushes it to disk, renames it over `path`
/// (a rename within one folder replaces the file in one step) and flushes the folder, so that
/// the rename itself survives a power loss (the `atomic-write-file` crate does each step).
///
/// A path that names something other than a regular file (`/dev/null`, a pipe, a terminal) is
/// written in place: replacing a device by a file would break it for every other program. A
/// symbolic link is followed, and the file it points to is replaced.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// Where an atomic write goes: the regular file (or the one a link points to) to replace, or
/// a device or pipe to write in place.
fn destination(path: &Path) -> std::io::Result<Option<std::path::PathBuf>> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() && !m.is_dir() => Ok(None),
        Ok(_) if std::fs::symlink_metadata(path)?.file_type().is_symlink() => Ok(Some(std::fs::canonicalize(path)?)),
        _ => Ok(Some(path.to_path_buf())),
    }
}

/// Streams a file into place atomically: [`write_atomic`] for output too large to hold twice
/// (a GIF, a trace). Dropped without [`AtomicFile::commit`], it leaves `path` as it was. A
/// device or pipe is written in place, as [`write_atomic`] says.
pub struct AtomicFile {
    out: Output,
    name: String,
}

enum Output {
    Replace(std::io::BufWriter<AtomicWriteFile>),
    InPlace(std::io::BufWriter<std::fs::File>),
}

impl AtomicFile {
    /// Starts writing `path`'s replacement.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let name = path.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
        let out = match destination(path)? {
            Some(target) => Output::Replace(std::io::BufWriter::new(AtomicWriteFile::open(target)?)),
            None => Output::InPlace(std::io::BufWriter::new(std::fs::OpenOptions::new().write(true).open(path)?)),
        };
        Ok(AtomicFile { out, name })
    }

    /// Puts the written file in place.
    pub fn commit(self) -> std::io::Result<()> {
        match self.out {
            Output::Replace(w) => {
                let f = w.into_inner().map_err(|e| e.into_error())?;
                crate::crash::crash_point(&format!("before-rename:{}", self.name));
                f.commit()
            }
            Output::InPlace(mut w) => w.flush(),
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.out {
            Output::Replace(w) => w.write(buf),
            Output::InPlace(w) => w.write(buf),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.out {
            Output::Replace(w) => w.flush(),
            Output::InPlace(w) => w.flush(),
        }
    }
}

/// Flushes the folder holding `path` to disk (its entries: a rename or a new file in it), as
/// [`write_atomic`] does for its own rename; for the checkpoint folder's swap. Only Unix can
/// open a folder for that; elsewhere a rename is as durable as the platform makes it.
pub fn sync_dir(path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        std::fs::File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        Ok(())
    }
}
