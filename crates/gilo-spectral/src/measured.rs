//! The measured re-radiation operator as a continuous function of (λo, λi), the one definition
//! that the fits are trained on and that every reference colour is computed from:
//!
//! `K(λo, λi) = k(λo, λi) + r(λi) δ(λo − λi)`, where
//! - `r` is the matrix diagonal interpolated linearly, extended by its end values over
//!   [`LAMBDA_RANGE`];
//! - `k` is the off-diagonal per-nm density (value / excitation step), interpolated bilinearly
//!   over the grid and zero outside it. Before interpolation the measurement noise is cleaned:
//!   negative values are clamped to 0, the anti-Stokes region `λo < λi − STOKES_TOLERANCE_NM`
//!   (physically empty, so pure noise) is zeroed, and the diagonal cells, which belong to `r`,
//!   are zero in `k`.

use crate::bispectral::Bispectral;
use crate::table::{LAMBDA_RANGE, interpolate};

/// Fluorescence re-emits at longer wavelengths than it absorbs (Stokes shift); emission up to
/// this many nm below the excitation is kept for the monochromators' band width.
pub const STOKES_TOLERANCE_NM: f64 = 10.0;

/// The cleaned, continuous form of a [`Bispectral`] matrix (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct MeasuredOperator {
    /// The material's name.
    pub name: String,
    diag_lambda: Vec<f64>,
    diag_value: Vec<f64>,
    emission: Vec<f64>,
    excitation: Vec<f64>,
    /// Cleaned per-nm density on the grid, `[o · excitation.len() + i]`.
    density: Vec<f64>,
}

impl MeasuredOperator {
    /// Cleans the matrix (module docs) and converts the off-diagonal to per-nm densities.
    pub fn new(m: &Bispectral) -> Self {
        let step = m.excitation_step();
        let n = m.excitation.len();
        let mut density = vec![0.0; m.values.len()];
        for (o, &lo) in m.emission.iter().enumerate() {
            for (i, &li) in m.excitation.iter().enumerate() {
                let diagonal = (lo - li).abs() < 1e-6;
                let anti_stokes = lo < li - STOKES_TOLERANCE_NM - 1e-6;
                if !diagonal && !anti_stokes {
                    density[o * n + i] = m.values[o * n + i].max(0.0) / step;
                }
            }
        }
        let (diag_lambda, diag_value): (Vec<f64>, Vec<f64>) =
            m.diagonal().into_iter().map(|(l, r)| (l, r.max(0.0))).unzip();
        Self {
            name: m.name.clone(),
            diag_lambda,
            diag_value,
            emission: m.emission.clone(),
            excitation: m.excitation.clone(),
            density,
        }
    }

    /// The reflectance `r(λ)`: linear between diagonal samples, the end values beyond them.
    pub fn reflectance(&self, lambda: f64) -> f64 {
        let (xs, ys) = (&self.diag_lambda, &self.diag_value);
        let clamped = lambda.clamp(xs[0], xs[xs.len() - 1]);
        interpolate(xs, ys, clamped)
    }

    /// The off-diagonal density `k(λo, λi)` per nm of excitation, bilinear, zero off the grid.
    pub fn density(&self, lambda_o: f64, lambda_i: f64) -> f64 {
        let (Some((o, to)), Some((i, ti))) = (cell(&self.emission, lambda_o), cell(&self.excitation, lambda_i)) else {
            return 0.0;
        };
        let n = self.excitation.len();
        let at = |a: usize, b: usize| self.density[a * n + b];
        let (o1, i1) = ((o + 1).min(self.emission.len() - 1), (i + 1).min(n - 1));
        (1.0 - to) * ((1.0 - ti) * at(o, i) + ti * at(o, i1)) + to * ((1.0 - ti) * at(o1, i) + ti * at(o1, i1))
    }

    /// The emission (λo) range of the off-diagonal, nm.
    pub fn emission_range(&self) -> [f64; 2] {
        [self.emission[0], self.emission[self.emission.len() - 1]]
    }

    /// The excitation (λi) range of the off-diagonal, nm.
    pub fn excitation_range(&self) -> [f64; 2] {
        [self.excitation[0], self.excitation[self.excitation.len() - 1]]
    }

    /// Total off-diagonal mass on the grid, `Σ k · Δλo Δλi`: zero for a non-fluorescent material.
    pub fn off_mass(&self) -> f64 {
        let (so, si) = (self.emission[1] - self.emission[0], self.excitation[1] - self.excitation[0]);
        self.density.iter().sum::<f64>() * so * si
    }

    /// The wavelength range over which the operator is defined.
    pub fn range(&self) -> [f64; 2] {
        LAMBDA_RANGE
    }
}

/// The grid cell holding `x` and the fraction across it, or `None` outside the grid.
fn cell(g: &[f64], x: f64) -> Option<(usize, f64)> {
    let (first, last) = (g[0], g[g.len() - 1]);
    if !(x >= first && x <= last) {
        return None;
    }
    let step = g[1] - g[0];
    let k = (((x - first) / step).floor() as usize).min(g.len() - 2);
    Some((k, ((x - g[k]) / step).clamp(0.0, 1.0)))
}
