//! Small dense linear algebra on row-major `n×n` blocks (n ≤ [`MAX_DIM`]), stored in flat slices.
//!
//! Every routine takes its size at run time and is `#[inline(always)]`, so callers that know the
//! size at compile time (the const-generic pair kernels in [`crate::pairwise`]) get fully
//! unrolled code from the same single implementation.

/// Largest supported dimension of a Gaussian (the design fixes 1..=8).
pub const MAX_DIM: usize = 8;

/// `ln(2π)`.
pub const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// In-place lower Cholesky factorisation `A = L Lᵀ` of the `n×n` row-major block `a`.
///
/// Only the lower triangle of `a` is read; on success the lower triangle holds `L` and the strict
/// upper triangle is zeroed. Returns `false` when a pivot is not strictly positive and finite,
/// i.e. `A` is not numerically positive definite.
#[inline(always)]
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut diag = a[j * n + j];
        for k in 0..j {
            diag -= a[j * n + k] * a[j * n + k];
        }
        if !(diag > 0.0 && diag.is_finite()) {
            return false;
        }
        let ljj = diag.sqrt();
        a[j * n + j] = ljj;
        let inv = 1.0 / ljj;
        for i in (j + 1)..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s * inv;
        }
        for i in 0..j {
            a[i * n + j] = 0.0;
        }
    }
    true
}

/// Solves `L x = b` in place (forward substitution) for a lower-triangular `L` from
/// [`cholesky_in_place`].
#[inline(always)]
pub fn forward_solve_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Solves `Lᵀ x = b` in place (back substitution) for a lower-triangular `L`.
#[inline(always)]
pub fn backward_solve_transposed_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in (i + 1)..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}

/// Solves `M x = b` in place for an SPD `M` (`n × n`, row-major, overwritten by its Cholesky
/// factor); false when `M` is not numerically positive definite or `x` is not finite.
pub fn spd_solve_in_place(m: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    if !cholesky_in_place(m, n) {
        return false;
    }
    forward_solve_in_place(m, n, b);
    backward_solve_transposed_in_place(m, n, b);
    b.iter().all(|v| v.is_finite())
}

/// Ridge-regularised normal equations: adds `λ = relative · mean(diag G)` to the diagonal of the
/// Gram matrix `G = BᵀB` and solves `(G + λI) x = Bᵀt` in place ([`spd_solve_in_place`]); false
/// when even the regularised system is not positive definite.
pub fn ridge_solve_in_place(gram: &mut [f64], n: usize, rhs: &mut [f64], relative: f64) -> bool {
    let ridge = relative * (0..n).map(|a| gram[a * n + a]).sum::<f64>().max(f64::MIN_POSITIVE) / n as f64;
    (0..n).for_each(|a| gram[a * n + a] += ridge);
    spd_solve_in_place(gram, n, rhs)
}

/// `ln |A|` from the Cholesky factor of `A`: `2 Σ ln L_ii`.
#[inline(always)]
pub fn log_det_from_cholesky(l: &[f64], n: usize) -> f64 {
    let mut s = 0.0;
    for i in 0..n {
        s += l[i * n + i].ln();
    }
    2.0 * s
}

/// Squared norm of a vector.
#[inline(always)]
pub fn norm_squared(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum()
}

/// `ln N(δ; 0, A)` from the Cholesky factor `L` of `A` and the whitened residual `u = L⁻¹ δ`:
/// `−½ (n ln 2π + ln|A| + ‖u‖²)` (MATH.md §8).
#[inline(always)]
pub fn log_normal_from_whitened(l: &[f64], n: usize, u: &[f64]) -> f64 {
    -0.5 * (n as f64 * LN_2PI + log_det_from_cholesky(l, n) + norm_squared(&u[..n]))
}

/// Checks that the `n×n` block is symmetric to a relative tolerance, and positive definite.
///
/// Returns a human-readable reason on failure.
pub fn check_spd(a: &[f64], n: usize) -> Result<(), String> {
    if let Some(v) = a[..n * n].iter().find(|v| !v.is_finite()) {
        return Err(format!("entry {v} is not finite"));
    }
    for i in 0..n {
        for j in 0..i {
            let (aij, aji) = (a[i * n + j], a[j * n + i]);
            let scale = (a[i * n + i].abs() * a[j * n + j].abs()).sqrt();
            if (aij - aji).abs() > 1e-10 * scale.max(f64::MIN_POSITIVE) {
                return Err(format!("not symmetric: [{i}][{j}]={aij} but [{j}][{i}]={aji}"));
            }
        }
    }
    let mut l = [0.0; MAX_DIM * MAX_DIM];
    l[..n * n].copy_from_slice(&a[..n * n]);
    if !cholesky_in_place(&mut l, n) {
        return Err("Cholesky factorisation failed: not positive definite".into());
    }
    Ok(())
}

/// Conservative eigenvalue bounds of an SPD block from its Cholesky factor `L`:
/// `λ_max ≤ tr(A) = ‖L‖²_F` and `λ_min ≥ 1 / tr(A⁻¹) = 1 / ‖L⁻¹‖²_F`.
///
/// Used by the culling index, where only valid bounds (not tight ones) matter.
pub fn eigen_bounds_from_cholesky(l: &[f64], n: usize) -> (f64, f64) {
    let trace = norm_squared(&l[..n * n]);
    let mut inv_frob = 0.0;
    let mut col = [0.0; MAX_DIM];
    for j in 0..n {
        col[..n].fill(0.0);
        col[j] = 1.0;
        forward_solve_in_place(l, n, &mut col[..n]);
        inv_frob += norm_squared(&col[..n]);
    }
    (1.0 / inv_frob, trace)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_reconstructs_and_solves() {
        let a = [4.0, 2.0, 0.4, 2.0, 3.0, 0.5, 0.4, 0.5, 2.0];
        let mut l = a;
        assert!(cholesky_in_place(&mut l, 3));
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| l[i * 3 + k] * l[j * 3 + k]).sum();
                assert!((s - a[i * 3 + j]).abs() < 1e-14);
            }
        }
        let mut b = [1.0, -2.0, 0.5];
        forward_solve_in_place(&l, 3, &mut b);
        backward_solve_transposed_in_place(&l, 3, &mut b);
        for i in 0..3 {
            let s: f64 = (0..3).map(|k| a[i * 3 + k] * b[k]).sum();
            assert!((s - [1.0, -2.0, 0.5][i]).abs() < 1e-13);
        }
        let (lo, hi) = eigen_bounds_from_cholesky(&l, 3);
        assert!(lo > 0.0 && lo <= 1.2 && hi >= 5.5);
    }

    #[test]
    fn rejects_indefinite_and_asymmetric() {
        assert!(check_spd(&[1.0, 2.0, 2.0, 1.0], 2).is_err());
        assert!(check_spd(&[1.0, 0.5, 0.4, 1.0], 2).is_err());
        assert!(check_spd(&[1.0, f64::NAN, f64::NAN, 1.0], 2).is_err());
        assert!(check_spd(&[1e-12, 0.0, 0.0, 1e12], 2).is_ok());
    }
}
