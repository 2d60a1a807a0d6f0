//! Directions: the equal-area octahedral map of the unit square onto the sphere (Clarberg 2008,
//! in the convention of pbrt-v4's `EqualAreaSquareToSphere`: the square's centre is +z, its
//! corners −z), and the equirectangular convention of environment maps.
//!
//! The octahedral map preserves area up to a constant, so `dω = 4π ds dt` exactly: a density
//! over the square is a density over directions divided by 4π.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// The direction of the point `(s, t) ∈ [0, 1]²` (a unit vector; the pole of the map is +z).
///
/// With `u = 2s − 1`, `v = 2t − 1`, `d = 1 − (|u| + |v|)` and `r = 1 − |d|`:
/// `φ = (π/4)((|v| − |u|)/r + 1)`, `z = sign(d)(1 − r²)`, and
/// `(x, y) = (sign(u) cos φ, sign(v) sin φ) · r √(2 − r²)`.
pub fn square_to_sphere(s: f64, t: f64) -> [f64; 3] {
    let (u, v) = (2.0 * s - 1.0, 2.0 * t - 1.0);
    let (au, av) = (u.abs(), v.abs());
    let signed_distance = 1.0 - (au + av);
    let r = 1.0 - signed_distance.abs();
    let phi = if r == 0.0 { 1.0 } else { (av - au) / r + 1.0 } * FRAC_PI_4;
    let z = (1.0 - r * r).copysign(signed_distance);
    let ring = r * (2.0 - r * r).max(0.0).sqrt();
    [phi.cos().copysign(u) * ring, phi.sin().copysign(v) * ring, z]
}

/// The inverse of [`square_to_sphere`] for a unit vector `d`: `(s, t) ∈ [0, 1]²`.
pub fn sphere_to_square(d: [f64; 3]) -> [f64; 2] {
    let [x, y, z] = d.map(f64::abs);
    let r = (1.0 - z).max(0.0).sqrt();
    let (a, b) = (x.max(y), x.min(y));
    let mut phi = if a == 0.0 { 0.0 } else { (b / a).atan() / FRAC_PI_2 };
    if x < y {
        phi = 1.0 - phi;
    }
    let mut v = phi * r;
    let mut u = r - v;
    if d[2] < 0.0 {
        (u, v) = (1.0 - v, 1.0 - u);
    }
    [(u.copysign(d[0]) + 1.0) / 2.0, (v.copysign(d[1]) + 1.0) / 2.0]
}

/// The solid angle per unit area of the octahedral square: `dω / (ds dt) = 4π`.
pub const OCTAHEDRAL_AREA_ELEMENT: f64 = 4.0 * PI;

/// The direction of pixel centre (i, j) of a W×H equirectangular map, row 0 at the top (an
/// interface): `θ = π(j + ½)/H` from +y, `φ = 2π(i + ½)/W + rotation`,
/// `ω = (sin θ cos φ, cos θ, sin θ sin φ)`.
pub fn equirect_direction(i: u32, j: u32, width: u32, height: u32, rotation_deg: f64) -> [f64; 3] {
    equirect_to_sphere((i as f64 + 0.5) / width as f64, (j as f64 + 0.5) / height as f64, rotation_deg)
}

/// The direction of the continuous equirectangular point `(s, t) ∈ [0, 1]²` (`s` across, `t`
/// down): `θ = π t`, `φ = 2π s + rotation`, `ω = (sin θ cos φ, cos θ, sin θ sin φ)`.
pub fn equirect_to_sphere(s: f64, t: f64, rotation_deg: f64) -> [f64; 3] {
    let theta = PI * t;
    let phi = 2.0 * PI * s + rotation_deg.to_radians();
    [theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()]
}

/// The inverse of [`equirect_to_sphere`] for a unit vector: `(s, t)` with `s ∈ [0, 1)` (wrapped)
/// and `t ∈ [0, 1]`.
pub fn sphere_to_equirect(d: [f64; 3], rotation_deg: f64) -> [f64; 2] {
    let t = d[1].clamp(-1.0, 1.0).acos() / PI;
    let s = ((d[2].atan2(d[0]) - rotation_deg.to_radians()) / (2.0 * PI)).rem_euclid(1.0);
    [if s >= 1.0 { 0.0 } else { s }, t]
}

/// The solid angle of row j of a W×H equirectangular map's pixels:
/// `(2π/W) (cos θ_j − cos θ_{j+1})`, exact for the pixel's latitude band.
pub fn equirect_pixel_solid_angle(j: u32, width: u32, height: u32) -> f64 {
    let (t0, t1) = (PI * j as f64 / height as f64, PI * (j + 1) as f64 / height as f64);
    2.0 * PI / width as f64 * (t0.cos() - t1.cos())
}
