//! The closed-form Dirichlet solution on the unit disk (the Poisson integral).
//!
//! With `z = φ/2π` counter-clockwise from `+x` (the built-in `disk`),
//! `u(r, θ) = ∫₀¹ P(r, θ, z) g(z) dz`, `P(r, θ, z) = (1 − r²)/(1 − 2r cos(θ − 2πz) + r²)`.
//!
//! `P(r, θ, ·)` is the density of the wrapped Cauchy distribution in `φ = 2πz` with location θ
//! and concentration r, whose inverse CDF is `φ(t) = θ + 2 atan(c · tan(π(t − ½)))`,
//! `c = (1 − r)/(1 + r)`. Substituting `z = φ(t)/2π` gives `u = ∫₀¹ g(φ(t)/2π mod 1) dt`: the
//! kernel's peak near `r → 1` is absorbed by the change of variables, and adaptive
//! Gauss–Legendre in `t` resolves what remains of `g`.

use gilo_core::Result;
use gilo_core::quadrature;
use gilo_image::Frame;
use gilo_image::Image;
use rayon::prelude::*;
use std::f64::consts::{PI, TAU};

/// The bbox of the unit disk, `(−1, −1, 1, 1)`.
pub const BBOX: [f64; 4] = [-1.0, -1.0, 1.0, 1.0];

/// `P(r, θ, z) = (1 − r²)/(1 − 2r cos(θ − 2πz) + r²)`, normalised so that `∫₀¹ P dz = 1`.
pub fn poisson_kernel(r: f64, theta: f64, z: f64) -> f64 {
    (1.0 - r * r) / (1.0 - 2.0 * r * (theta - TAU * z).cos() + r * r)
}

/// `u(r, θ) = ∫₀¹ P(r, θ, z) g(z) dz` for `0 ≤ r < 1` (see the [module docs](self)), to an
/// absolute tolerance of about `10⁻¹⁰·max|g|`; for `r ≥ 1` the boundary value `g(θ/2π mod 1)`.
pub fn closed_form(g: &dyn Fn(f64) -> f64, r: f64, theta: f64) -> f64 {
    let zeta = (theta / TAU).rem_euclid(1.0);
    if r >= 1.0 {
        return g(zeta);
    }
    let c = (1.0 - r) / (1.0 + r);
    let z_of = |t: f64| (zeta + (c * (PI * (t - 0.5)).tan()).atan() / PI).rem_euclid(1.0);
    quadrature::integrate_adaptive(|t| g(z_of(t)), 0.0, 1.0, 8, 1e-10)
}

/// [`closed_form`] at the point `(x, y)`, with `r = |(x, y)|`, `θ = atan2(y, x)`.
pub fn closed_form_at(g: &dyn Fn(f64) -> f64, p: [f64; 2]) -> f64 {
    closed_form(g, p[0].hypot(p[1]), p[1].atan2(p[0]))
}

/// The closed form on the W×H grid over [`BBOX`] (the render convention of [`Frame`]),
/// W×H×1, 0 at pixel centres with `r ≥ 1` and wherever `g` gives a non-finite value.
pub fn closed_form_image(g: &(dyn Fn(f64) -> f64 + Sync), width: u32, height: u32) -> Result<Image> {
    let grid = Frame::new(width, height, BBOX)?;
    let data = (0..grid.pixels())
        .into_par_iter()
        .map(|p| {
            let c = grid.centre_of(p);
            if c[0].hypot(c[1]) >= 1.0 {
                return 0.0;
            }
            let u = closed_form_at(g, c);
            if u.is_finite() { u as f32 } else { 0.0 }
        })
        .collect();
    Image::from_data(width, height, 1, data)
}

/// The closed form on the W×H grid over [`BBOX`] for boundary values tabulated at
/// `z_k = k/n` (`samples[k] = g(z_k)`), by the periodic trapezoid rule
/// `u = (1/n) Σ_k P(r, θ, z_k) g(z_k)`: cheap for a `g` of many lobes, and accurate while the
/// spacing `1/n` resolves both `g` and `P(r, θ, ·)`, whose width is about `(1 − r)/2π`. Pixels
/// with centres at `r ≥ 1` are 0.
pub fn closed_form_image_tabulated(samples: &[f64], width: u32, height: u32) -> Result<Image> {
    if samples.is_empty() || samples.iter().any(|v| !v.is_finite()) {
        return Err(gilo_core::GiloError::InvalidArgument(
            "the tabulated boundary values must be finite and non-empty".into(),
        ));
    }
    let grid = Frame::new(width, height, BBOX)?;
    let n = samples.len() as f64;
    let data = (0..grid.pixels())
        .into_par_iter()
        .map(|p| {
            let c = grid.centre_of(p);
            let (r, theta) = (c[0].hypot(c[1]), c[1].atan2(c[0]));
            if r >= 1.0 {
                return 0.0;
            }
            let u: f64 = samples.iter().enumerate().map(|(k, g)| poisson_kernel(r, theta, k as f64 / n) * g).sum();
            (u / n) as f32
        })
        .collect();
    Image::from_data(width, height, 1, data)
}

/// One flag per pixel of the W×H grid on [`BBOX`]: whether its centre lies within `radius` of
/// the origin.
pub fn within(width: u32, height: u32, radius: f64) -> Result<Vec<bool>> {
    let grid = Frame::new(width, height, BBOX)?;
    Ok((0..grid.pixels()).map(|p| grid.centre_of(p)).map(|c| c[0].hypot(c[1]) <= radius).collect())
}

/// Relative L2 error `‖u − exact‖ / ‖exact‖` over the pixels of the W×H grid on [`BBOX`] whose
/// centres lie within `radius` of the origin (the r ≤ 0.95 metric).
pub fn rel_l2_within(u: &Image, exact: &Image, radius: f64) -> Result<f64> {
    gilo_image::metrics::rel_l2(u, exact, Some(&within(u.width, u.height, radius)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Direct trapezoid rule on the periodic kernel (spectrally accurate for smooth periodic g).
    fn direct(g: &dyn Fn(f64) -> f64, r: f64, theta: f64, n: usize) -> f64 {
        (0..n).map(|k| (k as f64 + 0.5) / n as f64).map(|z| poisson_kernel(r, theta, z) * g(z)).sum::<f64>() / n as f64
    }

    #[test]
    fn substitution_matches_direct_quadrature() {
        let g = |z: f64| (TAU * z).cos() + 0.5 * (3.0 * TAU * z).sin() + (-(z - 0.4f64).powi(2) / 0.01).exp();
        for &(r, th) in &[(0.0, 0.0), (0.3, 1.0), (0.8, -2.0), (0.97, 2.5), (0.995, 0.3)] {
            let a = closed_form(&g, r, th);
            let b = direct(&g, r, th, 200_000);
            assert!((a - b).abs() < 1e-8, "r={r} θ={th}: {a} vs {b}");
        }
    }

    #[test]
    fn tabulated_closed_form_matches_the_adaptive_one() {
        let g = |z: f64| (-(z - 0.3f64).powi(2) / (2.0 * 0.02f64.powi(2))).exp() - 0.5 * (TAU * z).sin();
        let samples: Vec<f64> = (0..8192).map(|k| g(k as f64 / 8192.0)).collect();
        let a = closed_form_image(&g, 24, 24).unwrap();
        let b = closed_form_image_tabulated(&samples, 24, 24).unwrap();
        let grid = Frame::new(24, 24, BBOX).unwrap();
        for p in 0..grid.pixels() {
            let c = grid.centre_of(p);
            if c[0].hypot(c[1]) <= 0.95 {
                assert!((a.data[p] - b.data[p]).abs() < 1e-5, "pixel {p}: {} vs {}", a.data[p], b.data[p]);
            }
        }
        assert!(closed_form_image_tabulated(&[], 4, 4).is_err());
    }

    #[test]
    fn harmonic_polynomials_are_reproduced() {
        // g = cos(2πkz) ⇒ u = r^k cos(kθ); the constant 1 ⇒ u = 1.
        for k in 0..4 {
            let g = move |z: f64| (TAU * k as f64 * z).cos();
            for &(r, th) in &[(0.5, 0.7), (0.9, 2.0), (0.999, -1.0)] {
                let u = closed_form(&g, r, th);
                let exact = r.powi(k) * (k as f64 * th).cos();
                assert!((u - exact).abs() < 1e-9, "k={k} r={r}: {u} vs {exact}");
            }
        }
    }
}
