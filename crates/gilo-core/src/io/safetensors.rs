//! Safetensors mixtures: tensors `weight [n, C]`, `mean [n, d]`, `cov [n, d, d]`, all F64
//! little-endian, with `dim`, `out_dim`, `channels` and the JSON `meta` in `__metadata__`.
//! Files holding several mixtures (hybrid operators) store each under a name prefix.

use super::{AtomicFile, check_chunk};
use crate::error::{GiloError, Result};
use crate::mixture::Mixture;
use safetensors::{Dtype, SafeTensors};
use serde_json::{Map, Value, json};
use std::io::Write;
use std::path::Path;

fn bad(msg: impl Into<String>) -> GiloError {
    GiloError::Format(msg.into())
}

const TENSORS: [&str; 3] = ["weight", "mean", "cov"];

/// The `__metadata__.format` tag of a mixture file.
pub(super) const MIXTURE_TAG: &str = "gilo-mixture";

/// A parsed safetensors file: its `__metadata__` strings and its tensors.
pub(super) struct Parsed<'a> {
    meta: std::collections::HashMap<String, String>,
    tensors: SafeTensors<'a>,
}

impl<'a> Parsed<'a> {
    /// The `__metadata__` string under `key`.
    pub(super) fn text(&self, key: &str) -> Option<&str> {
        self.meta.get(key).map(String::as_str)
    }

    /// The tensor `name`, if the file has it.
    pub(super) fn tensor(&self, name: &str) -> Option<safetensors::tensor::TensorView<'a>> {
        self.tensors.tensor(name).ok()
    }
}

/// Parses the header and checks `__metadata__.format`: it must be `tag` when present, and must be
/// present when `required`.
pub(super) fn open<'a>(bytes: &'a [u8], tag: &str, required: bool) -> Result<Parsed<'a>> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let meta = header.metadata().clone().ok_or_else(|| bad("missing __metadata__ (dim, channels)"))?;
    match meta.get("format") {
        Some(found) if found != tag => return Err(bad(format!("this is a \"{found}\" file, not a \"{tag}\" file"))),
        None if required => return Err(bad(format!("metadata lacks \"format\" (expected \"{tag}\")"))),
        _ => {}
    }
    let tensors = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    Ok(Parsed { meta, tensors })
}

/// Reads the mixture stored as tensors `{prefix}weight`, `{prefix}mean`, `{prefix}cov` with
/// metadata `{prefix}dim`, `{prefix}out_dim`, `{prefix}channels`, `{prefix}meta` (shape checks
/// only; the caller validates SPD).
pub(super) fn read_part(file: &Parsed<'_>, prefix: &str) -> Result<Mixture> {
    let meta = &file.meta;
    let field = |k: &str| -> Result<Option<usize>> {
        meta.get(&format!("{prefix}{k}"))
            .map(|v| v.parse::<usize>().map_err(|_| bad(format!("metadata \"{prefix}{k}\" is not an integer: {v}"))))
            .transpose()
    };
    let dim = field("dim")?.ok_or_else(|| bad(format!("metadata lacks \"{prefix}dim\"")))?;
    let channels = field("channels")?.unwrap_or(1);
    let mut m = Mixture::new(dim, channels)?;
    m.set_out_dim(field("out_dim")?)?;
    m.meta = read_meta(file, &format!("{prefix}meta"))?;
    let mut data = Vec::new();
    let mut n = None;
    for (name, tail) in TENSORS.iter().zip([vec![channels], vec![dim], vec![dim, dim]]) {
        let name = format!("{prefix}{name}");
        let t = file.tensors.tensor(&name).map_err(|_| bad(format!("missing tensor \"{name}\"")))?;
        if t.dtype() != Dtype::F64 {
            return Err(bad(format!("tensor \"{name}\" is {:?}, expected F64", t.dtype())));
        }
        let shape = t.shape();
        let rows = *shape.first().unwrap_or(&0);
        if shape.len() != 1 + tail.len() || shape[1..] != tail[..] || n.is_some_and(|n| n != rows) {
            return Err(bad(format!("tensor \"{name}\" has shape {shape:?}, expected [n, {tail:?}]")));
        }
        n = Some(rows);
        data.push(
            t.data().chunks_exact(8).map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8]))).collect::<Vec<_>>(),
        );
    }
    let n = n.unwrap_or(0);
    let (c, d) = (channels, dim);
    for i in 0..n {
        m.push(&data[0][i * c..(i + 1) * c], &data[1][i * d..(i + 1) * d], &data[2][i * d * d..(i + 1) * d * d])?;
    }
    Ok(m)
}

/// The JSON object stored as a string under metadata `key` (empty when absent).
pub(super) fn read_meta(file: &Parsed<'_>, key: &str) -> Result<Map<String, Value>> {
    file.meta.get(key).map_or(Ok(Map::new()), |s| {
        serde_json::from_str::<Value>(s)
            .ok()
            .and_then(|v| v.as_object().cloned())
            .ok_or_else(|| bad(format!("metadata \"{key}\" is not a JSON object")))
    })
}

/// Parses a safetensors mixture (shape checks only; the caller validates SPD).
pub(super) fn parse(bytes: &[u8]) -> Result<Mixture> {
    read_part(&open(bytes, MIXTURE_TAG, false)?, "")
}

/// A safetensors header under construction: F64 tensor entries laid out back to back, and the
/// `__metadata__` strings.
pub(super) struct Header {
    tensors: Map<String, Value>,
    metadata: Map<String, Value>,
    offset: usize,
}

impl Header {
    /// An empty header whose metadata carries `format = tag`.
    pub(super) fn new(tag: &str) -> Self {
        let mut metadata = Map::new();
        metadata.insert("format".into(), tag.into());
        Self { tensors: Map::new(), metadata, offset: 0 }
    }

    /// Adds the entries of an `n`-lobe mixture part as [`read_part`] reads them; its data must
    /// follow the data of earlier parts, as `weight`, `mean`, `cov`.
    pub(super) fn part(
        &mut self,
        prefix: &str,
        n: usize,
        dim: usize,
        out_dim: Option<usize>,
        channels: usize,
        meta: &Map<String, Value>,
    ) -> Result<()> {
        for (name, shape) in TENSORS.iter().zip([vec![n, channels], vec![n, dim], vec![n, dim, dim]]) {
            self.tensor(&format!("{prefix}{name}"), Dtype::F64, &shape);
        }
        self.metadata.insert(format!("{prefix}dim"), dim.to_string().into());
        if let Some(k) = out_dim {
            self.metadata.insert(format!("{prefix}out_dim"), k.to_string().into());
        }
        self.metadata.insert(format!("{prefix}channels"), channels.to_string().into());
        self.meta(&format!("{prefix}meta"), meta)
    }

    /// Adds the entry of tensor `name` of `dtype` and `shape`; its data must follow the data of
    /// the entries added before it.
    pub(super) fn tensor(&mut self, name: &str, dtype: Dtype, shape: &[usize]) {
        let bytes = dtype.size() * shape.iter().product::<usize>();
        let offsets = [self.offset, self.offset + bytes];
        self.tensors
            .insert(name.into(), json!({"dtype": format!("{dtype:?}"), "shape": shape, "data_offsets": offsets}));
        self.offset += bytes;
    }

    /// Stores `text` under metadata `key`.
    pub(super) fn text(&mut self, key: &str, text: String) {
        self.metadata.insert(key.into(), Value::String(text));
    }

    /// Stores `meta` as a JSON string under `key`.
    pub(super) fn meta(&mut self, key: &str, meta: &Map<String, Value>) -> Result<()> {
        let text = serde_json::to_string(meta).map_err(std::io::Error::from)?;
        self.metadata.insert(key.into(), Value::String(text));
        Ok(())
    }

    /// Writes the 8-byte header length and the header JSON, padded to a multiple of 8 bytes.
    pub(super) fn write(mut self, out: &mut impl Write) -> Result<()> {
        self.tensors.insert("__metadata__".into(), Value::Object(self.metadata));
        let mut text = serde_json::to_vec(&self.tensors).map_err(std::io::Error::from)?;
        while text.len() % 8 != 0 {
            text.push(b' ');
        }
        out.write_all(&(text.len() as u64).to_le_bytes())?;
        out.write_all(&text)?;
        Ok(())
    }
}

/// Writes values as F32 little-endian tensor data.
pub(super) fn write_f32s(out: &mut impl Write, values: &[f32]) -> Result<()> {
    for v in values {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

/// Writes values as F64 little-endian tensor data.
pub(super) fn write_f64s(out: &mut impl Write, values: &[f64]) -> Result<()> {
    for v in values {
        out.write_all(&v.to_le_bytes())?;
    }
    Ok(())
}

/// Streams each tensor to its own temporary file, then assembles header + data on finish.
pub(super) struct SafetensorsWriter {
    target: std::path::PathBuf,
    parts: Vec<AtomicFile>,
    dim: usize,
    out_dim: Option<usize>,
    channels: usize,
    len: usize,
}

impl SafetensorsWriter {
    pub(super) fn create(path: &Path, dim: usize, out_dim: Option<usize>, channels: usize) -> Result<Self> {
        let parts = TENSORS
            .iter()
            .map(|t| AtomicFile::create_tagged(path, &format!(".{t}")))
            .collect::<std::io::Result<Vec<_>>>()?;
        Ok(Self { target: path.to_path_buf(), parts, dim, out_dim, channels, len: 0 })
    }

    pub(super) fn push(&mut self, chunk: &Mixture) -> Result<()> {
        check_chunk(chunk, self.dim, self.channels)?;
        for (part, values) in self.parts.iter_mut().zip([chunk.weights(), chunk.means(), chunk.covs()]) {
            write_f64s(part, values)?;
        }
        self.len += chunk.len();
        Ok(())
    }

    pub(super) fn finish(mut self, meta: &Map<String, Value>) -> Result<()> {
        let mut header = Header::new(MIXTURE_TAG);
        header.part("", self.len, self.dim, self.out_dim, self.channels, meta)?;
        let mut out = AtomicFile::create(&self.target)?;
        header.write(&mut out)?;
        for part in &mut self.parts {
            let mut f = part.reopen_for_reading()?;
            std::io::copy(&mut f, &mut out)?;
        }
        out.commit()?;
        Ok(())
    }
}
