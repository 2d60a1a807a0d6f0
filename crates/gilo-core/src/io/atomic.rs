//! Atomic file creation: write to a temporary sibling, then rename.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A file that appears at its target path only when [`AtomicFile::commit`] succeeds.
///
/// The temporary file lives in the same folder (so the rename is atomic on one filesystem) and is
/// removed if the value is dropped uncommitted.
pub struct AtomicFile {
    writer: Option<BufWriter<File>>,
    temp: PathBuf,
    target: PathBuf,
}

fn gone() -> std::io::Error {
    std::io::Error::other("atomic file already committed")
}

impl AtomicFile {
    /// Creates the temporary file `.<name>.<tag>.tmp-<pid>` beside `target`.
    pub fn create(target: &Path) -> std::io::Result<Self> {
        Self::create_tagged(target, "")
    }

    /// Like [`AtomicFile::create`], with a tag that keeps several temporaries for one target apart.
    pub(crate) fn create_tagged(target: &Path, tag: &str) -> std::io::Result<Self> {
        let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let temp = target.with_file_name(format!(".{name}{tag}.tmp-{}", std::process::id()));
        let file = File::create(&temp)?;
        Ok(Self { writer: Some(BufWriter::with_capacity(1 << 20, file)), temp, target: target.to_path_buf() })
    }

    /// Flushes the buffer and reopens the temporary file for reading (it stays uncommitted).
    pub(crate) fn reopen_for_reading(&mut self) -> std::io::Result<File> {
        self.flush()?;
        File::open(&self.temp)
    }

    /// Flushes, syncs and renames the file into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let writer = self.writer.take().ok_or_else(gone)?;
        let file = writer.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        std::fs::rename(&self.temp, &self.target)
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer.as_mut().ok_or_else(gone)?.write(buf)
    }
    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        self.writer.as_mut().ok_or_else(gone)?.write_all(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.writer.as_mut().ok_or_else(gone)?.flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.writer.take().is_some() {
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// Writes `bytes` to `path` through an [`AtomicFile`] (temporary sibling, fsync, rename), so the
/// file appears whole or not at all; errors name `path`.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> crate::Result<()> {
    let write = || -> std::io::Result<()> {
        let mut file = AtomicFile::create(path)?;
        file.write_all(bytes)?;
        file.commit()
    };
    write().map_err(|e| crate::GiloError::Io(e).in_file(path))
}
