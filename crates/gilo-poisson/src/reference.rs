//! The reference Poisson kernel: per-pixel harmonic-measure densities on `z` bins, and its file.
//!
//! # File format
//! One safetensors file with two little-endian f32 tensors, `density` of shape `[B, H, W]`
//! (`P_b` at pixel `(i, j)` is `density[b][j][i]`) and `mask` of shape `[H, W]` (1 inside, 0
//! outside), and `__metadata__` holding `format = "gilo-poisson-reference"`, `version = "1"` and
//! `meta`, the JSON of [`ReferenceMeta`]. Writes are atomic (temporary file, then rename). The
//! meta's `z_spans` (one per boundary curve) replaces the `periodic` flag of older files, which
//! still read: `periodic: true` is one closed span over `[0, 1)`, `false` one open span.

use crate::domain::ZSpan;
use crate::wos::{WosOptions, WosStats};
use gilo_core::io::write_atomically;
use gilo_core::{GiloError, Result};
use gilo_image::Frame;
use gilo_image::Image;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

const FORMAT: &str = "gilo-poisson-reference";

/// The binned Poisson kernel `P(x, y, z_b)` of a domain on a W×H pixel grid over `bbox`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceVolume {
    /// Width W.
    pub width: u32,
    /// Height H.
    pub height: u32,
    /// Number of `z` bins B; bin `b` covers `[b/B, (b+1)/B)`.
    pub z_bins: usize,
    /// `(x0, y0, x1, y1)` of the pixel grid ([`Frame`] convention).
    pub bbox: [f64; 4],
    /// B images W×H×1: slice `b` is the density `P_b(x) = n_b(x)/(N·Δz)` at the pixel centre
    /// or averaged over the pixel (by `options.footprint`), 0 outside.
    pub slices: Vec<Image>,
    /// `W·H` interior flags, 1 inside and 0 outside (flat index `j·W + i`).
    pub mask: Vec<f32>,
    /// Walks per interior pixel N.
    pub walks: u32,
    /// The span of `z` of each boundary curve ([`Domain::z_spans`](crate::Domain::z_spans)).
    pub z_spans: Vec<ZSpan>,
    /// Seed of the run.
    pub seed: u64,
    /// Walk parameters of the run.
    pub options: WosOptions,
    /// Counts and timing of the run.
    pub stats: WosStats,
}

/// Everything in a [`ReferenceVolume`] but the arrays (the file's `meta` JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceMeta {
    /// Width W.
    pub width: u32,
    /// Height H.
    pub height: u32,
    /// Bins B.
    pub z_bins: usize,
    /// Grid bbox.
    pub bbox: [f64; 4],
    /// Walks per pixel.
    pub walks: u32,
    /// The spans of `z`, one per boundary curve.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_spans: Option<Vec<ZSpan>>,
    /// Periodic `z` (files written before `z_spans`; see the [module docs](self)).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub periodic: Option<bool>,
    /// Seed.
    pub seed: u64,
    /// Walk parameters.
    pub options: WosOptions,
    /// Run statistics.
    pub stats: WosStats,
}

impl ReferenceVolume {
    /// Bin width `Δz = 1/B`.
    pub fn dz(&self) -> f64 {
        1.0 / self.z_bins as f64
    }

    /// Bin centre `z_b = (b + ½)/B`.
    pub fn z_of(&self, bin: usize) -> f64 {
        (bin as f64 + 0.5) / self.z_bins as f64
    }

    /// The pixel grid.
    pub fn grid(&self) -> Result<Frame> {
        Frame::new(self.width, self.height, self.bbox)
    }

    /// The mask as a W×H×1 image.
    pub fn mask_image(&self) -> Image {
        Image { width: self.width, height: self.height, channels: 1, data: self.mask.clone() }
    }

    /// `P_b` at flat pixel index `p`.
    pub fn density(&self, p: usize, bin: usize) -> f32 {
        self.slices[bin].data[p]
    }

    /// The density column `(P_0(x), …, P_{B−1}(x))` at flat pixel index `p`.
    pub fn column(&self, p: usize) -> Vec<f64> {
        self.slices.iter().map(|s| f64::from(s.data[p])).collect()
    }

    /// The Monte Carlo noise of the density as a relative L2 figure, `√(Σ Var P_b / Σ P_b²)`
    /// over interior pixels and bins, with the multinomial `Var P_b ≈ P_b B / N`: a fit cannot
    /// meaningfully match the reference more closely than this.
    pub fn noise_rel_l2(&self) -> f64 {
        let scale = self.z_bins as f64 / f64::from(self.walks.max(1));
        let (mut var, mut energy) = (0.0, 0.0);
        for s in &self.slices {
            for (p, m) in s.data.iter().zip(&self.mask) {
                if *m != 0.0 {
                    var += f64::from(*p) * scale;
                    energy += f64::from(*p).powi(2);
                }
            }
        }
        (var / energy.max(f64::MIN_POSITIVE)).sqrt()
    }

    /// The reference solution `u(x) = Σ_b P_b(x) g(z_b) Δz` (midpoint rule in `z`), 0 outside;
    /// `g` is read as everywhere else, e.g. [`SpanValues::eval`](crate::boundary::SpanValues::eval).
    pub fn integrate(&self, g: &dyn Fn(f64) -> f64) -> Image {
        let gz: Vec<f64> = (0..self.z_bins).map(|b| g(self.z_of(b)) * self.dz()).collect();
        let data = (0..self.mask.len())
            .map(|p| {
                if self.mask[p] == 0.0 {
                    return 0.0;
                }
                let u: f64 = self.slices.iter().zip(&gz).map(|(s, w)| f64::from(s.data[p]) * w).sum();
                if u.is_finite() { u as f32 } else { 0.0 }
            })
            .collect();
        Image { width: self.width, height: self.height, channels: 1, data }
    }

    fn meta(&self) -> ReferenceMeta {
        ReferenceMeta {
            width: self.width,
            height: self.height,
            z_bins: self.z_bins,
            bbox: self.bbox,
            walks: self.walks,
            z_spans: Some(self.z_spans.clone()),
            periodic: None,
            seed: self.seed,
            options: self.options,
            stats: self.stats,
        }
    }

    /// Writes the safetensors file of the [module docs](self), atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        let density: Vec<u8> = self.slices.iter().flat_map(|s| &s.data).flat_map(|v| v.to_le_bytes()).collect();
        let mask: Vec<u8> = self.mask.iter().flat_map(|v| v.to_le_bytes()).collect();
        let (w, h) = (self.width as usize, self.height as usize);
        let bad = |e: safetensors::SafeTensorError| GiloError::Format(format!("cannot encode reference: {e}"));
        let tensors = vec![
            ("density", TensorView::new(Dtype::F32, vec![self.z_bins, h, w], &density).map_err(bad)?),
            ("mask", TensorView::new(Dtype::F32, vec![h, w], &mask).map_err(bad)?),
        ];
        let meta = serde_json::to_string(&self.meta()).map_err(|e| GiloError::Format(e.to_string()))?;
        let info = HashMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("version".to_string(), "1".to_string()),
            ("meta".to_string(), meta),
        ]);
        let bytes = safetensors::serialize(tensors, &Some(info)).map_err(bad)?;
        write_atomically(path, &bytes)
    }

    /// Reads a file written by [`ReferenceVolume::save`]; errors name the file.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| GiloError::Io(e).in_file(path))?;
        Self::parse(&bytes).map_err(|e| e.in_file(path))
    }

    fn parse(bytes: &[u8]) -> Result<Self> {
        let bad = |m: String| GiloError::Format(m);
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
        let info = header.metadata().as_ref().ok_or_else(|| bad("missing __metadata__".into()))?;
        if info.get("format").map(String::as_str) != Some(FORMAT) {
            return Err(bad(format!("not a {FORMAT} file")));
        }
        if info.get("version").map(String::as_str) != Some("1") {
            return Err(bad(format!("unsupported {FORMAT} version {:?}", info.get("version"))));
        }
        let meta: ReferenceMeta = serde_json::from_str(info.get("meta").ok_or_else(|| bad("missing meta".into()))?)
            .map_err(|e| bad(format!("bad meta: {e}")))?;
        Frame::new(meta.width, meta.height, meta.bbox)?;
        if meta.z_bins == 0 || meta.walks == 0 {
            return Err(bad("z_bins and walks must be at least 1".into()));
        }
        let z_spans = match (&meta.z_spans, meta.periodic) {
            (Some(spans), _) => spans.clone(),
            (None, Some(closed)) => vec![ZSpan { lo: 0.0, hi: 1.0, closed }],
            (None, None) => return Err(bad("meta has neither z_spans nor periodic".into())),
        };
        if !gilo_fit::slice::spans_cover_unit(&z_spans) {
            return Err(bad(format!("z_spans must tile [0, 1) in order, got {z_spans:?}")));
        }
        let tensors = SafeTensors::deserialize(bytes).map_err(|e| bad(format!("invalid safetensors: {e}")))?;
        let (w, h, b) = (meta.width as usize, meta.height as usize, meta.z_bins);
        let read = |name: &str, shape: Vec<usize>| -> Result<Vec<f32>> {
            let t = tensors.tensor(name).map_err(|e| bad(format!("tensor {name}: {e}")))?;
            if t.dtype() != Dtype::F32 || t.shape() != shape.as_slice() {
                return Err(bad(format!("tensor {name}: expected F32 {shape:?}, got {:?} {:?}", t.dtype(), t.shape())));
            }
            let v: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            if v.iter().any(|x| !x.is_finite()) {
                return Err(GiloError::NonFinite(format!("tensor {name}")));
            }
            Ok(v)
        };
        let density = read("density", vec![b, h, w])?;
        let mask = read("mask", vec![h, w])?;
        let slices = density
            .chunks_exact(w * h)
            .map(|d| Image::from_data(meta.width, meta.height, 1, d.to_vec()))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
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
            stats: meta.stats,
        })
    }
}
