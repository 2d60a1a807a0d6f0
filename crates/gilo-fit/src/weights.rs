//! The final linear weight solve: with every lobe's mean and covariance fixed, a mixture is linear
//! in its weights, so the weights that best match a reference in linear values, non-negative and
//! with a prescribed total mass, are a convex quadratic programme.
//!
//! Per channel, with design columns `a_i` (lobe i at unit weight, sampled as the reference),
//! Gram matrix `G = AᵀA`, right-hand side `b = Aᵀy` and per-lobe masses `m_i > 0`:
//!
//! ```text
//! min ½ wᵀG w − bᵀw   subject to   w ≥ 0,   Σ m_i w_i = E
//! ```
//!
//! Substituting `v_i = m_i w_i` turns the feasible set into the scaled simplex
//! `{v ≥ 0, Σ v = E}`, onto which the Euclidean projection is exact (sort and threshold, Duchi et
//! al. 2008). The solver is accelerated projected gradient (FISTA, Beck & Teboulle 2009) with
//! step `1/L`, `L` from power iteration on `G'` (with a 5% margin), restarted whenever the
//! objective rises. Every iterate is feasible, so the mass constraint holds to rounding whatever
//! the number of iterations; more iterations only improve the fit.

use gilo_core::{GiloError, Result};

/// Iteration cap of [`nonnegative_weights_with_mass`].
pub const MAX_ITERATIONS: usize = 20_000;

/// The projection of `y` onto `{v ≥ 0, Σ v = total}` (`total ≥ 0`).
pub fn project_to_simplex(y: &[f64], total: f64) -> Vec<f64> {
    if total <= 0.0 || y.is_empty() {
        return vec![0.0; y.len()];
    }
    let mut u = y.to_vec();
    u.sort_by(|a, b| b.total_cmp(a));
    let (mut sum, mut tau) = (0.0, 0.0);
    for (j, &x) in u.iter().enumerate() {
        sum += x;
        let t = (sum - total) / (j + 1) as f64;
        if x - t > 0.0 {
            tau = t;
        }
    }
    y.iter().map(|&x| (x - tau).max(0.0)).collect()
}

/// Minimises `½ wᵀG w − bᵀw` over `w ≥ 0` with `Σ m_i w_i = total` (module docs), from `start`
/// (clamped and projected). `gram` is n×n row-major and symmetric positive semi-definite.
pub fn nonnegative_weights_with_mass(
    gram: &[f64],
    rhs: &[f64],
    mass: &[f64],
    total: f64,
    start: &[f64],
) -> Result<Vec<f64>> {
    let n = rhs.len();
    if gram.len() != n * n || mass.len() != n || start.len() != n {
        return Err(GiloError::Dimension(format!(
            "weight solve: Gram {} entries, rhs {n}, masses {}, start {}",
            gram.len(),
            mass.len(),
            start.len()
        )));
    }
    if mass.iter().any(|m| !(m.is_finite() && *m > 0.0)) || !(total.is_finite() && total >= 0.0) {
        return Err(GiloError::InvalidArgument("weight solve: masses must be positive and the total ≥ 0".into()));
    }
    if gram.iter().chain(rhs).chain(start).any(|v| !v.is_finite()) {
        return Err(GiloError::NonFinite("weight solve input".into()));
    }
    if n == 0 || total == 0.0 {
        return Ok(vec![0.0; n]);
    }
    // In v = m ⊙ w: G' = D⁻¹ G D⁻¹, b' = D⁻¹ b with D = diag(m).
    let g: Vec<f64> = (0..n * n).map(|k| gram[k] / (mass[k / n] * mass[k % n])).collect();
    let b: Vec<f64> = rhs.iter().zip(mass).map(|(x, m)| x / m).collect();
    let apply = |v: &[f64], out: &mut [f64]| {
        for (r, o) in out.iter_mut().enumerate() {
            *o = g[r * n..(r + 1) * n].iter().zip(v).map(|(a, x)| a * x).sum();
        }
    };
    let objective =
        |v: &[f64], gv: &[f64]| v.iter().zip(gv).zip(&b).map(|((x, gx), bx)| 0.5 * x * gx - bx * x).sum::<f64>();
    // L = λmax(G') by power iteration from the all-ones vector (G' ≥ 0 entrywise for
    // non-negative columns, so it is not orthogonal to the top eigenvector).
    let mut x = vec![1.0; n];
    let mut gx = vec![0.0; n];
    let mut lambda = 0.0;
    for _ in 0..100 {
        apply(&x, &mut gx);
        let norm = gx.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            break;
        }
        lambda = norm / x.iter().map(|v| v * v).sum::<f64>().sqrt();
        x.iter_mut().zip(&gx).for_each(|(a, b)| *a = b / norm);
    }
    if lambda <= 0.0 {
        // No column sees the reference: any feasible point is optimal.
        return Ok(project_to_simplex(&vec![total / n as f64; n], total)
            .iter()
            .zip(mass)
            .map(|(v, m)| v / m)
            .collect());
    }
    let step = 1.0 / (1.05 * lambda);
    let start: Vec<f64> = start.iter().zip(mass).map(|(w, m)| w.max(0.0) * m).collect();
    let mut v = project_to_simplex(&start, total);
    let mut gv = vec![0.0; n];
    apply(&v, &mut gv);
    let mut f = objective(&v, &gv);
    let (mut y, mut t) = (v.clone(), 1.0f64);
    let mut gy = vec![0.0; n];
    for _ in 0..MAX_ITERATIONS {
        apply(&y, &mut gy);
        let trial: Vec<f64> = y.iter().zip(&gy).zip(&b).map(|((yi, gi), bi)| yi - step * (gi - bi)).collect();
        let next = project_to_simplex(&trial, total);
        apply(&next, &mut gv);
        let f_next = objective(&next, &gv);
        if f_next > f && t > 1.0 {
            // Momentum overshot: restart from the last iterate.
            y.copy_from_slice(&v);
            t = 1.0;
            continue;
        }
        let moved = next.iter().zip(&v).map(|(a, b)| (a - b).abs()).sum::<f64>();
        let t_next = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
        let beta = (t - 1.0) / t_next;
        y = next.iter().zip(&v).map(|(a, b)| a + beta * (a - b)).collect();
        v = next;
        f = f_next.min(f);
        t = t_next;
        if moved <= 1e-13 * total {
            break;
        }
    }
    Ok(v.iter().zip(mass).map(|(v, m)| v / m).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gilo_core::synthetic::Rng;

    /// The optimum by enumeration: for every support set S, the equality-constrained least
    /// squares on S (a KKT solve), kept if feasible; the best objective wins.
    fn brute_force(a: &[Vec<f64>], y: &[f64], mass: &[f64], total: f64) -> (f64, Vec<f64>) {
        let n = a.len();
        let obj = |w: &[f64]| {
            let r: Vec<f64> = (0..y.len()).map(|p| (0..n).map(|i| a[i][p] * w[i]).sum::<f64>() - y[p]).collect();
            0.5 * r.iter().map(|x| x * x).sum::<f64>()
        };
        let mut best = (f64::INFINITY, vec![]);
        for set in 1u32..(1 << n) {
            let s: Vec<usize> = (0..n).filter(|i| set & (1 << i) != 0).collect();
            let k = s.len();
            // [AᵀA m; mᵀ 0] [w; λ] = [Aᵀy; total], by Gaussian elimination with pivoting.
            let mut mat = vec![vec![0.0; k + 2]; k + 1];
            for (r, &i) in s.iter().enumerate() {
                for (c, &j) in s.iter().enumerate() {
                    mat[r][c] = (0..y.len()).map(|p| a[i][p] * a[j][p]).sum();
                }
                mat[r][k] = mass[i];
                mat[r][k + 1] = (0..y.len()).map(|p| a[i][p] * y[p]).sum();
                mat[k][r] = mass[i];
            }
            mat[k][k + 1] = total;
            for col in 0..=k {
                let piv = (col..=k).max_by(|&p, &q| mat[p][col].abs().total_cmp(&mat[q][col].abs())).unwrap();
                mat.swap(col, piv);
                let pivot = mat[col].clone();
                for (r, row) in mat.iter_mut().enumerate() {
                    if r != col {
                        let f = row[col] / pivot[col];
                        row[col..].iter_mut().zip(&pivot[col..]).for_each(|(x, p)| *x -= f * p);
                    }
                }
            }
            let mut w = vec![0.0; n];
            for (r, &i) in s.iter().enumerate() {
                w[i] = mat[r][k + 1] / mat[r][r];
            }
            if w.iter().all(|&x| x >= -1e-12) {
                let o = obj(&w);
                if o < best.0 {
                    best = (o, w);
                }
            }
        }
        best
    }

    #[test]
    fn matches_enumeration_of_supports_and_keeps_the_mass() {
        let mut rng = Rng::new(5);
        for case in 0..20 {
            let n = 2 + case % 4;
            let pixels = 12;
            let a: Vec<Vec<f64>> = (0..n).map(|_| (0..pixels).map(|_| rng.uniform(0.0, 1.0)).collect()).collect();
            let y: Vec<f64> = (0..pixels).map(|_| rng.uniform(0.0, 2.0)).collect();
            let mass: Vec<f64> = (0..n).map(|_| rng.uniform(0.5, 2.0)).collect();
            let total = rng.uniform(0.1, 5.0);
            let gram: Vec<f64> = (0..n * n).map(|k| (0..pixels).map(|p| a[k / n][p] * a[k % n][p]).sum()).collect();
            let rhs: Vec<f64> = (0..n).map(|i| (0..pixels).map(|p| a[i][p] * y[p]).sum()).collect();
            let w = nonnegative_weights_with_mass(&gram, &rhs, &mass, total, &vec![1.0; n]).unwrap();
            let kept: f64 = w.iter().zip(&mass).map(|(w, m)| w * m).sum();
            assert!((kept - total).abs() < 1e-12 * total, "case {case}: mass {kept} vs {total}");
            assert!(w.iter().all(|&x| x >= 0.0));
            let (best, reference) = brute_force(&a, &y, &mass, total);
            let r: Vec<f64> = (0..pixels).map(|p| (0..n).map(|i| a[i][p] * w[i]).sum::<f64>() - y[p]).collect();
            let ours = 0.5 * r.iter().map(|x| x * x).sum::<f64>();
            assert!(ours <= best + 1e-8 * (1.0 + best), "case {case}: {ours} vs {best} ({w:?} vs {reference:?})");
        }
    }

    #[test]
    fn projection_lands_on_the_simplex() {
        let p = project_to_simplex(&[3.0, -1.0, 0.5, 2.0], 2.0);
        assert!((p.iter().sum::<f64>() - 2.0).abs() < 1e-15 && p.iter().all(|&x| x >= 0.0));
        assert_eq!(p, vec![1.5, 0.0, 0.0, 0.5]);
        assert!(nonnegative_weights_with_mass(&[1.0], &[1.0], &[0.0], 1.0, &[1.0]).is_err());
    }
}
