//! Slicing an N-d mixture to the 2D (or any lower-d) mixture that is rendered and compared,
//! forward and backward: conditioning (MATH.md §3) and marginalisation (§4).
//!
//! Conditioning lobe `w N([f; k]; μ, Σ)` at `k = v`, with `T = Σkk`, `δ = v − μk`, `a = T⁻¹δ` and
//! `B = Σfk T⁻¹`:
//!
//! ```text
//! w' = w N(v; μk, T),   μ' = μf + B δ,   Σ' = Σff − B Σkf
//! ```
//!
//! Backward, from upstream `(gw', gμ', G')` (G' symmetric) with `gN = Σ_c gw'_c w_c`:
//!
//! ```text
//! ∂w    = gw' N
//! ∂δ    = −gN N a + Bᵀ gμ'                          (∂μk = −∂δ)
//! ∂T    = gN N ½(a aᵀ − T⁻¹) + Bᵀ G' B − sym(Bᵀ (gμ' δᵀ) T⁻¹)
//! ∂Σfk  = −2 G' B + gμ' δᵀ T⁻¹                      (split half into each off-diagonal block)
//! ∂Σff  = G',  ∂μf = gμ'
//! ```
//!
//! All covariance gradients use the symmetric convention of `gilo-raster`: a perturbation `ε`
//! of both `Σij` and `Σji` changes `L` by `2ε ∂L/∂Σij`.
//!
//! A periodic slice (one fixed coordinate with period `p`, such as the boundary parameter of a
//! closed curve) is the sum of the conditionals at `v − p`, `v` and `v + p`: the slice of the
//! periodic extension `Σ_k f(·, v + k p)`. Each lobe emits its image at `v` and, where it is
//! not negligible (`δᵀT⁻¹δ ≤` [`PERIODIC_IMAGE_MAHALANOBIS`]), at `v ± p`; the backward pass
//! sums the images' gradients into their source lobe.

use crate::params::MixtureGrad;
use gilo_core::linalg::{self, LN_2PI, MAX_DIM};
use gilo_core::{GiloError, Mixture, Result};

/// How a slice is taken: the kept coordinates (in output order) and, for conditioning, the
/// coordinates fixed and their values. An empty `fixed` list with `marginal = false` is the
/// identity (fitting a 2D mixture directly).
#[derive(Debug, Clone, PartialEq)]
pub struct SliceSpec {
    /// Coordinates that remain, in the order of the output.
    pub keep: Vec<usize>,
    /// Coordinates conditioned on (empty for a marginal).
    pub fixed: Vec<usize>,
    /// Values of the fixed coordinates.
    pub values: Vec<f64>,
    /// Period of the (single) fixed coordinate, for a periodic slice (see the module docs).
    pub period: Option<f64>,
}

/// Periodic images with a squared Mahalanobis distance above this are dropped: their density is
/// below `e⁻⁴⁰ ≈ 4·10⁻¹⁸` of the lobe's peak.
pub const PERIODIC_IMAGE_MAHALANOBIS: f64 = 80.0;

impl SliceSpec {
    /// Conditioning on `fixed = values`, keeping every other coordinate in ascending order.
    pub fn condition(dim: usize, fixed: &[usize], values: &[f64]) -> Result<Self> {
        let keep = (0..dim).filter(|k| !fixed.contains(k)).collect();
        let s = Self { keep, fixed: fixed.to_vec(), values: values.to_vec(), period: None };
        s.check(dim)?;
        Ok(s)
    }

    /// Marginal onto `keep`.
    pub fn marginal(dim: usize, keep: &[usize]) -> Result<Self> {
        let s = Self { keep: keep.to_vec(), fixed: Vec::new(), values: Vec::new(), period: None };
        s.check(dim)?;
        Ok(s)
    }

    /// The same slice of the extension periodic in the fixed coordinate, with period `period`.
    pub fn periodic(mut self, period: f64) -> Result<Self> {
        if self.fixed.len() != 1 || !(period.is_finite() && period > 0.0) {
            return Err(GiloError::InvalidArgument(format!(
                "a periodic slice fixes exactly one coordinate and has a positive period (got {} fixed, period {period})",
                self.fixed.len()
            )));
        }
        self.period = Some(period);
        Ok(self)
    }

    /// The offsets of the fixed value that a lobe may be sliced at: `0`, then `∓p` if periodic.
    fn image_offsets(&self) -> &'static [f64] {
        if self.period.is_some() { &[0.0, -1.0, 1.0] } else { &[0.0] }
    }

    fn check(&self, dim: usize) -> Result<()> {
        let mut seen = [false; MAX_DIM];
        for &k in self.keep.iter().chain(&self.fixed) {
            if k >= dim || seen[k] {
                return Err(GiloError::Dimension(format!("slice coordinate {k} out of range or repeated")));
            }
            seen[k] = true;
        }
        if self.keep.is_empty() || self.fixed.len() != self.values.len() {
            return Err(GiloError::Dimension("a slice keeps ≥ 1 coordinate and gives one value per fixed one".into()));
        }
        if self.values.iter().any(|v| !v.is_finite()) {
            return Err(GiloError::NonFinite("slice value".into()));
        }
        Ok(())
    }
}

/// Per-lobe quantities of the forward pass that the backward pass reuses.
#[derive(Debug, Clone)]
pub struct SliceCache {
    spec: SliceSpec,
    /// The source lobe of each sliced lobe (several for the images of a periodic slice).
    source: Vec<usize>,
    /// `N(v; μk, T)` per lobe (1 for marginals).
    density: Vec<f64>,
    /// `a = T⁻¹ δ`, N × k.
    a: Vec<f64>,
    /// `δ = v − μk`, N × k.
    delta: Vec<f64>,
    /// `B = Σfk T⁻¹`, N × f × k.
    b: Vec<f64>,
    /// `T⁻¹`, N × k × k.
    t_inv: Vec<f64>,
}

/// Slices `m` by `spec`, returning the sliced mixture and the cache for [`slice_backward`].
/// Without a period, sliced lobe `i` comes from lobe `i`; a periodic slice appends the images.
pub fn slice_forward(m: &Mixture, spec: &SliceSpec) -> Result<(Mixture, SliceCache)> {
    spec.check(m.dim())?;
    let d = m.dim();
    let (f, k) = (spec.keep.len(), spec.fixed.len());
    let n = m.len();
    let mut out = Mixture::new(f, m.channels())?;
    let mut cache = SliceCache {
        spec: spec.clone(),
        source: Vec::with_capacity(n),
        density: Vec::with_capacity(n),
        a: Vec::with_capacity(n * k),
        delta: Vec::with_capacity(n * k),
        b: Vec::with_capacity(n * f * k),
        t_inv: Vec::with_capacity(n * k * k),
    };
    let mut w = vec![0.0; m.channels()];
    let (mut mean, mut cov) = (vec![0.0; f], vec![0.0; f * f]);
    for (i, lobe) in m.lobes().enumerate() {
        let s = |r: usize, c: usize| lobe.cov[r * d + c];
        // T = Σkk and its inverse through Cholesky solves.
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        for (r, &kr) in spec.fixed.iter().enumerate() {
            for (c, &kc) in spec.fixed.iter().enumerate() {
                l[r * k + c] = s(kr, kc);
            }
        }
        if !linalg::cholesky_in_place(&mut l[..k * k], k) {
            return Err(GiloError::NotSpd { index: i, why: "conditioned block is not SPD".into() });
        }
        let mut t_inv = [0.0; MAX_DIM * MAX_DIM];
        for c in 0..k {
            let mut e = [0.0; MAX_DIM];
            e[c] = 1.0;
            linalg::forward_solve_in_place(&l[..k * k], k, &mut e[..k]);
            linalg::backward_solve_transposed_in_place(&l[..k * k], k, &mut e[..k]);
            for r in 0..k {
                t_inv[r * k + c] = e[r];
            }
        }
        let log_norm = k as f64 * LN_2PI + linalg::log_det_from_cholesky(&l[..k * k], k);
        // B = Σfk T⁻¹ and Σ' = Σff − B Σkf do not depend on the slice value.
        let mut b = vec![0.0; f * k];
        for (r, &fr) in spec.keep.iter().enumerate() {
            for c in 0..k {
                b[r * k + c] = (0..k).map(|e| s(fr, spec.fixed[e]) * t_inv[e * k + c]).sum();
            }
            for (c, &fc) in spec.keep.iter().enumerate().take(r + 1) {
                let v = s(fr, fc) - (0..k).map(|e| b[r * k + e] * s(spec.fixed[e], fc)).sum::<f64>();
                cov[r * f + c] = v;
                cov[c * f + r] = v;
            }
        }
        for &offset in spec.image_offsets() {
            let shift = offset * spec.period.unwrap_or(0.0);
            let delta: Vec<f64> = (0..k).map(|r| spec.values[r] + shift - lobe.mean[spec.fixed[r]]).collect();
            let a: Vec<f64> = (0..k).map(|r| (0..k).map(|c| t_inv[r * k + c] * delta[c]).sum()).collect();
            let maha: f64 = delta.iter().zip(&a).map(|(x, y)| x * y).sum();
            if offset != 0.0 && maha > PERIODIC_IMAGE_MAHALANOBIS {
                continue;
            }
            let density = if k == 0 { 1.0 } else { (-0.5 * (log_norm + maha)).exp() };
            for (r, &fr) in spec.keep.iter().enumerate() {
                mean[r] = lobe.mean[fr] + (0..k).map(|c| b[r * k + c] * delta[c]).sum::<f64>();
            }
            for (o, x) in w.iter_mut().zip(lobe.weight) {
                *o = x * density;
            }
            out.push(&w, &mean, &cov)?;
            cache.source.push(i);
            cache.density.push(density);
            cache.a.extend_from_slice(&a);
            cache.delta.extend_from_slice(&delta);
            cache.b.extend_from_slice(&b);
            cache.t_inv.extend_from_slice(&t_inv[..k * k]);
        }
    }
    Ok((out, cache))
}

/// Back-propagates gradients of the sliced mixture (`upstream`, over `keep`) to the N-d
/// mixture `m` (formulas in the module docs). `m` must be the mixture given to [`slice_forward`].
pub fn slice_backward(m: &Mixture, cache: &SliceCache, upstream: &MixtureGrad) -> Result<MixtureGrad> {
    let spec = &cache.spec;
    let (d, ch) = (m.dim(), m.channels());
    let (f, k) = (spec.keep.len(), spec.fixed.len());
    let n = cache.source.len();
    if upstream.weight.len() != n * ch || upstream.mean.len() != n * f || upstream.cov.len() != n * f * f {
        return Err(GiloError::Dimension("upstream gradient does not match the slice".into()));
    }
    if cache.source.last().is_some_and(|&i| i >= m.len()) {
        return Err(GiloError::Dimension("the mixture is not the one that was sliced".into()));
    }
    let mut g = MixtureGrad::zeros(m.len(), d, ch);
    for (i, &src) in cache.source.iter().enumerate() {
        let lobe = m.lobe(src);
        let (gw, gmu, gcov) = (
            &upstream.weight[i * ch..(i + 1) * ch],
            &upstream.mean[i * f..(i + 1) * f],
            &upstream.cov[i * f * f..(i + 1) * f * f],
        );
        let dens = cache.density[i];
        let a = &cache.a[i * k..(i + 1) * k];
        let delta = &cache.delta[i * k..(i + 1) * k];
        let b = &cache.b[i * f * k..(i + 1) * f * k];
        let ti = &cache.t_inv[i * k * k..(i + 1) * k * k];
        let g_n: f64 = gw.iter().zip(lobe.weight).map(|(x, y)| x * y).sum();
        for (o, x) in g.weight[src * ch..(src + 1) * ch].iter_mut().zip(gw) {
            *o += x * dens;
        }
        let glog = g_n * dens;
        let gd = &mut g.cov[src * d * d..(src + 1) * d * d];
        let gm = &mut g.mean[src * d..(src + 1) * d];
        // Kept block: ∂Σff = G', ∂μf = gμ'.
        for (r, &fr) in spec.keep.iter().enumerate() {
            gm[fr] += gmu[r];
            for (c, &fc) in spec.keep.iter().enumerate() {
                gd[fr * d + fc] += gcov[r * f + c];
            }
        }
        if k == 0 {
            continue;
        }
        // gB = gμ' δᵀ; ∂δ = −glog a + Bᵀ gμ'.
        for e in 0..k {
            let bt_gmu: f64 = (0..f).map(|r| b[r * k + e] * gmu[r]).sum();
            gm[spec.fixed[e]] -= -glog * a[e] + bt_gmu;
        }
        // ∂Σfk = −2 G' B + gB T⁻¹, split evenly between the (f, k) and (k, f) entries.
        for (r, &fr) in spec.keep.iter().enumerate() {
            for (e, &ke) in spec.fixed.iter().enumerate() {
                let from_cov: f64 = -2.0 * (0..f).map(|q| gcov[r * f + q] * b[q * k + e]).sum::<f64>();
                let from_mean: f64 = gmu[r] * (0..k).map(|q| delta[q] * ti[q * k + e]).sum::<f64>();
                let v = 0.5 * (from_cov + from_mean);
                gd[fr * d + ke] += v;
                gd[ke * d + fr] += v;
            }
        }
        // ∂T = glog ½(aaᵀ − T⁻¹) + Bᵀ G' B − sym(Bᵀ gB T⁻¹), with Bᵀ gB = (Bᵀ gμ') δᵀ.
        let bt_gmu: Vec<f64> = (0..k).map(|e| (0..f).map(|r| b[r * k + e] * gmu[r]).sum()).collect();
        let delta_ti: Vec<f64> = (0..k).map(|e| (0..k).map(|q| delta[q] * ti[q * k + e]).sum()).collect();
        for (p, &kp) in spec.fixed.iter().enumerate() {
            for (q, &kq) in spec.fixed.iter().enumerate() {
                let logn = glog * 0.5 * (a[p] * a[q] - ti[p * k + q]);
                let btgb: f64 =
                    (0..f).map(|r| b[r * k + p] * (0..f).map(|c| gcov[r * f + c] * b[c * k + q]).sum::<f64>()).sum();
                let mean_term = -0.5 * (bt_gmu[p] * delta_ti[q] + bt_gmu[q] * delta_ti[p]);
                gd[kp * d + kq] += logn + btgb + mean_term;
            }
        }
    }
    Ok(g)
}
