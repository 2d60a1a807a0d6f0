//! Model size control: moment-preserving splits where the gradient says more detail is needed,
//! and pruning of negligible lobes ("model only what a scene needs").
//!
//! A split replaces `w N(μ, Σ)` by `½w N(μ ± a√λ v, Σ − a²λ vvᵀ)` with `(λ, v)` the principal
//! eigenpair of Σ and `a = ½`; the two children have exactly the parent's mass, mean and
//! covariance, so the fitted function changes smoothly and the optimiser can pull them apart.

use gilo_core::linalg::MAX_DIM;
use gilo_core::{Mixture, Result};

/// Principal eigenpair of an SPD block by power iteration (60 steps from a fixed start).
pub fn principal_axis(cov: &[f64], d: usize) -> (f64, [f64; MAX_DIM]) {
    let mut v = [0.0; MAX_DIM];
    // Start from the axis of largest variance, which is never orthogonal to the top eigenvector
    // of a non-degenerate SPD matrix in practice, plus a small tilt to break symmetry.
    let start = (0..d).max_by(|&a, &b| cov[a * d + a].total_cmp(&cov[b * d + b])).unwrap_or(0);
    for (k, x) in v.iter_mut().enumerate().take(d) {
        *x = if k == start { 1.0 } else { 1e-3 * (k as f64 + 1.0) };
    }
    let mut lambda = 0.0;
    for _ in 0..60 {
        let mut w = [0.0; MAX_DIM];
        for r in 0..d {
            w[r] = (0..d).map(|c| cov[r * d + c] * v[c]).sum();
        }
        let norm = w[..d].iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm <= 0.0 || !norm.is_finite() {
            break;
        }
        lambda = norm;
        for k in 0..d {
            v[k] = w[k] / norm;
        }
    }
    (lambda, v)
}

/// Splits lobes `which` of `m` (moment-preserving), returning the new mixture and, per new lobe,
/// the index of the lobe it came from (`None` for the children of a split).
pub fn split(m: &Mixture, which: &[usize]) -> Result<(Mixture, Vec<Option<usize>>)> {
    let d = m.dim();
    let mut out = Mixture::new(d, m.channels())?;
    out.set_out_dim(m.out_dim())?;
    out.meta = m.meta.clone();
    let mut origin = Vec::with_capacity(m.len() + which.len());
    let mut is_split = vec![false; m.len()];
    for &i in which {
        if i < m.len() {
            is_split[i] = true;
        }
    }
    for (i, lobe) in m.lobes().enumerate() {
        if !is_split[i] {
            out.push(lobe.weight, lobe.mean, lobe.cov)?;
            origin.push(Some(i));
        }
    }
    let a = 0.5;
    for (_, lobe) in m.lobes().enumerate().filter(|(i, _)| is_split[*i]) {
        let (lambda, v) = principal_axis(lobe.cov, d);
        let half: Vec<f64> = lobe.weight.iter().map(|w| 0.5 * w).collect();
        let mut cov = lobe.cov.to_vec();
        for r in 0..d {
            for c in 0..d {
                cov[r * d + c] -= a * a * lambda * v[r] * v[c];
            }
        }
        for sign in [1.0, -1.0] {
            let mean: Vec<f64> = (0..d).map(|k| lobe.mean[k] + sign * a * lambda.sqrt() * v[k]).collect();
            out.push(&half, &mean, &cov)?;
            origin.push(None);
        }
    }
    Ok((out, origin))
}

/// Indices of the lobes whose largest |weight| is below `threshold`.
pub fn negligible(m: &Mixture, threshold: f64) -> Vec<usize> {
    (0..m.len()).filter(|&i| m.lobe(i).weight.iter().all(|w| w.abs() < threshold)).collect()
}
