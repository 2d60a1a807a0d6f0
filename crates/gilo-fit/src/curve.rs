//! Fitting 1-D Gaussian mixtures to tabulated curves: emission spectra, colour-matching functions
//! and reflectances.
//!
//! **Model.** `f(x) = Σ_k w_k N(x; μ_k, σ_k²)` with the normalised Gaussian
//! `N(x; μ, σ²) = exp(−(x − μ)²/2σ²) / (σ√(2π))` (MATH.md, Convention), so `w_k` is lobe `k`'s
//! area.
//!
//! **Sampling.** A [`Curve`] holds samples `(x_i, y_i)`. The model's prediction of sample `i` is
//! - [`CurveSample::Point`]: `f̂_i = f(x_i)`;
//! - [`CurveSample::BinAverage`]: `f̂_i = (1/h_i) ∫_{e_i}^{e_{i+1}} f = Σ_k w_k [Φ(β_ik) − Φ(α_ik)] / h_i`
//!   with `α_ik = (e_i − μ_k)/σ_k`, `β_ik = (e_{i+1} − μ_k)/σ_k`, `Φ` the standard normal CDF and
//!   bin edges halfway between samples, `e_i = (x_{i−1} + x_i)/2`, the end bins reaching half a
//!   spacing beyond the end samples. The bin width `h_i = e_{i+1} − e_i` is the local spacing
//!   `(x_{i+1} − x_{i−1})/2` (the one neighbour's distance at either end); on a uniform grid the
//!   bin is exactly `[x_i − h/2, x_i + h/2]`, and on an uneven one the bins still tile the range.
//!   `Φ(β) − Φ(α)` is taken from the small tails `Φ(−|z|) = ½ erfc(|z|/√2)`, so it keeps its
//!   relative precision far from the lobe, and each edge is evaluated once for its two bins.
//!
//! **Loss.** Trapezoid-weighted least squares: `L = Σ_i r_i²` with residuals
//! `r_i = √t_i (f̂_i − y_i)` and trapezoid weights `t_0 = (x_1 − x_0)/2`,
//! `t_i = (x_{i+1} − x_{i−1})/2`, `t_{n−1} = (x_{n−1} − x_{n−2})/2`, so `L ≈ ∫ (f̂ − y)²`. The
//! reported error is `rel_l2 = √(L / Σ_i t_i y_i²)`.
//!
//! **Parameterisation.** Each lobe is three free numbers `p = (θ, μ, s)` ([`CurveParameterisation`]):
//! `w = e^θ` when weights must be non-negative (else `w = θ`), and `σ = σ_min + e^s`, so no
//! lobe can be negative or narrower than `σ_min`. During fitting every step is projected onto
//! `μ ∈ [x_0 − span, x_{n−1} + span]`, `e^s ∈ [10⁻³ σ_min, 4·span]` (`span = x_{n−1} − x_0`) and
//! `|w| ≤ 100 Σ_i t_i |y_i|` (non-negative weights also `w ≥ 10⁻¹⁵ Σ_i t_i |y_i|`), so a lobe that
//! drifts off the data can neither leave for good nor grow without limit.
//!
//! **Algorithm** (deterministic: no randomness, no threads). Greedy growth: each new lobe is seeded
//! on the current residual `e_i = y_i − f̂_i`, from two candidates — the largest positive residual
//! (centre by a parabola through its three samples, `σ` from the residual's half-maximum width
//! `σ = HWHM/√(2 ln 2)`, weight matching the peak sample) and the positive run of largest area
//! (`w` = its trapezoid area, `μ`, `σ` its centroid and spread); with signed weights "positive"
//! means "of the sign of the largest `|e_i|`". Each candidate is refined alone against the fixed
//! others and the one with the lower loss is kept; then all lobes are refined together. Every
//! refinement is Levenberg–Marquardt with Marquardt-scaled damping
//! `(JᵀJ + λ diag JᵀJ) δ = −Jᵀr`, the analytic Jacobian of [`curve_residual_jacobian`], steps that
//! do not lower `L` rejected (λ × 4) and accepted ones relaxing λ ÷ 3. During growth a refinement
//! stops once the last 5 accepted steps lowered `L` by less than 0.01% each on average (it only has
//! to prepare the next seed); the final polish of all lobes runs to 10⁻¹⁰. Each refinement is
//! capped at [`CurveFitOptions::max_iterations`]. The fit cuts each lobe at 12σ (dropping
//! contributions below `5·10⁻³²` of its peak); the reported errors are those of the returned
//! mixture, uncut. Growth stops at the lobe budget, when the target `rel_l2` is met, or when no
//! candidate lowers the loss (so a fit may hold fewer lobes than asked).
//!
//! **Negative data.** With `non_negative` set, samples below zero are not an error: the fit is the
//! best non-negative mixture, the negative part simply stays in the residual (and in `rel_l2`).
//! Data with no positive sample gives an empty mixture. Callers that want to reject negative data
//! check it first.

use gilo_core::linalg;
use gilo_core::{GiloError, Mixture, Result};

/// [`curve_residual_jacobian`] and the reported errors evaluate a lobe only within this many
/// standard deviations (plus half the widest bin) of its mean. Beyond that `exp(−z²/2)` and
/// `erfc(z/√2)` underflow to exactly zero in f64, so the cut changes no value.
const EXACT_SUPPORT_Z: f64 = 40.0;

/// The fit itself cuts lobes at this many standard deviations, dropping contributions below
/// `e^{−72} ≈ 5·10⁻³²` of a lobe's peak: far below any sample's rounding, and it makes the
/// normal equations of narrow lobes several times cheaper.
const FIT_SUPPORT_Z: f64 = 12.0;

/// Levenberg–Marquardt stops when its last [`LM_WINDOW`] accepted steps lowered the loss by less
/// than this fraction each on average (the final polish).
const LM_FTOL: f64 = 1e-10;

/// The same tolerance for the refinements during growth, which only prepare the next seed.
const GROWTH_FTOL: f64 = 1e-4;

/// Number of accepted steps over which the loss decrease is averaged.
const LM_WINDOW: usize = 5;

/// Bound on `|w|` relative to the curve's area `Σ_i t_i |y_i|`, so that a lobe that drifts off
/// the data cannot grow without limit.
const MAX_WEIGHT: f64 = 100.0;

/// Iteration cap for refining a single candidate lobe against the others held fixed.
const CANDIDATE_ITERATIONS: usize = 20;

/// Tabulated samples `(x_i, y_i)` of a curve, `x` strictly increasing and every value finite.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Abscissae (e.g. wavelengths in nm), strictly increasing.
    pub x: Vec<f64>,
    /// Values at `x`, finite.
    pub y: Vec<f64>,
}

impl Curve {
    /// A curve from its samples after [`Curve::validate`].
    pub fn new(x: Vec<f64>, y: Vec<f64>) -> Result<Curve> {
        let curve = Curve { x, y };
        curve.validate()?;
        Ok(curve)
    }

    /// Checks `len(x) = len(y) ≥ 2`, every value finite and `x_{i+1} > x_i`.
    pub fn validate(&self) -> Result<()> {
        let (x, y) = (&self.x, &self.y);
        if x.len() != y.len() {
            return Err(GiloError::InvalidArgument(format!("curve has {} x values but {} y values", x.len(), y.len())));
        }
        if x.len() < 2 {
            return Err(GiloError::InvalidArgument(format!("a curve needs at least 2 samples, got {}", x.len())));
        }
        if let Some(i) = x.iter().zip(y).position(|(a, b)| !a.is_finite() || !b.is_finite()) {
            return Err(GiloError::NonFinite(format!("curve sample {i}: x = {}, y = {}", x[i], y[i])));
        }
        if let Some(i) = x.windows(2).position(|w| w[1] <= w[0]) {
            return Err(GiloError::InvalidArgument(format!(
                "curve x must be strictly increasing: x[{i}] = {} then x[{}] = {}",
                x[i],
                i + 1,
                x[i + 1]
            )));
        }
        Ok(())
    }
}

/// How many lobes a curve fit may use.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CurveBudget {
    /// Grow to this many lobes (fewer only when no further lobe lowers the loss).
    Lobes(usize),
    /// Grow until `rel_l2 ≤ rel_l2` or `max_lobes` lobes.
    TargetRelL2 {
        /// Target relative error `√(Σ t_i (f̂_i − y_i)² / Σ t_i y_i²)`.
        rel_l2: f64,
        /// Most lobes to use when the target is not met.
        max_lobes: usize,
    },
}

/// What a sample `y_i` measures of the underlying function `f`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CurveSample {
    /// The value at the sample: `y_i = f(x_i)`.
    Point,
    /// The mean over the sample's bin: `y_i = (1/h_i) ∫_{e_i}^{e_{i+1}} f` with edges halfway
    /// between samples, `h_i = e_{i+1} − e_i` the local spacing (on a uniform grid the bin is
    /// `[x_i − h/2, x_i + h/2]`); for a lobe this is
    /// `w [Φ((e_{i+1} − μ)/σ) − Φ((e_i − μ)/σ)] / h_i`.
    BinAverage,
}

/// Options of [`fit_curve`].
#[derive(Debug, Clone, PartialEq)]
pub struct CurveFitOptions {
    /// How many lobes to use.
    pub budget: CurveBudget,
    /// Weights `w = e^θ ≥ 0` when set, else signed `w = θ`.
    pub non_negative: bool,
    /// What each sample measures.
    pub sample: CurveSample,
    /// Lower bound `σ_min` on every lobe's `σ = σ_min + e^s`; `0` means half the finest sample
    /// spacing, `σ_min = ½ min_i (x_{i+1} − x_i)` (see [`CurveFitOptions::min_sigma_for`]).
    pub min_sigma: f64,
    /// Levenberg–Marquardt iterations allowed in each refinement (one after every added lobe,
    /// and the final polish).
    pub max_iterations: usize,
}

impl Default for CurveFitOptions {
    /// 8 lobes, non-negative weights, point samples, automatic `σ_min`, 100 iterations.
    fn default() -> Self {
        Self {
            budget: CurveBudget::Lobes(8),
            non_negative: true,
            sample: CurveSample::Point,
            min_sigma: 0.0,
            max_iterations: 100,
        }
    }
}

impl CurveFitOptions {
    /// The `σ_min` used for `curve`: `min_sigma` when positive, else `½ min_i (x_{i+1} − x_i)`.
    pub fn min_sigma_for(&self, curve: &Curve) -> f64 {
        if self.min_sigma > 0.0 {
            self.min_sigma
        } else {
            0.5 * curve.x.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min)
        }
    }

    fn check(&self) -> Result<()> {
        if !(self.min_sigma.is_finite() && self.min_sigma >= 0.0) {
            return Err(GiloError::InvalidArgument(format!(
                "min_sigma must be finite and ≥ 0 (0 = automatic), got {}",
                self.min_sigma
            )));
        }
        if let CurveBudget::TargetRelL2 { rel_l2, .. } = self.budget
            && !(rel_l2.is_finite() && rel_l2 >= 0.0)
        {
            return Err(GiloError::InvalidArgument(format!("target rel_l2 must be finite and ≥ 0, got {rel_l2}")));
        }
        Ok(())
    }
}

/// The result of [`fit_curve`].
#[derive(Debug, Clone)]
pub struct CurveFit {
    /// The fitted `f(x) = Σ_k w_k N(x; μ_k, σ_k²)`: 1-d, 1 channel.
    pub mixture: Mixture,
    /// `√(Σ_i t_i (f̂_i − y_i)² / Σ_i t_i y_i²)` over the samples (trapezoid weights `t_i`; 0 for
    /// the zero curve).
    pub rel_l2: f64,
    /// `max_i |f̂_i − y_i|`.
    pub max_abs_error: f64,
    /// Levenberg–Marquardt iterations (Jacobian evaluations) over all refinements.
    pub iterations: usize,
}

/// How a lobe's three free parameters `p = (θ, μ, s)` map to `(w, μ, σ)`:
/// `w = e^θ` if `non_negative` else `w = θ`, and `σ = σ_min + e^s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveParameterisation {
    /// Whether `w = e^θ` (else `w = θ`).
    pub non_negative: bool,
    /// `σ_min ≥ 0` in `σ = σ_min + e^s`.
    pub min_sigma: f64,
}

impl CurveParameterisation {
    /// `(w, μ, σ) = (e^θ or θ, μ, σ_min + e^s)` of the lobe parameters `p = [θ, μ, s]`.
    pub fn decode(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let w = if self.non_negative { p[0].exp() } else { p[0] };
        (w, p[1], self.min_sigma + p[2].exp())
    }

    /// `dw/dθ`: `e^θ` or 1.
    fn weight_derivative(&self, theta: f64) -> f64 {
        if self.non_negative { theta.exp() } else { 1.0 }
    }

    /// The parameters `[θ, μ, s] = [ln w or w, μ, ln(σ − σ_min)]` of a lobe; errors when `w ≤ 0`
    /// with non-negative weights or `σ ≤ σ_min`.
    pub fn encode(&self, w: f64, mu: f64, sigma: f64) -> Result<[f64; 3]> {
        if !(w.is_finite() && mu.is_finite() && sigma.is_finite()) {
            return Err(GiloError::NonFinite(format!("lobe w = {w}, μ = {mu}, σ = {sigma}")));
        }
        if self.non_negative && w <= 0.0 {
            return Err(GiloError::InvalidArgument(format!("non-negative parameterisation needs w > 0, got {w}")));
        }
        if sigma <= self.min_sigma {
            return Err(GiloError::InvalidArgument(format!("σ = {sigma} must exceed σ_min = {}", self.min_sigma)));
        }
        let theta = if self.non_negative { w.ln() } else { w };
        Ok([theta, mu, (sigma - self.min_sigma).ln()])
    }

    /// The 1-d, 1-channel mixture `Σ_k w_k N(x; μ_k, σ_k²)` of the flat parameters
    /// `[θ_0, μ_0, s_0, θ_1, …]`.
    pub fn mixture(&self, params: &[f64]) -> Result<Mixture> {
        if !params.len().is_multiple_of(3) {
            return Err(GiloError::Dimension(format!("{} parameters are not whole lobes of 3", params.len())));
        }
        let mut m = Mixture::new(1, 1)?;
        for p in params.chunks_exact(3) {
            let (w, mu, sigma) = self.decode([p[0], p[1], p[2]]);
            m.push(&[w], &[mu], &[sigma * sigma])?;
        }
        m.validate()?;
        Ok(m)
    }
}

/// Residuals `r_i = √t_i (f̂_i − y_i)` of the curve fit at the flat lobe parameters
/// `params = [θ_0, μ_0, s_0, θ_1, …]` and their Jacobian, the hand-written backward pass.
///
/// Returns `(r, J)` with `J[j·n + i] = ∂r_i/∂p_j` (`n` samples; one contiguous column per
/// parameter). With `g_ik` lobe `k`'s unit-weight prediction of sample `i`,
/// `∂r_i/∂θ_k = √t_i g_ik dw/dθ`, `∂r_i/∂μ_k = √t_i w_k ∂g_ik/∂μ` and
/// `∂r_i/∂s_k = √t_i w_k (∂g_ik/∂σ) e^{s_k}`, where
/// - Point, `z = (x_i − μ)/σ`, `g = φ(z)/σ`: `∂g/∂μ = g z/σ`, `∂g/∂σ = g (z² − 1)/σ`;
/// - BinAverage, `α = (e_i − μ)/σ`, `β = (e_{i+1} − μ)/σ`, `g = [Φ(β) − Φ(α)]/h_i`:
///   `∂g/∂μ = (φ(α) − φ(β))/(σ h_i)`,
///   `∂g/∂σ = (α φ(α) − β φ(β))/(σ h_i)`.
pub fn curve_residual_jacobian(
    curve: &Curve,
    sample: CurveSample,
    parameterisation: &CurveParameterisation,
    params: &[f64],
) -> Result<(Vec<f64>, Vec<f64>)> {
    curve.validate()?;
    if !(parameterisation.min_sigma.is_finite() && parameterisation.min_sigma >= 0.0) {
        return Err(GiloError::InvalidArgument(format!(
            "σ_min must be finite and ≥ 0, got {}",
            parameterisation.min_sigma
        )));
    }
    if !params.len().is_multiple_of(3) {
        return Err(GiloError::Dimension(format!("{} parameters are not whole lobes of 3", params.len())));
    }
    if let Some(j) = params.iter().position(|p| !p.is_finite()) {
        return Err(GiloError::NonFinite(format!("parameter {j} is {}", params[j])));
    }
    let samples = Samples::new(curve, sample, EXACT_SUPPORT_Z);
    let mut eval = Eval::default();
    samples.evaluate(parameterisation, params, None, &mut eval, true);
    Ok((eval.resid, eval.jac))
}

/// Fits a 1-d Gaussian mixture to `curve` (see the module docs for the model, loss and algorithm).
///
/// The zero curve gives an empty mixture with `rel_l2 = 0`.
pub fn fit_curve(curve: &Curve, options: &CurveFitOptions) -> Result<CurveFit> {
    curve.validate()?;
    options.check()?;
    let param = CurveParameterisation { non_negative: options.non_negative, min_sigma: options.min_sigma_for(curve) };
    let samples = Samples::new(curve, options.sample, FIT_SUPPORT_Z);
    let (max_lobes, target) = match options.budget {
        CurveBudget::Lobes(n) => (n, 0.0),
        CurveBudget::TargetRelL2 { rel_l2, max_lobes } => (max_lobes, rel_l2),
    };
    let n = curve.x.len();
    let span = curve.x[n - 1] - curve.x[0];
    let mass_scale: f64 = samples.t.iter().zip(&curve.y).map(|(t, y)| t * y.abs()).sum();
    let bounds = Bounds {
        mu: (curve.x[0] - span, curve.x[n - 1] + span),
        s: ((1e-3 * param.min_sigma).ln(), (4.0 * span).ln()),
        theta: if param.non_negative {
            ((1e-15 * mass_scale).ln(), (MAX_WEIGHT * mass_scale).ln())
        } else {
            (-MAX_WEIGHT * mass_scale, MAX_WEIGHT * mass_scale)
        },
    };
    let lm = Lm { samples: &samples, param, bounds };
    let mut params: Vec<f64> = Vec::new();
    let mut cur = Eval::default();
    lm.samples.evaluate(&param, &params, None, &mut cur, false);
    let mut iterations = 0;
    let rel = |loss: f64| if samples.norm2 > 0.0 { (loss / samples.norm2).sqrt() } else { 0.0 };
    while params.len() / 3 < max_lobes && rel(cur.loss) > target && samples.norm2 > 0.0 {
        let residual: Vec<f64> = curve.y.iter().zip(&cur.pred).map(|(y, p)| y - p).collect();
        let mut best: Option<([f64; 3], f64)> = None;
        for seed in seeds(&samples, &param, &residual) {
            let Ok(p) = param.encode(seed.0, seed.1, seed.2) else { continue };
            let mut p = p.to_vec();
            lm.bounds.project(&mut p);
            let mut eval = Eval::default();
            iterations += lm.refine(
                &mut p,
                Some(&cur.pred),
                CANDIDATE_ITERATIONS.min(options.max_iterations),
                GROWTH_FTOL,
                &mut eval,
            );
            if eval.loss < best.map_or(cur.loss, |b| b.1) {
                best = Some(([p[0], p[1], p[2]], eval.loss));
            }
        }
        let Some((lobe, _)) = best else { break };
        params.extend_from_slice(&lobe);
        let mut eval = Eval::default();
        iterations += lm.refine(&mut params, None, options.max_iterations, GROWTH_FTOL, &mut eval);
        cur = eval;
    }
    if !params.is_empty() {
        let mut eval = Eval::default();
        iterations += lm.refine(&mut params, None, options.max_iterations, LM_FTOL, &mut eval);
        cur = eval;
    }
    // Report the errors of the returned mixture without the fit's cut.
    Samples::new(curve, options.sample, EXACT_SUPPORT_Z).evaluate(&param, &params, None, &mut cur, false);
    let max_abs_error = cur.pred.iter().zip(&curve.y).map(|(p, y)| (p - y).abs()).fold(0.0, f64::max);
    Ok(CurveFit { mixture: param.mixture(&params)?, rel_l2: rel(cur.loss), max_abs_error, iterations })
}

/// Seeds `(w, μ, σ)` for a new lobe from the residual `e`: the peak seed and the largest-area seed.
fn seeds(samples: &Samples, param: &CurveParameterisation, e: &[f64]) -> Vec<(f64, f64, f64)> {
    let x = samples.x;
    let n = x.len();
    let scale = samples.y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // The sign of lobe to add: positive for non-negative weights, else that of the largest |e|.
    let peak_of = |sign: f64| (0..n).fold(0, |b, i| if sign * e[i] > sign * e[b] { i } else { b });
    let sign = if param.non_negative {
        1.0
    } else {
        let p = (0..n).fold(0, |b, i| if e[i].abs() > e[b].abs() { i } else { b });
        if e[p] < 0.0 { -1.0 } else { 1.0 }
    };
    let p = peak_of(sign);
    let ep = sign * e[p];
    if ep <= 1e-14 * scale {
        return Vec::new();
    }
    let sigma_floor = param.min_sigma * 1.01 + 1e-12 * (x[n - 1] - x[0]);
    let mut out = Vec::with_capacity(2);

    // Peak seed: parabola vertex through the three samples around the peak, σ from the half-max
    // width, weight so that the lobe reproduces the peak sample.
    let mut mu = x[p];
    if p > 0 && p + 1 < n {
        let (x0, x1, x2) = (x[p - 1], x[p], x[p + 1]);
        let (y0, y1, y2) = (sign * e[p - 1], ep, sign * e[p + 1]);
        let d0 = (y1 - y0) / (x1 - x0);
        let d1 = (y2 - y1) / (x2 - x1);
        let curv = (d1 - d0) / (x2 - x0);
        if curv < 0.0 {
            mu = (0.5 * (x0 + x1) - d0 / (2.0 * curv)).clamp(x0, x2);
        }
    }
    let half = 0.5 * ep;
    let mut left = p;
    while left > 0 && sign * e[left - 1] > half {
        left -= 1;
    }
    let mut right = p;
    while right + 1 < n && sign * e[right + 1] > half {
        right += 1;
    }
    let cross = |a: usize, b: usize| {
        let (ya, yb) = (sign * e[a], sign * e[b]);
        x[a] + (x[b] - x[a]) * (half - ya) / (yb - ya)
    };
    let hw_left = (left > 0).then(|| x[p] - cross(left - 1, left));
    let hw_right = (right + 1 < n).then(|| cross(right + 1, right) - x[p]);
    let hwhm = match (hw_left, hw_right) {
        (Some(l), Some(r)) => 0.5 * (l + r),
        (Some(h), None) | (None, Some(h)) => h,
        (None, None) => 0.5 * (x[n - 1] - x[0]),
    };
    let sigma = (hwhm / (2.0 * std::f64::consts::LN_2).sqrt()).max(sigma_floor);
    let mut g = 0.0;
    samples.for_each_basis(mu, sigma, p, p + 1, |_, v, _, _| g = v);
    if g > 0.0 {
        out.push((sign * ep / g, mu, sigma));
    }

    // Area seed: the run of same-signed residual with the largest trapezoid area.
    let mut best: Option<(f64, usize, usize)> = None;
    let mut i = 0;
    while i < n {
        if sign * e[i] <= 0.0 {
            i += 1;
            continue;
        }
        let start = i;
        let mut area = 0.0;
        while i < n && sign * e[i] > 0.0 {
            area += samples.t[i] * sign * e[i];
            i += 1;
        }
        if best.is_none_or(|b| area > b.0) {
            best = Some((area, start, i));
        }
    }
    if let Some((area, a, b)) = best
        && area > 0.0
    {
        let mean = (a..b).map(|i| samples.t[i] * sign * e[i] * x[i]).sum::<f64>() / area;
        let var = (a..b).map(|i| samples.t[i] * sign * e[i] * (x[i] - mean).powi(2)).sum::<f64>() / area;
        out.push((sign * area, mean, var.sqrt().max(sigma_floor)));
    }
    out
}

/// The samples with their trapezoid weights and bins.
struct Samples<'a> {
    x: &'a [f64],
    y: &'a [f64],
    /// Trapezoid weights `t_i`.
    t: Vec<f64>,
    sqrt_t: Vec<f64>,
    /// Bin edges `e_0 < … < e_n`, bin `i` being `[e_i, e_{i+1}]` (BinAverage only).
    edges: Vec<f64>,
    /// How far beyond `x_i` its bin reaches at most (0 for Point).
    reach: f64,
    /// Lobes are evaluated within `support_z` standard deviations (plus `reach`) of their mean.
    support_z: f64,
    sample: CurveSample,
    /// `Σ t_i y_i²`.
    norm2: f64,
}

/// One evaluation of the model at the samples.
#[derive(Default)]
struct Eval {
    /// `f̂_i` (without any fixed base).
    pred: Vec<f64>,
    /// `r_i = √t_i (f̂_i + base_i − y_i)`.
    resid: Vec<f64>,
    /// `∂r_i/∂p_j` at `jac[j·n + i]` (when asked for).
    jac: Vec<f64>,
    /// Per lobe, the sample range `lo..hi` outside which its column is exactly zero.
    supports: Vec<(usize, usize)>,
    /// `Σ r_i²`.
    loss: f64,
}

impl<'a> Samples<'a> {
    fn new(curve: &'a Curve, sample: CurveSample, support_z: f64) -> Self {
        let x = &curve.x;
        let n = x.len();
        let t: Vec<f64> = (0..n).map(|i| 0.5 * (x[(i + 1).min(n - 1)] - x[i.saturating_sub(1)])).collect();
        let edges: Vec<f64> = match sample {
            CurveSample::Point => Vec::new(),
            CurveSample::BinAverage => (0..=n)
                .map(|i| match i {
                    0 => x[0] - 0.5 * (x[1] - x[0]),
                    i if i == n => x[n - 1] + 0.5 * (x[n - 1] - x[n - 2]),
                    i => 0.5 * (x[i - 1] + x[i]),
                })
                .collect(),
        };
        let reach = edges.windows(2).zip(x.iter()).fold(0.0f64, |r, (e, x)| r.max(e[1] - x).max(x - e[0]));
        let norm2 = t.iter().zip(&curve.y).map(|(t, y)| t * y * y).sum();
        let sqrt_t = t.iter().map(|v| v.sqrt()).collect();
        Self { x, y: &curve.y, t, sqrt_t, edges, reach, support_z, sample, norm2 }
    }

    /// Calls `f(i, g_i, ∂g_i/∂μ, ∂g_i/∂σ)` for the samples `i ∈ lo..hi` of a unit-weight lobe
    /// `N(·; μ, σ²)`. BinAverage evaluates `erfc` and `φ` once per edge, shared by the two bins
    /// that meet there.
    fn for_each_basis(&self, mu: f64, sigma: f64, lo: usize, hi: usize, mut f: impl FnMut(usize, f64, f64, f64)) {
        match self.sample {
            CurveSample::Point => {
                for i in lo..hi {
                    let z = (self.x[i] - mu) / sigma;
                    let g = std_normal_pdf(z) / sigma;
                    f(i, g, g * z / sigma, g * (z * z - 1.0) / sigma);
                }
            }
            CurveSample::BinAverage => {
                let edge = |e: f64| {
                    let z = (e - mu) / sigma;
                    (z, normal_tail(z), std_normal_pdf(z))
                };
                let (mut za, mut ta, mut pa) = edge(self.edges[lo]);
                for i in lo..hi {
                    let (b, h) = (self.edges[i + 1], self.edges[i + 1] - self.edges[i]);
                    let (zb, tb, pb) = edge(b);
                    // Φ(z_b) − Φ(z_a) from the small tails T(z) = Φ(−|z|).
                    let mass = if za >= 0.0 {
                        ta - tb
                    } else if zb <= 0.0 {
                        tb - ta
                    } else {
                        1.0 - ta - tb
                    };
                    let sh = sigma * h;
                    f(i, mass / h, (pa - pb) / sh, (za * pa - zb * pb) / sh);
                    (za, ta, pa) = (zb, tb, pb);
                }
            }
        }
    }

    /// Samples `lo..hi` where a lobe at `(μ, σ)` can be nonzero.
    fn support(&self, mu: f64, sigma: f64) -> (usize, usize) {
        let r = self.support_z * sigma + self.reach;
        (self.x.partition_point(|&v| v < mu - r), self.x.partition_point(|&v| v <= mu + r))
    }

    /// Evaluates the model (plus an optional fixed `base` prediction) at `params` into `out`.
    fn evaluate(
        &self,
        param: &CurveParameterisation,
        params: &[f64],
        base: Option<&[f64]>,
        out: &mut Eval,
        with_jac: bool,
    ) {
        let n = self.x.len();
        out.pred.clear();
        out.pred.resize(n, 0.0);
        out.supports.clear();
        out.jac.clear();
        if with_jac {
            out.jac.resize(params.len() * n, 0.0);
        }
        for (k, p) in params.chunks_exact(3).enumerate() {
            let (w, mu, sigma) = param.decode([p[0], p[1], p[2]]);
            let dw = param.weight_derivative(p[0]);
            let ds = sigma - param.min_sigma;
            let (lo, hi) = self.support(mu, sigma);
            out.supports.push((lo, hi));
            let col = 3 * k * n;
            let (pred, jac) = (&mut out.pred, &mut out.jac);
            self.for_each_basis(mu, sigma, lo, hi, |i, g, g_mu, g_sigma| {
                pred[i] += w * g;
                if with_jac {
                    let st = self.sqrt_t[i];
                    jac[col + i] = st * g * dw;
                    jac[col + n + i] = st * w * g_mu;
                    jac[col + 2 * n + i] = st * w * g_sigma * ds;
                }
            });
        }
        out.resid.clear();
        out.resid.extend((0..n).map(|i| self.sqrt_t[i] * (out.pred[i] + base.map_or(0.0, |b| b[i]) - self.y[i])));
        out.loss = out.resid.iter().map(|r| r * r).sum();
    }
}

/// Box bounds applied to the parameters after every step.
struct Bounds {
    /// Range of `μ`.
    mu: (f64, f64),
    /// Range of `s = ln(σ − σ_min)`.
    s: (f64, f64),
    /// Range of `θ`.
    theta: (f64, f64),
}

impl Bounds {
    fn project(&self, params: &mut [f64]) {
        for p in params.chunks_exact_mut(3) {
            p[0] = p[0].clamp(self.theta.0, self.theta.1);
            p[1] = p[1].clamp(self.mu.0, self.mu.1);
            p[2] = p[2].clamp(self.s.0, self.s.1);
        }
    }
}

/// Levenberg–Marquardt on the curve residual.
struct Lm<'a> {
    samples: &'a Samples<'a>,
    param: CurveParameterisation,
    bounds: Bounds,
}

impl Lm<'_> {
    /// Refines `params` (with `base` held fixed) for at most `max_iter` iterations; leaves the
    /// evaluation at the final parameters in `cur` and returns the iterations used.
    fn refine(&self, params: &mut Vec<f64>, base: Option<&[f64]>, max_iter: usize, ftol: f64, cur: &mut Eval) -> usize {
        let n = self.samples.x.len();
        let m = params.len();
        self.samples.evaluate(&self.param, params, base, cur, true);
        let mut trial = Eval::default();
        let (mut a, mut g, mut chol, mut step) = (vec![0.0; m * m], vec![0.0; m], vec![0.0; m * m], vec![0.0; m]);
        let mut lambda = 1e-3;
        let mut iterations = 0;
        let mut history = std::collections::VecDeque::with_capacity(LM_WINDOW + 1);
        while iterations < max_iter && cur.loss > 0.0 {
            iterations += 1;
            normal_equations(cur, n, m, &mut a, &mut g);
            let max_diag = (0..m).map(|j| a[j * m + j]).fold(0.0, f64::max);
            if max_diag <= 0.0 {
                break;
            }
            let improved = loop {
                chol.copy_from_slice(&a);
                for j in 0..m {
                    chol[j * m + j] += lambda * a[j * m + j].max(1e-12 * max_diag);
                }
                step.copy_from_slice(&g);
                if linalg::spd_solve_in_place(&mut chol, m, &mut step) {
                    let mut candidate: Vec<f64> = params.iter().zip(&step).map(|(p, d)| p - d).collect();
                    self.bounds.project(&mut candidate);
                    self.samples.evaluate(&self.param, &candidate, base, &mut trial, true);
                    if trial.loss < cur.loss {
                        lambda = (lambda / 3.0).max(1e-12);
                        *params = candidate;
                        break true;
                    }
                }
                lambda *= 4.0;
                if lambda > 1e12 {
                    break false;
                }
            };
            if !improved {
                break;
            }
            history.push_back(cur.loss);
            std::mem::swap(cur, &mut trial);
            if history.len() > LM_WINDOW {
                history.pop_front();
            }
            let oldest = history[0];
            if oldest - cur.loss <= history.len() as f64 * ftol * oldest {
                break;
            }
        }
        iterations
    }
}

/// `A = JᵀJ` (`m × m`, row-major) and `g = Jᵀr`, by 3×3 lobe blocks over the overlap of the
/// two lobes' supports.
fn normal_equations(e: &Eval, n: usize, m: usize, a: &mut [f64], g: &mut [f64]) {
    let cols = |k: usize, lo: usize, hi: usize| -> [&[f64]; 3] {
        let c = |j: usize| &e.jac[j * n + lo..j * n + hi];
        [c(3 * k), c(3 * k + 1), c(3 * k + 2)]
    };
    let lobes = m / 3;
    for k in 0..lobes {
        let (lo, hi) = e.supports[k];
        let r = [&e.resid[lo..hi]; 3];
        let gk = block(cols(k, lo, hi), r);
        for c in 0..3 {
            g[3 * k + c] = gk[c][0];
        }
        for l in k..lobes {
            let (from, to) = (lo.max(e.supports[l].0), hi.min(e.supports[l].1));
            let b = if from < to { block(cols(k, from, to), cols(l, from, to)) } else { [[0.0; 3]; 3] };
            for (p, row) in b.iter().enumerate() {
                for (q, &v) in row.iter().enumerate() {
                    a[(3 * k + p) * m + 3 * l + q] = v;
                    a[(3 * l + q) * m + 3 * k + p] = v;
                }
            }
        }
    }
}

/// The 3×3 dot products `Σ_i u_p[i] v_q[i]` of equally long columns in one pass (nine independent
/// sums, each in sample order, so results are reproducible).
fn block(u: [&[f64]; 3], v: [&[f64]; 3]) -> [[f64; 3]; 3] {
    let len = u[0].len();
    let [u0, u1, u2] = u;
    let [v0, v1, v2] = v;
    let (u0, u1, u2, v0, v1, v2) = (&u0[..len], &u1[..len], &u2[..len], &v0[..len], &v1[..len], &v2[..len]);
    let mut acc = [0.0f64; 9];
    for i in 0..len {
        let (a0, a1, a2, b0, b1, b2) = (u0[i], u1[i], u2[i], v0[i], v1[i], v2[i]);
        acc[0] += a0 * b0;
        acc[1] += a0 * b1;
        acc[2] += a0 * b2;
        acc[3] += a1 * b0;
        acc[4] += a1 * b1;
        acc[5] += a1 * b2;
        acc[6] += a2 * b0;
        acc[7] += a2 * b1;
        acc[8] += a2 * b2;
    }
    [[acc[0], acc[1], acc[2]], [acc[3], acc[4], acc[5]], [acc[6], acc[7], acc[8]]]
}

/// `φ(z) = exp(−z²/2)/√(2π)`.
fn std_normal_pdf(z: f64) -> f64 {
    const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;
    INV_SQRT_2PI * (-0.5 * z * z).exp()
}

/// The smaller tail `T(z) = Φ(−|z|) = ½ erfc(|z|/√2)` of the standard normal.
fn normal_tail(z: f64) -> f64 {
    0.5 * erfc(z.abs() * std::f64::consts::FRAC_1_SQRT_2)
}

/// The complementary error function `erfc(x) = (2/√π) ∫_x^∞ e^{−t²} dt`, to about 3e-13
/// relative, from two classical expansions:
/// - `|x| < 2`: `erf x = (2/√π) e^{−x²} Σ_n 2ⁿ x^{2n+1} / (1·3·5···(2n+1))`, a series of
///   positive terms (no cancellation), and `erfc = 1 − erf`;
/// - `2 ≤ |x| < 27.3`: Laplace's continued fraction
///   `erfc x = (e^{−x²}/√π) / (x + (1/2)/(x + 1/(x + (3/2)/(x + 2/(x + …)))))`, 60 levels evaluated
///   from the bottom up;
/// - beyond, 0 (below the smallest subnormal); `erfc(−x) = 2 − erfc(x)`.
pub fn erfc(x: f64) -> f64 {
    const TWO_OVER_SQRT_PI: f64 = std::f64::consts::FRAC_2_SQRT_PI;
    if x.is_nan() {
        return x;
    }
    let a = x.abs();
    let tail = if a < 2.0 {
        let (a2, mut term, mut sum, mut n) = (a * a, a, a, 0.0);
        while term > 1e-17 * sum {
            n += 1.0;
            term *= 2.0 * a2 / (2.0 * n + 1.0);
            sum += term;
        }
        1.0 - TWO_OVER_SQRT_PI * (-a2).exp() * sum
    } else if a < 27.3 {
        let f = (1..=60).rev().fold(a, |f, k| a + 0.5 * k as f64 / f);
        0.5 * TWO_OVER_SQRT_PI * (-a * a).exp() / f
    } else {
        0.0
    };
    if x < 0.0 { 2.0 - tail } else { tail }
}
