//! Real spherical harmonics and the SH baseline of Sloan, Kautz and Snyder 2002.
//!
//! **Basis** (orthonormal on the sphere, polar axis +z): with `x = cos θ`, the associated
//! Legendre functions `P_l^m` (no Condon–Shortley phase) and
//! `K_l^m = √((2l+1)/(4π) · (l−m)!/(l+m)!)`,
//! `Y_l^0 = K_l^0 P_l^0(x)`, `Y_l^m = √2 K_l^m cos(mφ) P_l^m(x)` and
//! `Y_l^{−m} = √2 K_l^m sin(mφ) P_l^m(x)` for `m > 0`; coefficient `l² + l + m`. Order n holds
//! `l < n`, n² functions.
//!
//! **Projection.** With `L ≈ Σ_i l_i Y_i`, `l_i = ∫ L Y_i dω` (a sum over the full-resolution
//! equirect pixels, each pixel's centre direction times its exact solid angle), and
//! `t_{v,i} = ∫∫ T_v Y_i ds dt = Σ_k T_v[k] Ȳ_{k,i} / R²` (`Ȳ_{k,i}` the mean of `Y_i` over
//! texel k by [`OctGrid`]'s midpoints), relighting is `B(v) = Σ_i t_{v,i} l_i`.

use crate::texels::OctGrid;
use gilo_image::Image;
use gilo_scene::directions::{equirect_direction, equirect_pixel_solid_angle};
use std::f64::consts::PI;

/// The n² real SH values `Y_i(d)` of order n at the unit direction `d`.
pub fn sh_basis(order: usize, d: [f64; 3]) -> Vec<f64> {
    let mut out = vec![0.0; order * order];
    let x = d[2].clamp(-1.0, 1.0);
    let phi = d[1].atan2(d[0]);
    let somx2 = ((1.0 - x) * (1.0 + x)).max(0.0).sqrt();
    // P_m^m = (2m−1)!! (1−x²)^{m/2}, then upward in l.
    let mut pmm = 1.0;
    for m in 0..order {
        if m > 0 {
            pmm *= (2 * m - 1) as f64 * somx2;
        }
        let (mut p_lm2, mut p_lm1) = (0.0, pmm);
        for l in m..order {
            let p = if l == m {
                pmm
            } else if l == m + 1 {
                x * (2 * m + 1) as f64 * pmm
            } else {
                ((2 * l - 1) as f64 * x * p_lm1 - (l + m - 1) as f64 * p_lm2) / (l - m) as f64
            };
            if l > m {
                (p_lm2, p_lm1) = (p_lm1, p);
            }
            let k = normalisation(l, m);
            let base = l * l + l;
            if m == 0 {
                out[base] = k * p;
            } else {
                let mf = m as f64;
                out[base + m] = std::f64::consts::SQRT_2 * k * (mf * phi).cos() * p;
                out[base - m] = std::f64::consts::SQRT_2 * k * (mf * phi).sin() * p;
            }
        }
    }
    out
}

/// `K_l^m = √((2l+1)/(4π) · (l−m)!/(l+m)!)`.
fn normalisation(l: usize, m: usize) -> f64 {
    let ratio: f64 = ((l - m + 1)..=(l + m)).map(|k| 1.0 / k as f64).product();
    ((2 * l + 1) as f64 / (4.0 * PI) * ratio).sqrt()
}

/// `l_i = Σ_pixels L Y_i(ω_pixel) ΔΩ` of an equirect RGB(A) map turned by `rotation_deg`: n²
/// RGB coefficients.
pub fn project_env(image: &Image, rotation_deg: f64, order: usize) -> Vec<[f64; 3]> {
    let (w, h, c) = (image.width, image.height, image.channels);
    let rows: Vec<Vec<[f64; 3]>> = (0..h)
        .map(|j| {
            let d_omega = equirect_pixel_solid_angle(j, w, h);
            let mut acc = vec![[0.0; 3]; order * order];
            for i in 0..w {
                let p = &image.data[(j as usize * w as usize + i as usize) * c..][..3];
                let y = sh_basis(order, equirect_direction(i, j, w, h, rotation_deg));
                for (a, yi) in acc.iter_mut().zip(&y) {
                    (0..3).for_each(|k| a[k] += p[k] as f64 * yi * d_omega);
                }
            }
            acc
        })
        .collect();
    let mut total = vec![[0.0; 3]; order * order];
    for row in rows {
        for (t, r) in total.iter_mut().zip(row) {
            (0..3).for_each(|k| t[k] += r[k]);
        }
    }
    total
}

/// `Ȳ_{k,i} / R²` for every texel k (row-major, n² values each): the weights that project a
/// texel-mean transport onto the basis.
pub fn texel_weights(grid: &OctGrid, order: usize) -> Vec<f64> {
    let n2 = order * order;
    let scale = 1.0 / grid.texels() as f64;
    let mut out = vec![0.0; grid.texels() * n2];
    for k in 0..grid.texels() {
        let subs = grid.sub_directions(k);
        for &d in subs {
            for (o, y) in out[k * n2..(k + 1) * n2].iter_mut().zip(sh_basis(order, d)) {
                *o += y * scale / subs.len() as f64;
            }
        }
    }
    out
}

/// The n²·C SH coefficients `t_{v,i,c}` of one vertex's transport `T[k][c]` (R²·C values).
pub fn project_transport(values: &[f32], channels: usize, weights: &[f64], order: usize) -> Vec<f64> {
    let n2 = order * order;
    let mut out = vec![0.0; n2 * channels];
    for (k, texel) in values.chunks_exact(channels).enumerate() {
        let w = &weights[k * n2..(k + 1) * n2];
        for (c, &t) in texel.iter().enumerate() {
            if t != 0.0 {
                for (i, wi) in w.iter().enumerate() {
                    out[i * channels + c] += t as f64 * wi;
                }
            }
        }
    }
    out
}
