//! pbrt-v4's visible-wavelength sampling: `p(λ) ∝ 1 / cosh²(0.0072 (λ − 538))` on 360–830 nm,
//! drawn by inverting its CDF, and four wavelengths per path with the hero rotated in sample
//! space (`u_j = u + j/4 mod 1`).

/// The sampled range, nm.
pub const VISIBLE_RANGE: [f64; 2] = [360.0, 830.0];

/// Wavelengths per path.
pub const WAVELENGTHS: usize = 4;

const A: f64 = 0.0072;
const MEAN: f64 = 538.0;

/// `tanh(A (λ − 538))` at the ends of [`VISIBLE_RANGE`]: the CDF is `(tanh(A(λ − 538)) − t0) /
/// (t1 − t0)`.
fn ends() -> (f64, f64) {
    ((A * (VISIBLE_RANGE[0] - MEAN)).tanh(), (A * (VISIBLE_RANGE[1] - MEAN)).tanh())
}

/// The density `A / ((t1 − t0) cosh²(A (λ − 538)))` on [`VISIBLE_RANGE`], 0 outside.
pub fn visible_pdf(lambda: f64) -> f64 {
    if !(VISIBLE_RANGE[0]..=VISIBLE_RANGE[1]).contains(&lambda) {
        return 0.0;
    }
    let (t0, t1) = ends();
    let c = (A * (lambda - MEAN)).cosh();
    A / ((t1 - t0) * c * c)
}

/// The wavelength at CDF value `u ∈ [0, 1)`: `538 + atanh(t0 + u (t1 − t0)) / A`.
pub fn sample_visible(u: f64) -> f64 {
    let (t0, t1) = ends();
    (MEAN + (t0 + u * (t1 - t0)).atanh() / A).clamp(VISIBLE_RANGE[0], VISIBLE_RANGE[1])
}

/// Four wavelengths from one uniform `u`, the hero first, rotated in sample space.
pub fn sample_four(u: f64) -> [f64; WAVELENGTHS] {
    std::array::from_fn(|j| sample_visible((u + j as f64 / WAVELENGTHS as f64).fract()))
}
