//! The N-d Gaussian mixture `f(z) = Σ_k w_k N(z; μ_k, Σ_k)` with C-channel weights, stored as
//! struct-of-arrays so that batches stream and vectorise.

use crate::error::{GiloError, Result};
use crate::linalg::{self, MAX_DIM};
use serde_json::{Map, Value};

/// A mixture of normalised N-d Gaussians with `channels` weights per lobe (MATH.md, Convention).
///
/// When `out_dim` is set the mixture is a kernel `K(x, y)`: the first `out_dim` coordinates are
/// the output `x` and the remaining `dim − out_dim` are the input `y`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mixture {
    dim: usize,
    out_dim: Option<usize>,
    channels: usize,
    weights: Vec<f64>,
    means: Vec<f64>,
    covs: Vec<f64>,
    /// Free-form metadata (provenance, culling statistics, ...).
    pub meta: Map<String, Value>,
}

/// A borrowed view of one lobe.
#[derive(Debug, Clone, Copy)]
pub struct Lobe<'a> {
    /// `channels` weights (the lobe's mass per channel).
    pub weight: &'a [f64],
    /// Mean, `dim` values.
    pub mean: &'a [f64],
    /// Covariance, `dim × dim` row-major.
    pub cov: &'a [f64],
}

/// Checks that `dim` is in 1..=[`MAX_DIM`].
pub fn check_dim(dim: usize) -> Result<()> {
    if (1..=MAX_DIM).contains(&dim) {
        Ok(())
    } else {
        Err(GiloError::Dimension(format!("dim {dim} is outside 1..={MAX_DIM}")))
    }
}

/// The channel count of a pairwise result: equal counts stay, a 1-channel side broadcasts.
pub fn broadcast_channels(a: usize, b: usize) -> Result<usize> {
    match (a, b) {
        (a, b) if a == b => Ok(a),
        (1, b) => Ok(b),
        (a, 1) => Ok(a),
        (a, b) => Err(GiloError::Channels(a, b)),
    }
}

impl Mixture {
    /// An empty mixture over `dim` coordinates with `channels` weights per lobe.
    pub fn new(dim: usize, channels: usize) -> Result<Self> {
        check_dim(dim)?;
        if channels == 0 {
            return Err(GiloError::InvalidArgument("channels must be at least 1".into()));
        }
        Ok(Self {
            dim,
            out_dim: None,
            channels,
            weights: Vec::new(),
            means: Vec::new(),
            covs: Vec::new(),
            meta: Map::new(),
        })
    }

    /// An empty kernel over `out_dim` output and `dim − out_dim` input coordinates.
    pub fn new_kernel(dim: usize, out_dim: usize, channels: usize) -> Result<Self> {
        let mut m = Self::new(dim, channels)?;
        m.set_out_dim(Some(out_dim))?;
        Ok(m)
    }

    /// Marks the first `out_dim` coordinates as the output (or clears the kernel split).
    pub fn set_out_dim(&mut self, out_dim: Option<usize>) -> Result<()> {
        if let Some(k) = out_dim
            && !(1..self.dim).contains(&k)
        {
            return Err(GiloError::Dimension(format!(
                "out_dim {k} must be in 1..{} for a {}-d kernel",
                self.dim, self.dim
            )));
        }
        self.out_dim = out_dim;
        Ok(())
    }

    /// Number of lobes.
    pub fn len(&self) -> usize {
        self.weights.len() / self.channels
    }

    /// True when the mixture has no lobes (it is the zero function).
    pub fn is_empty(&self) -> bool {
        self.weights.is_empty()
    }

    /// Number of coordinates.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of output coordinates, when this is a kernel.
    pub fn out_dim(&self) -> Option<usize> {
        self.out_dim
    }

    /// The kernel split `(n_x, n_y)`, or an error naming `what` when this is not a kernel.
    pub fn kernel_split(&self, what: &str) -> Result<(usize, usize)> {
        match self.out_dim {
            Some(k) => Ok((k, self.dim - k)),
            None => Err(GiloError::Dimension(format!("{what} must be a kernel (a mixture with out_dim)"))),
        }
    }

    /// Number of weight channels.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// All weights, `len × channels` row-major.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// All means, `len × dim` row-major.
    pub fn means(&self) -> &[f64] {
        &self.means
    }

    /// All covariances, `len × dim × dim` row-major.
    pub fn covs(&self) -> &[f64] {
        &self.covs
    }

    /// Mutable weights, for optimisers that update them in place.
    pub fn weights_mut(&mut self) -> &mut [f64] {
        &mut self.weights
    }

    /// Mutable means, for optimisers that update them in place.
    pub fn means_mut(&mut self) -> &mut [f64] {
        &mut self.means
    }

    /// Mutable covariances; callers must keep them SPD (see [`Mixture::validate`]).
    pub fn covs_mut(&mut self) -> &mut [f64] {
        &mut self.covs
    }

    /// Lobe `i`.
    pub fn lobe(&self, i: usize) -> Lobe<'_> {
        let (c, d) = (self.channels, self.dim);
        Lobe {
            weight: &self.weights[i * c..(i + 1) * c],
            mean: &self.means[i * d..(i + 1) * d],
            cov: &self.covs[i * d * d..(i + 1) * d * d],
        }
    }

    /// Iterates over the lobes in order.
    pub fn lobes(&self) -> impl ExactSizeIterator<Item = Lobe<'_>> + '_ {
        (0..self.len()).map(|i| self.lobe(i))
    }

    /// Appends a lobe after checking the slice lengths (not SPD: see [`Mixture::validate`]).
    pub fn push(&mut self, weight: &[f64], mean: &[f64], cov: &[f64]) -> Result<()> {
        let d = self.dim;
        if weight.len() != self.channels || mean.len() != d || cov.len() != d * d {
            return Err(GiloError::Dimension(format!(
                "lobe needs {} weights, {d} mean values and {} covariance values; got {}, {}, {}",
                self.channels,
                d * d,
                weight.len(),
                mean.len(),
                cov.len()
            )));
        }
        self.push_unchecked(weight, mean, cov);
        Ok(())
    }

    /// A mixture with this one's shape over the given flat storage (no metadata); the caller
    /// guarantees the lengths are whole lobes of the same count.
    pub(crate) fn with_storage(&self, weights: Vec<f64>, means: Vec<f64>, covs: Vec<f64>) -> Mixture {
        debug_assert_eq!(weights.len() / self.channels, means.len() / self.dim);
        Mixture {
            dim: self.dim,
            out_dim: self.out_dim,
            channels: self.channels,
            weights,
            means,
            covs,
            meta: Map::new(),
        }
    }

    /// Appends a lobe whose slice lengths the caller guarantees.
    pub(crate) fn push_unchecked(&mut self, weight: &[f64], mean: &[f64], cov: &[f64]) {
        self.weights.extend_from_slice(weight);
        self.means.extend_from_slice(mean);
        self.covs.extend_from_slice(cov);
    }

    /// Appends every lobe of `other`, which must have the same dim and channels.
    pub fn extend_from(&mut self, other: &Mixture) -> Result<()> {
        if other.dim != self.dim || other.channels != self.channels {
            return Err(GiloError::Dimension(format!(
                "cannot append a {}-d, {}-channel mixture to a {}-d, {}-channel one",
                other.dim, other.channels, self.dim, self.channels
            )));
        }
        self.weights.extend_from_slice(&other.weights);
        self.means.extend_from_slice(&other.means);
        self.covs.extend_from_slice(&other.covs);
        Ok(())
    }

    /// Checks that every value is finite and every covariance is SPD.
    pub fn validate(&self) -> Result<()> {
        let d = self.dim;
        for (i, lobe) in self.lobes().enumerate() {
            if lobe.weight.iter().chain(lobe.mean).any(|v| !v.is_finite()) {
                return Err(GiloError::NonFinite(format!("lobe {i}: weight or mean is not finite")));
            }
            linalg::check_spd(lobe.cov, d).map_err(|why| GiloError::NotSpd { index: i, why })?;
        }
        Ok(())
    }

    /// Total mass `∫ f = Σ_k w_k`, per channel.
    pub fn total_mass(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.channels];
        for lobe in self.lobes() {
            for (acc, w) in m.iter_mut().zip(lobe.weight) {
                *acc += w;
            }
        }
        m
    }

    /// L1 norm bound `Σ_k |w_k|`, per channel (the integral of |f| is at most this).
    pub fn abs_mass(&self) -> Vec<f64> {
        let mut m = vec![0.0; self.channels];
        for lobe in self.lobes() {
            for (acc, w) in m.iter_mut().zip(lobe.weight) {
                *acc += w.abs();
            }
        }
        m
    }

    /// Prepares the mixture for repeated point evaluation (one Cholesky per lobe).
    pub fn evaluator(&self) -> Result<Evaluator<'_>> {
        Evaluator::new(self)
    }

    /// Evaluates the mixture at one point, returning `channels` values.
    ///
    /// For many points use [`Mixture::evaluator`], which factors each covariance once.
    pub fn eval(&self, point: &[f64]) -> Result<Vec<f64>> {
        let ev = self.evaluator()?;
        let mut out = vec![0.0; self.channels];
        ev.eval_into(point, &mut out)?;
        Ok(out)
    }
}

/// A mixture with each lobe's Cholesky factor and log-normaliser precomputed.
///
/// Evaluates `Σ_k w_k exp(ln N(p; μ_k, Σ_k))` with `ln N` in log space (MATH.md §8), so distant
/// points give exact zeros rather than NaN.
#[derive(Debug)]
pub struct Evaluator<'a> {
    mixture: &'a Mixture,
    chol: Vec<f64>,
    log_norm: Vec<f64>,
}

impl<'a> Evaluator<'a> {
    fn new(mixture: &'a Mixture) -> Result<Self> {
        let d = mixture.dim;
        let mut chol = mixture.covs.clone();
        let mut log_norm = Vec::with_capacity(mixture.len());
        for (i, l) in chol.chunks_exact_mut(d * d).enumerate() {
            if !linalg::cholesky_in_place(l, d) {
                return Err(GiloError::NotSpd { index: i, why: "Cholesky factorisation failed".into() });
            }
            log_norm.push(-0.5 * (d as f64 * linalg::LN_2PI + linalg::log_det_from_cholesky(l, d)));
        }
        Ok(Self { mixture, chol, log_norm })
    }

    /// Adds the mixture's value at `point` into `out` (`channels` values, zeroed first).
    pub fn eval_into(&self, point: &[f64], out: &mut [f64]) -> Result<()> {
        let m = self.mixture;
        let d = m.dim;
        if point.len() != d || out.len() != m.channels {
            return Err(GiloError::Dimension(format!("point has {} coordinates, mixture has dim {d}", point.len())));
        }
        out.fill(0.0);
        let mut r = [0.0; MAX_DIM];
        for i in 0..m.len() {
            let lobe = m.lobe(i);
            for k in 0..d {
                r[k] = point[k] - lobe.mean[k];
            }
            linalg::forward_solve_in_place(&self.chol[i * d * d..(i + 1) * d * d], d, &mut r[..d]);
            let density = (self.log_norm[i] - 0.5 * linalg::norm_squared(&r[..d])).exp();
            for (o, w) in out.iter_mut().zip(lobe.weight) {
                *o += w * density;
            }
        }
        Ok(())
    }
}
