//! sRGB albedo → reflectance spectrum, after Jakob and Hanika 2019 ("A Low-Dimensional Function
//! Space for Efficient Spectral Upsampling"): `r(λ) = S(c₀t² + c₁t + c₂)` with the sigmoid
//! `S(x) = ½ + x / (2√(1 + x²))` and `t = (λ − 360) / 470` on 360–830 nm.
//!
//! The three coefficients are fitted per albedo by damped Gauss–Newton (Levenberg–Marquardt) on
//! the linear-sRGB residual of the reflectance seen under D65, `M · ∫ [x̄, ȳ, z̄] r D65 / ∫ ȳ D65`
//! (the paper builds a table with the CIELAB residual; one small solve per material needs no
//! table). The spectrum is then fitted as a non-negative 1-d Gaussian mixture on 300–830 nm, the
//! form every estimator uses.

use crate::colour::{cmf_table, embedded_illuminant, xyz_to_linear_srgb};
use crate::spectrum_fit::fit_spectrum;
use crate::table::{Table, grid};
use gilo_core::{GiloError, Mixture, Result};
use gilo_fit::curve::CurveBudget;

/// The sigmoid `S(x) = ½ + x / (2√(1 + x²))` of Jakob and Hanika 2019, Eq. 3.
pub fn sigmoid(x: f64) -> f64 {
    0.5 + x / (2.0 * (1.0 + x * x).sqrt())
}

/// `S(c₀t² + c₁t + c₂)` at λ nm, `t = (λ − 360) / 470`.
pub fn sigmoid_polynomial(c: [f64; 3], lambda: f64) -> f64 {
    let t = (lambda - 360.0) / 470.0;
    sigmoid((c[0] * t + c[1]) * t + c[2])
}

/// The linear-sRGB colour of reflectances under D65 on a 5 nm grid.
struct Observer {
    lambda: Vec<f64>,
    /// `[x̄, ȳ, z̄](λ) D65(λ) / Σ ȳ D65` per grid point.
    weights: Vec<[f64; 3]>,
}

impl Observer {
    fn new() -> Self {
        let cmf = cmf_table();
        let d65 = embedded_illuminant("D65").expect("D65 is embedded");
        let lambda = grid(360.0, 830.0, 5.0);
        let mut weights: Vec<[f64; 3]> =
            lambda.iter().map(|&l| [0, 1, 2].map(|c| cmf.value(c, l) * d65.value(0, l))).collect();
        let norm: f64 = weights.iter().map(|w| w[1]).sum();
        weights.iter_mut().for_each(|w| w.iter_mut().for_each(|v| *v /= norm));
        Self { lambda, weights }
    }

    fn rgb(&self, c: [f64; 3]) -> [f64; 3] {
        let mut xyz = [0.0; 3];
        for (&l, w) in self.lambda.iter().zip(&self.weights) {
            let r = sigmoid_polynomial(c, l);
            (0..3).for_each(|k| xyz[k] += w[k] * r);
        }
        xyz_to_linear_srgb(xyz)
    }
}

/// Solves the 3×3 system `a x = b` by Cramer's rule (`a` is SPD here: `JᵀJ + μI`).
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> [f64; 3] {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    [0, 1, 2].map(|k| {
        let mut m = a;
        (0..3).for_each(|r| m[r][k] = b[r]);
        det(m) / d
    })
}

/// The sigmoid-polynomial coefficients whose reflectance under D65 has the linear-sRGB colour
/// `rgb` (each in [0, 1]), and the remaining residual norm.
pub fn fit_coefficients(rgb: [f64; 3]) -> Result<([f64; 3], f64)> {
    if rgb.iter().any(|v| !v.is_finite()) {
        return Err(GiloError::NonFinite(format!("albedo {rgb:?} is not finite")));
    }
    if rgb.iter().any(|v| !(0.0..=1.0).contains(v)) {
        return Err(GiloError::InvalidArgument(format!("albedo {rgb:?} must lie in [0, 1]")));
    }
    let obs = Observer::new();
    let residual = |c: [f64; 3]| {
        let got = obs.rgb(c);
        [0, 1, 2].map(|k| got[k] - rgb[k])
    };
    let norm = |r: [f64; 3]| r.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (mut c, mut mu) = ([0.0; 3], 1e-3);
    let mut r = residual(c);
    for _ in 0..100 {
        if norm(r) < 1e-7 {
            break;
        }
        const H: f64 = 1e-5;
        let jac: [[f64; 3]; 3] = [0, 1, 2].map(|k| {
            let (mut up, mut down) = (c, c);
            up[k] += H;
            down[k] -= H;
            let (a, b) = (residual(up), residual(down));
            [0, 1, 2].map(|i| (a[i] - b[i]) / (2.0 * H))
        }); // jac[k][i] = ∂r_i/∂c_k
        let mut jtj = [[0.0; 3]; 3];
        let mut jtr = [0.0; 3];
        for a in 0..3 {
            for b in 0..3 {
                jtj[a][b] = (0..3).map(|i| jac[a][i] * jac[b][i]).sum();
            }
            jtj[a][a] += mu;
            jtr[a] = -(0..3).map(|i| jac[a][i] * r[i]).sum::<f64>();
        }
        let step = solve3(jtj, jtr);
        let trial = [0, 1, 2].map(|k| c[k] + step[k]);
        let rt = residual(trial);
        if step.iter().all(|v| v.is_finite()) && norm(rt) < norm(r) {
            (c, r, mu) = (trial, rt, (mu * 0.3).max(1e-12));
        } else {
            mu *= 10.0;
            if mu > 1e8 {
                break;
            }
        }
    }
    Ok((c, norm(r)))
}

/// A linear-sRGB albedo as a non-negative 1-d Gaussian mixture of `lobes` lobes: the fitted
/// sigmoid polynomial sampled every 5 nm over 300–830 nm and fitted (module docs).
pub fn albedo_mixture(rgb: [f64; 3], lobes: usize) -> Result<Mixture> {
    let (c, _) = fit_coefficients(rgb)?;
    let lambda = grid(300.0, 830.0, 5.0);
    let values = lambda.iter().map(|&l| sigmoid_polynomial(c, l)).collect();
    let t = Table::single("reflectance", lambda, values)?;
    Ok(fit_spectrum(&t, 0, CurveBudget::Lobes(lobes))?.mixture)
}
