//! Dense references: spectra and operators sampled on a regular wavelength grid (1 nm by
//! default), where `u = A g` is a matrix product, `A[o][i] = k(λo, λi) Δλ + δ_oi r(λo)`, and a
//! colour is `Σ x̄(λ) u(λ) Δλ`. This is the independent check of every closed form.

use crate::table::{LAMBDA_RANGE, Table, grid};
use gilo_core::hybrid::HybridOperator;
use gilo_core::{Mixture, Result};

/// The reference grid step, nm.
pub const DENSE_STEP_NM: f64 = 1.0;

/// A regular wavelength grid over [`LAMBDA_RANGE`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Wavelengths, nm.
    pub lambda: Vec<f64>,
    /// Step Δλ, nm.
    pub step: f64,
}

impl Default for Grid {
    fn default() -> Self {
        Self::new(DENSE_STEP_NM)
    }
}

impl Grid {
    /// The grid `300, 300 + step, ..., 830` nm.
    pub fn new(step: f64) -> Self {
        Self { lambda: grid(LAMBDA_RANGE[0], LAMBDA_RANGE[1], step), step }
    }

    /// Number of wavelengths.
    pub fn len(&self) -> usize {
        self.lambda.len()
    }

    /// True for an empty grid (never, for a constructed one).
    pub fn is_empty(&self) -> bool {
        self.lambda.is_empty()
    }

    /// A table column sampled on the grid (zero outside its range).
    pub fn sample_table(&self, t: &Table, column: usize) -> Vec<f64> {
        t.resample(column, &self.lambda)
    }

    /// A 1-d mixture's channel `c` sampled on the grid.
    pub fn sample_mixture(&self, m: &Mixture, c: usize) -> Result<Vec<f64>> {
        let ev = m.evaluator()?;
        let mut out = vec![0.0; m.channels()];
        self.lambda
            .iter()
            .map(|&l| {
                ev.eval_into(&[l], &mut out)?;
                Ok(out[c])
            })
            .collect()
    }

    /// `Σ w(λ) u(λ) Δλ`.
    pub fn integrate(&self, w: &[f64], u: &[f64]) -> f64 {
        w.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() * self.step
    }
}

/// An operator on a [`Grid`]: `u_o = Σ_i A[o][i] g_i`.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseOperator {
    /// The grid both sides live on.
    pub grid: Grid,
    /// `n × n`, row-major.
    pub matrix: Vec<f64>,
}

impl DenseOperator {
    /// `A[o][i] = off(λo, λi) Δλ` off the diagonal plus `diag(λ)` on it.
    pub fn from_parts(grid: Grid, diag: impl Fn(f64) -> f64, off: impl Fn(f64, f64) -> f64) -> Self {
        let n = grid.len();
        let mut matrix = vec![0.0; n * n];
        for (o, &lo) in grid.lambda.iter().enumerate() {
            for (i, &li) in grid.lambda.iter().enumerate() {
                matrix[o * n + i] = off(lo, li) * grid.step;
            }
            matrix[o * n + o] += diag(lo);
        }
        Self { grid, matrix }
    }

    /// A hybrid operator sampled on the grid: its off-diagonal mixture evaluated at every
    /// (λo, λi), its diagonal mixture at every λ (channel 0).
    pub fn from_hybrid(grid: Grid, op: &HybridOperator) -> Result<Self> {
        let n = grid.len();
        let diag = grid.sample_mixture(op.diag(), 0)?;
        let off_ev = op.off().evaluator()?;
        let mut v = vec![0.0; op.off().channels()];
        let mut off = vec![0.0; n * n];
        for (o, &lo) in grid.lambda.iter().enumerate() {
            for (i, &li) in grid.lambda.iter().enumerate() {
                off_ev.eval_into(&[lo, li], &mut v)?;
                off[o * n + i] = v[0];
            }
        }
        let index = |l: f64| ((l - grid.lambda[0]) / grid.step).round() as usize;
        Ok(Self::from_parts(grid.clone(), |l| diag[index(l)], |lo, li| off[index(lo) * n + index(li)]))
    }

    /// `A g`.
    pub fn apply(&self, g: &[f64]) -> Vec<f64> {
        let n = self.grid.len();
        self.matrix.chunks_exact(n).map(|row| row.iter().zip(g).map(|(a, b)| a * b).sum()).collect()
    }

    /// `A^k g`.
    pub fn apply_times(&self, g: &[f64], k: usize) -> Vec<f64> {
        (0..k).fold(g.to_vec(), |u, _| self.apply(&u))
    }
}
