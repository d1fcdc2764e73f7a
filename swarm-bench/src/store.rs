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

use std::io::Write;
use std::path::Path;

/// Writes `bytes` to `path` atomically, by the rules of [`dme::atomic`] (a symbolic link is
/// followed; a device or pipe is written in place).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes)?;
    f.commit()
}

/// [`dme::atomic::AtomicFile`] with the crash tests' point between writing and renaming.
pub struct AtomicFile {
    inner: dme::atomic::AtomicFile,
    name: String,
}

impl AtomicFile {
    /// Starts writing `path`'s replacement.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let name = path.file_name().map_or(String::new(), |n| n.to_string_lossy().into_owned());
        Ok(AtomicFile { inner: dme::atomic::AtomicFile::create(path)?, name })
    }

    /// Puts the written file in place.
    pub fn commit(mut self) -> std::io::Result<()> {
        self.inner.flush()?;
        crate::crash::crash_point(&format!("before-rename:{}", self.name));
        self.inner.commit()
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}
