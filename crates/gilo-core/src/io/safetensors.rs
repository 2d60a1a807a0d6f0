//! Safetensors mixtures: tensors `weight [n, C]`, `mean [n, d]`, `cov [n, d, d]`, all F64
//! little-endian, with `dim`, `out_dim`, `channels` and the JSON `meta` in `__metadata__`.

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

/// Parses a safetensors mixture (shape checks only; the caller validates SPD).
pub(super) fn parse(bytes: &[u8]) -> Result<Mixture> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let meta = header.metadata().as_ref().ok_or_else(|| bad("missing __metadata__ (dim, channels)"))?;
    let field = |k: &str| -> Result<Option<usize>> {
        meta.get(k)
            .map(|v| v.parse::<usize>().map_err(|_| bad(format!("metadata \"{k}\" is not an integer: {v}"))))
            .transpose()
    };
    let dim = field("dim")?.ok_or_else(|| bad("metadata lacks \"dim\""))?;
    let channels = field("channels")?.unwrap_or(1);
    let mut m = Mixture::new(dim, channels)?;
    m.set_out_dim(field("out_dim")?)?;
    if let Some(s) = meta.get("meta") {
        m.meta = serde_json::from_str::<Value>(s)
            .ok()
            .and_then(|v| v.as_object().cloned())
            .ok_or_else(|| bad("metadata \"meta\" is not a JSON object"))?;
    }
    let tensors = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let mut data = Vec::new();
    let mut n = None;
    for (name, tail) in TENSORS.iter().zip([vec![channels], vec![dim], vec![dim, dim]]) {
        let t = tensors.tensor(name).map_err(|_| bad(format!("missing tensor \"{name}\"")))?;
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
            for v in values {
                part.write_all(&v.to_le_bytes())?;
            }
        }
        self.len += chunk.len();
        Ok(())
    }

    pub(super) fn finish(mut self, meta: &Map<String, Value>) -> Result<()> {
        let (n, c, d) = (self.len, self.channels, self.dim);
        let shapes = [vec![n, c], vec![n, d], vec![n, d, d]];
        let mut header = Map::new();
        let mut offset = 0usize;
        for (name, shape) in TENSORS.iter().zip(&shapes) {
            let bytes = 8 * shape.iter().product::<usize>();
            header.insert(
                (*name).into(),
                json!({"dtype": "F64", "shape": shape, "data_offsets": [offset, offset + bytes]}),
            );
            offset += bytes;
        }
        let mut m = Map::new();
        m.insert("format".into(), "gilo-mixture".into());
        m.insert("dim".into(), d.to_string().into());
        if let Some(k) = self.out_dim {
            m.insert("out_dim".into(), k.to_string().into());
        }
        m.insert("channels".into(), c.to_string().into());
        m.insert("meta".into(), Value::String(serde_json::to_string(meta).map_err(std::io::Error::from)?));
        header.insert("__metadata__".into(), Value::Object(m));
        let mut text = serde_json::to_vec(&header).map_err(std::io::Error::from)?;
        while text.len() % 8 != 0 {
            text.push(b' ');
        }
        let mut out = AtomicFile::create(&self.target)?;
        out.write_all(&(text.len() as u64).to_le_bytes())?;
        out.write_all(&text)?;
        for part in &mut self.parts {
            let mut f = part.reopen_for_reading()?;
            std::io::copy(&mut f, &mut out)?;
        }
        out.commit()?;
        Ok(())
    }
}
