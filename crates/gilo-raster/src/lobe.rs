//! Lobes prepared for rasterisation (host side, f64) and the per-pixel functions that every
//! stage, forward and backward, CPU and WGSL, evaluates (mirrored in `shaders/common.wgsl`).
//!
//! In pixel coordinates (see [`crate::frame`]) a lobe is `w · exp(ln_norm − q/2) · s(q)` with
//! `q = ‖U d‖²`, `d = p − μ_px` and `U = L⁻¹`, `L` the Cholesky factor of `Σ_px = D⁻¹ Σ D⁻¹`,
//! `D = diag(hx, hy)`; `ln_norm = −ln 2π − ½ ln det Σ` is the world-space log normaliser, so the
//! pixel value is the world density `w N(p; μ, Σ)`. `s` is the taper of [`crate::cutoff`].
//!
//! Precision: the per-pixel arithmetic is f32. For a lobe of condition number κ, the f32
//! rounding of pixel offsets and of `u21·dx + u22·dy` gives a relative value error of about
//! `1e-7·√κ·q` (≈ 0.5% for a point-sampled κ = 1e8 lobe; ≤ 1e-5 for κ ≤ 1e4). Means are
//! rounded to f32 pixel coordinates (error ≤ 6e-8·|μ_px|).

use crate::budget::Truncation;
use crate::cutoff::Cutoff;
use crate::exp::{exp_approx, fmax, fmin};
use bytemuck::{Pod, Zeroable};
use gilo_core::{GiloError, Mixture, Result};
use gilo_image::{Filter, Frame};
use rayon::prelude::*;

/// Largest supported channel count C.
pub const MAX_CHANNELS: usize = 4;

/// Largest `ln_norm` kept: peak densities above `e^{40}` saturate (keeps f32 finite).
const MAX_LN_NORM: f64 = 40.0;

/// One lobe as the rasteriser sees it: 64 bytes, the layout of `struct Lobe` in `common.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RasterLobe {
    /// Mean in pixel coordinates, x.
    pub mx: f32,
    /// Mean in pixel coordinates, y.
    pub my: f32,
    /// Whitening `U = L⁻¹` (lower triangular), entry (0,0).
    pub u11: f32,
    /// Whitening entry (1,0).
    pub u21: f32,
    /// Whitening entry (1,1).
    pub u22: f32,
    /// World log normaliser `−ln 2π − ½ ln det Σ`.
    pub ln_norm: f32,
    /// Support end `q_cut` (Mahalanobis radius²).
    pub q_cut: f32,
    /// `1/(q_cut − q_in)`, the taper slope.
    pub inv_band: f32,
    /// Patch id: the lobe adds only where the mask admits it ([`crate::options::mask_admits`]), when a mask is used.
    pub id: u32,
    /// Half-width of the support's bounding box in pixels, `√(q_cut Σ_px,xx)`.
    pub ext_x: f32,
    /// Half-height of the support's bounding box in pixels, `√(q_cut Σ_px,yy)`.
    pub ext_y: f32,
    /// Padding (keeps `w` 16-byte aligned as in WGSL).
    pub pad: f32,
    /// Channel weights, zero beyond C.
    pub w: [f32; 4],
}

/// Lobes ready for one frame: the prepared lobes that touch it and their source indices.
#[derive(Debug, Clone, Default)]
pub struct Prepared {
    /// Lobes whose support touches at least one pixel centre, in source order.
    pub lobes: Vec<RasterLobe>,
    /// `source[k]` is the mixture index of `lobes[k]`.
    pub source: Vec<u32>,
    /// Channel count C.
    pub channels: usize,
}

/// The pixel-coordinate Cholesky data of one lobe (f64), shared by preparation and gradients.
#[derive(Debug, Clone, Copy)]
pub struct PixelCov {
    /// `Σ_px = D⁻¹ Σ_eff D⁻¹` as (xx, xy, yy).
    pub cov: [f64; 3],
    /// `L` (lower Cholesky factor of `Σ_px`) as (l11, l21, l22).
    pub chol: [f64; 3],
}

/// Effective world covariance of lobe `cov` (row-major 2×2) under `filter`, symmetrised:
/// `Σ_eff = ½(Σ + Σᵀ) + diag(added variance)`.
pub fn effective_cov(cov: &[f64], frame: &Frame, filter: Filter) -> [f64; 3] {
    let add = filter.added_variance(frame);
    [cov[0] + add[0], 0.5 * (cov[1] + cov[2]), cov[3] + add[1]]
}

/// Pixel-space covariance and its Cholesky factor, or why it is not SPD.
pub fn pixel_cov(eff: [f64; 3], frame: &Frame) -> std::result::Result<PixelCov, String> {
    let sxx = eff[0] / (frame.hx * frame.hx);
    let sxy = eff[1] / (frame.hx * frame.hy);
    let syy = eff[2] / (frame.hy * frame.hy);
    if !(sxx.is_finite() && sxy.is_finite() && syy.is_finite()) {
        return Err("covariance is not finite".into());
    }
    if sxx <= 0.0 {
        return Err(format!("variance Σxx = {} is not positive", eff[0]));
    }
    let l11 = sxx.sqrt();
    let l21 = sxy / l11;
    let schur = syy - l21 * l21;
    if schur.is_nan() || schur <= 0.0 || schur < 1e-14 * syy.abs() {
        return Err("determinant is not positive".into());
    }
    Ok(PixelCov { cov: [sxx, sxy, syy], chol: [l11, l21, schur.sqrt()] })
}

/// Why a lobe cannot be rasterised.
#[derive(Debug, Clone, PartialEq)]
pub enum Reject {
    /// A weight or mean coordinate is NaN or infinite.
    NonFinite,
    /// The covariance is not SPD (or too extreme for f32), with the reason.
    NotSpd(String),
}

/// Checks that a lobe can be rasterised on `frame` (finite weight and mean, SPD covariance) and
/// returns its pixel-space covariance.
pub fn validate_lobe(
    weight: &[f64],
    mean: &[f64],
    cov: &[f64],
    frame: &Frame,
    filter: Filter,
) -> std::result::Result<PixelCov, Reject> {
    if weight.iter().chain(mean).any(|v| !v.is_finite()) {
        return Err(Reject::NonFinite);
    }
    pixel_cov(effective_cov(cov, frame, filter), frame).map_err(Reject::NotSpd)
}

/// Prepares one lobe for `frame`; `Ok(None)` when its support misses every pixel centre.
pub fn prepare_lobe(
    weight: &[f64],
    mean: &[f64],
    cov: &[f64],
    id: u32,
    frame: &Frame,
    filter: Filter,
    cutoff: &Cutoff,
) -> std::result::Result<Option<RasterLobe>, Reject> {
    let pc = validate_lobe(weight, mean, cov, frame, filter)?;
    let [l11, l21, l22] = pc.chol;
    let mx = (mean[0] - frame.x0) / frame.hx;
    let my = (mean[1] - frame.y0) / frame.hy;
    let ext_x = (cutoff.q_cut * pc.cov[0]).sqrt();
    let ext_y = (cutoff.q_cut * pc.cov[2]).sqrt();
    // Cull: the bounding box must contain a pixel centre (i + ½ for 0 ≤ i < W).
    let hits = |c: f64, e: f64, n: u32| c + e >= 0.5 && c - e <= n as f64 - 0.5;
    if !hits(mx, ext_x, frame.width) || !hits(my, ext_y, frame.height) {
        return Ok(None);
    }
    let (u11, u22) = (1.0 / l11, 1.0 / l22);
    let u21 = -l21 / (l11 * l22);
    // Every |U d| over the image must stay far from f32 overflow (no inf − inf = NaN).
    let reach = mx.abs().max(my.abs()) + frame.width.max(frame.height) as f64 + 1.0;
    if (u11.abs() + u21.abs() + u22.abs()) * reach > 1e18 {
        return Err(Reject::NotSpd("lobe is too narrow or too far away for f32 rasterisation".into()));
    }
    let ln_norm = -(2.0 * std::f64::consts::PI).ln() - (l11 * l22 * frame.hx * frame.hy).ln();
    let mut w = [0.0f32; 4];
    for (d, s) in w.iter_mut().zip(weight) {
        *d = *s as f32;
    }
    Ok(Some(RasterLobe {
        mx: mx as f32,
        my: my as f32,
        u11: u11 as f32,
        u21: u21 as f32,
        u22: u22 as f32,
        ln_norm: ln_norm.min(MAX_LN_NORM) as f32,
        q_cut: cutoff.q_cut as f32,
        inv_band: (1.0 / (cutoff.q_cut - cutoff.q_in)) as f32,
        id,
        ext_x: ext_x as f32,
        ext_y: ext_y as f32,
        pad: 0.0,
        w,
    }))
}

/// Checks that `mixture` is 2D with 1..=4 channels and that `patch_ids`, when given, has one id
/// per lobe.
pub fn check_mixture(mixture: &Mixture, patch_ids: Option<&[u32]>) -> Result<()> {
    if mixture.dim() != 2 {
        return Err(GiloError::Dimension(format!("the rasteriser needs a 2D mixture, got dim {}", mixture.dim())));
    }
    if mixture.channels() > MAX_CHANNELS {
        return Err(GiloError::InvalidArgument(format!(
            "the rasteriser supports 1..={MAX_CHANNELS} channels, got {}",
            mixture.channels()
        )));
    }
    if let Some(ids) = patch_ids
        && ids.len() != mixture.len()
    {
        return Err(GiloError::Dimension(format!("{} patch ids for {} lobes", ids.len(), mixture.len())));
    }
    Ok(())
}

/// Prepares every lobe of a 2D mixture for `frame` (in parallel, order kept), dropping lobes
/// whose support misses the frame and lobes the truncation drops (the budget of
/// [`crate::budget`]). Errors name the first bad lobe.
pub fn prepare(
    mixture: &Mixture,
    frame: &Frame,
    filter: Filter,
    truncation: &Truncation,
    patch_ids: Option<&[u32]>,
) -> Result<Prepared> {
    check_mixture(mixture, patch_ids)?;
    if mixture.len() > u32::MAX as usize {
        return Err(GiloError::InvalidArgument("more than 2^32 lobes".into()));
    }
    if let Truncation::PerLobe(cutoffs) = truncation
        && cutoffs.len() != mixture.len()
    {
        return Err(GiloError::Dimension(format!("{} cutoffs for {} lobes", cutoffs.len(), mixture.len())));
    }
    let out: Vec<std::result::Result<Option<RasterLobe>, Reject>> = (0..mixture.len())
        .into_par_iter()
        .map(|i| {
            let l = mixture.lobe(i);
            let Some(cutoff) = truncation.cutoff(i) else {
                // Dropped by the budget, but bad input is still an error.
                return validate_lobe(l.weight, l.mean, l.cov, frame, filter).map(|_| None);
            };
            let id = patch_ids.map_or(0, |ids| ids[i]);
            prepare_lobe(l.weight, l.mean, l.cov, id, frame, filter, cutoff)
        })
        .collect();
    let mut prepared = Prepared { channels: mixture.channels(), ..Default::default() };
    for (i, r) in out.into_iter().enumerate() {
        match r {
            Ok(Some(l)) => {
                prepared.lobes.push(l);
                prepared.source.push(i as u32);
            }
            Ok(None) => {}
            Err(Reject::NonFinite) => {
                return Err(GiloError::NonFinite(format!("lobe {i}: weight or mean is not finite")));
            }
            Err(Reject::NotSpd(why)) => return Err(GiloError::NotSpd { index: i, why }),
        }
    }
    Ok(prepared)
}

/// The shared per-pixel quantities at offset `d = (dx, dy) = p − μ_px`.
#[derive(Debug, Clone, Copy)]
pub struct PixelTerms {
    /// Whitened offset `u = U d`, first component `u11·dx`.
    pub u1: f32,
    /// Whitened offset, second component `u21·dx + u22·dy`.
    pub u2: f32,
    /// `e = exp(ln_norm − q/2)` with `q = u1² + u2²`.
    pub e: f32,
    /// Taper parameter `t = clamp((q_cut − q)·inv_band, 0, 1)`.
    pub t: f32,
}

/// `q = ‖U d‖²`, the Mahalanobis radius² of offset `d` (pixel units).
#[inline(always)]
pub fn mahalanobis(l: &RasterLobe, dx: f32, dy: f32) -> f32 {
    let u1 = l.u11 * dx;
    let u2 = l.u21 * dx + l.u22 * dy;
    u1 * u1 + u2 * u2
}

/// Evaluates [`PixelTerms`] at offset `d` (the one place that computes `q`, `e` and `t`).
#[inline(always)]
pub fn pixel_terms(l: &RasterLobe, dx: f32, dy: f32) -> PixelTerms {
    let u1 = l.u11 * dx;
    let u2 = l.u21 * dx + l.u22 * dy;
    let q = u1 * u1 + u2 * u2;
    let e = exp_approx(l.ln_norm - 0.5 * q);
    let t = fmin(fmax((l.q_cut - q) * l.inv_band, 0.0), 1.0);
    PixelTerms { u1, u2, e, t }
}

/// The lobe's unit-weight value at offset `d`: `G = e · s`, `s = t²(3 − 2t)`.
#[inline(always)]
pub fn pixel_weight(l: &RasterLobe, dx: f32, dy: f32) -> f32 {
    let p = pixel_terms(l, dx, dy);
    p.e * (p.t * p.t * (3.0 - 2.0 * p.t))
}

/// Value and derivatives of `G(q)` at offset `d`, for the backward pass.
#[derive(Debug, Clone, Copy)]
pub struct PixelGrad {
    /// `G = e·s`.
    pub g: f32,
    /// `K = dG/dq = e·(ds/dq − s/2)` with `ds/dq = −6t(1−t)·inv_band`.
    pub k: f32,
    /// `Σ_px⁻¹ d = Uᵀ u`, x component `u11·u1 + u21·u2`.
    pub gx: f32,
    /// `Σ_px⁻¹ d`, y component `u22·u2`.
    pub gy: f32,
}

/// [`PixelGrad`] at offset `d`, sharing [`pixel_terms`] with the forward pass.
#[inline(always)]
pub fn pixel_weight_grad(l: &RasterLobe, dx: f32, dy: f32) -> PixelGrad {
    let p = pixel_terms(l, dx, dy);
    let s = p.t * p.t * (3.0 - 2.0 * p.t);
    let ds = -6.0 * p.t * (1.0 - p.t) * l.inv_band;
    PixelGrad { g: p.e * s, k: p.e * (ds - 0.5 * s), gx: l.u11 * p.u1 + l.u21 * p.u2, gy: l.u22 * p.u2 }
}
