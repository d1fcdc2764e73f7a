//! Writing files atomically: a temporary file beside the target, flushed to disk, then renamed
//! over it (a rename within one folder replaces the file in one step), and the folder flushed,
//! so that a crash or a power loss leaves the old file or the new one, never a truncated one.
//! The `atomic-write-file` crate does each step; this module adds the rules for what the path
//! names. [`SetNetwork::save`](crate::SetNetwork::save) writes through it.
//!
//! A path that names something other than a regular file (`/dev/null`, a pipe, a terminal) is
//! written in place: replacing a device by a file would break it for every other program. A
//! symbolic link is followed, and the file it points to is replaced.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("dme-atomic-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! dme::atomic::write(&dir.join("a.json"), b"{}")?;
//! assert_eq!(std::fs::read(dir.join("a.json"))?, b"{}");
//! # std::fs::remove_dir_all(dir)?;
//! # Ok::<(), std::io::Error>(())
//! ```

use atomic_write_file::AtomicWriteFile;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically, by the module's rules.
pub fn write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// Where an atomic write goes: the regular file (or the one a link points to) to replace, or
/// `None` for a device or pipe, written in place.
fn destination(path: &Path) -> std::io::Result<Option<PathBuf>> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() && !m.is_dir() => Ok(None),
        Ok(_) if std::fs::symlink_metadata(path)?.file_type().is_symlink() => {
            Ok(Some(std::fs::canonicalize(path)?))
        }
        _ => Ok(Some(path.to_path_buf())),
    }
}

/// Streams a file into place atomically: [`write()`] for output too large to hold twice (a GIF,
/// a trace). Dropped without [`AtomicFile::commit`], it leaves `path` as it was.
pub struct AtomicFile {
    out: Output,
}

enum Output {
    Replace(BufWriter<AtomicWriteFile>),
    InPlace(BufWriter<std::fs::File>),
}

impl AtomicFile {
    /// Starts writing `path`'s replacement.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let out = match destination(path)? {
            Some(target) => Output::Replace(BufWriter::new(AtomicWriteFile::open(target)?)),
            None => {
                Output::InPlace(BufWriter::new(std::fs::OpenOptions::new().write(true).open(path)?))
            }
        };
        Ok(AtomicFile { out })
    }

    /// Puts the written file in place.
    pub fn commit(self) -> std::io::Result<()> {
        match self.out {
            Output::Replace(w) => w.into_inner().map_err(|e| e.into_error())?.commit(),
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
    /// Flushes the buffer into the temporary file (or the device); only
    /// [`AtomicFile::commit`] puts the file in place.
    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.out {
            Output::Replace(w) => w.flush(),
            Output::InPlace(w) => w.flush(),
        }
    }
}

/// Flushes the folder holding `path` to disk (its entries: a rename or a new file in it), as
/// [`write()`] does for its own rename; for a swap of two renames. Only Unix can open a folder
/// for that; elsewhere a rename is as durable as the platform makes it.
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
