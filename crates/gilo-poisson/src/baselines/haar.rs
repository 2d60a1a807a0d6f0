//! Haar top-K per vertex (nonlinear wavelet approximation, Ng et al. 2003).
//!
//! With the orthonormal Haar transform `H` on `B = 2^m` bins, `⟨P, g⟩ = ⟨HP, Hg⟩`; keeping the
//! K coefficients of `HP` largest in magnitude (the L2-optimal K-term approximation) gives
//! `u(x_v) ≈ Σ_{i ∈ top-K} (HP)_i (H gw)_i` with `gw_b = g(z_b) Δz`. Each kept coefficient stores
//! an index and a value: 2 floats.

use super::{VertexBaseline, VertexField};
use crate::reference::ReferenceVolume;
use gilo_core::{GiloError, Result};
use rayon::prelude::*;
use std::f64::consts::FRAC_1_SQRT_2;

/// The orthonormal Haar transform in place (`x.len()` a power of two): repeatedly
/// `a_i = (x_{2i} + x_{2i+1})/√2`, `d_i = (x_{2i} − x_{2i+1})/√2`, averages first.
pub fn haar_forward(x: &mut [f64]) {
    let mut tmp = vec![0.0; x.len()];
    let mut len = x.len();
    while len >= 2 {
        let half = len / 2;
        for i in 0..half {
            tmp[i] = (x[2 * i] + x[2 * i + 1]) * FRAC_1_SQRT_2;
            tmp[half + i] = (x[2 * i] - x[2 * i + 1]) * FRAC_1_SQRT_2;
        }
        x[..len].copy_from_slice(&tmp[..len]);
        len = half;
    }
}

/// The inverse of [`haar_forward`].
pub fn haar_inverse(x: &mut [f64]) {
    let mut tmp = vec![0.0; x.len()];
    let mut len = 2;
    while len <= x.len() {
        let half = len / 2;
        for i in 0..half {
            tmp[2 * i] = (x[i] + x[half + i]) * FRAC_1_SQRT_2;
            tmp[2 * i + 1] = (x[i] - x[half + i]) * FRAC_1_SQRT_2;
        }
        x[..len].copy_from_slice(&tmp[..len]);
        len *= 2;
    }
}

/// Per-vertex top-K Haar coefficients of the reference.
#[derive(Debug, Clone)]
pub struct HaarTopK {
    field: VertexField,
    k: usize,
    /// Per vertex, K `(index, value)` pairs (fewer only when `K > B`).
    coefficients: Vec<Vec<(u32, f32)>>,
}

impl HaarTopK {
    /// Compresses `reference` on an `nx × ny` vertex grid, keeping `k ≥ 1` coefficients per
    /// vertex (ties broken by the lower index). `B` must be a power of two.
    pub fn build(reference: &ReferenceVolume, nx: usize, ny: usize, k: usize) -> Result<Self> {
        if !reference.z_bins.is_power_of_two() {
            return Err(GiloError::InvalidArgument(format!(
                "Haar needs a power-of-two bin count, got {}",
                reference.z_bins
            )));
        }
        if k == 0 {
            return Err(GiloError::InvalidArgument("Haar top-K needs K ≥ 1".into()));
        }
        let (field, columns) = VertexField::sample(reference, nx, ny)?;
        let coefficients = columns
            .into_par_iter()
            .map(|mut col| {
                haar_forward(&mut col);
                let mut idx: Vec<usize> = (0..col.len()).collect();
                idx.sort_by(|&a, &b| col[b].abs().total_cmp(&col[a].abs()).then(a.cmp(&b)));
                idx.into_iter().take(k).map(|i| (i as u32, col[i] as f32)).collect()
            })
            .collect();
        Ok(Self { field, k, coefficients })
    }

    /// K, the coefficients kept per vertex.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The reconstructed density column `P̃(x_v, ·) = H⁻¹(top-K of HP)` at vertex `v`.
    pub fn reconstruct(&self, v: usize) -> Vec<f64> {
        let mut col = vec![0.0; self.field.z_bins];
        for &(i, c) in &self.coefficients[v] {
            col[i as usize] = f64::from(c);
        }
        haar_inverse(&mut col);
        col
    }
}

impl VertexBaseline for HaarTopK {
    fn name(&self) -> &'static str {
        "haar-top-k"
    }

    /// `2·K` floats per vertex.
    fn floats(&self) -> usize {
        self.field.vertices.len() * 2 * self.k
    }

    fn field(&self) -> &VertexField {
        &self.field
    }

    fn vertex_values(&self, gw: &[f64]) -> Vec<f64> {
        let mut hg = gw.to_vec();
        haar_forward(&mut hg);
        self.coefficients.iter().map(|c| c.iter().map(|&(i, v)| f64::from(v) * hg[i as usize]).sum()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn haar_is_orthonormal_and_invertible() {
        let x: Vec<f64> = (0..16).map(|i| ((i * 7 % 5) as f64).sin() + i as f64 * 0.1).collect();
        let mut y = x.clone();
        haar_forward(&mut y);
        let (nx, ny): (f64, f64) = (x.iter().map(|v| v * v).sum(), y.iter().map(|v| v * v).sum());
        assert!((nx - ny).abs() < 1e-12);
        assert!((y[0] - x.iter().sum::<f64>() / 4.0).abs() < 1e-12, "DC = Σx/√16");
        haar_inverse(&mut y);
        assert!(x.iter().zip(&y).all(|(a, b)| (a - b).abs() < 1e-12));
    }
}
