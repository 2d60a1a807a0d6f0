//! K 1D Gaussians per vertex, fitted to the binned density by EM.
//!
//! The vertex density is `P̃(z) = Σ_k w_k N(z; μ_k, σ_k²)` (wrapped, `Σ_{m ∈ ℤ} N(z + m)`, when
//! `z` is periodic). Fit: greedy peak picking on the bin masses `m_b = P_b Δz` (a lobe at the
//! largest residual bin, width from its half maximum, then subtracted), then EM on the
//! histogram: responsibilities `γ_bk ∝ w_k N(z_b; μ_k, σ_k²)` (nearest periodic image),
//! `w_k = Σ_b m_b γ_bk`, `μ_k` and `σ_k²` the `m γ`-weighted mean and variance, with
//! `σ_k² ≥ Δz²/12`. Solve: `u = Σ_k w_k Σ_b M_kb g(z_b)`, where `M_kb` is the exact mass of lobe
//! `k` in bin `b` (erf differences). Each lobe stores 3 floats.

use super::{VertexBaseline, VertexField};
use crate::reference::ReferenceVolume;
use gilo_core::{GiloError, Result};
use rayon::prelude::*;

/// EM iterations after the greedy initialisation.
const EM_ITERATIONS: usize = 50;

/// One 1D lobe `w N(z; μ, σ²)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lobe1d {
    /// Weight (the lobe's mass).
    pub weight: f32,
    /// Mean μ.
    pub mean: f32,
    /// Variance σ².
    pub variance: f32,
}

/// Per-vertex 1D Gaussian mixtures of the reference.
#[derive(Debug, Clone)]
pub struct Gaussians1d {
    field: VertexField,
    k: usize,
    periodic: bool,
    lobes: Vec<Vec<Lobe1d>>,
}

/// The standard normal CDF `Φ(x) = ½ erfc(−x/√2)`, with the Chebyshev fit of `erfc` from
/// Numerical Recipes (fractional error below 1.2·10⁻⁷).
pub fn normal_cdf(x: f64) -> f64 {
    let z = (-x * std::f64::consts::FRAC_1_SQRT_2).abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98 + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let erfc = t * poly.exp();
    let erfc = if x <= 0.0 { erfc } else { 2.0 - erfc };
    0.5 * erfc
}

impl Gaussians1d {
    /// Fits `k ≥ 1` lobes per vertex of an `nx × ny` grid; periodic in `z` when the reference's
    /// boundary is a single closed curve (one closed span over `[0, 1)`).
    pub fn build(reference: &ReferenceVolume, nx: usize, ny: usize, k: usize) -> Result<Self> {
        if k == 0 {
            return Err(GiloError::InvalidArgument("1D Gaussians need K ≥ 1".into()));
        }
        let (field, columns) = VertexField::sample(reference, nx, ny)?;
        let periodic = reference.z_spans == [crate::domain::ZSpan::WHOLE_CLOSED];
        let lobes = columns.into_par_iter().map(|col| fit_column(&col, k, periodic)).collect();
        Ok(Self { field, k, periodic, lobes })
    }

    /// K, the lobes per vertex.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The lobes of vertex `v`.
    pub fn lobes(&self, v: usize) -> &[Lobe1d] {
        &self.lobes[v]
    }

    /// The mass of `N(μ, σ²)` in bin `b`: `Φ((z_{b+1} − μ)/σ) − Φ((z_b − μ)/σ)`, summed over the
    /// images `μ + m`, `|m| ≤ 2`, when periodic.
    fn bin_mass(&self, lobe: &Lobe1d, b: usize) -> f64 {
        let dz = 1.0 / self.field.z_bins as f64;
        let (mu, s) = (f64::from(lobe.mean), f64::from(lobe.variance).sqrt());
        let (lo, hi) = (b as f64 * dz, (b + 1) as f64 * dz);
        let images: &[f64] = if self.periodic { &[-2.0, -1.0, 0.0, 1.0, 2.0] } else { &[0.0] };
        images.iter().map(|m| normal_cdf((hi - mu - m) / s) - normal_cdf((lo - mu - m) / s)).sum()
    }
}

/// `z − μ`, taken to the nearest periodic image when `periodic`.
fn offset(z: f64, mu: f64, periodic: bool) -> f64 {
    let d = z - mu;
    if periodic { d - d.round() } else { d }
}

/// Greedy initialisation and EM on the bin masses of one density column (see the module docs).
fn fit_column(col: &[f64], k: usize, periodic: bool) -> Vec<Lobe1d> {
    let nb = col.len();
    let dz = 1.0 / nb as f64;
    let mass: Vec<f64> = col.iter().map(|p| (p * dz).max(0.0)).collect();
    let total: f64 = mass.iter().sum();
    let z = |b: usize| (b as f64 + 0.5) * dz;
    let floor = dz * dz / 12.0;
    if total <= 1e-12 {
        return vec![Lobe1d { weight: 0.0, mean: 0.5, variance: 1.0 }; k];
    }
    // Greedy peaks: (w, μ, σ²).
    let mut res = mass.clone();
    let mut lobes: Vec<(f64, f64, f64)> = Vec::with_capacity(k);
    for j in 0..k {
        let (b, peak) = res.iter().enumerate().fold((0, -1.0), |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc });
        if peak <= 0.0 {
            lobes.push((total / k as f64 * 1e-3, (j as f64 + 0.5) / k as f64, 0.01));
            continue;
        }
        let step = |i: usize, dir: isize| -> Option<usize> {
            let n = i as isize + dir;
            if periodic {
                Some(n.rem_euclid(nb as isize) as usize)
            } else {
                (0..nb as isize).contains(&n).then_some(n as usize)
            }
        };
        let mut half = 0usize;
        for dir in [-1isize, 1] {
            let (mut i, mut run) = (b, 0usize);
            while let Some(n) = step(i, dir) {
                if res[n] < 0.5 * peak || run >= nb / 2 {
                    break;
                }
                i = n;
                run += 1;
            }
            half += run;
        }
        let sigma = ((half as f64 + 1.0) * 0.5 * dz / 1.1774).max(0.5 * dz);
        let var = (sigma * sigma).max(floor);
        for (i, r) in res.iter_mut().enumerate() {
            let d = offset(z(i), z(b), periodic);
            *r = (*r - peak * (-0.5 * d * d / var).exp()).max(0.0);
        }
        lobes.push((peak * (std::f64::consts::TAU * var).sqrt() / dz, z(b), var));
    }
    let mut gamma = vec![0.0; k];
    for _ in 0..EM_ITERATIONS {
        let mut acc = vec![(0.0f64, 0.0f64, 0.0f64); k];
        for (b, &m) in mass.iter().enumerate() {
            if m == 0.0 {
                continue;
            }
            let mut s = 0.0;
            for (g, &(w, mu, var)) in gamma.iter_mut().zip(&lobes) {
                let d = offset(z(b), mu, periodic);
                *g = w * (-0.5 * d * d / var).exp() / var.sqrt();
                s += *g;
            }
            if s <= 0.0 || !s.is_finite() {
                continue;
            }
            for ((a, g), &(_, mu, _)) in acc.iter_mut().zip(&gamma).zip(&lobes) {
                let r = m * g / s;
                let d = offset(z(b), mu, periodic);
                a.0 += r;
                a.1 += r * d;
                a.2 += r * d * d;
            }
        }
        for (l, a) in lobes.iter_mut().zip(&acc) {
            if a.0 <= 1e-15 {
                l.0 = 0.0;
                continue;
            }
            let shift = a.1 / a.0;
            let var = (a.2 / a.0 - shift * shift).max(floor);
            let mu = if periodic { (l.1 + shift).rem_euclid(1.0) } else { l.1 + shift };
            *l = (a.0, mu, var);
        }
    }
    lobes.iter().map(|&(w, mu, var)| Lobe1d { weight: w as f32, mean: mu as f32, variance: var as f32 }).collect()
}

impl VertexBaseline for Gaussians1d {
    fn name(&self) -> &'static str {
        "gauss-1d"
    }

    /// `3·K` floats per vertex.
    fn floats(&self) -> usize {
        self.field.vertices.len() * 3 * self.k
    }

    fn field(&self) -> &VertexField {
        &self.field
    }

    fn vertex_values(&self, gw: &[f64]) -> Vec<f64> {
        let g: Vec<f64> = gw.iter().map(|v| v * self.field.z_bins as f64).collect();
        self.lobes
            .par_iter()
            .map(|lobes| {
                lobes
                    .iter()
                    .filter(|l| l.weight != 0.0)
                    .map(|l| {
                        f64::from(l.weight) * g.iter().enumerate().map(|(b, gb)| self.bin_mass(l, b) * gb).sum::<f64>()
                    })
                    .sum()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_matches_known_values() {
        for &(x, p) in &[(0.0, 0.5), (1.0, 0.841_344_746), (-1.96, 0.024_997_895), (3.0, 0.998_650_102)] {
            assert!((normal_cdf(x) - p).abs() < 1e-7, "Φ({x}) = {} vs {p}", normal_cdf(x));
        }
    }

    #[test]
    fn em_recovers_two_separated_lobes() {
        let nb = 128;
        let pdf =
            |z: f64, mu: f64, s: f64| (-0.5 * ((z - mu) / s).powi(2)).exp() / (s * (std::f64::consts::TAU).sqrt());
        let col: Vec<f64> = (0..nb)
            .map(|b| (b as f64 + 0.5) / nb as f64)
            .map(|z| 0.3 * pdf(z, 0.25, 0.03) + 0.7 * pdf(z, 0.7, 0.05))
            .collect();
        let mut lobes = fit_column(&col, 2, false);
        lobes.sort_by(|a, b| a.mean.total_cmp(&b.mean));
        assert!((lobes[0].mean - 0.25).abs() < 2e-3 && (lobes[1].mean - 0.7).abs() < 2e-3, "{lobes:?}");
        assert!((lobes[0].weight - 0.3).abs() < 5e-3 && (lobes[1].weight - 0.7).abs() < 5e-3, "{lobes:?}");
        assert!((lobes[1].variance.sqrt() - 0.05).abs() < 2e-3, "{lobes:?}");
    }
}
