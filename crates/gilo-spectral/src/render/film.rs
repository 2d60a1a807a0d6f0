//! Rendering an image: rayon over 8×8 tiles, every pixel sample seeded from
//! `(seed, pixel, sample)` alone and tiles gathered in order, so the bits do not depend on the
//! thread count; the film keeps per-pixel sums of XYZ and of the squares of linear sRGB.

use super::estimator::Estimator;
use super::integrator::trace;
use super::scene::Scene;
use crate::colour::xyz_to_linear_srgb;
use gilo_core::synthetic::Rng;
use gilo_core::{GiloError, Result};
use gilo_image::Image;
use rayon::prelude::*;
use std::ops::Range;

/// Tile side, pixels.
pub const TILE: u32 = 8;

/// What a render does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderSettings {
    /// The spectral estimator.
    pub estimator: Estimator,
    /// Surface vertices per path.
    pub max_depth: usize,
    /// The seed of every random choice.
    pub seed: u64,
}

/// Per-pixel sums of a render.
#[derive(Debug, Clone, PartialEq)]
pub struct Film {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
    /// Samples per pixel so far.
    pub spp: u32,
    /// `Σ XYZ` per pixel, row-major.
    pub sum: Vec<[f64; 3]>,
    /// `Σ (linear sRGB)²` per pixel, for the variance of the mean sRGB.
    pub sum_sq: Vec<[f64; 3]>,
}

/// SplitMix64's output for `x`.
fn mix(x: u64) -> u64 {
    Rng::new(x).next_u64()
}

/// The generator of stream `stream` (0: geometry, 1: wavelengths) of one pixel sample.
pub fn sample_rng(seed: u64, pixel: u64, sample: u32, stream: u64) -> Rng {
    Rng::new(mix(mix(mix(mix(seed) ^ pixel) ^ sample as u64) ^ stream))
}

impl Film {
    /// An empty film.
    pub fn new(width: u32, height: u32) -> Self {
        let n = width as usize * height as usize;
        Self { width, height, spp: 0, sum: vec![[0.0; 3]; n], sum_sq: vec![[0.0; 3]; n] }
    }

    /// Adds another film's samples.
    pub fn add(&mut self, other: &Film) {
        self.spp += other.spp;
        for (a, b) in self.sum.iter_mut().zip(&other.sum) {
            (0..3).for_each(|c| a[c] += b[c]);
        }
        for (a, b) in self.sum_sq.iter_mut().zip(&other.sum_sq) {
            (0..3).for_each(|c| a[c] += b[c]);
        }
    }

    /// The per-pixel mean XYZ.
    pub fn mean(&self) -> Vec<[f64; 3]> {
        let n = self.spp.max(1) as f64;
        self.sum.iter().map(|s| s.map(|v| v / n)).collect()
    }

    /// The per-pixel standard error of the mean linear sRGB.
    pub fn srgb_standard_error(&self) -> Vec<[f64; 3]> {
        let n = self.spp.max(1) as f64;
        self.sum
            .iter()
            .zip(&self.sum_sq)
            .map(|(s, q)| {
                let mean = xyz_to_linear_srgb(s.map(|v| v / n));
                std::array::from_fn(|c| ((q[c] / n - mean[c].powi(2)).max(0.0) / (n - 1.0).max(1.0)).sqrt())
            })
            .collect()
    }

    fn image(&self, f: impl Fn([f64; 3]) -> [f64; 3]) -> Result<Image> {
        let data = self.mean().into_iter().flat_map(|x| f(x).map(|v| v as f32)).collect();
        Image::from_data(self.width, self.height, 3, data)
    }

    /// The mean as an XYZ image.
    pub fn xyz_image(&self) -> Result<Image> {
        self.image(|x| x)
    }

    /// The mean as a linear-sRGB image.
    pub fn srgb_image(&self) -> Result<Image> {
        self.image(xyz_to_linear_srgb)
    }
}

/// Renders samples `samples` of every pixel; `on_tile` is called as each tile finishes.
pub fn render(
    scene: &Scene,
    settings: &RenderSettings,
    samples: Range<u32>,
    on_tile: &(dyn Fn() + Sync),
) -> Result<Film> {
    let (w, h) = scene.size;
    let (tx, ty) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let tiles: Vec<Vec<(u32, [[f64; 3]; 2])>> = (0..tx * ty)
        .into_par_iter()
        .map(|t| {
            let mut spectrum = settings.estimator.state(&scene.observer);
            let (x0, y0) = ((t % tx) * TILE, (t / tx) * TILE);
            let mut out = Vec::with_capacity((TILE * TILE) as usize);
            for y in y0..(y0 + TILE).min(h) {
                for x in x0..(x0 + TILE).min(w) {
                    let pixel = y * w + x;
                    let (mut s, mut q) = ([0.0; 3], [0.0; 3]);
                    for k in samples.clone() {
                        let mut geometry = sample_rng(settings.seed, pixel as u64, k, 0);
                        let mut wavelengths = sample_rng(settings.seed, pixel as u64, k, 1);
                        let jitter = (geometry.uniform(0.0, 1.0), geometry.uniform(0.0, 1.0));
                        let at = (x as f64 + jitter.0, y as f64 + jitter.1);
                        let v =
                            trace(scene, spectrum.as_mut(), &mut geometry, &mut wavelengths, at, settings.max_depth)?;
                        if v.iter().any(|c| !c.is_finite()) {
                            return Err(GiloError::NonFinite(format!("pixel ({x}, {y}) sample {k}: XYZ {v:?}")));
                        }
                        let rgb = xyz_to_linear_srgb(v);
                        for c in 0..3 {
                            s[c] += v[c];
                            q[c] += rgb[c] * rgb[c];
                        }
                    }
                    out.push((pixel, [s, q]));
                }
            }
            on_tile();
            Ok(out)
        })
        .collect::<Result<_>>()?;
    let mut film = Film::new(w, h);
    film.spp = samples.len() as u32;
    for (pixel, [s, q]) in tiles.into_iter().flatten() {
        film.sum[pixel as usize] = s;
        film.sum_sq[pixel as usize] = q;
    }
    Ok(film)
}
