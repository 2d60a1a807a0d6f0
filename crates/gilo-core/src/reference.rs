//! A deliberately plain O(I·J) implementation of apply (MATH.md §2), written straight from the
//! formulas with an explicit inverse and heap matrices: the baseline that the benches compare
//! the real engine against, and a cross-check for tests. Not for production use.

use crate::error::{GiloError, Result};
use crate::mixture::Mixture;

fn invert(a: &[f64], n: usize) -> Option<Vec<f64>> {
    // Gauss–Jordan elimination with partial pivoting.
    let mut m = a.to_vec();
    let mut inv: Vec<f64> = (0..n * n).map(|k| if k / n == k % n { 1.0 } else { 0.0 }).collect();
    for c in 0..n {
        let p = (c..n).max_by(|&x, &y| m[x * n + c].abs().total_cmp(&m[y * n + c].abs()))?;
        if m[p * n + c] == 0.0 {
            return None;
        }
        for k in 0..n {
            m.swap(c * n + k, p * n + k);
            inv.swap(c * n + k, p * n + k);
        }
        let d = m[c * n + c];
        for k in 0..n {
            m[c * n + k] /= d;
            inv[c * n + k] /= d;
        }
        for r in (0..n).filter(|&r| r != c) {
            let f = m[r * n + c];
            for k in 0..n {
                m[r * n + k] -= f * m[c * n + k];
                inv[r * n + k] -= f * inv[c * n + k];
            }
        }
    }
    Some(inv)
}

/// Applies `kernel` to `input` pair by pair with no culling, index or specialisation:
/// `T = Σyy + S`, `μ' = μx + Σxy T⁻¹ (m − μy)`, `Σ' = Σxx − Σxy T⁻¹ Σyx`,
/// `w' = w v N(m; μy, T)`. Output order: input lobe, then kernel lobe. Single channel.
pub fn apply_naive(kernel: &Mixture, input: &Mixture) -> Result<Mixture> {
    let (nx, ny) = kernel.kernel_split("the applied kernel")?;
    if input.dim() != ny || kernel.channels() != 1 || input.channels() != 1 {
        return Err(GiloError::Dimension("apply_naive needs matching dims and one channel".into()));
    }
    let d = nx + ny;
    let mut out = Mixture::new(nx, 1)?;
    for g in input.lobes() {
        for k in kernel.lobes() {
            let at = |r: usize, c: usize| k.cov[r * d + c];
            let t: Vec<f64> = (0..ny * ny).map(|e| at(nx + e / ny, nx + e % ny) + g.cov[e]).collect();
            let ti = invert(&t, ny).ok_or_else(|| GiloError::InvalidArgument("singular T".into()))?;
            let det = {
                let mut l = t.clone();
                if !crate::linalg::cholesky_in_place(&mut l, ny) {
                    return Err(GiloError::InvalidArgument("T not SPD".into()));
                }
                crate::linalg::log_det_from_cholesky(&l, ny).exp()
            };
            let delta: Vec<f64> = (0..ny).map(|e| g.mean[e] - k.mean[nx + e]).collect();
            let ti_delta: Vec<f64> = (0..ny).map(|r| (0..ny).map(|c| ti[r * ny + c] * delta[c]).sum()).collect();
            let maha: f64 = (0..ny).map(|r| delta[r] * ti_delta[r]).sum();
            let density = (-0.5 * maha).exp() / ((2.0 * std::f64::consts::PI).powi(ny as i32) * det).sqrt();
            let mean: Vec<f64> =
                (0..nx).map(|r| k.mean[r] + (0..ny).map(|c| at(r, nx + c) * ti_delta[c]).sum::<f64>()).collect();
            let mut cov = vec![0.0; nx * nx];
            for r in 0..nx {
                for c in 0..nx {
                    let mut s = at(r, c);
                    for a in 0..ny {
                        for b in 0..ny {
                            s -= at(r, nx + a) * ti[a * ny + b] * at(nx + b, c);
                        }
                    }
                    cov[r * nx + c] = s;
                }
            }
            out.push(&[k.weight[0] * g.weight[0] * density], &mean, &cov)?;
        }
    }
    Ok(out)
}
