//! What the estimators read at a path vertex: a material's operator in every form they use, a
//! light's emission spectrum likewise, and the colour-matching functions.
//!
//! Every estimator uses the same fitted operators, spectra and CMF mixture, so all converge to
//! the same image: the closed forms through the fixed-size lobes of `gilo_core::small`, HWSS by
//! point evaluation, the reference through their samples on a 5 nm grid.

use crate::colour::cmf_table;
use crate::dense::{DenseOperator, Grid};
use crate::spectrum_fit::{DEFAULT_CMF_LOBES, fit_cmf};
use gilo_core::hybrid::HybridOperator;
use gilo_core::small::{CmfLobe, Lobe1, Lobe2, SmallHybrid, cmf_lobes_from_mixture, lobes1_from_mixture};
use gilo_core::{Mixture, Result};

/// The reference grid step, nm (the "at most 5 nm").
pub const REFERENCE_STEP_NM: f64 = 5.0;

/// The reference grid's range, nm: wider than the CMFs and the measured data, because the
/// closed forms and HWSS integrate the fitted mixtures over all wavelengths, and a fitted
/// excitation lobe can reach far into the UV (HERPIORA's at 276 nm, σ 81 nm). On 300–830 nm
/// the reference lost 0.25% of HERPIORA's colour under D65; on this range it agrees with the
/// closed form to 1e-6 (z̄, whose narrowest lobes have σ ≈ 2 nm, to 3e-5).
pub const REFERENCE_RANGE: [f64; 2] = [100.0, 900.0];

/// The reference grid: [`REFERENCE_RANGE`] every [`REFERENCE_STEP_NM`].
pub fn reference_grid() -> Grid {
    Grid {
        lambda: crate::table::grid(REFERENCE_RANGE[0], REFERENCE_RANGE[1], REFERENCE_STEP_NM),
        step: REFERENCE_STEP_NM,
    }
}

/// The visible range over which Russian roulette measures a material's albedo, nm.
const ALBEDO_RANGE: [f64; 2] = [400.0, 700.0];

/// Russian roulette keeps a path with its material's albedo, clamped to this range.
pub const SURVIVAL_RANGE: [f64; 2] = [0.05, 0.95];

/// `N(x; μ, σ²)`.
pub fn gauss(x: f64, mean: f64, var: f64) -> f64 {
    let d = x - mean;
    (-0.5 * d * d / var).exp() / (std::f64::consts::TAU * var).sqrt()
}

/// `Σ w N(λ; μ, σ²)` of plain lobes.
pub fn eval_lobes(lobes: &[Lobe1], lambda: f64) -> f64 {
    lobes.iter().map(|l| l.weight * gauss(lambda, l.mean, l.var)).sum()
}

/// A diffuse material `K / π` with `K = K_off + r δ` (fluorescent) or `r δ` (plain).
#[derive(Debug, Clone)]
pub struct Material {
    /// The name in the scene file.
    pub name: String,
    /// Its index in the scene's materials.
    pub index: u32,
    /// The operator.
    pub operator: HybridOperator,
    /// The same as fixed-size lobes, for the closed forms and HWSS.
    pub small: SmallHybrid,
    /// Its transpose `Kᵀ(λo, λi) = K(λi, λo)`, for stochastic summation on the camera side.
    pub transposed: SmallHybrid,
    /// The same on the reference grid.
    pub dense: DenseOperator,
    /// Russian roulette's survival probability after this material.
    pub survival: f64,
}

impl Material {
    /// Material `index` from a 1-channel operator, on `grid`.
    pub fn new(name: &str, index: u32, operator: HybridOperator, grid: &Grid) -> Result<Self> {
        let small = SmallHybrid::from_operator(&operator)?;
        let transposed = SmallHybrid::from_operator(&operator.transpose())?;
        let dense = DenseOperator::from_hybrid(grid.clone(), &operator)?;
        let survival = albedo(&dense).clamp(SURVIVAL_RANGE[0], SURVIVAL_RANGE[1]);
        Ok(Self { name: name.into(), index, operator, small, transposed, dense, survival })
    }

    /// True when the material re-radiates (has an off-diagonal part).
    pub fn fluorescent(&self) -> bool {
        !self.small.off.is_empty()
    }

    /// The reflectance `r(λ)`.
    pub fn reflectance(&self, lambda: f64) -> f64 {
        eval_lobes(&self.small.diag, lambda)
    }

    /// The conditional `K_off(λo, ·)` at `λo` as 1-d lobes over λi (MATH.md §4): each lobe
    /// `w N([λo; λi]; μ, Σ)` becomes `w N(λo; μo, Σoo) · N(λi; μi + Σoi (λo − μo)/Σoo,
    /// Σii − Σoi²/Σoo)`. Written into `out` (cleared first).
    pub fn excitation_at(&self, lambda_o: f64, out: &mut Vec<Lobe1>) {
        out.clear();
        out.extend(self.small.off.iter().map(|l: &Lobe2| {
            let [soo, soi, sii] = l.cov;
            Lobe1 {
                weight: l.weight * gauss(lambda_o, l.mean[0], soo),
                mean: l.mean[1] + soi * (lambda_o - l.mean[0]) / soo,
                var: sii - soi * soi / soo,
            }
        }));
    }
}

/// The mean over [`ALBEDO_RANGE`] of the light a material sends out per unit input,
/// `Σ_o A[o][i]`: a wavelength-free number, so that Russian roulette is the same for every
/// estimator.
fn albedo(a: &DenseOperator) -> f64 {
    let n = a.grid.len();
    let (mut sum, mut count) = (0.0, 0);
    for (i, &l) in a.grid.lambda.iter().enumerate() {
        if (ALBEDO_RANGE[0]..=ALBEDO_RANGE[1]).contains(&l) {
            sum += (0..n).map(|o| a.matrix[o * n + i]).sum::<f64>();
            count += 1;
        }
    }
    sum / count.max(1) as f64
}

/// An emission spectrum in every form the estimators use.
#[derive(Debug, Clone)]
pub struct Emission {
    /// The 1-d mixture.
    pub mixture: Mixture,
    /// Its lobes.
    pub lobes: Vec<Lobe1>,
    /// Its samples on the reference grid.
    pub dense: Vec<f64>,
}

impl Emission {
    /// An emission from a 1-d, 1-channel mixture, on `grid`.
    pub fn new(mixture: Mixture, grid: &Grid) -> Result<Self> {
        let mut lobes = Vec::new();
        lobes1_from_mixture(&mixture, &mut lobes)?;
        let dense = grid.sample_mixture(&mixture, 0)?;
        Ok(Self { mixture, lobes, dense })
    }

    /// The spectrum at λ.
    pub fn at(&self, lambda: f64) -> f64 {
        eval_lobes(&self.lobes, lambda)
    }
}

/// The colour-matching functions every estimator integrates against, normalised so that
/// `∫ ȳ = 1` (a light of unit equal-energy spectrum seen directly has Y = 1).
#[derive(Debug, Clone)]
pub struct Observer {
    /// The 3-channel CMF mixture (x̄, ȳ, z̄).
    pub mixture: Mixture,
    /// Its lobes.
    pub lobes: Vec<CmfLobe>,
    /// The reference grid.
    pub grid: Grid,
    /// `[x̄, ȳ, z̄](λ) Δλ` on the grid: the camera-side importance of the reference.
    pub dense: [Vec<f64>; 3],
}

impl Observer {
    /// The embedded CIE 1931 CMFs fitted with [`DEFAULT_CMF_LOBES`] lobes each.
    pub fn new() -> Result<Self> {
        let (raw, _) = fit_cmf(&cmf_table(), DEFAULT_CMF_LOBES)?;
        let y_mass: f64 = raw.lobes().map(|l| l.weight[1]).sum();
        let mut mixture = Mixture::new(1, 3)?;
        for l in raw.lobes() {
            let w: Vec<f64> = l.weight.iter().map(|v| v / y_mass).collect();
            mixture.push(&w, l.mean, l.cov)?;
        }
        let mut lobes = Vec::new();
        cmf_lobes_from_mixture(&mixture, &mut lobes)?;
        let grid = reference_grid();
        let dense =
            [0, 1, 2].map(|c| grid.sample_mixture(&mixture, c).map(|v| v.into_iter().map(|x| x * grid.step).collect()));
        let [x, y, z] = dense;
        Ok(Self { mixture, lobes, grid, dense: [x?, y?, z?] })
    }

    /// `[x̄, ȳ, z̄](λ)`.
    pub fn at(&self, lambda: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        for l in &self.lobes {
            let g = gauss(lambda, l.mean, l.var);
            (0..3).for_each(|c| out[c] += l.weights[c] * g);
        }
        out
    }
}
