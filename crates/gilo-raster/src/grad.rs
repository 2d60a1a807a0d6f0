//! Per-lobe gradients in world units, from the per-lobe pixel sums of the backward stage.
//!
//! With `D = diag(hx, hy)`, `Σ_eff` the filtered covariance and the sums of
//! [`crate::cpu::RawGrad`]:
//! * `∂L/∂w_c = sw_c`
//! * `∂L/∂μ = −2 D⁻¹ sm` (from `∂q/∂μ = −2 Σ⁻¹(p − μ)`)
//! * `∂L/∂Σ = −D⁻¹ ss D⁻¹ − ½ sg Σ_eff⁻¹` (from `∂q/∂Σ = −Σ⁻¹(p−μ)(p−μ)ᵀΣ⁻¹` and
//!   `∂ ln N/∂Σ = −½ Σ⁻¹` in the normaliser); the filter adds a constant, so `∂L/∂Σ = ∂L/∂Σ_eff`.
//!
//! `∂L/∂Σ` is the gradient with respect to the full matrix with the two off-diagonal entries
//! treated as independent (a symmetric matrix): a perturbation `δ` of both `Σ01` and `Σ10`
//! changes `L` by `2·δ·∂L/∂Σ01`.

use crate::cpu::RawGrad;
use crate::lobe::effective_cov;
use gilo_core::Mixture;
use gilo_image::{Filter, Frame};

/// ∂L/∂(weight, mean, covariance) for every lobe, laid out like the mixture's arrays.
#[derive(Debug, Clone, PartialEq)]
pub struct LobeGrads {
    /// Channels C.
    pub channels: usize,
    /// `∂L/∂w`, N × C.
    pub weight: Vec<f64>,
    /// `∂L/∂μ`, N × 2.
    pub mean: Vec<f64>,
    /// `∂L/∂Σ`, N × 4 row-major (symmetric).
    pub cov: Vec<f64>,
}

impl LobeGrads {
    /// All-zero gradients for `n` lobes of C channels.
    pub fn zeros(n: usize, channels: usize) -> Self {
        Self { channels, weight: vec![0.0; n * channels], mean: vec![0.0; n * 2], cov: vec![0.0; n * 4] }
    }

    /// Number of lobes.
    pub fn len(&self) -> usize {
        self.mean.len() / 2
    }

    /// True when there are no lobes.
    pub fn is_empty(&self) -> bool {
        self.mean.is_empty()
    }

    /// Adds lobe `i`'s world-space gradient from its raw sums (see the module formulas).
    pub fn add_raw(&mut self, i: usize, raw: &RawGrad, mixture: &Mixture, frame: &Frame, filter: Filter) {
        let c = self.channels;
        for k in 0..c {
            self.weight[i * c + k] += raw.sw[k];
        }
        let (hx, hy) = (frame.hx, frame.hy);
        self.mean[i * 2] += -2.0 * raw.sm[0] / hx;
        self.mean[i * 2 + 1] += -2.0 * raw.sm[1] / hy;
        let [a, b, d] = effective_cov(mixture.lobe(i).cov, frame, filter);
        let det = a * d - b * b;
        let inv = [d / det, -b / det, a / det];
        let gxx = -raw.ss[0] / (hx * hx) - 0.5 * raw.sg * inv[0];
        let gxy = -raw.ss[1] / (hx * hy) - 0.5 * raw.sg * inv[1];
        let gyy = -raw.ss[2] / (hy * hy) - 0.5 * raw.sg * inv[2];
        let g = &mut self.cov[i * 4..i * 4 + 4];
        g[0] += gxx;
        g[1] += gxy;
        g[2] += gxy;
        g[3] += gyy;
    }
}
