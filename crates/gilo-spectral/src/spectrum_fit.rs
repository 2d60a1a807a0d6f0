//! 1-d Gaussian fits of tabulated spectra (illuminants, CMFs), and Wyman, Sloan and Shirley
//! 2013's multi-lobe analytic CMFs as the baseline at its own parameter count.

use crate::table::Table;
use gilo_core::{Mixture, Result};
use gilo_fit::curve::{Curve, CurveBudget, CurveFit, CurveFitOptions, CurveSample, fit_curve};

/// Fits column `column` of `table` with the given budget. The fit is negative-free when the
/// data is, and treats a table coarser than 1 nm as bin averages, whose lobes may be as narrow
/// as a fifth of the step: an emission line narrower than the step keeps its mass and shape
/// (FL11 at 20 lobes: 2.6% rel L2 with σ ≥ half a step, 0.4% with σ ≥ a fifth).
pub fn fit_spectrum(table: &Table, column: usize, budget: CurveBudget) -> Result<CurveFit> {
    let curve = Curve::new(table.lambda.clone(), table.columns[column].clone())?;
    let step = table.lambda.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    let binned = step > 1.0 + 1e-9;
    let options = CurveFitOptions {
        budget,
        non_negative: table.columns[column].iter().all(|v| *v >= 0.0),
        sample: if binned { CurveSample::BinAverage } else { CurveSample::Point },
        min_sigma: if binned { 0.2 * step } else { 0.0 },
        ..CurveFitOptions::default()
    };
    fit_curve(&curve, &options)
}

/// Fits several columns of `table`, each with `budget`, packed into one C-channel 1-d mixture
/// whose lobes fitted to column c have weight only in channel c (so `inner_product(m, u)` gives
/// one integral per column). Returns the mixture and each column's rel L2.
pub fn fit_columns(table: &Table, columns: &[usize], budget: CurveBudget) -> Result<(Mixture, Vec<f64>)> {
    let mut out = Mixture::new(1, columns.len())?;
    let mut errors = Vec::with_capacity(columns.len());
    for (c, &column) in columns.iter().enumerate() {
        let fit = fit_spectrum(table, column, budget)?;
        errors.push(fit.rel_l2);
        for l in fit.mixture.lobes() {
            let mut w = vec![0.0; columns.len()];
            w[c] = l.weight[0];
            out.push(&w, l.mean, l.cov)?;
        }
    }
    Ok((out, errors))
}

/// The CIE CMFs (`xbar, ybar, zbar`) fitted with `lobes` lobes each, as a 3-channel mixture:
/// `inner_product(cmf, u)` is the XYZ of u ([`fit_columns`]).
pub fn fit_cmf(table: &Table, lobes: usize) -> Result<(Mixture, Vec<f64>)> {
    let columns = ["xbar", "ybar", "zbar"].map(|n| table.column_index(n)).into_iter().collect::<Result<Vec<_>>>()?;
    fit_columns(table, &columns, CurveBudget::Lobes(lobes))
}

/// The budget of an illuminant fitted on the fly for a closed-form colour: 0.3% rel L2, at
/// most 48 lobes (at 1% FL11's lines still cost the UV brightener CIBA12 ΔE00 1.4).
pub const ILLUMINANT_BUDGET: CurveBudget = CurveBudget::TargetRelL2 { rel_l2: 0.003, max_lobes: 48 };

/// CMF lobes per function used by the closed-form colour commands by default.
pub const DEFAULT_CMF_LOBES: usize = 8;

/// Wyman, Sloan and Shirley 2013 (JCGT 2(2)), the multi-lobe fit of the CIE 1931 CMFs: sums of
/// piecewise Gaussians `α exp(−½ (λ − μ)² / σ²)` with σ = σ₁ left of μ and σ₂ right of it.
/// Rows are (α, μ, σ₁, σ₂) in nm.
pub const WYMAN_2013: [&[[f64; 4]]; 3] = [
    &[[1.056, 599.8, 37.9, 31.0], [0.362, 442.0, 16.0, 26.7], [-0.065, 501.1, 20.4, 26.2]],
    &[[0.821, 568.8, 46.9, 40.5], [0.286, 530.9, 16.3, 31.1]],
    &[[1.217, 437.0, 11.8, 36.0], [0.681, 459.0, 26.0, 13.8]],
];

/// Parameters of [`WYMAN_2013`]: 4 per piecewise lobe, 7 lobes.
pub const WYMAN_2013_PARAMETERS: usize = 28;

/// The Wyman 2013 approximation of CMF `c` (0 = x̄, 1 = ȳ, 2 = z̄) at λ nm.
pub fn wyman_2013(c: usize, lambda: f64) -> f64 {
    WYMAN_2013[c]
        .iter()
        .map(|&[a, mu, s1, s2]| {
            let s = if lambda < mu { s1 } else { s2 };
            a * (-0.5 * ((lambda - mu) / s).powi(2)).exp()
        })
        .sum()
}

/// Relative L2 `‖f̂ − f‖ / ‖f‖` over a table column's samples.
pub fn rel_l2_on_samples(table: &Table, column: usize, f: impl Fn(f64) -> f64) -> f64 {
    let (mut e, mut n) = (0.0, 0.0);
    for (&l, &y) in table.lambda.iter().zip(&table.columns[column]) {
        e += (f(l) - y).powi(2);
        n += y * y;
    }
    (e / n.max(f64::MIN_POSITIVE)).sqrt()
}
