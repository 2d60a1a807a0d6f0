//! Mixture files, chosen by extension: `.json` (the interchange format) and `.safetensors`
//! (large mixtures), and hybrid operator files ([`read_hybrid`], [`write_hybrid`]) likewise.
//! Reference files ([`ReferenceSet`]) hold the slices of a precomputed reference, whole or
//! as one [`Shard`] of a sharded run ([`merge_references`]).
//! Both round-trip every f64 exactly. Writes are atomic: data goes to a temporary file in the
//! target's folder, which is renamed over the target only on success.

mod atomic;
mod hybrid;
mod json;
mod reference_merge;
mod reference_set;
mod safetensors;
mod shard;

pub use atomic::{AtomicFile, write_atomically};
pub use hybrid::{HYBRID_TAG, read_hybrid, write_hybrid};
pub use reference_merge::{merge_reference_files, merge_references};
pub use reference_set::{REFERENCE_TAG, ReferenceSet, SliceLayout};
pub use shard::Shard;

use crate::error::{GiloError, Result};
use crate::mixture::Mixture;
use serde_json::{Map, Value};
use std::path::Path;

/// The on-disk formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `{"dim", "out_dim", "channels", "gaussians": [{"weight", "mean", "cov"}], "meta"}`.
    Json,
    /// Tensors `weight [n, C]`, `mean [n, d]`, `cov [n, d, d]` in F64, header metadata.
    Safetensors,
}

impl Format {
    /// The format named by a path's extension.
    pub fn from_path(path: &Path) -> Result<Self> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("json") => Ok(Format::Json),
            Some("safetensors") => Ok(Format::Safetensors),
            _ => Err(GiloError::InvalidArgument("unknown mixture file extension (use .json or .safetensors)".into())
                .in_file(path)),
        }
    }
}

/// Reads and validates a mixture (dims, finiteness, SPD); errors name the file.
pub fn read_mixture(path: &Path) -> Result<Mixture> {
    let format = Format::from_path(path)?;
    let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
    let m = match format {
        Format::Json => json::parse(&bytes),
        Format::Safetensors => safetensors::parse(&bytes),
    }
    .and_then(|m| m.validate().map(|()| m))
    .map_err(|e| e.in_file(path))?;
    Ok(m)
}

/// Writes a whole mixture atomically.
pub fn write_mixture(path: &Path, m: &Mixture) -> Result<()> {
    let mut w = MixtureWriter::create(path, m.dim(), m.out_dim(), m.channels())?;
    w.push(m)?;
    w.finish(&m.meta)
}

/// A streaming mixture writer: lobes are pushed in chunks and the file appears, complete, only
/// on [`MixtureWriter::finish`]. Dropping it unfinished leaves no file behind.
pub struct MixtureWriter {
    inner: WriterImpl,
    path: std::path::PathBuf,
}

enum WriterImpl {
    Json(json::JsonWriter),
    Safetensors(safetensors::SafetensorsWriter),
}

impl MixtureWriter {
    /// Starts writing a mixture with the given shape to `path`.
    pub fn create(path: &Path, dim: usize, out_dim: Option<usize>, channels: usize) -> Result<Self> {
        let shape = Mixture::new(dim, channels).and_then(|mut m| m.set_out_dim(out_dim).map(|()| m));
        let located = |e: GiloError| e.in_file(path);
        shape.map_err(located)?;
        let inner = match Format::from_path(path)? {
            Format::Json => WriterImpl::Json(json::JsonWriter::create(path, dim, out_dim, channels).map_err(located)?),
            Format::Safetensors => WriterImpl::Safetensors(
                safetensors::SafetensorsWriter::create(path, dim, out_dim, channels).map_err(located)?,
            ),
        };
        Ok(Self { inner, path: path.to_path_buf() })
    }

    /// Appends every lobe of `chunk` (which must have the writer's shape and finite values).
    pub fn push(&mut self, chunk: &Mixture) -> Result<()> {
        if let Some(v) = chunk.weights().iter().chain(chunk.means()).chain(chunk.covs()).find(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite(format!("refusing to write the value {v}")).in_file(&self.path));
        }
        match &mut self.inner {
            WriterImpl::Json(w) => w.push(chunk),
            WriterImpl::Safetensors(w) => w.push(chunk),
        }
        .map_err(|e| e.in_file(&self.path))
    }

    /// Writes the metadata and moves the finished file into place.
    pub fn finish(self, meta: &Map<String, Value>) -> Result<()> {
        let path = self.path;
        match self.inner {
            WriterImpl::Json(w) => w.finish(meta),
            WriterImpl::Safetensors(w) => w.finish(meta),
        }
        .map_err(|e| e.in_file(&path))
    }
}

/// Checks a chunk's shape against the writer's.
fn check_chunk(chunk: &Mixture, dim: usize, channels: usize) -> Result<()> {
    if chunk.dim() != dim || chunk.channels() != channels {
        return Err(GiloError::Dimension(format!(
            "chunk is {}-d with {} channels, file is {dim}-d with {channels}",
            chunk.dim(),
            chunk.channels()
        )));
    }
    Ok(())
}
