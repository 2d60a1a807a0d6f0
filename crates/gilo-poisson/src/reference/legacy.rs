//! The older reference file, format `gilo-poisson-reference` version 1, which still reads.
//!
//! One safetensors file with F32 tensors `density [B, H, W]` and `mask [H, W]`, and
//! `__metadata__` holding `format`, `version = "1"` and `meta`, the JSON of [`LegacyMeta`]. Its
//! meta's `z_spans` replaced a `periodic` flag of still older files: `periodic: true` is one
//! closed span over `[0, 1)`, `false` one open span.

use super::ReferenceVolume;
use crate::domain::ZSpan;
use crate::wos::{WosCounts, WosOptions};
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use safetensors::{Dtype, SafeTensors};
use serde::Deserialize;

/// The format tag of these files.
const FORMAT: &str = "gilo-poisson-reference";

/// The counts these files stored (beside a wall-clock time, which is dropped).
#[derive(Deserialize)]
struct LegacyStats {
    walks: u64,
    steps: u64,
    capped: u64,
    pixels: u64,
}

/// The `meta` JSON of these files.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LegacyMeta {
    width: u32,
    height: u32,
    z_bins: usize,
    bbox: [f64; 4],
    walks: u32,
    #[serde(default)]
    z_spans: Option<Vec<ZSpan>>,
    #[serde(default)]
    periodic: Option<bool>,
    seed: u64,
    options: WosOptions,
    stats: LegacyStats,
}

fn bad(m: impl Into<String>) -> GiloError {
    GiloError::Format(m.into())
}

/// Whether `bytes` are a file of this format (judged by its format tag alone).
pub(super) fn is_legacy(bytes: &[u8]) -> bool {
    SafeTensors::read_metadata(bytes)
        .is_ok_and(|(_, header)| header.metadata().as_ref().and_then(|m| m.get("format")).is_some_and(|f| f == FORMAT))
}

/// The F32 tensor `name`, which must have exactly `shape`.
fn read(tensors: &SafeTensors<'_>, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
    let t = tensors.tensor(name).map_err(|e| bad(format!("tensor {name}: {e}")))?;
    if t.dtype() != Dtype::F32 || t.shape() != shape {
        return Err(bad(format!("tensor {name}: expected F32 {shape:?}, got {:?} {:?}", t.dtype(), t.shape())));
    }
    let v: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if v.iter().any(|x| !x.is_finite()) {
        return Err(GiloError::NonFinite(format!("tensor {name}")));
    }
    Ok(v)
}

/// Parses a file of this format.
pub(super) fn parse(bytes: &[u8]) -> Result<ReferenceVolume> {
    let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let info = header.metadata().as_ref().ok_or_else(|| bad("missing __metadata__"))?;
    if info.get("version").map(String::as_str) != Some("1") {
        return Err(bad(format!("unsupported {FORMAT} version {:?}", info.get("version"))));
    }
    let meta: LegacyMeta = serde_json::from_str(info.get("meta").ok_or_else(|| bad("missing meta"))?)
        .map_err(|e| bad(format!("bad meta: {e}")))?;
    let z_spans = match (meta.z_spans, meta.periodic) {
        (Some(spans), _) => spans,
        (None, Some(closed)) => vec![ZSpan { lo: 0.0, hi: 1.0, closed }],
        (None, None) => return Err(bad("meta has neither z_spans nor periodic")),
    };
    let tensors = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
    let (w, h, b) = (meta.width as usize, meta.height as usize, meta.z_bins);
    let density = read(&tensors, "density", &[b, h, w])?;
    let mask = read(&tensors, "mask", &[h, w])?;
    let slices = density
        .chunks_exact((w * h).max(1))
        .map(|d| Image::from_data(meta.width, meta.height, 1, d.to_vec()))
        .collect::<Result<Vec<_>>>()?;
    let s = meta.stats;
    ReferenceVolume {
        width: meta.width,
        height: meta.height,
        z_bins: meta.z_bins,
        bbox: meta.bbox,
        slices,
        mask,
        walks: meta.walks,
        z_spans,
        seed: meta.seed,
        options: meta.options,
        counts: WosCounts { walks: s.walks, steps: s.steps, capped: s.capped, pixels: s.pixels },
        domain: None,
    }
    .checked()
}
