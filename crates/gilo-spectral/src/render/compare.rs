//! Equal-time comparison of the estimators against the reference (the paper's Figs. 26–27,
//! measured): colour error after each progressive pass, and render time against depth.
//!
//! Errors are per pixel against the reference mean, under a white of D65 chromaticity whose
//! luminance is the reference's 99th-percentile Y:
//! - ΔE₀₀ (CIEDE2000) per pixel, its mean and 95th percentile;
//! - the linear-sRGB relative MSE `(Σ (x − r)² − Σ σ_r²) / Σ r²` over pixels and channels,
//!   where `σ_r²` is the reference's own variance of the mean (from its per-pixel sample
//!   variance; the reference uses another seed, so its error is independent and this subtracts
//!   it from the expectation). `raw_rel_mse` keeps it in.

use super::estimator::Estimator;
use super::film::{Film, RenderSettings, render};
use super::scene::Scene;
use crate::colour::{delta_e_xyz, xyz_to_linear_srgb};
use gilo_core::Result;
use serde::Serialize;
use std::time::Instant;

/// D65's white point, Y = 1.
pub const D65_WHITE: [f64; 3] = [0.95047, 1.0, 1.08883];

/// The colour error of an image against the reference.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ColourError {
    /// Mean ΔE₀₀.
    pub mean_delta_e: f64,
    /// 95th-percentile ΔE₀₀.
    pub p95_delta_e: f64,
    /// Linear-sRGB relative MSE less the reference's own variance (module docs).
    pub rel_mse: f64,
    /// The same without the correction.
    pub raw_rel_mse: f64,
}

/// The reference a comparison measures against.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Mean XYZ per pixel.
    pub mean: Vec<[f64; 3]>,
    /// Σ over pixels and sRGB channels of the variance of the mean.
    pub srgb_variance: f64,
    /// The CIELAB white.
    pub white: [f64; 3],
}

impl Reference {
    /// From a reference film.
    pub fn new(film: &Film) -> Self {
        let mean = film.mean();
        let mut ys: Vec<f64> = mean.iter().map(|x| x[1]).collect();
        ys.sort_by(f64::total_cmp);
        let y99 = ys[((ys.len() - 1) as f64 * 0.99) as usize].max(1e-12);
        let srgb_variance = film.srgb_standard_error().iter().flatten().map(|se| se * se).sum();
        Self { mean, srgb_variance, white: D65_WHITE.map(|v| v * y99) }
    }

    /// The reference's own error as a relative MSE: its variance of the mean over `Σ r²`.
    pub fn own_rel_mse(&self) -> f64 {
        let den: f64 = self.mean.iter().map(|x| xyz_to_linear_srgb(*x).iter().map(|v| v * v).sum::<f64>()).sum();
        self.srgb_variance / den.max(f64::MIN_POSITIVE)
    }

    /// ΔE₀₀ of each pixel of `xyz`.
    pub fn delta_e(&self, xyz: &[[f64; 3]]) -> Vec<f64> {
        xyz.iter().zip(&self.mean).map(|(a, b)| delta_e_xyz(*a, *b, self.white)).collect()
    }

    /// The errors of an image.
    pub fn error(&self, xyz: &[[f64; 3]]) -> ColourError {
        let mut de = self.delta_e(xyz);
        let mean_delta_e = de.iter().sum::<f64>() / de.len() as f64;
        de.sort_by(f64::total_cmp);
        let p95_delta_e = de[((de.len() - 1) as f64 * 0.95) as usize];
        let (mut num, mut den) = (0.0, 0.0);
        for (a, b) in xyz.iter().zip(&self.mean) {
            let (a, b) = (xyz_to_linear_srgb(*a), xyz_to_linear_srgb(*b));
            for c in 0..3 {
                num += (a[c] - b[c]).powi(2);
                den += b[c] * b[c];
            }
        }
        let den = den.max(f64::MIN_POSITIVE);
        ColourError { mean_delta_e, p95_delta_e, rel_mse: (num - self.srgb_variance) / den, raw_rel_mse: num / den }
    }
}

/// The error after one progressive pass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Checkpoint {
    /// Render seconds so far (error evaluation excluded).
    pub seconds: f64,
    /// Samples per pixel so far.
    pub spp: u32,
    /// The error of the image so far.
    pub error: ColourError,
}

/// One estimator's equal-time run.
#[derive(Debug, Clone)]
pub struct EqualTimeRun {
    /// The estimator.
    pub estimator: Estimator,
    /// The accumulated film.
    pub film: Film,
    /// The error after each pass.
    pub checkpoints: Vec<Checkpoint>,
}

impl EqualTimeRun {
    /// Render seconds in all.
    pub fn seconds(&self) -> f64 {
        self.checkpoints.last().map_or(0.0, |c| c.seconds)
    }

    /// Camera paths per second.
    pub fn paths_per_second(&self) -> f64 {
        (self.film.width * self.film.height) as f64 * self.film.spp as f64 / self.seconds().max(1e-9)
    }

    /// The final error.
    pub fn error(&self) -> ColourError {
        self.checkpoints.last().expect("a run has one pass at least").error
    }
}

/// Renders progressive passes until `budget` seconds of rendering are spent: the first pass is
/// 1 spp, each later one as many samples as there are so far (the spp doubles, so the
/// checkpoints spread evenly on a log time axis), capped by the time left at the rate so far;
/// the run stops when not one more sample fits. Samples are numbered on from pass to pass, so
/// the result equals one render of the final spp.
pub fn equal_time(
    scene: &Scene,
    settings: &RenderSettings,
    budget: f64,
    reference: &Reference,
    on_pass: &dyn Fn(u32, f64),
) -> Result<EqualTimeRun> {
    let (w, h) = scene.size;
    let mut film = Film::new(w, h);
    let (mut seconds, mut checkpoints) = (0.0, Vec::new());
    loop {
        let per_sample = seconds / film.spp.max(1) as f64;
        let left = budget - seconds;
        let next = if film.spp == 0 {
            1
        } else {
            let fits = (left / per_sample.max(1e-12)).floor().min(u32::MAX as f64) as u32;
            fits.min(film.spp)
        };
        if next == 0 {
            break;
        }
        let start = Instant::now();
        let pass = render(scene, settings, film.spp..film.spp + next, &|| {})?;
        seconds += start.elapsed().as_secs_f64();
        film.add(&pass);
        checkpoints.push(Checkpoint { seconds, spp: film.spp, error: reference.error(&film.mean()) });
        on_pass(film.spp, seconds);
    }
    Ok(EqualTimeRun { estimator: settings.estimator, film, checkpoints })
}

/// Seconds to render `spp` samples per pixel at `settings` (the figure after the paper's Fig. 26).
pub fn render_seconds(scene: &Scene, settings: &RenderSettings, spp: u32) -> Result<f64> {
    let start = Instant::now();
    render(scene, settings, 0..spp, &|| {})?;
    Ok(start.elapsed().as_secs_f64())
}
