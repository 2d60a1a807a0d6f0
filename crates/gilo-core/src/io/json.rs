//! The JSON mixture format (an interface; see README.md):
//! `{"dim", "out_dim"?, "channels"?, "gaussians": [{"weight", "mean", "cov"}], "meta"?}`.
//! `weight` is a number when C = 1, otherwise an array of C numbers.

use super::{AtomicFile, check_chunk};
use crate::error::{GiloError, Result};
use crate::mixture::Mixture;
use serde_json::{Map, Value};
use std::io::Write;
use std::path::Path;

fn bad(msg: impl Into<String>) -> GiloError {
    GiloError::Format(msg.into())
}

fn as_usize(v: Option<&Value>, key: &str) -> Result<Option<usize>> {
    match v {
        None | Some(Value::Null) => Ok(None),
        Some(v) => v
            .as_u64()
            .map(|n| Some(n as usize))
            .ok_or_else(|| bad(format!("\"{key}\" must be a non-negative integer, found {v}"))),
    }
}

fn numbers(v: &Value, n: usize, what: &str) -> Result<Vec<f64>> {
    let arr = v.as_array().ok_or_else(|| bad(format!("{what} must be an array of {n} numbers")))?;
    if arr.len() != n {
        return Err(bad(format!("{what} has {} entries, expected {n}", arr.len())));
    }
    arr.iter().map(|x| x.as_f64().ok_or_else(|| bad(format!("{what} contains a non-number: {x}")))).collect()
}

/// Parses a file's bytes as JSON.
pub(super) fn parse_value(bytes: &[u8]) -> Result<Value> {
    serde_json::from_slice(bytes).map_err(|e| bad(format!("invalid JSON: {e}")))
}

/// Parses a JSON mixture (shape checks only; the caller validates SPD).
pub(super) fn parse(bytes: &[u8]) -> Result<Mixture> {
    from_value(&parse_value(bytes)?)
}

/// Parses one mixture object, the top level of a mixture file or a part of a larger file
/// (shape checks only; the caller validates SPD).
pub(super) fn from_value(root: &Value) -> Result<Mixture> {
    let obj = root.as_object().ok_or_else(|| bad("a mixture must be a JSON object"))?;
    let dim = as_usize(obj.get("dim"), "dim")?.ok_or_else(|| match obj.get("format") {
        Some(tag) => bad(format!("missing \"dim\": this is a {tag} file, not a mixture")),
        None => bad("missing \"dim\""),
    })?;
    let channels = as_usize(obj.get("channels"), "channels")?.unwrap_or(1);
    let mut m = Mixture::new(dim, channels)?;
    m.set_out_dim(as_usize(obj.get("out_dim"), "out_dim")?)?;
    let lobes = obj.get("gaussians").and_then(Value::as_array).ok_or_else(|| bad("missing \"gaussians\" array"))?;
    let mut cov = Vec::with_capacity(dim * dim);
    for (i, g) in lobes.iter().enumerate() {
        let field = |k: &str| g.get(k).ok_or_else(|| bad(format!("gaussian {i}: missing \"{k}\"")));
        let weight = match field("weight")? {
            Value::Number(n) if channels == 1 => {
                vec![n.as_f64().ok_or_else(|| bad(format!("gaussian {i}: bad weight")))?]
            }
            w @ Value::Array(_) => numbers(w, channels, &format!("gaussian {i}: weight"))?,
            w => return Err(bad(format!("gaussian {i}: weight must be {channels} number(s), found {w}"))),
        };
        let mean = numbers(field("mean")?, dim, &format!("gaussian {i}: mean"))?;
        let rows = field("cov")?
            .as_array()
            .filter(|r| r.len() == dim)
            .ok_or_else(|| bad(format!("gaussian {i}: cov must be {dim} rows of {dim} numbers")))?;
        cov.clear();
        for (r, row) in rows.iter().enumerate() {
            cov.extend(numbers(row, dim, &format!("gaussian {i}: cov row {r}"))?);
        }
        m.push(&weight, &mean, &cov).map_err(|e| bad(format!("gaussian {i}: {e}")))?;
    }
    if let Some(meta) = obj.get("meta") {
        m.meta = meta.as_object().cloned().ok_or_else(|| bad("\"meta\" must be an object"))?;
    }
    Ok(m)
}

/// Streams lobes into a JSON file, one lobe per line.
pub(super) struct JsonWriter {
    file: AtomicFile,
    dim: usize,
    channels: usize,
    first: bool,
}

fn write_numbers(w: &mut impl Write, values: &[f64]) -> Result<()> {
    w.write_all(b"[")?;
    for (k, v) in values.iter().enumerate() {
        if k > 0 {
            w.write_all(b", ")?;
        }
        serde_json::to_writer(&mut *w, v).map_err(std::io::Error::from)?;
    }
    w.write_all(b"]")?;
    Ok(())
}

/// Writes the opening of a mixture object, up to the start of its `gaussians` array.
fn write_head(w: &mut impl Write, dim: usize, out_dim: Option<usize>, channels: usize) -> Result<()> {
    write!(w, "{{\"dim\": {dim}, ")?;
    if let Some(k) = out_dim {
        write!(w, "\"out_dim\": {k}, ")?;
    }
    write!(w, "\"channels\": {channels},\n \"gaussians\": [")?;
    Ok(())
}

/// Writes every lobe of `chunk`, one per line; `first` tracks whether a separator is due.
fn write_lobes(w: &mut impl Write, chunk: &Mixture, first: &mut bool) -> Result<()> {
    for lobe in chunk.lobes() {
        w.write_all(if std::mem::take(first) { b"\n  {\"weight\": " } else { b",\n  {\"weight\": " })?;
        if chunk.channels() == 1 {
            serde_json::to_writer(&mut *w, &lobe.weight[0]).map_err(std::io::Error::from)?;
        } else {
            write_numbers(w, lobe.weight)?;
        }
        w.write_all(b", \"mean\": ")?;
        write_numbers(w, lobe.mean)?;
        w.write_all(b", \"cov\": [")?;
        for (r, row) in lobe.cov.chunks_exact(chunk.dim()).enumerate() {
            if r > 0 {
                w.write_all(b", ")?;
            }
            write_numbers(w, row)?;
        }
        w.write_all(b"]}")?;
    }
    Ok(())
}

/// Closes the `gaussians` array and writes `meta`, ending the mixture object.
fn write_tail(w: &mut impl Write, meta: &Map<String, Value>) -> Result<()> {
    w.write_all(b"\n ],\n \"meta\": ")?;
    serde_json::to_writer(&mut *w, meta).map_err(std::io::Error::from)?;
    w.write_all(b"}")?;
    Ok(())
}

/// Writes a whole mixture as one JSON object (the text of a mixture file, without its final
/// newline), for files that hold mixtures as parts.
pub(super) fn write_object(w: &mut impl Write, m: &Mixture) -> Result<()> {
    write_head(w, m.dim(), m.out_dim(), m.channels())?;
    write_lobes(w, m, &mut true)?;
    write_tail(w, &m.meta)
}

impl JsonWriter {
    pub(super) fn create(path: &Path, dim: usize, out_dim: Option<usize>, channels: usize) -> Result<Self> {
        let mut file = AtomicFile::create(path)?;
        write_head(&mut file, dim, out_dim, channels)?;
        Ok(Self { file, dim, channels, first: true })
    }

    pub(super) fn push(&mut self, chunk: &Mixture) -> Result<()> {
        check_chunk(chunk, self.dim, self.channels)?;
        write_lobes(&mut self.file, chunk, &mut self.first)
    }

    pub(super) fn finish(mut self, meta: &Map<String, Value>) -> Result<()> {
        write_tail(&mut self.file, meta)?;
        self.file.write_all(b"\n")?;
        self.file.commit()?;
        Ok(())
    }
}
