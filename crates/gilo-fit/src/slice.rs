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
//!
//! A slice may also be restricted to one [`ZSpan`] of a fixed coordinate that lives on `[0, 1)`
//! split into spans (the boundary parameter of a domain with several curves): only the lobes
//! whose mean, taken modulo 1, lies in the span are sliced (at that reduced mean), with period
//! `hi − lo` on a closed span and none on an open one, so that spans never share a lobe. The
//! fitter keeps a lobe in its span as it moves ([`crate::slicer::Slicer::wrap_mean`]).
//!
//! A slice may finally be **folded** ([`Folding`]): the function on the kept coordinates is
//! the sum of every sliced lobe and its images under point maps `x ↦ ±x + o` (a point
//! reflection or a translation, so the image keeps the covariance Σ'), as on a domain whose
//! edges are glued to one another (the equal-area octahedral square: each edge folds onto
//! itself through a half-turn about its midpoint). An image is emitted only where it reaches the
//! folding's window (every kept axis within `√`[`PERIODIC_IMAGE_MAHALANOBIS`] marginal σ of it).
//! Backward, an image's `(gw, gμ, G)` reach its sliced lobe as `(gw, ±gμ, G)`.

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
    /// The span of the (single) fixed coordinate whose lobes alone are sliced (module docs).
    pub span: Option<ZSpan>,
    /// Images of every sliced lobe under point maps of the kept coordinates (module docs).
    pub folding: Option<Folding>,
}

/// A point map of the kept coordinates, `x ↦ sign·x + offset` with `sign = ±1`.
#[derive(Debug, Clone, PartialEq)]
pub struct PointMap {
    /// `+1` (a translation) or `−1` (a point reflection through `offset / 2`).
    pub sign: f64,
    /// The offset, one per kept coordinate.
    pub offset: Vec<f64>,
}

/// The images that fold a slice (module docs): maps, and the window `[lo, hi]` per kept
/// coordinate where an image must reach to be emitted.
#[derive(Debug, Clone, PartialEq)]
pub struct Folding {
    /// The point maps (the identity is implied and always emitted).
    pub maps: Vec<PointMap>,
    /// `[lo, hi]` per kept coordinate.
    pub window: Vec<[f64; 2]>,
}

impl Folding {
    /// Whether a lobe at `mean` with covariance `cov` (f × f) reaches the window.
    fn reaches(&self, mean: &[f64], cov: &[f64]) -> bool {
        let f = mean.len();
        self.window.iter().enumerate().all(|(r, &[lo, hi])| {
            let gap = (lo - mean[r]).max(mean[r] - hi).max(0.0);
            gap * gap <= PERIODIC_IMAGE_MAHALANOBIS * cov[r * f + r]
        })
    }
}

/// One interval `[lo, hi)` of a coordinate on `[0, 1)`, closed (periodic with period `hi − lo`,
/// like the boundary parameter along a closed curve) or open.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZSpan {
    /// Start of the span.
    pub lo: f64,
    /// End of the span (exclusive).
    pub hi: f64,
    /// Whether the span is periodic (its end joins its start).
    pub closed: bool,
}

impl ZSpan {
    /// The whole of `[0, 1)`, closed: a single closed curve.
    pub const WHOLE_CLOSED: ZSpan = ZSpan { lo: 0.0, hi: 1.0, closed: true };

    /// The span's length `hi − lo`, its period when closed.
    pub fn period(&self) -> f64 {
        self.hi - self.lo
    }

    /// The offsets of the images of a lobe of this span: `0`, and `∓(hi − lo)` when closed.
    pub fn shifts(&self) -> Vec<f64> {
        if self.closed { vec![0.0, -self.period(), self.period()] } else { vec![0.0] }
    }
}

/// The index of the span of `spans` (sorted, covering `[0, 1)`) that holds `z` modulo 1.
pub fn span_of(spans: &[ZSpan], z: f64) -> usize {
    let z = z.rem_euclid(1.0);
    spans.partition_point(|s| s.lo <= z).saturating_sub(1)
}

/// Whether `spans` are sorted, non-empty, contiguous and cover `[0, 1)`.
pub fn spans_cover_unit(spans: &[ZSpan]) -> bool {
    let contiguous = spans.windows(2).all(|w| w[0].hi == w[1].lo);
    let ordered = spans.iter().all(|s| s.lo < s.hi);
    contiguous && ordered && spans.first().is_some_and(|s| s.lo == 0.0) && spans.last().is_some_and(|s| s.hi == 1.0)
}

/// Periodic images with a squared Mahalanobis distance above this are dropped: their density is
/// below `e⁻⁴⁰ ≈ 4·10⁻¹⁸` of the lobe's peak.
pub const PERIODIC_IMAGE_MAHALANOBIS: f64 = 80.0;

impl SliceSpec {
    /// Conditioning on `fixed = values`, keeping every other coordinate in ascending order.
    pub fn condition(dim: usize, fixed: &[usize], values: &[f64]) -> Result<Self> {
        let keep = (0..dim).filter(|k| !fixed.contains(k)).collect();
        let s = Self { keep, fixed: fixed.to_vec(), values: values.to_vec(), period: None, span: None, folding: None };
        s.check(dim)?;
        Ok(s)
    }

    /// Marginal onto `keep`.
    pub fn marginal(dim: usize, keep: &[usize]) -> Result<Self> {
        let s = Self {
            keep: keep.to_vec(),
            fixed: Vec::new(),
            values: Vec::new(),
            period: None,
            span: None,
            folding: None,
        };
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

    /// The same slice restricted to the lobes of `span` (module docs): periodic with period
    /// `hi − lo` if the span is closed.
    pub fn within(self, span: ZSpan) -> Result<Self> {
        let mut s = if span.closed { self.periodic(span.period())? } else { self };
        if s.fixed.len() != 1 || !(0.0 <= span.lo && span.lo < span.hi && span.hi <= 1.0) {
            return Err(GiloError::InvalidArgument(format!(
                "a span slice fixes exactly one coordinate and has 0 ≤ lo < hi ≤ 1 (got {} fixed, {span:?})",
                s.fixed.len()
            )));
        }
        s.span = Some(span);
        Ok(s)
    }

    /// The same slice folded by `folding` (module docs): one offset and one window interval per
    /// kept coordinate, signs ±1.
    pub fn folded(mut self, folding: Folding) -> Result<Self> {
        let f = self.keep.len();
        let bad_map = |m: &PointMap| {
            m.offset.len() != f || m.offset.iter().any(|v| !v.is_finite()) || (m.sign != 1.0 && m.sign != -1.0)
        };
        if folding.window.len() != f
            || folding.window.iter().any(|w| w[0].partial_cmp(&w[1]) != Some(std::cmp::Ordering::Less))
            || folding.maps.iter().any(bad_map)
        {
            return Err(GiloError::InvalidArgument(format!(
                "a folding needs a window interval lo < hi and an offset per kept coordinate ({f}) and signs ±1"
            )));
        }
        self.folding = Some(folding);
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
    /// The sign of the point map that made each sliced lobe (+1 for the lobe itself).
    sign: Vec<f64>,
}

impl SliceCache {
    /// The source lobe of each sliced lobe, in the sliced mixture's order.
    pub fn sources(&self) -> &[usize] {
        &self.source
    }
}

/// Slices `m` by `spec`, returning the sliced mixture and the cache for [`slice_backward`].
/// Without a period or span, sliced lobe `i` comes from lobe `i`; a periodic slice appends the
/// images, and a span slice skips the lobes of other spans.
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
        sign: Vec::with_capacity(n),
    };
    let mut w = vec![0.0; m.channels()];
    let (mut mean, mut cov) = (vec![0.0; f], vec![0.0; f * f]);
    for (i, lobe) in m.lobes().enumerate() {
        // A span slice sees its own lobes only, each at its mean reduced modulo 1.
        let reduction = match spec.span {
            Some(span) => {
                let mu = lobe.mean[spec.fixed[0]];
                let reduced = mu.rem_euclid(1.0);
                if !(span.lo <= reduced && reduced < span.hi) {
                    continue;
                }
                mu - reduced
            }
            None => 0.0,
        };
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
            let delta: Vec<f64> =
                (0..k).map(|r| spec.values[r] + shift + reduction - lobe.mean[spec.fixed[r]]).collect();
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
            let identity = PointMap { sign: 1.0, offset: vec![0.0; f] };
            let maps = std::iter::once(&identity).chain(spec.folding.iter().flat_map(|fold| &fold.maps));
            for (j, map) in maps.enumerate() {
                let image: Vec<f64> = mean.iter().zip(&map.offset).map(|(x, o)| map.sign * x + o).collect();
                if j > 0 && spec.folding.as_ref().is_some_and(|fold| !fold.reaches(&image, &cov)) {
                    continue;
                }
                out.push(&w, &image, &cov)?;
                cache.source.push(i);
                cache.sign.push(map.sign);
                cache.density.push(density);
                cache.a.extend_from_slice(&a);
                cache.delta.extend_from_slice(&delta);
                cache.b.extend_from_slice(&b);
                cache.t_inv.extend_from_slice(&t_inv[..k * k]);
            }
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
        // An image x ↦ ±x + o passes ±gμ' to its sliced lobe (Σ' and w' are unchanged).
        let mut signed = [0.0; MAX_DIM];
        for (o, g) in signed.iter_mut().zip(&upstream.mean[i * f..(i + 1) * f]) {
            *o = cache.sign[i] * g;
        }
        let (gw, gmu, gcov) =
            (&upstream.weight[i * ch..(i + 1) * ch], &signed[..f], &upstream.cov[i * f * f..(i + 1) * f * f]);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2D mixture (x, z) of unit-weight lobes at the given z, σx = 0.1, σz = 0.05.
    fn lobes_at(zs: &[f64]) -> Mixture {
        let mut m = Mixture::new(2, 1).unwrap();
        for &z in zs {
            m.push(&[1.0], &[0.0, z], &[0.01, 0.0, 0.0, 0.0025]).unwrap();
        }
        m
    }

    #[test]
    fn a_span_slice_sees_its_own_lobes_with_images_at_its_period() {
        let (a, b) = (ZSpan { lo: 0.0, hi: 0.5, closed: true }, ZSpan { lo: 0.5, hi: 1.0, closed: false });
        assert!(spans_cover_unit(&[a, b]) && !spans_cover_unit(&[b, a]));
        assert_eq!((span_of(&[a, b], 0.49), span_of(&[a, b], 0.5), span_of(&[a, b], -0.2)), (0, 1, 1));
        // Lobe 0 (z = 0.02) is span a's; lobe 1 (z = 0.52) is span b's; lobe 2 (z = 1.04) is a's,
        // read at 0.04.
        let m = lobes_at(&[0.02, 0.52, 1.04]);
        let at = |v: f64, span: ZSpan| {
            let spec = SliceSpec::condition(2, &[1], &[v]).unwrap().within(span).unwrap();
            slice_forward(&m, &spec).unwrap().0
        };
        let density = |d: f64| (-0.5 * d * d / 0.0025).exp() / (std::f64::consts::TAU * 0.0025).sqrt();
        // Near a's end, its lobes act through their images at +0.5; span b's lobe not at all.
        let end = at(0.48, a);
        let total: f64 = end.weights().iter().sum();
        assert!((total - density(0.04) - density(0.06)).abs() < 1e-9 * total, "{total}");
        // Span b is open: its lobe acts at 0.52 only, not through an image at 0.52 ± 0.5.
        let open = at(0.98, b).weights().iter().sum::<f64>();
        assert!((open - density(0.46)).abs() <= 1e-9 * open && open < 1e-9 * density(0.04), "{open}");
        assert!(
            SliceSpec::condition(2, &[1], &[0.1]).unwrap().within(ZSpan { lo: 0.5, hi: 0.4, closed: false }).is_err()
        );
    }
}
