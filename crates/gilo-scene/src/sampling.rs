//! Seeded direction sampling for ray-traced precomputes: uniform sphere, cosine-weighted
//! hemisphere, and stratified (jittered) points of the unit square. Every draw comes from
//! gilo-core's one generator ([`Rng`]), so a seed fixes every result.

use gilo_core::synthetic::Rng;
use std::f64::consts::PI;

/// A uniform direction on the unit sphere from `(u1, u2) ∈ [0, 1)²`:
/// `z = 1 − 2u1`, `φ = 2πu2` (pdf `1/4π`).
pub fn uniform_sphere(u1: f64, u2: f64) -> [f64; 3] {
    let z = 1.0 - 2.0 * u1;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * PI * u2;
    [r * phi.cos(), r * phi.sin(), z]
}

/// A cosine-weighted direction about `normal` (unit) from `(u1, u2) ∈ [0, 1)²`, by Malley's
/// method: a uniform point of the unit disk (`r = √u1`, `φ = 2πu2`) lifted to the hemisphere
/// (pdf `cos θ / π`).
pub fn cosine_hemisphere(normal: [f64; 3], u1: f64, u2: f64) -> [f64; 3] {
    let (r, phi) = (u1.sqrt(), 2.0 * PI * u2);
    let (x, y) = (r * phi.cos(), r * phi.sin());
    let z = (1.0 - u1).max(0.0).sqrt();
    let [t, b] = tangent_frame(normal);
    [0, 1, 2].map(|k| x * t[k] + y * b[k] + z * normal[k])
}

/// Two unit vectors completing `n` (unit) to a right-handed orthonormal frame (Duff et al. 2017).
pub fn tangent_frame(n: [f64; 3]) -> [[f64; 3]; 2] {
    let sign = 1f64.copysign(n[2]);
    let a = -1.0 / (sign + n[2]);
    let b = n[0] * n[1] * a;
    [[1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]], [b, sign + n[1] * n[1] * a, -n[1]]]
}

/// `nx × ny` jittered points of the unit square, one uniform point in each cell, row by row.
pub fn stratified(nx: usize, ny: usize, rng: &mut Rng) -> Vec<[f64; 2]> {
    (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| [(i as f64 + rng.uniform(0.0, 1.0)) / nx as f64, (j as f64 + rng.uniform(0.0, 1.0)) / ny as f64])
        .collect()
}
