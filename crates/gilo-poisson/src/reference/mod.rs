//! The reference Poisson kernel: per-pixel harmonic-measure densities on `z` bins.
//!
//! * [`build`]: the WoS run ([`harmonic_measure`]), whole or one [`Shard`](gilo_core::io::Shard)
//!   of it ([`harmonic_measure_part`]).
//! * [`file`](mod@file): the file, the generic reference container
//!   ([`ReferenceSet`](gilo_core::io::ReferenceSet)) of kind [`file::KIND`] with a
//!   [`WosProvenance`]; files of the older `gilo-poisson-reference` format still read.

pub mod build;
pub mod file;
mod legacy;

pub use build::{
    ReferenceSpec, SpanBins, default_z_bins, harmonic_measure, harmonic_measure_part, harmonic_measure_with,
};
pub use file::WosProvenance;

use crate::domain::ZSpan;
use crate::wos::{WosCounts, WosOptions};
use gilo_core::{GiloError, Result};
use gilo_image::{Frame, Image};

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
    /// Counts of the run (its timing is logged, not kept, so that reruns and merged shards give
    /// the same file).
    pub counts: WosCounts,
    /// The JSON of the domain ([`Domain::to_json`](crate::Domain::to_json)); `None` in files of
    /// the older format, which did not record it.
    pub domain: Option<String>,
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

    /// Checks what a file could get wrong: the grid, the walk count, the spans, the array sizes.
    fn checked(self) -> Result<Self> {
        let bad = |m: String| GiloError::Format(m);
        let grid = Frame::new(self.width, self.height, self.bbox)?;
        if self.z_bins == 0 || self.walks == 0 {
            return Err(bad("z_bins and walks must be at least 1".into()));
        }
        if !gilo_fit::slice::spans_cover_unit(&self.z_spans) {
            return Err(bad(format!("z_spans must tile [0, 1) in order, got {:?}", self.z_spans)));
        }
        let sizes_ok = self.slices.len() == self.z_bins
            && self.mask.len() == grid.pixels()
            && self.slices.iter().all(|s| (s.width, s.height, s.channels) == (self.width, self.height, 1));
        if !sizes_ok {
            return Err(bad("the slices and the mask do not match the grid".into()));
        }
        Ok(self)
    }
}
