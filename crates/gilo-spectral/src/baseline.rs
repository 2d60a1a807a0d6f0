//! The equal-float baseline of the paper's Fig. 24: a piecewise-constant re-radiation matrix.
//!
//! [`LAMBDA_RANGE`] is cut into n equal bins. The reflectance gets one value per bin (its mean),
//! and the off-diagonal one value per bin pair with `bin(λo) ≥ bin(λi)` (the Stokes side,
//! its mean density, so each cell keeps its mass; the little mass that the Stokes tolerance
//! leaves above the diagonal bin joins the diagonal bin of its column). That is `n + n(n+1)/2` floats, a stronger
//! baseline than a full n² matrix at the same memory.

use crate::dense::{DenseOperator, Grid};
use crate::measured::MeasuredOperator;
use crate::table::LAMBDA_RANGE;
use gilo_core::{GiloError, Result};

/// A piecewise-constant operator (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewiseConstant {
    bins: usize,
    diag: Vec<f64>,
    /// `off[bo · bins + bi]`, zero where `bo < bi`.
    off: Vec<f64>,
}

impl PiecewiseConstant {
    /// Floats used by `bins` bins: `n + n(n+1)/2`.
    pub fn floats_for_bins(bins: usize) -> usize {
        bins + bins * (bins + 1) / 2
    }

    /// The most bins whose floats fit in `floats`.
    pub fn bins_for_floats(floats: usize) -> usize {
        (1..).take_while(|&n| Self::floats_for_bins(n) <= floats).last().unwrap_or(0)
    }

    /// Projects `m` onto `bins` bins by averaging it over a dense grid.
    pub fn project(m: &MeasuredOperator, bins: usize, grid: &Grid) -> Result<Self> {
        if bins == 0 {
            return Err(GiloError::InvalidArgument("a piecewise-constant operator needs at least one bin".into()));
        }
        let bin = |l: f64| bin_of(l, bins);
        let mut diag = vec![0.0; bins];
        let mut diag_count = vec![0usize; bins];
        let mut off = vec![0.0; bins * bins];
        let mut off_count = vec![0usize; bins * bins];
        for &lo in &grid.lambda {
            diag[bin(lo)] += m.reflectance(lo);
            diag_count[bin(lo)] += 1;
            for &li in &grid.lambda {
                let k = bin(lo) * bins + bin(li);
                off[k] += m.density(lo, li);
                off_count[k] += 1;
            }
        }
        for (v, c) in diag.iter_mut().zip(&diag_count) {
            *v /= (*c).max(1) as f64;
        }
        // The mass that the Stokes tolerance puts above the diagonal bin moves onto it, so
        // every excitation bin keeps its re-radiated energy.
        for bo in 0..bins {
            for bi in bo + 1..bins {
                off[bi * bins + bi] += std::mem::take(&mut off[bo * bins + bi]);
            }
        }
        for (v, c) in off.iter_mut().zip(&off_count) {
            *v /= (*c).max(1) as f64;
        }
        Ok(Self { bins, diag, off })
    }

    /// Floats stored.
    pub fn float_count(&self) -> usize {
        Self::floats_for_bins(self.bins)
    }

    /// The operator on a dense grid.
    pub fn to_dense(&self, grid: Grid) -> DenseOperator {
        let n = self.bins;
        DenseOperator::from_parts(
            grid,
            |l| self.diag[bin_of(l, n)],
            |lo, li| self.off[bin_of(lo, n) * n + bin_of(li, n)],
        )
    }
}

/// The bin of λ among `bins` equal bins over [`LAMBDA_RANGE`].
fn bin_of(lambda: f64, bins: usize) -> usize {
    let [lo, hi] = LAMBDA_RANGE;
    (((lambda - lo) / (hi - lo) * bins as f64).floor().max(0.0) as usize).min(bins - 1)
}
