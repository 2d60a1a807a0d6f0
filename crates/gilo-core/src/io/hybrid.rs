//! Hybrid operator files (MATH.md §7), chosen by extension like mixture files and written
//! atomically:
//!
//! - `.json`: `{"format": "gilo-hybrid-operator-1", "off": <mixture>, "diag": <mixture>,
//!   "meta": {...}}`, where each part is an object of the JSON mixture format.
//! - `.safetensors`: F64 tensors `off.weight [n, C]`, `off.mean [n, 2]`, `off.cov [n, 2, 2]` and
//!   `diag.weight`, `diag.mean`, `diag.cov` (an empty part has `n = 0`), with `format`,
//!   `off.dim`, `off.out_dim`, `off.channels`, `off.meta`, `diag.…` and `meta` in `__metadata__`.
//!
//! Both round-trip every f64 exactly. A plain mixture file read as a hybrid operator (or the
//! reverse) is a format error that names the file.

use super::safetensors as st;
use super::{AtomicFile, Format, json};
use crate::error::{GiloError, Result};
use crate::hybrid::{HybridOperator, in_part};
use serde_json::Value;
use std::io::Write;
use std::path::Path;

/// The format tag of hybrid operator files (JSON `format`, safetensors `__metadata__.format`).
pub const HYBRID_TAG: &str = "gilo-hybrid-operator-1";

fn bad(msg: impl Into<String>) -> GiloError {
    GiloError::Format(msg.into())
}

/// Reads and validates a hybrid operator (MATH.md §7: a 2-d off-diagonal kernel and a 1-d
/// diagonal, finite and SPD); errors name the file.
pub fn read_hybrid(path: &Path) -> Result<HybridOperator> {
    let format = Format::from_path(path)?;
    let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
    match format {
        Format::Json => parse_json(&bytes),
        Format::Safetensors => parse_safetensors(&bytes),
    }
    .map_err(|e| e.in_file(path))
}

fn parse_json(bytes: &[u8]) -> Result<HybridOperator> {
    let root = json::parse_value(bytes)?;
    let obj = root.as_object().ok_or_else(|| bad("top level must be an object"))?;
    match obj.get("format") {
        Some(Value::String(tag)) if tag == HYBRID_TAG => {}
        Some(tag) => return Err(bad(format!("this is a {tag} file, not a \"{HYBRID_TAG}\" file"))),
        None => return Err(bad(format!("missing \"format\": \"{HYBRID_TAG}\" (a plain mixture file?)"))),
    }
    let part = |name: &str| {
        obj.get(name)
            .ok_or_else(|| bad(format!("missing \"{name}\"")))
            .and_then(json::from_value)
            .map_err(|e| in_part(e, name))
    };
    let mut op = HybridOperator::new(part("off")?, part("diag")?)?;
    if let Some(meta) = obj.get("meta") {
        op.meta = meta.as_object().cloned().ok_or_else(|| bad("\"meta\" must be an object"))?;
    }
    Ok(op)
}

fn parse_safetensors(bytes: &[u8]) -> Result<HybridOperator> {
    let file = st::open(bytes, HYBRID_TAG, true)?;
    let part = |name: &str| st::read_part(&file, &format!("{name}.")).map_err(|e| in_part(e, name));
    let mut op = HybridOperator::new(part("off")?, part("diag")?)?;
    op.meta = st::read_meta(&file, "meta")?;
    Ok(op)
}

/// Writes a hybrid operator atomically in the format its extension names.
pub fn write_hybrid(path: &Path, op: &HybridOperator) -> Result<()> {
    let format = Format::from_path(path)?;
    let write = || -> Result<()> {
        let mut file = AtomicFile::create(path)?;
        match format {
            Format::Json => write_json(&mut file, op)?,
            Format::Safetensors => write_safetensors(&mut file, op)?,
        }
        file.commit()?;
        Ok(())
    };
    write().map_err(|e| e.in_file(path))
}

fn write_json(file: &mut AtomicFile, op: &HybridOperator) -> Result<()> {
    write!(file, "{{\"format\": \"{HYBRID_TAG}\",\n \"off\": ")?;
    json::write_object(file, op.off())?;
    file.write_all(b",\n \"diag\": ")?;
    json::write_object(file, op.diag())?;
    file.write_all(b",\n \"meta\": ")?;
    serde_json::to_writer(&mut *file, &op.meta).map_err(std::io::Error::from)?;
    file.write_all(b"}\n")?;
    Ok(())
}

fn write_safetensors(file: &mut AtomicFile, op: &HybridOperator) -> Result<()> {
    let parts = [("off.", op.off()), ("diag.", op.diag())];
    let mut header = st::Header::new(HYBRID_TAG);
    for (prefix, m) in parts {
        header.part(prefix, m.len(), m.dim(), m.out_dim(), m.channels(), &m.meta)?;
    }
    header.meta("meta", &op.meta)?;
    header.write(file)?;
    for (_, m) in parts {
        for values in [m.weights(), m.means(), m.covs()] {
            st::write_f64s(file, values)?;
        }
    }
    Ok(())
}
