//! Image losses with hand-written backward passes: L1, L2, D-SSIM and the 3DGS default
//! `L1 + λ·D-SSIM` (Kerbl et al. 2023, λ = 0.2).
//!
//! **Precision.** Images come in as `f32` (what the rasterizer writes) or `f64` (what the
//! finite-difference tests need), through the [`Sample`] trait; every statistic, sum and gradient
//! is accumulated in `f64` and the gradient is handed back in the image's own type. So the fitter
//! pays no conversion of its `f32` images, and the f64 path checks the very same code.
//!
//! **Layout.** An image is `W × H × C` interleaved: pixel `(x, y)` channel `c` is at
//! `(y·W + x)·C + c`. A mask holds one weight per pixel (`W × H`).
//!
//! **Mask.** A pixel of weight `m_p = 0` is ignored: its values never change the loss and its
//! gradient is exactly zero. Every loss is a weighted mean over pixels and channels,
//! `L = Σ_p m_p Σ_c ℓ_pc / (C Σ_p m_p)`.
//!
//! **SSIM windows (Wang et al. 2004) under a mask, and borders.** The local statistics are
//! *mask-normalised* Gaussian averages: `μ_x(p) = G(m·x)(p) / G(m)(p)`, likewise `E[x²]`, `E[y²]`,
//! `E[xy]`, where `G` is the separable 11×11 Gaussian (σ = 1.5) with zero padding. So masked-out
//! pixels never enter a window, and outside the image counts as masked out: at the border the
//! window is renormalised over the pixels inside the image (no padding values are invented). The
//! SSIM map is then averaged with the mask, `SSIM_c = Σ_p m_p S_c(p) / Σ_p m_p`, per channel, and
//! the channels are averaged. The backward pass is the exact adjoint of this forward pass.

use gilo_core::{GiloError, Result};
use rayon::prelude::*;

/// A pixel value type: the loss reads images of this type and returns gradients of it.
pub trait Sample: Copy + Send + Sync + 'static {
    /// The value as `f64`.
    fn to_f64(self) -> f64;
    /// The nearest value of this type to `v`.
    fn from_f64(v: f64) -> Self;
}

impl Sample for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(v: f64) -> Self {
        v as f32
    }
}

impl Sample for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(v: f64) -> Self {
        v
    }
}

/// Width, height and channel count of an interleaved `W × H × C` image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageShape {
    /// Pixels per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Channels per pixel (interleaved, last).
    pub channels: usize,
}

impl ImageShape {
    /// Number of pixels `W·H`.
    pub fn pixels(&self) -> usize {
        self.width * self.height
    }

    /// Number of values `W·H·C`.
    pub fn values(&self) -> usize {
        self.pixels() * self.channels
    }
}

/// A per-pixel mask (`W × H`); 0 ignores the pixel.
#[derive(Debug, Clone, Copy)]
pub enum Mask<'a> {
    /// Non-negative finite weights (fractional weights weight the pixel's share of the mean).
    F32(&'a [f32]),
    /// Binary: 0 ignores the pixel, any other value counts it with weight 1.
    U8(&'a [u8]),
}

/// SSIM constants (Wang et al. 2004): `C1 = (k1·L)²`, `C2 = (k2·L)²`, Gaussian window of
/// standard deviation `sigma` and `2·radius + 1` taps per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SsimParams {
    /// Data range `L` (1.0 for images in [0, 1]).
    pub data_range: f64,
    /// `k1` of `C1 = (k1 L)²` (standard 0.01).
    pub k1: f64,
    /// `k2` of `C2 = (k2 L)²` (standard 0.03).
    pub k2: f64,
    /// Window standard deviation in pixels (standard 1.5).
    pub sigma: f64,
    /// Window half-width in pixels (standard 5, an 11×11 window).
    pub radius: usize,
}

impl Default for SsimParams {
    fn default() -> Self {
        Self { data_range: 1.0, k1: 0.01, k2: 0.03, sigma: 1.5, radius: 5 }
    }
}

impl SsimParams {
    fn constants(&self) -> (f64, f64) {
        ((self.k1 * self.data_range).powi(2), (self.k2 * self.data_range).powi(2))
    }

    fn check(&self) -> Result<()> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if ok(self.data_range) && ok(self.k1) && ok(self.k2) && ok(self.sigma) {
            Ok(())
        } else {
            Err(GiloError::InvalidArgument(format!("SSIM parameters must be finite and positive: {self:?}")))
        }
    }

    /// The normalised 1D Gaussian taps `g_k ∝ exp(−k²/2σ²)`, `k = −r..=r`.
    fn kernel(&self) -> Vec<f64> {
        let r = self.radius as f64;
        let taps: Vec<f64> =
            (0..=2 * self.radius).map(|k| (-(k as f64 - r).powi(2) / (2.0 * self.sigma * self.sigma)).exp()).collect();
        let sum: f64 = taps.iter().sum();
        taps.into_iter().map(|t| t / sum).collect()
    }
}

/// Which loss to evaluate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LossKind {
    /// Mean absolute error `Σ m |x − y| / (C Σ m)`.
    L1,
    /// Mean squared error `Σ m (x − y)² / (C Σ m)`.
    L2,
    /// Structural dissimilarity `(1 − SSIM) / 2`.
    DSsim(SsimParams),
    /// `L1 + λ·D-SSIM`, the 3DGS photometric loss (λ = 0.2 there).
    L1DSsim {
        /// Weight λ of the D-SSIM term.
        lambda: f64,
        /// SSIM constants.
        ssim: SsimParams,
    },
}

impl Default for LossKind {
    /// `L1 + 0.2·D-SSIM` with the standard SSIM constants.
    fn default() -> Self {
        LossKind::L1DSsim { lambda: 0.2, ssim: SsimParams::default() }
    }
}

/// A loss value (accumulated in f64) and its gradient with respect to the predicted image.
#[derive(Debug, Clone, PartialEq)]
pub struct LossOutput<T> {
    /// The loss.
    pub value: f64,
    /// `∂L/∂pred`, laid out like the image.
    pub grad: Vec<T>,
}

/// Evaluates `kind` on `pred` against `target` (both `W × H × C`), with an optional mask, and
/// returns the value and `∂L/∂pred`.
///
/// Errors: image or mask sizes that do not match `shape`, an empty shape, non-finite pixels or
/// mask weights, negative mask weights, bad SSIM parameters or λ. An all-zero mask gives a zero
/// loss and a zero gradient (nothing is compared).
pub fn loss<T: Sample>(
    kind: &LossKind,
    shape: ImageShape,
    pred: &[T],
    target: &[T],
    mask: Option<Mask<'_>>,
) -> Result<LossOutput<T>> {
    let prep = Prepared::new(shape, pred, target, mask)?;
    let mut grad = vec![0.0; shape.values()];
    let value = if prep.mass > 0.0 { prep.accumulate(kind, &mut grad)? } else { 0.0 };
    Ok(LossOutput { value, grad: grad.into_iter().map(T::from_f64).collect() })
}

/// [`loss`] with [`LossKind::L1`].
pub fn l1<T: Sample>(shape: ImageShape, pred: &[T], target: &[T], mask: Option<Mask<'_>>) -> Result<LossOutput<T>> {
    loss(&LossKind::L1, shape, pred, target, mask)
}

/// [`loss`] with [`LossKind::L2`].
pub fn l2<T: Sample>(shape: ImageShape, pred: &[T], target: &[T], mask: Option<Mask<'_>>) -> Result<LossOutput<T>> {
    loss(&LossKind::L2, shape, pred, target, mask)
}

/// [`loss`] with [`LossKind::DSsim`]: `(1 − SSIM)/2`.
pub fn dssim<T: Sample>(
    params: SsimParams,
    shape: ImageShape,
    pred: &[T],
    target: &[T],
    mask: Option<Mask<'_>>,
) -> Result<LossOutput<T>> {
    loss(&LossKind::DSsim(params), shape, pred, target, mask)
}

/// [`loss`] with [`LossKind::L1DSsim`]: `L1 + λ·(1 − SSIM)/2`.
pub fn l1_dssim<T: Sample>(
    lambda: f64,
    params: SsimParams,
    shape: ImageShape,
    pred: &[T],
    target: &[T],
    mask: Option<Mask<'_>>,
) -> Result<LossOutput<T>> {
    loss(&LossKind::L1DSsim { lambda, ssim: params }, shape, pred, target, mask)
}

/// The masked mean SSIM (channels averaged) of `pred` against `target`, without a gradient.
/// An all-zero mask gives 1 (no dissimilarity observed).
pub fn ssim<T: Sample>(
    params: SsimParams,
    shape: ImageShape,
    pred: &[T],
    target: &[T],
    mask: Option<Mask<'_>>,
) -> Result<f64> {
    let prep = Prepared::new(shape, pred, target, mask)?;
    if prep.mass <= 0.0 {
        return Ok(1.0);
    }
    params.check()?;
    Ok(prep.ssim_sum(&params, None) / (prep.mass * shape.channels as f64))
}

/// Validated inputs in f64, planar per channel, with the per-pixel weights.
struct Prepared {
    shape: ImageShape,
    /// `pred`, then `target`, as `C` planes of `W·H` values each.
    pred: Vec<Vec<f64>>,
    target: Vec<Vec<f64>>,
    weights: Vec<f64>,
    /// `Σ_p m_p`.
    mass: f64,
}

impl Prepared {
    fn new<T: Sample>(shape: ImageShape, pred: &[T], target: &[T], mask: Option<Mask<'_>>) -> Result<Self> {
        if shape.values() == 0 {
            return Err(GiloError::InvalidArgument(format!("empty image shape {shape:?}")));
        }
        for (name, img) in [("prediction", pred.len()), ("target", target.len())] {
            if img != shape.values() {
                return Err(GiloError::Dimension(format!(
                    "{name} has {img} values, a {}×{}×{} image needs {}",
                    shape.width,
                    shape.height,
                    shape.channels,
                    shape.values()
                )));
            }
        }
        let weights = mask_weights(mask, shape.pixels())?;
        let mass = weights.iter().sum();
        Ok(Self {
            shape,
            pred: planes(pred, shape, "prediction")?,
            target: planes(target, shape, "target")?,
            weights,
            mass,
        })
    }

    /// Adds `∂L/∂pred` (interleaved) into `grad` and returns `L`; needs `mass > 0`.
    fn accumulate(&self, kind: &LossKind, grad: &mut [f64]) -> Result<f64> {
        match *kind {
            LossKind::L1 => Ok(self.pointwise(1.0, grad, |d| (d.abs(), d.signum_or_zero()))),
            LossKind::L2 => Ok(self.pointwise(1.0, grad, |d| (d * d, 2.0 * d))),
            LossKind::DSsim(params) => self.dssim(&params, 1.0, grad),
            LossKind::L1DSsim { lambda, ssim } => {
                if !(lambda.is_finite() && lambda >= 0.0) {
                    return Err(GiloError::InvalidArgument(format!("λ must be finite and ≥ 0, got {lambda}")));
                }
                let l1 = self.pointwise(1.0, grad, |d| (d.abs(), d.signum_or_zero()));
                Ok(l1 + self.dssim(&ssim, lambda, grad)?)
            }
        }
    }

    /// `scale · Σ_p m_p Σ_c ℓ(x − y) / (C Σ m)` for a pointwise `ℓ` returning `(ℓ(d), ℓ'(d))`;
    /// adds the scaled gradient into `grad`.
    fn pointwise(&self, scale: f64, grad: &mut [f64], f: impl Fn(f64) -> (f64, f64)) -> f64 {
        let c_count = self.shape.channels;
        let norm = scale / (self.mass * c_count as f64);
        let mut total = 0.0;
        for (c, (xs, ys)) in self.pred.iter().zip(&self.target).enumerate() {
            for (p, ((x, y), m)) in xs.iter().zip(ys).zip(&self.weights).enumerate() {
                if *m == 0.0 {
                    continue;
                }
                let (v, dv) = f(x - y);
                total += m * v;
                grad[p * c_count + c] += norm * m * dv;
            }
        }
        total * norm
    }

    /// `scale · (1 − SSIM)/2`, adding its gradient into `grad`.
    fn dssim(&self, params: &SsimParams, scale: f64, grad: &mut [f64]) -> Result<f64> {
        params.check()?;
        let c_count = self.shape.channels;
        let mut plane_grads = vec![Vec::new(); c_count];
        let sum = self.ssim_sum(params, Some(&mut plane_grads));
        let norm = self.mass * c_count as f64;
        // L = scale·(1 − sum/norm)/2, so ∂L/∂x = −scale/(2 norm) · ∂sum/∂x.
        let g_scale = -0.5 * scale / norm;
        for (c, pg) in plane_grads.iter().enumerate() {
            for (p, g) in pg.iter().enumerate() {
                grad[p * c_count + c] += g_scale * g;
            }
        }
        Ok(scale * 0.5 * (1.0 - sum / norm))
    }

    /// `Σ_c Σ_p m_p S_c(p)`; with `grads`, also each channel's `∂/∂x` of its own sum.
    fn ssim_sum(&self, params: &SsimParams, grads: Option<&mut Vec<Vec<f64>>>) -> f64 {
        let blur = Blur::new(params.kernel(), self.shape.width, self.shape.height);
        let norm = blur.apply(&self.weights);
        let inv_norm: Vec<f64> = norm.iter().map(|n| if *n > 0.0 { 1.0 / n } else { 0.0 }).collect();
        let (c1, c2) = params.constants();
        let want_grad = grads.is_some();
        let per_channel: Vec<(f64, Vec<f64>)> = (0..self.shape.channels)
            .into_par_iter()
            .map(|c| {
                let plane = SsimPlane { blur: &blur, weights: &self.weights, inv_norm: &inv_norm, c1, c2 };
                plane.eval(&self.pred[c], &self.target[c], want_grad)
            })
            .collect();
        let total = per_channel.iter().map(|(s, _)| s).sum();
        if let Some(out) = grads {
            *out = per_channel.into_iter().map(|(_, g)| g).collect();
        }
        total
    }
}

/// `sign(d)` with `sign(0) = 0`, the subgradient L1 uses so that equal images get zero gradient.
trait SignumOrZero {
    fn signum_or_zero(self) -> f64;
}

impl SignumOrZero for f64 {
    fn signum_or_zero(self) -> f64 {
        if self == 0.0 { 0.0 } else { self.signum() }
    }
}

/// Per-pixel weights from an optional mask, checked.
fn mask_weights(mask: Option<Mask<'_>>, pixels: usize) -> Result<Vec<f64>> {
    let weights: Vec<f64> = match mask {
        None => return Ok(vec![1.0; pixels]),
        Some(Mask::F32(m)) => m.iter().map(|&v| f64::from(v)).collect(),
        Some(Mask::U8(m)) => m.iter().map(|&v| if v == 0 { 0.0 } else { 1.0 }).collect(),
    };
    if weights.len() != pixels {
        return Err(GiloError::Dimension(format!("mask has {} values, the image has {pixels} pixels", weights.len())));
    }
    if let Some(bad) = weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
        return Err(GiloError::InvalidArgument(format!("mask weights must be finite and ≥ 0, found {bad}")));
    }
    Ok(weights)
}

/// Splits an interleaved image into f64 channel planes, rejecting non-finite values.
fn planes<T: Sample>(img: &[T], shape: ImageShape, name: &str) -> Result<Vec<Vec<f64>>> {
    let c_count = shape.channels;
    let mut out = vec![Vec::with_capacity(shape.pixels()); c_count];
    for (i, v) in img.iter().enumerate() {
        let v = v.to_f64();
        if !v.is_finite() {
            return Err(GiloError::NonFinite(format!("{name} value {i} is {v}")));
        }
        out[i % c_count].push(v);
    }
    Ok(out)
}

/// The separable zero-padded Gaussian blur `G` on a `W × H` plane. `G` is symmetric (`Gᵀ = G`),
/// which the SSIM backward pass relies on.
struct Blur {
    taps: Vec<f64>,
    width: usize,
    height: usize,
}

impl Blur {
    fn new(taps: Vec<f64>, width: usize, height: usize) -> Self {
        Self { taps, width, height }
    }

    fn radius(&self) -> usize {
        self.taps.len() / 2
    }

    /// `G(src)`.
    fn apply(&self, src: &[f64]) -> Vec<f64> {
        let mut tmp = vec![0.0; src.len()];
        for (row_in, row_out) in src.chunks_exact(self.width).zip(tmp.chunks_exact_mut(self.width)) {
            self.horizontal(row_in, row_out);
        }
        self.vertical(&tmp)
    }

    /// One row of the horizontal pass, as one shifted axpy per tap (vectorises).
    fn horizontal(&self, row: &[f64], out: &mut [f64]) {
        let (r, w) = (self.radius(), self.width);
        for (k, g) in self.taps.iter().enumerate() {
            // out[x] += g · row[x + k − r] for every x with 0 ≤ x + k − r < w.
            let (x_lo, x_hi) = (r.saturating_sub(k), (w + r).saturating_sub(k).min(w));
            if x_lo >= x_hi {
                continue;
            }
            let src = &row[x_lo + k - r..x_hi + k - r];
            for (o, v) in out[x_lo..x_hi].iter_mut().zip(src) {
                *o += g * v;
            }
        }
    }

    fn vertical(&self, src: &[f64]) -> Vec<f64> {
        let (r, w, h) = (self.radius(), self.width, self.height);
        let mut out = vec![0.0; src.len()];
        for (y, row_out) in out.chunks_exact_mut(w).enumerate() {
            let lo = y.saturating_sub(r);
            let hi = (y + r).min(h - 1);
            for yy in lo..=hi {
                let g = self.taps[yy + r - y];
                for (o, v) in row_out.iter_mut().zip(&src[yy * w..(yy + 1) * w]) {
                    *o += g * v;
                }
            }
        }
        out
    }
}

/// One channel's SSIM with the shared blur, mask weights and `1/G(m)`.
struct SsimPlane<'a> {
    blur: &'a Blur,
    weights: &'a [f64],
    inv_norm: &'a [f64],
    c1: f64,
    c2: f64,
}

impl SsimPlane<'_> {
    /// The mask-normalised local average `G(m·v)/G(m)`.
    fn local_mean(&self, v: impl Iterator<Item = f64>) -> Vec<f64> {
        let weighted: Vec<f64> = v.zip(self.weights).map(|(v, m)| v * m).collect();
        let mut out = self.blur.apply(&weighted);
        for (o, n) in out.iter_mut().zip(self.inv_norm) {
            *o *= n;
        }
        out
    }

    /// `(Σ_p m_p S(p), ∂/∂x of that sum)` (the gradient is empty unless `want_grad`).
    ///
    /// With `A1 = 2μxμy + C1`, `A2 = 2σxy + C2`, `B1 = μx² + μy² + C1`, `B2 = σx² + σy² + C2`,
    /// `S = A1 A2 / (B1 B2)`, and taking `μx`, `E[x²]`, `E[xy]` as the independent statistics:
    /// `∂S/∂μx = S (2μy/A1 − 2μy/A2 − 2μx/B1 + 2μx/B2)`, `∂S/∂E[x²] = −S/B2`,
    /// `∂S/∂E[xy] = 2S/A2`. Each statistic is `G(m·f(x))/G(m)`, whose adjoint gives
    /// `∂/∂x_q = m_q [G(gμ/N) + 2 x_q G(gxx/N) + y_q G(gxy/N)](q)` with `g· = m_p ∂S/∂·`, `N = G(m)`.
    fn eval(&self, x: &[f64], y: &[f64], want_grad: bool) -> (f64, Vec<f64>) {
        let mx = self.local_mean(x.iter().copied());
        let my = self.local_mean(y.iter().copied());
        let exx = self.local_mean(x.iter().map(|v| v * v));
        let eyy = self.local_mean(y.iter().map(|v| v * v));
        let exy = self.local_mean(x.iter().zip(y).map(|(a, b)| a * b));
        let n = x.len();
        let mut sum = 0.0;
        let (mut g_mu, mut g_xx, mut g_xy) =
            if want_grad { (vec![0.0; n], vec![0.0; n], vec![0.0; n]) } else { (Vec::new(), Vec::new(), Vec::new()) };
        for p in 0..n {
            let m = self.weights[p];
            if m == 0.0 {
                continue;
            }
            let (ux, uy) = (mx[p], my[p]);
            let sxx = exx[p] - ux * ux;
            let syy = eyy[p] - uy * uy;
            let sxy = exy[p] - ux * uy;
            let a1 = 2.0 * ux * uy + self.c1;
            let a2 = 2.0 * sxy + self.c2;
            let b1 = ux * ux + uy * uy + self.c1;
            let b2 = sxx + syy + self.c2;
            let s = a1 * a2 / (b1 * b2);
            sum += m * s;
            if want_grad {
                let ms = m * s * self.inv_norm[p];
                g_mu[p] = ms * (2.0 * uy / a1 - 2.0 * uy / a2 - 2.0 * ux / b1 + 2.0 * ux / b2);
                g_xx[p] = -ms / b2;
                g_xy[p] = 2.0 * ms / a2;
            }
        }
        if !want_grad {
            return (sum, Vec::new());
        }
        let (b_mu, b_xx, b_xy) = (self.blur.apply(&g_mu), self.blur.apply(&g_xx), self.blur.apply(&g_xy));
        let grad = (0..n).map(|q| self.weights[q] * (b_mu[q] + 2.0 * x[q] * b_xx[q] + y[q] * b_xy[q])).collect();
        (sum, grad)
    }
}
