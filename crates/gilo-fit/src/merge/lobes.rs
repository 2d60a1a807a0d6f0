//! The lobe store shared by both reductions: struct-of-arrays lobes with their mass, sign,
//! Cholesky factor and log-determinant, the moment-preserving merge and the two divergences.

use gilo_core::linalg::{self, MAX_DIM};
use gilo_core::{GiloError, Mixture, Result};

/// Lobes with the per-lobe quantities both reductions need.
#[derive(Debug, Clone)]
pub(crate) struct LobeSet {
    pub(crate) dim: usize,
    pub(crate) channels: usize,
    pub(crate) weight: Vec<f64>,
    pub(crate) mean: Vec<f64>,
    pub(crate) cov: Vec<f64>,
    pub(crate) chol: Vec<f64>,
    pub(crate) logdet: Vec<f64>,
    /// `Σ_c |w_c|`.
    pub(crate) mass: Vec<f64>,
    /// `Σ_c w_c ≥ 0`.
    pub(crate) positive: Vec<bool>,
}

impl LobeSet {
    pub(crate) fn new(dim: usize, channels: usize) -> Self {
        Self {
            dim,
            channels,
            weight: Vec::new(),
            mean: Vec::new(),
            cov: Vec::new(),
            chol: Vec::new(),
            logdet: Vec::new(),
            mass: Vec::new(),
            positive: Vec::new(),
        }
    }

    /// Every lobe of a validated mixture.
    pub(crate) fn from_mixture(m: &Mixture) -> Result<Self> {
        m.validate()?;
        let mut set = Self::new(m.dim(), m.channels());
        for (i, lobe) in m.lobes().enumerate() {
            set.push(lobe.weight, lobe.mean, lobe.cov)
                .map_err(|_| GiloError::NotSpd { index: i, why: "Cholesky factorisation failed".into() })?;
        }
        Ok(set)
    }

    pub(crate) fn len(&self) -> usize {
        self.mass.len()
    }

    pub(crate) fn mean_of(&self, i: usize) -> &[f64] {
        &self.mean[i * self.dim..(i + 1) * self.dim]
    }

    pub(crate) fn cov_of(&self, i: usize) -> &[f64] {
        let dd = self.dim * self.dim;
        &self.cov[i * dd..(i + 1) * dd]
    }

    pub(crate) fn chol_of(&self, i: usize) -> &[f64] {
        let dd = self.dim * self.dim;
        &self.chol[i * dd..(i + 1) * dd]
    }

    pub(crate) fn weight_of(&self, i: usize) -> &[f64] {
        &self.weight[i * self.channels..(i + 1) * self.channels]
    }

    /// Appends a lobe and returns its index; fails (appending nothing) when `cov` is not SPD.
    pub(crate) fn push(&mut self, weight: &[f64], mean: &[f64], cov: &[f64]) -> Result<usize> {
        let d = self.dim;
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        l[..d * d].copy_from_slice(cov);
        if !linalg::cholesky_in_place(&mut l[..d * d], d) {
            return Err(GiloError::NotSpd { index: self.len(), why: "merged covariance".into() });
        }
        self.weight.extend_from_slice(weight);
        self.mean.extend_from_slice(mean);
        self.cov.extend_from_slice(cov);
        self.chol.extend_from_slice(&l[..d * d]);
        self.logdet.push(linalg::log_det_from_cholesky(&l[..d * d], d));
        self.mass.push(weight.iter().map(|w| w.abs()).sum());
        self.positive.push(weight.iter().sum::<f64>() >= 0.0);
        Ok(self.len() - 1)
    }

    /// Moment-matches `members` (see [`moment_match`]) into `weight`, `mean`, `cov`.
    pub(crate) fn merged_into(&self, members: &[usize], weight: &mut [f64], mean: &mut [f64], cov: &mut [f64]) {
        weight.fill(0.0);
        for &i in members {
            for (o, w) in weight.iter_mut().zip(self.weight_of(i)) {
                *o += w;
            }
        }
        let parts = members.iter().map(|&i| (self.mass[i], self.mean_of(i), self.cov_of(i)));
        moment_match(self.dim, parts, mean, cov);
    }

    /// Appends the moment-matched merge of `members` and returns its index.
    pub(crate) fn push_merged(&mut self, members: &[usize]) -> Result<usize> {
        let (c, d) = (self.channels, self.dim);
        let (mut w, mut mu, mut cov) = (vec![0.0; c], [0.0; MAX_DIM], [0.0; MAX_DIM * MAX_DIM]);
        self.merged_into(members, &mut w, &mut mu[..d], &mut cov[..d * d]);
        self.push(&w, &mu[..d], &cov[..d * d])
    }

    /// The Runnalls cost of merging `i` and `j` (see [`runnalls_cost`]); `+∞` when the merged
    /// covariance is numerically not SPD.
    pub(crate) fn pair_cost(&self, i: usize, j: usize) -> f64 {
        let d = self.dim;
        let (mut mu, mut cov) = ([0.0; MAX_DIM], [0.0; MAX_DIM * MAX_DIM]);
        let parts = [i, j].map(|k| (self.mass[k], self.mean_of(k), self.cov_of(k)));
        moment_match(d, parts.into_iter(), &mut mu[..d], &mut cov[..d * d]);
        if !linalg::cholesky_in_place(&mut cov[..d * d], d) {
            return f64::INFINITY;
        }
        let merged = linalg::log_det_from_cholesky(&cov[..d * d], d);
        runnalls_cost(self.mass[i], self.logdet[i], self.mass[j], self.logdet[j], merged)
    }

    /// `KL(lobe i of self ‖ lobe j of other)` (see [`gaussian_kl`]).
    pub(crate) fn kl_to(&self, i: usize, other: &LobeSet, j: usize) -> f64 {
        gaussian_kl(
            self.dim,
            (self.mean_of(i), self.chol_of(i), self.logdet[i]),
            (other.mean_of(j), other.chol_of(j), other.logdet[j]),
        )
    }

    /// The lobes `ids` as a mixture shaped like `template` (dim, channels, out_dim, metadata).
    pub(crate) fn to_mixture(&self, template: &Mixture, ids: &[usize]) -> Result<Mixture> {
        let mut out = Mixture::new(self.dim, self.channels)?;
        out.set_out_dim(template.out_dim())?;
        out.meta = template.meta.clone();
        for &i in ids {
            out.push(self.weight_of(i), self.mean_of(i), self.cov_of(i))?;
        }
        Ok(out)
    }

    /// Per-axis length scale `s_a = √(mean_k Σ_k,aa)`, the typical lobe width (1 when
    /// degenerate), which the neighbour searches divide means by.
    pub(crate) fn axis_scales(&self) -> Vec<f64> {
        let d = self.dim;
        (0..d)
            .map(|a| {
                let s =
                    (0..self.len()).map(|k| self.cov[k * d * d + a * d + a]).sum::<f64>() / self.len().max(1) as f64;
                let s = s.sqrt();
                if s.is_finite() && s > 0.0 { s } else { 1.0 }
            })
            .collect()
    }

    /// Means divided by `scales`, `len × dim`.
    pub(crate) fn scaled_means(&self, scales: &[f64]) -> Vec<f64> {
        self.mean.chunks_exact(self.dim).flat_map(|m| m.iter().zip(scales).map(|(v, s)| v / s)).collect()
    }
}

/// Moment matching of `(mass a_k, mean μ_k, covariance Σ_k)` parts:
/// `μ = Σ a_k μ_k / a`, `Σ = Σ a_k (Σ_k + (μ_k − μ)(μ_k − μ)ᵀ) / a` with `a = Σ a_k`
/// (two passes, so no `E[zzᵀ] − μμᵀ` cancellation). When every mass is zero the parts count
/// equally.
pub(crate) fn moment_match<'a>(
    d: usize,
    parts: impl Iterator<Item = (f64, &'a [f64], &'a [f64])> + Clone,
    mean: &mut [f64],
    cov: &mut [f64],
) {
    let total: f64 = parts.clone().map(|(a, _, _)| a).sum();
    let uniform = total.is_nan() || total <= 0.0;
    let mass = |a: f64| if uniform { 1.0 } else { a };
    let norm: f64 = parts.clone().map(|(a, _, _)| mass(a)).sum();
    mean.fill(0.0);
    for (a, mu, _) in parts.clone() {
        for (m, v) in mean.iter_mut().zip(mu) {
            *m += mass(a) / norm * v;
        }
    }
    cov.fill(0.0);
    let mut delta = [0.0; MAX_DIM];
    for (a, mu, sigma) in parts {
        let f = mass(a) / norm;
        for k in 0..d {
            delta[k] = mu[k] - mean[k];
        }
        for r in 0..d {
            for c in 0..d {
                cov[r * d + c] += f * (sigma[r * d + c] + delta[r] * delta[c]);
            }
        }
    }
    // Symmetrise exactly (the sums above are symmetric up to rounding order only).
    for r in 0..d {
        for c in 0..r {
            let s = 0.5 * (cov[r * d + c] + cov[c * d + r]);
            cov[r * d + c] = s;
            cov[c * d + r] = s;
        }
    }
}

/// Runnalls' (2007) upper bound on `KL` caused by merging lobes `i` and `j`:
/// `B(i, j) = ½ [(a_i + a_j) ln|Σ_ij| − a_i ln|Σ_i| − a_j ln|Σ_j|]`, clamped at 0 against rounding.
pub(crate) fn runnalls_cost(a_i: f64, logdet_i: f64, a_j: f64, logdet_j: f64, logdet_merged: f64) -> f64 {
    (0.5 * ((a_i + a_j) * logdet_merged - a_i * logdet_i - a_j * logdet_j)).max(0.0)
}

/// `KL(N(μ0, Σ0) ‖ N(μ1, Σ1)) = ½ [tr(Σ1⁻¹Σ0) + (μ1 − μ0)ᵀ Σ1⁻¹ (μ1 − μ0) − d + ln|Σ1| − ln|Σ0|]`
/// from each side's `(mean, Cholesky factor, ln|Σ|)`; `tr(Σ1⁻¹Σ0) = ‖L1⁻¹ L0‖²_F`.
pub(crate) fn gaussian_kl(d: usize, p: (&[f64], &[f64], f64), q: (&[f64], &[f64], f64)) -> f64 {
    let (mu0, l0, ld0) = p;
    let (mu1, l1, ld1) = q;
    let mut col = [0.0; MAX_DIM];
    let mut trace = 0.0;
    for c in 0..d {
        for r in 0..d {
            col[r] = if r >= c { l0[r * d + c] } else { 0.0 };
        }
        linalg::forward_solve_in_place(l1, d, &mut col[..d]);
        trace += linalg::norm_squared(&col[..d]);
    }
    for k in 0..d {
        col[k] = mu1[k] - mu0[k];
    }
    linalg::forward_solve_in_place(l1, d, &mut col[..d]);
    let maha = linalg::norm_squared(&col[..d]);
    (0.5 * (trace + maha - d as f64 + ld1 - ld0)).max(0.0)
}
