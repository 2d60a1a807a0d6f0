//! The fitting parameterisation of an N-d mixture (the paper's "NDG" choice, §7): per lobe, C
//! weights, a mean, and a lower-triangular Cholesky factor `L` of `Σ = L Lᵀ`, stored as its log
//! diagonal `s_j = ln L_jj` and its column-normalised off-diagonal `u_ij = L_ij / L_jj` (i > j).
//! Every parameter vector maps to an SPD covariance, and both kinds of Cholesky parameter are
//! scale-free, so one learning rate suits them whatever the lobe's size.
//!
//! Weights are stored as `θ = asinh(w / a)`, `w = a sinh θ`, with one scale `a` per fit (the
//! median initial |w|). An optimiser step on θ is additive for |w| ≲ a (a weight may cross zero)
//! and relative for |w| ≫ a, so a lobe a thousand times brighter than the median is corrected as
//! quickly as a dim one (with linear weights and a median-relative rate it would take
//! thousands of steps).
//!
//! Storage is grouped (struct-of-arrays): all weights, then all means, then all Cholesky
//! entries, so each optimiser group is one contiguous range with a fixed per-lobe stride.

use gilo_core::linalg::{self, MAX_DIM};
use gilo_core::{GiloError, Mixture, Result};
use serde::{Deserialize, Serialize};

/// Number of entries of a `d×d` lower triangle: `d(d+1)/2`.
pub fn tri_len(d: usize) -> usize {
    d * (d + 1) / 2
}

/// Index of `(r, c)`, `c ≤ r`, in a row-major packed lower triangle.
pub fn tri_index(r: usize, c: usize) -> usize {
    r * (r + 1) / 2 + c
}

/// Mixture parameters in the grouped layout `[weights N·C | means N·d | cholesky N·d(d+1)/2]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Dimension d.
    pub dim: usize,
    /// Channels C.
    pub channels: usize,
    /// Kernel split carried through to the fitted mixture.
    pub out_dim: Option<usize>,
    /// The weight scale `a` of `w = a sinh θ`.
    pub weight_scale: f64,
    /// The parameter vector.
    pub data: Vec<f64>,
}

/// The three parameter groups.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    /// Lobe weights.
    Weight,
    /// Lobe means.
    Mean,
    /// Cholesky entries (log diagonal).
    Cholesky,
}

impl Params {
    /// Parameters of `m` (its covariances must be SPD), with the weight scale its median |w|
    /// (1 if every weight is 0).
    pub fn from_mixture(m: &Mixture) -> Result<Self> {
        let mut w: Vec<f64> = m.weights().iter().map(|x| x.abs()).filter(|x| *x > 0.0).collect();
        w.sort_by(f64::total_cmp);
        Self::with_weight_scale(m, w.get(w.len() / 2).copied().unwrap_or(1.0))
    }

    /// Parameters of `m` with the weight scale `a` (positive and finite).
    pub fn with_weight_scale(m: &Mixture, a: f64) -> Result<Self> {
        if !(a.is_finite() && a > 0.0) {
            return Err(GiloError::InvalidArgument(format!("weight scale {a} must be positive and finite")));
        }
        let (d, c, n) = (m.dim(), m.channels(), m.len());
        let t = tri_len(d);
        let mut data = vec![0.0; n * (c + d + t)];
        let (w, rest) = data.split_at_mut(n * c);
        let (mu, ch) = rest.split_at_mut(n * d);
        for (theta, x) in w.iter_mut().zip(m.weights()) {
            *theta = (x / a).asinh();
        }
        mu.copy_from_slice(m.means());
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        for (i, lobe) in m.lobes().enumerate() {
            l[..d * d].copy_from_slice(lobe.cov);
            if !linalg::cholesky_in_place(&mut l[..d * d], d) {
                return Err(GiloError::NotSpd { index: i, why: "cannot parameterise by Cholesky".into() });
            }
            for r in 0..d {
                for col in 0..=r {
                    let v = l[r * d + col];
                    ch[i * t + tri_index(r, col)] = if r == col { v.ln() } else { v / l[col * d + col] };
                }
            }
        }
        Ok(Self { dim: d, channels: c, out_dim: m.out_dim(), weight_scale: a, data })
    }

    /// Number of lobes.
    pub fn len(&self) -> usize {
        self.data.len() / self.stride()
    }

    /// True when there are no lobes.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// Parameters per lobe: `C + d + d(d+1)/2`.
    pub fn stride(&self) -> usize {
        self.channels + self.dim + tri_len(self.dim)
    }

    /// Per-lobe stride of a group.
    pub fn group_stride(&self, g: Group) -> usize {
        match g {
            Group::Weight => self.channels,
            Group::Mean => self.dim,
            Group::Cholesky => tri_len(self.dim),
        }
    }

    /// The contiguous range of a group in `data`.
    pub fn group_range(&self, g: Group) -> std::ops::Range<usize> {
        let n = self.len();
        let (c, d) = (self.channels, self.dim);
        match g {
            Group::Weight => 0..n * c,
            Group::Mean => n * c..n * (c + d),
            Group::Cholesky => n * (c + d)..self.data.len(),
        }
    }

    /// Lower Cholesky factor of lobe `i`, dense `d×d` row-major.
    pub fn cholesky(&self, i: usize, out: &mut [f64]) {
        let (d, t) = (self.dim, tri_len(self.dim));
        let base = self.group_range(Group::Cholesky).start + i * t;
        out[..d * d].fill(0.0);
        for c in 0..d {
            let diag = self.data[base + tri_index(c, c)].exp();
            out[c * d + c] = diag;
            for r in (c + 1)..d {
                out[r * d + c] = self.data[base + tri_index(r, c)] * diag;
            }
        }
    }

    /// The mixture these parameters describe: `Σ = L Lᵀ`.
    pub fn to_mixture(&self) -> Result<Mixture> {
        let (d, c) = (self.dim, self.channels);
        let mut m = Mixture::new(d, c)?;
        m.set_out_dim(self.out_dim)?;
        let (wr, mr) = (self.group_range(Group::Weight), self.group_range(Group::Mean));
        let w: Vec<f64> = self.data[wr].iter().map(|t| self.weight_scale * t.sinh()).collect();
        let mu = &self.data[mr];
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        let mut cov = [0.0; MAX_DIM * MAX_DIM];
        for i in 0..self.len() {
            self.cholesky(i, &mut l);
            for r in 0..d {
                for s in 0..=r {
                    let v: f64 = (0..=s).map(|k| l[r * d + k] * l[s * d + k]).sum();
                    cov[r * d + s] = v;
                    cov[s * d + r] = v;
                }
            }
            m.push(&w[i * c..(i + 1) * c], &mu[i * d..(i + 1) * d], &cov[..d * d])?;
        }
        Ok(m)
    }

    /// Chain rule from mixture gradients (`∂L/∂w`, `∂L/∂μ`, symmetric `∂L/∂Σ` with off-diagonal
    /// entries treated as independent) to parameter gradients: `∂L/∂θ = a cosh θ ∂L/∂w`;
    /// `∂L/∂L = 2 Ḡ L` on the lower triangle, then `∂L/∂u_ij = L_jj ∂L/∂L_ij` and
    /// `∂L/∂s_j = Σ_{i≥j} L_ij ∂L/∂L_ij`.
    pub fn backward(&self, grad: &MixtureGrad) -> Vec<f64> {
        let (d, t) = (self.dim, tri_len(self.dim));
        let mut out = vec![0.0; self.data.len()];
        let (wr, mr, cr) =
            (self.group_range(Group::Weight), self.group_range(Group::Mean), self.group_range(Group::Cholesky));
        for ((o, g), t) in out[wr.clone()].iter_mut().zip(&grad.weight).zip(&self.data[wr]) {
            *o = g * self.weight_scale * t.cosh();
        }
        out[mr].copy_from_slice(&grad.mean);
        let mut l = [0.0; MAX_DIM * MAX_DIM];
        for i in 0..self.len() {
            self.cholesky(i, &mut l);
            let g = &grad.cov[i * d * d..(i + 1) * d * d];
            let base = cr.start + i * t;
            for c in 0..d {
                let mut g_diag = 0.0;
                for r in c..d {
                    let gl: f64 = 2.0 * (0..d).map(|k| g[r * d + k] * l[k * d + c]).sum::<f64>();
                    g_diag += gl * l[r * d + c];
                    if r > c {
                        out[base + tri_index(r, c)] = gl * l[c * d + c];
                    }
                }
                out[base + tri_index(c, c)] = g_diag;
            }
        }
        out
    }

    /// Keeps the lobes where `keep[i]` is true.
    pub fn retain(&mut self, keep: &[bool]) {
        let mut data = Vec::with_capacity(self.data.len());
        for g in [Group::Weight, Group::Mean, Group::Cholesky] {
            let (range, s) = (self.group_range(g), self.group_stride(g));
            for (i, chunk) in self.data[range].chunks_exact(s).enumerate() {
                if keep.get(i).copied().unwrap_or(true) {
                    data.extend_from_slice(chunk);
                }
            }
        }
        self.data = data;
    }

    /// Appends the lobes of `other` (same dim and channels).
    pub fn append(&mut self, other: &Params) -> Result<()> {
        if (other.dim, other.channels, other.weight_scale) != (self.dim, self.channels, self.weight_scale) {
            return Err(GiloError::Dimension("appending parameters of another shape or weight scale".into()));
        }
        let mut data = Vec::with_capacity(self.data.len() + other.data.len());
        for g in [Group::Weight, Group::Mean, Group::Cholesky] {
            data.extend_from_slice(&self.data[self.group_range(g)]);
            data.extend_from_slice(&other.data[other.group_range(g)]);
        }
        self.data = data;
        Ok(())
    }
}

/// Gradients with respect to a mixture's weights, means and (symmetric) covariances.
#[derive(Debug, Clone, PartialEq)]
pub struct MixtureGrad {
    /// `∂L/∂w`, N × C.
    pub weight: Vec<f64>,
    /// `∂L/∂μ`, N × d.
    pub mean: Vec<f64>,
    /// `∂L/∂Σ`, N × d × d, symmetric, off-diagonal entries treated as independent.
    pub cov: Vec<f64>,
}

impl MixtureGrad {
    /// Zero gradients for `n` lobes.
    pub fn zeros(n: usize, dim: usize, channels: usize) -> Self {
        Self { weight: vec![0.0; n * channels], mean: vec![0.0; n * dim], cov: vec![0.0; n * dim * dim] }
    }
}
