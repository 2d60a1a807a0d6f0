//! An equirectangular environment at full resolution as a piecewise-constant radiance (each
//! pixel's RGB over its exact latitude–longitude cell, [`equirect_pixel_solid_angle`]), with
//! luminance importance sampling.
//!
//! A pixel is drawn with probability `P_ij = Y_ij ΔΩ_j / Σ Y ΔΩ` (Rec. 709 luminance `Y`),
//! through a row marginal and per-row conditional CDFs, then a direction uniformly in solid
//! angle inside it (`φ` uniform over the pixel's column, `cos θ` uniform over its band), so
//! `p(ω) = P_ij / ΔΩ_j = Y_ij / Σ Y ΔΩ`.

use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use gilo_scene::directions::{equirect_pixel_solid_angle, sphere_to_equirect};
use std::f64::consts::PI;

/// Rec. 709 luminance.
pub fn luminance(rgb: [f64; 3]) -> f64 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// A full-resolution equirect environment with its sampling tables.
#[derive(Debug, Clone)]
pub struct EnvSampler {
    width: usize,
    height: usize,
    rotation_deg: f64,
    rgb: Vec<[f64; 3]>,
    /// Cumulative row weights `Σ_{j' ≤ j} Σ_i Y ΔΩ`, normalised to end at 1.
    rows: Vec<f64>,
    /// Per row, the cumulative column weights, normalised to end at 1.
    columns: Vec<f64>,
    /// `Σ Y ΔΩ`.
    total: f64,
}

/// Checks an environment image: 3 (RGB) or 4 (RGBA) channels, finite non-negative radiance,
/// at least 2×1 pixels.
pub fn check_env_image(image: &Image) -> Result<()> {
    if !matches!(image.channels, 3 | 4) {
        return Err(GiloError::Format(format!(
            "an environment map needs RGB or RGBA channels, this image has {}",
            image.channels
        )));
    }
    if image.width < 2 || image.height < 1 {
        return Err(GiloError::Dimension(format!("environment map of {}x{} pixels", image.width, image.height)));
    }
    if let Some(k) = image.data.iter().position(|v| !v.is_finite() || *v < 0.0) {
        let p = k / image.channels;
        return Err(GiloError::NonFinite(format!(
            "radiance {} at pixel ({}, {}) is not a finite non-negative number",
            image.data[k],
            p % image.width as usize,
            p / image.width as usize
        )));
    }
    Ok(())
}

impl EnvSampler {
    /// The sampler of an equirect image (see [`check_env_image`]) turned by `rotation_deg`
    /// about +y (added to φ, as [`gilo_scene::EnvMap`]).
    pub fn new(image: &Image, rotation_deg: f64) -> Result<Self> {
        check_env_image(image)?;
        if !rotation_deg.is_finite() {
            return Err(GiloError::InvalidArgument(format!("--env-rotate {rotation_deg} is not finite")));
        }
        let (w, h, c) = (image.width as usize, image.height as usize, image.channels);
        let rgb: Vec<[f64; 3]> = image.data.chunks_exact(c).map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
        let mut columns = Vec::with_capacity(w * h);
        let mut rows = Vec::with_capacity(h);
        let mut total = 0.0;
        for j in 0..h {
            let d_omega = equirect_pixel_solid_angle(j as u32, w as u32, h as u32);
            let mut acc = 0.0;
            let start = columns.len();
            for i in 0..w {
                acc += luminance(rgb[j * w + i]).max(0.0) * d_omega;
                columns.push(acc);
            }
            if acc > 0.0 {
                columns[start..].iter_mut().for_each(|x| *x /= acc);
            }
            total += acc;
            rows.push(total);
        }
        if total > 0.0 {
            rows.iter_mut().for_each(|x| *x /= total);
        }
        Ok(Self { width: w, height: h, rotation_deg, rgb, rows, columns, total })
    }

    /// The pixel holding direction `d` (unit).
    fn pixel_of(&self, d: [f64; 3]) -> usize {
        let [s, t] = sphere_to_equirect(d, self.rotation_deg);
        let i = ((s * self.width as f64) as usize).min(self.width - 1);
        let j = ((t * self.height as f64) as usize).min(self.height - 1);
        j * self.width + i
    }

    /// The radiance in direction `d` (unit).
    pub fn radiance(&self, d: [f64; 3]) -> [f64; 3] {
        self.rgb[self.pixel_of(d)]
    }

    /// The solid-angle density of [`EnvSampler::sample`] at `d` (0 for a black map).
    pub fn pdf(&self, d: [f64; 3]) -> f64 {
        if self.total <= 0.0 { 0.0 } else { luminance(self.radiance(d)).max(0.0) / self.total }
    }

    /// True when the map has any luminance to sample.
    pub fn can_sample(&self) -> bool {
        self.total > 0.0
    }

    /// A direction drawn with density [`EnvSampler::pdf`] (only when [`EnvSampler::can_sample`]).
    pub fn sample(&self, rng: &mut Rng) -> [f64; 3] {
        let pick = |cdf: &[f64], u: f64| cdf.partition_point(|&x| x <= u).min(cdf.len() - 1);
        let j = pick(&self.rows, rng.uniform(0.0, 1.0));
        let i = pick(&self.columns[j * self.width..(j + 1) * self.width], rng.uniform(0.0, 1.0));
        let (w, h) = (self.width as f64, self.height as f64);
        let phi = 2.0 * PI * (i as f64 + rng.uniform(0.0, 1.0)) / w + self.rotation_deg.to_radians();
        let (c0, c1) = ((PI * j as f64 / h).cos(), (PI * (j + 1) as f64 / h).cos());
        let cos_theta = c0 + (c1 - c0) * rng.uniform(0.0, 1.0);
        let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
        [sin_theta * phi.cos(), cos_theta, sin_theta * phi.sin()]
    }

    /// The brightest pixel's luminance over the map's mean luminance `Σ Y ΔΩ / 4π` (a sun gives
    /// thousands; 0 for a black map).
    pub fn peak_to_mean(&self) -> f64 {
        let peak = self.rgb.iter().map(|&p| luminance(p)).fold(0.0, f64::max);
        if self.total > 0.0 { peak * 4.0 * PI / self.total } else { 0.0 }
    }

    /// `∫ L dω` per channel (the exact integral of the piecewise-constant map).
    pub fn integral(&self) -> [f64; 3] {
        let mut sum = [0.0; 3];
        for j in 0..self.height {
            let d_omega = equirect_pixel_solid_angle(j as u32, self.width as u32, self.height as u32);
            for p in &self.rgb[j * self.width..(j + 1) * self.width] {
                (0..3).for_each(|c| sum[c] += p[c] * d_omega);
            }
        }
        sum
    }
}
